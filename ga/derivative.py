"""Symbolic differentiation of expression trees.

``derivative(expr, "x")`` returns a new :class:`~ga.tree.Expr` – built from the same node kinds
(``const var neg + - * / ^``) – whose value is ∂f/∂x.  The normals of the analytic renderer
(:mod:`workbench.studies.analytic`) are its values at the hit points, so they are exact up to rounding,
not finite differences.

Algorithm
---------
One forward sweep over the postfix tuple.  The derivative of node ``i`` is kept as a *rope*: a
short list of pieces, each a new node, a reference to an original subtree (a slice of the input
tuple) or a reference to the rope of a child's derivative.  Ropes share their pieces, so the
sweep costs O(1) per node whatever the shape of the tree; one final iterative flattening writes
the postfix tuple of the result.  Nothing recurses: a 100,000-node chain is differentiated like a
ten-node tree.  The *result* can be larger than the input – a product rule copies both factors,
so a chain of products of x-dependent factors has a derivative of quadratic size; beyond
:data:`MAX_DERIVATIVE_NODES` a ``ValueError`` says so.

Subtrees that do not contain the variable have derivative zero and are pruned, and ``1``
factors are never written (d/dx of ``x`` is the marker *one*), so that ``d/dx (a*x + b)`` is the
one node ``a`` rather than ``0*x + a*1 + 0``.

Rules (u, v are the operands, u', v' their derivatives)
-------------------------------------------------------
========  ===================================================================================
``-u``    ``-u'``
``u±v``   ``u' ± v'``
``u*v``   ``u'*v + u*v'``
``u/v``   ``u'/v - (u/v)*(v'/v)`` – every division is by ``v`` itself, so the derivative passes
          through exactly the same protected divisions as the function (see below)
``u^v``   constant exponent ``c`` (a variable-free subtree, folded to its value): ``0`` for
          ``c = 0``, ``u'`` for ``c = 1``, ``c*u^(c-1)*u'`` for integer ``c``,
          ``c*(u*u)^((c-1)/2)*u'`` for fractional ``c`` (see below); exponent containing the
          variable:
          ``ValueError`` – ``u^v · ln u`` needs a logarithm, which the node set does not have
          (the breeder never puts a variable into an exponent, the paper's rule).
========  ===================================================================================

Protected semantics
-------------------
The function differentiated is the one :func:`ga.evaluate.evaluate` computes (its rules 1–4):
values clamped to ``[-1e300, 1e300]``, denominators with ``|v| < 1e-12`` replaced by
``copysign(1e-12, v)``, the sign-preserving power ``sign(u)·|u|^c`` (``|u|^c`` for even integer
``c``), NaN only from NaN input.  Wherever no guard is active the derivative tree's value is the
derivative of that protected function, exactly (up to rounding) – in particular for a negative
base with a fractional exponent, where it is ``c·|u|^(c−1)`` (the derivative of the protected
``sign(u)|u|^c``, not NaN).  The guards themselves are thin, and inside them the derivative tree
is evaluated with the *same* protected operators, so it is finite wherever the function is:

* **division guard** (``|v| < 1e-12``): the tree gives ``u'/v̂ − (u/v̂)(v'/v̂)`` with the
  guarded ``v̂ = ±1e-12``; the protected function is locally ``u/v̂`` with ``v̂`` constant, whose
  derivative lacks the second term.  Only inside this band do the two differ.
* **power at u = 0 with c < 1**: the true derivative is infinite; the tree gives the clamped
  ``±1e300`` (``0^negative`` clamps), or ``0`` where a factor ``u'`` is zero.
* **clamp** (``|f| = 1e300``): the protected function is flat there; the tree gives the
  derivative of the unclamped function (itself clamped).
* **variable exponents**: ``u^v`` with ``v`` depending on other variables only is
  differentiated by ``v·u^(v−1)·u'`` – exact where ``u > 0`` or ``v`` is an integer (see
  :func:`_power_general`); ``v`` depending on the variable itself raises ``ValueError``.

Constants of the result are renamed ``a1, a2, …`` in order of first use, as every operator of
``ga`` returns its trees, so the result always prints as postfix.

Examples
--------
>>> from ga import X, Y, const
>>> from ga.derivative import derivative
>>> a = const("a1", 3.0)
>>> f = a * X * X + Y
>>> derivative(f, "y").size
1
>>> derivative(f, "x").size   # a1*x + a1*x: no 0 terms, no factors of 1
7
"""

from __future__ import annotations

import struct

import numpy as np

from .evaluate import evaluate
from .tree import ARITY, VARIABLES, Expr, Node

__all__ = ["derivative", "gradient", "MAX_DERIVATIVE_NODES"]

#: Largest derivative tree :func:`derivative` will write.  A product chain ``((x*x)*x)*x…`` of n
#: nodes has a derivative of about n²/2 nodes (every level copies the subtree below it – a
#: flat tree cannot share); beyond this limit a ``ValueError`` says so instead of filling memory.
MAX_DERIVATIVE_NODES = 5_000_000

# Markers for the two derivatives that are not written as trees.
_ZERO = None
_ONE = -1


def _literal(value: float) -> Node:
    # Named after the value's bits, as ga.tree names literals, so equal values share a name and a
    # derivative's constants never clash with each other.
    value = float(value)
    return Node("const", f"k{struct.pack('<d', value).hex()}", value)


class _Ropes:
    """Derivative pieces: rope ``r`` is ``items[r]``, a list of pieces, of ``sizes[r]`` nodes.

    A piece is a :class:`Node`, ``("s", i)`` – the original subtree rooted at ``i`` – or
    ``("r", k)`` – rope ``k``.
    """

    def __init__(self, expr: Expr):
        self.nodes = expr.nodes
        self.starts = expr.starts
        self.items: list[list] = []
        self.sizes: list[int] = []

    def subtree_size(self, i: int) -> int:
        return i - self.starts[i] + 1

    def piece_size(self, piece) -> int:
        if isinstance(piece, Node):
            return 1
        kind, k = piece
        return self.subtree_size(k) if kind == "s" else self.sizes[k]

    def new(self, *pieces) -> int:
        self.items.append(list(pieces))
        self.sizes.append(sum(self.piece_size(p) for p in pieces))
        if self.sizes[-1] > MAX_DERIVATIVE_NODES:
            raise ValueError(
                f"the derivative would have more than {MAX_DERIVATIVE_NODES:,} nodes "
                "(a flat tree copies every shared factor); differentiate a smaller tree"
            )
        return len(self.items) - 1

    def flatten(self, rope: int) -> tuple[Node, ...]:
        out: list[Node] = []
        nodes = self.nodes
        stack = [iter(self.items[rope])]
        while stack:
            piece = next(stack[-1], None)
            if piece is None:
                stack.pop()
            elif isinstance(piece, Node):
                out.append(piece)
            elif piece[0] == "s":
                k = piece[1]
                out.extend(nodes[self.starts[k] : k + 1])
            else:
                stack.append(iter(self.items[piece[1]]))
        return tuple(out)


def _fold_constant(expr: Expr, index: int) -> float:
    """Value of a variable-free subtree under the protected semantics."""
    sub = expr.subtree(index)
    zero = np.zeros(1)
    return float(evaluate(sub, zero, zero, zero)[0])


def derivative(expr: Expr, var: str) -> Expr:
    """The partial derivative ∂f/∂``var`` of a tree, as a tree.

    Parameters
    ----------
    expr : Expr
        The function f(x, y, z).
    var : {"x", "y", "z"}
        The variable to differentiate by.

    Returns
    -------
    Expr
        A tree built from the same node kinds, constants renamed ``a1, a2, …`` in order of
        first use.  A function that does not depend on ``var`` gives the one-node tree ``0``.

    Raises
    ------
    ValueError
        If ``var`` is not a variable name, if an exponent depends on ``var`` (that needs a
        logarithm, which trees cannot express), or if the result would exceed
        :data:`MAX_DERIVATIVE_NODES` nodes.

    Notes
    -----
    See the module docstring for the rules and how they treat the protected operators.  The
    result is not simplified beyond pruning zero terms and unit factors.
    """
    if not isinstance(expr, Expr):
        raise TypeError(f"expr must be a ga.Expr, not {type(expr).__name__}")
    if var not in VARIABLES:
        raise ValueError(f"var must be one of {', '.join(VARIABLES)}, not {var!r}")
    nodes = expr.nodes
    starts = expr.starts
    ropes = _Ropes(expr)
    n = len(nodes)
    # dep[i]: the subtree at i contains the variable; has_vars[i]: it contains any variable.
    dep = [False] * n
    has_vars = [False] * n
    d: list = [_ZERO] * n
    for i, node in enumerate(nodes):
        kind = node.kind
        arity = ARITY[kind]
        if arity == 0:
            if kind == "var":
                has_vars[i] = True
                if node.name == var:
                    dep[i] = True
                    d[i] = _ONE
            continue
        if arity == 1:
            c = i - 1
            dep[i], has_vars[i] = dep[c], has_vars[c]
            if dep[i]:
                d[i] = _neg(ropes, d[c])
            continue
        b = i - 1
        a = starts[b] - 1
        dep[i] = dep[a] or dep[b]
        has_vars[i] = has_vars[a] or has_vars[b]
        if not dep[i]:
            continue
        da, db = d[a], d[b]
        if kind == "+":
            d[i] = _add(ropes, da, db)
        elif kind == "-":
            d[i] = _sub(ropes, da, db)
        elif kind == "*":
            d[i] = _add(ropes, _mul(ropes, da, ("s", b)), _mul(ropes, ("s", a), db))
        elif kind == "/":
            # u'/v - (u/v)*(v'/v): every division is by v itself, as in the function.
            first = _div(ropes, da, ("s", b))
            second = _ZERO
            if db is not _ZERO:
                quotient = ropes.new(("s", i))  # the node u/v itself
                second = _mul(ropes, ("r", quotient), _div(ropes, db, ("s", b)))
            d[i] = _sub(ropes, first, second)
        else:  # "^"
            if dep[b]:
                raise ValueError(
                    f"node {i}: the exponent of '^' depends on {var}; its derivative needs a "
                    "logarithm, which expression trees cannot express"
                )
            if has_vars[b]:
                # Exponent depends on another variable only: d/dx u^v = v u^(v-1) u'.
                d[i] = _power_general(ropes, a, b, da)
            else:
                d[i] = _power_constant(ropes, a, _fold_constant(expr, b), da)
    root = d[n - 1]
    if root is _ZERO:
        out = Expr((_literal(0.0),), _trusted=True)
    elif root is _ONE:
        out = Expr((_literal(1.0),), _trusted=True)
    elif isinstance(root, tuple):  # an original subtree
        out = expr.subtree(root[1])
    else:
        out = Expr(ropes.flatten(root), _trusted=True)
    return out.renamed_constants()


def gradient(expr: Expr) -> tuple[Expr, Expr, Expr]:
    """``(∂f/∂x, ∂f/∂y, ∂f/∂z)`` as three trees (see :func:`derivative`)."""
    return tuple(derivative(expr, v) for v in VARIABLES)  # type: ignore[return-value]


# -- rope algebra with zero / one pruning --------------------------------------------------------
# A derivative value is _ZERO, _ONE, a rope id (int >= 0) or ("s", i), an original subtree.


def _piece(value):
    if isinstance(value, tuple):
        return value
    if value is _ONE:
        return _literal(1.0)
    return ("r", value)


def _neg(ropes: _Ropes, a):
    if a is _ZERO:
        return _ZERO
    if a is _ONE:
        return ropes.new(_literal(-1.0))
    return ropes.new(_piece(a), Node("neg"))


def _add(ropes: _Ropes, a, b):
    if a is _ZERO:
        return b
    if b is _ZERO:
        return a
    return ropes.new(_piece(a), _piece(b), Node("+"))


def _sub(ropes: _Ropes, a, b):
    if b is _ZERO:
        return a
    if a is _ZERO:
        return _neg(ropes, b)
    return ropes.new(_piece(a), _piece(b), Node("-"))


def _mul(ropes: _Ropes, a, b):
    if a is _ZERO or b is _ZERO:
        return _ZERO
    if a is _ONE:
        return b
    if b is _ONE:
        return a
    return ropes.new(_piece(a), _piece(b), Node("*"))


def _div(ropes: _Ropes, a, b):
    if a is _ZERO:
        return _ZERO
    return ropes.new(_piece(a), _piece(b), Node("/"))


def _power_constant(ropes: _Ropes, a: int, c: float, da):
    """d/dx u^c for a constant exponent c, following ga.evaluate's protected power.

    The protected power is ``sign(u)·|u|^c`` unless c is an even integer (then ``|u|^c = u^c``).
    Its derivative is ``c·u^(c−1)`` for integer c – right for either sign of u, because ``c−1``
    has the other parity – and ``c·|u|^(c−1)`` for fractional c, written ``c·(u*u)^((c−1)/2)``:
    the base ``u*u`` is never negative, so no sign is flipped.
    """
    if da is _ZERO or c == 0.0:
        return _ZERO
    if c == 1.0:
        return da
    u = ("s", a)
    if c == 2.0:
        core = ropes.new(_literal(2.0), u, Node("*"))
    elif c == int(c):
        core = ropes.new(_literal(c), u, _literal(c - 1.0), Node("^"), Node("*"))
    else:
        core = ropes.new(_literal(c), u, u, Node("*"), _literal((c - 1.0) / 2.0), Node("^"), Node("*"))
    return _mul(ropes, core, da)


def _power_general(ropes: _Ropes, a: int, b: int, da):
    """d/dx u^v where v depends on other variables only: ``v · u^(v−1) · u'``.

    Exact where ``u > 0`` and wherever ``v`` is integer-valued; for a negative base and a
    fractional exponent the protected power's derivative is ``v·|u|^(v−1)``, which this
    expression gives with the sign of u (no single tree without a conditional serves both
    cases).  The breeder never puts variables into exponents, so bred trees never meet this.
    """
    if da is _ZERO:
        return _ZERO
    u, v = ("s", a), ("s", b)
    core = ropes.new(v, u, v, _literal(1.0), Node("-"), Node("^"), Node("*"))
    return _mul(ropes, core, da)
