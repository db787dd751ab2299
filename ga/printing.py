"""Printing expression trees: the paper's postfix notation and a readable infix form.

:func:`to_postfix` writes what :func:`ga.postfix.parse_postfix` reads back (see :mod:`ga.postfix`
for the notation and its rules); :func:`to_infix` shows the tree's grouping with parentheses.

This module imports nothing from ``ga``: it reads a tree only through ``expr.nodes`` (each node's
``kind``, ``name``, ``value`` and ``arity``) and ``expr.starts``, so that :class:`ga.tree.Expr`
can print itself (its ``repr``) and :mod:`ga.postfix` can build trees, without either importing
the other.  Both re-export these functions; ``ga.postfix.to_postfix`` stays the usual spelling.

Examples
--------
>>> from ga.postfix import parse_postfix
>>> from ga.printing import to_infix, to_postfix
>>> e = parse_postfix("xx*a1-", {"a1": 2.0})
>>> to_postfix(e), to_postfix(e, sep=" "), to_infix(e), to_infix(e, values=True)
('xx*a1-', 'x x * a1 -', 'x*x - a1', 'x*x - 2')
"""

from __future__ import annotations

__all__ = ["CONSTANT_LETTERS", "is_constant_name", "to_infix", "to_postfix"]

#: Letters that start a constant's name (``a12``): any but x, y, z.
CONSTANT_LETTERS = frozenset("abcdefghijklmnopqrstuvw")


def is_constant_name(name: str) -> bool:
    """True if ``name`` is a valid constant token: a letter a–w followed by digits (``a12``)."""
    return (
        len(name) >= 2
        and name[0] in CONSTANT_LETTERS
        and name[1:].isascii()
        and name[1:].isdigit()
    )


def _postfix_tokens(expr: "Expr") -> list[tuple[str, int]]:
    """Tokens of ``expr`` with the stack depth after each one."""
    out: list[tuple[str, int]] = []
    depth = 0
    for node in expr.nodes:
        kind = node.kind
        if kind == "const" or kind == "var":
            depth += 1
            out.append((node.name, depth))
        elif kind == "neg":
            # Rule U lets '-' mean negation only when it is the sole operand.
            out.append(("-" if depth == 1 else "~", depth))
        else:
            depth -= 1
            out.append((kind, depth))
    return out


def to_postfix(expr: "Expr", *, width: int | None = None, sep: str = "") -> str:
    """Print ``expr`` in the paper's postfix notation.

    Parameters
    ----------
    expr : Expr
        The tree.  Constant names must be valid tokens (letter + digits, see
        :func:`is_constant_name`); :meth:`ga.Expr.renamed_constants` gives such names.
    width : int, optional
        Break into lines of about this many characters.  A line is broken only after a token
        that leaves two or more operands on the stack (rule L), so a line may be longer when
        the tree offers no such place (e.g. a long chain of negations).
    sep : str, default: ""
        Put between tokens (``" "`` for a spaced form); the paper writes none.

    Returns
    -------
    str
        One line (or several joined by ``"\\n"`` if ``width`` is given), no trailing newline.

    Raises
    ------
    ValueError
        If a constant's name is not a valid token.
    """
    tokens = _postfix_tokens(expr)
    for node in expr.nodes:
        if node.kind == "const" and not is_constant_name(node.name):
            raise ValueError(
                f"constant name {node.name!r} cannot be printed in postfix; "
                "use expr.renamed_constants() first"
            )
    if width is None:
        return sep.join(t for t, _ in tokens)
    lines: list[str] = []
    current: list[str] = []
    length = 0
    for token, depth in tokens:
        current.append(token)
        length += len(token) + len(sep)
        if length >= width and depth >= 2:
            lines.append(sep.join(current))
            current, length = [], 0
    if current:
        lines.append(sep.join(current))
    return "\n".join(lines)


# Precedence for infix printing: higher binds tighter.
_PREC = {"+": 1, "-": 1, "*": 2, "/": 2, "neg": 3, "^": 4, "const": 5, "var": 5}
_SPACED = {"+": " + ", "-": " - ", "*": "*", "/": "/", "^": "^"}


def _format_value(value: float) -> str:
    text = repr(float(value))
    if text.endswith(".0") and "e" not in text:
        text = text[:-2]
    return text


def to_infix(expr: "Expr", *, values: bool = False) -> str:
    """A readable infix form of ``expr``, e.g. ``'x*x + y*y - a1'``.

    Parentheses are printed wherever the tree's grouping differs from the usual reading
    (left-associative ``+ - * /``, right-associative ``^`` binding tighter than unary minus),
    so ``a - (b - c)`` and ``a + (b + c)`` keep theirs: the infix shows the tree exactly.

    Parameters
    ----------
    expr : Expr
        The tree.
    values : bool, default: False
        Print constants by value (``3*x``) instead of by name (``a0*x``).

    Returns
    -------
    str
    """
    nodes = expr.nodes
    n = len(nodes)
    starts = expr.starts
    # paren[i]: does the subtree at i need parentheses inside its parent?  One forward pass.
    paren = [False] * n
    for i in range(n):
        kind = nodes[i].kind
        arity = nodes[i].arity
        if arity == 0:
            continue
        p = _PREC[kind]
        right = i - 1
        if arity == 1:
            paren[right] = _PREC[nodes[right].kind] < p
            continue
        left = starts[right] - 1
        pl, pr = _PREC[nodes[left].kind], _PREC[nodes[right].kind]
        if kind == "^":
            paren[left] = pl <= p  # (a^b)^c and (-a)^b
            paren[right] = pr < p
        else:
            paren[left] = pl < p
            # Right operand of equal precedence, or a negation: keep the tree's grouping visible.
            paren[right] = pr <= p or nodes[right].kind == "neg"
    pieces: list[str] = []
    stack: list[int | str] = [n - 1]
    while stack:
        item = stack.pop()
        if isinstance(item, str):
            pieces.append(item)
            continue
        i = item
        node = nodes[i]
        kind = node.kind
        if paren[i]:
            pieces.append("(")
            stack.append(")")
        arity = nodes[i].arity
        if arity == 0:
            if kind == "const" and values:
                text = _format_value(node.value)
                pieces.append(f"({text})" if text.startswith("-") else text)
            else:
                pieces.append(node.name)
        elif arity == 1:
            pieces.append("-")
            stack.append(i - 1)
        else:
            right = i - 1
            stack.append(right)
            stack.append(_SPACED[kind])
            stack.append(starts[right] - 1)
    return "".join(pieces)
