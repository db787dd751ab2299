"""Hypothesis strategies for expression trees (shared by the ga-foundation tests)."""

from __future__ import annotations

from hypothesis import strategies as st

from ga.tree import Expr, Node

_BINARY = ["+", "-", "*", "/", "^"]


@st.composite
def exprs(draw, max_leaves: int = 12, finite: bool = True, names=None, values=None):
    """Random valid trees, built as postfix sequences (any shape, unary negation included).

    Constants are drawn from a table so that a name always has one value.
    """
    if values is None:
        values = st.floats(allow_nan=not finite, allow_infinity=not finite, width=64)
    if names is None:
        names = st.integers(0, 30).map(lambda k: f"a{k}")
    table = draw(st.dictionaries(names, values, min_size=1, max_size=6))
    table_names = sorted(table)
    leaves_left = draw(st.integers(1, max_leaves))
    nodes: list[Node] = []
    depth = 0
    while leaves_left or depth > 1:
        moves = []
        if leaves_left:
            moves += ["leaf", "leaf"]
        if depth >= 1:
            moves.append("neg")
        if depth >= 2:
            moves += ["bin", "bin", "bin"]
        move = draw(st.sampled_from(moves))
        if move == "leaf":
            if draw(st.booleans()):
                nodes.append(Node("var", draw(st.sampled_from("xyz"))))
            else:
                name = draw(st.sampled_from(table_names))
                nodes.append(Node("const", name, table[name]))
            leaves_left -= 1
            depth += 1
        elif move == "neg":
            nodes.append(Node("neg"))
        else:
            nodes.append(Node(draw(st.sampled_from(_BINARY))))
            depth -= 1
    return Expr(nodes)
