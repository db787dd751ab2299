"""Simplification for display: constant folding and removal of identities, values unchanged.

:func:`simplify` rewrites a tree bottom-up in one iterative pass (no recursion, linear time):

* an operator whose operands are all numbers is replaced by its value, computed by
  :func:`ga.evaluate.evaluate` itself, so that the protected semantics (division by ~0, powers
  of negative numbers …) are reproduced exactly; a fold whose value is not finite is skipped;
* the identities ``a * 1``, ``1 * a``, ``a / 1``, ``a - 0``, ``a ^ 1`` → ``a`` and ``--a`` → ``a``
  – each only if the evaluator really treats it as one: every candidate rule is probed once
  against :func:`evaluate` on extreme and ordinary values (±0, ±1e-300, ±2.5, ±1e300 …) and
  kept only if every result is **bit for bit** the same.

The probe is bitwise because the protected division tells ``-0`` from ``+0`` (``1/+0`` is
``+1e12``, ``1/-0`` is ``-1e12``).  That rules out ``a + 0 → a`` and ``0 + a → a`` (``-0 + 0`` is
``+0``) and ``0 - a → -a`` (``0 - 0`` is ``+0``, ``-0`` is ``-0``): with them, ``1/(x + 0)``
would change sign at ``x = -0``.  They are candidates all the same, so an evaluator without
that distinction would get them.

No other algebra (no reassociation, no ``a * 0 → 0``), so the simplified tree evaluates to the
same float64 values as the original, bit for bit.
"""

from __future__ import annotations

import functools
import math

import numpy as np

from .evaluate import evaluate
from .tree import Expr, Node

__all__ = ["simplify", "identity_rules"]

# (operator, which operand is the number, the number, result: "a" or "neg a")
_CANDIDATES = (
    ("+", "right", 0.0, "a"),
    ("+", "left", 0.0, "a"),
    ("-", "right", 0.0, "a"),
    ("-", "left", 0.0, "neg"),
    ("*", "right", 1.0, "a"),
    ("*", "left", 1.0, "a"),
    ("/", "right", 1.0, "a"),
    ("^", "right", 1.0, "a"),
)

_PROBES = np.array([0.0, -0.0, 1e-300, -1e-300, 1e-8, -1e-8, 0.5, -0.5, 1.0, -1.0, 2.5, -2.5,
                    3.0, -3.0, 1e10, -1e10, 1e300, -1e300])


def _evaluate(expr: Expr, x: np.ndarray) -> np.ndarray:
    zeros = np.zeros_like(x)
    return np.asarray(evaluate(expr, x, zeros, zeros), dtype=float)


@functools.lru_cache(maxsize=1)
def identity_rules() -> frozenset:
    """The identities that :func:`ga.evaluate.evaluate` honours exactly, probed once.

    Returns
    -------
    frozenset of tuple
        ``(operator, side, number, result)`` entries, e.g. ``("*", "right", 1.0, "a")`` for
        ``a * 1 = a``, plus ``("neg", "", 0.0, "a")`` when ``--a = a``.
    """
    x = Expr((Node("var", "x"),))
    reference = _evaluate(x, _PROBES)
    rules = set()
    for op, side, number, result in _CANDIDATES:
        c = Expr((Node("const", "c", number),))
        tree = Expr((c + x if side == "left" else x + c).nodes[:-1] + (Node(op),))
        want = -reference if result == "neg" else reference
        got = _evaluate(tree, _PROBES)
        if _same_bits(got, want):
            rules.add((op, side, number, result))
    if _same_bits(_evaluate(-(-x), _PROBES), reference):
        rules.add(("neg", "", 0.0, "a"))
    return frozenset(rules)


def _same_bits(a: np.ndarray, b: np.ndarray) -> bool:
    return a.shape == b.shape and bool(np.all(a.view(np.int64) == b.view(np.int64)))


def _fold(nodes: list[Node]) -> float | None:
    value = float(_evaluate(Expr(nodes), np.zeros(1))[0])
    return value if math.isfinite(value) else None


def simplify(expr: Expr) -> Expr:
    """Fold constants and remove identities without changing the function's values.

    Parameters
    ----------
    expr : Expr

    Returns
    -------
    Expr
        The simplified tree, constants renamed ``a1, a2, …``.

    Examples
    --------
    >>> from ga import X, const
    >>> from ga.postfix import to_postfix
    >>> to_postfix(simplify(X * const("a1", 1.0) + const("a2", 2.0) * const("a3", 3.0)))
    'xa1+'
    >>> to_postfix(simplify(-(-(X / const("a1", 1.0))) - const("a2", 0.0)))
    'x'
    """
    rules = identity_rules()
    out: list[Node] = []  # postfix, with dead entries
    dead: list[bool] = []
    # stack items: [start in out, constant value or None, root index in out, operand item of a neg]
    stack: list[tuple] = []

    def push_node(node: Node, start: int, value, inner=None):
        out.append(node)
        dead.append(False)
        stack.append((start, value, len(out) - 1, inner))

    def negate(item, node: Node):
        start, value, root, inner = item
        if value is not None:
            folded = _fold([out[root], node])
            if folded is not None:
                del out[start:], dead[start:]
                push_node(Node("const", "a", folded), start, folded)
                return
        if inner is not None and ("neg", "", 0.0, "a") in rules:
            dead[root] = True  # --a: drop the inner neg and this one
            stack.append((start,) + tuple(inner[1:]))
            return
        push_node(node, start, None, item)

    for node in expr.nodes:
        arity = node.arity
        if arity == 0:
            push_node(node, len(out), node.value if node.kind == "const" else None)
        elif arity == 1:
            negate(stack.pop(), node)
        else:
            right = stack.pop()
            left = stack.pop()
            lv, rv = left[1], right[1]
            if lv is not None and rv is not None:
                folded = _fold([out[left[2]], out[right[2]], node])
                if folded is not None:
                    del out[left[0]:], dead[left[0]:]
                    push_node(Node("const", "a", folded), left[0], folded)
                    continue
            if rv is not None and (node.kind, "right", rv, "a") in rules:
                del out[right[0]:], dead[right[0]:]  # a constant is one node, at the end
                stack.append(left)
                continue
            if lv is not None and (node.kind, "left", lv, "a") in rules:
                dead[left[2]] = True
                stack.append((left[0],) + tuple(right[1:]))
                continue
            if lv is not None and (node.kind, "left", lv, "neg") in rules:
                dead[left[2]] = True
                negate((left[0],) + tuple(right[1:]), Node("neg"))
                continue
            push_node(node, left[0], None)
    return Expr(n for n, d in zip(out, dead) if not d).renamed_constants()
