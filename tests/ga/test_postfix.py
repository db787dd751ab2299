"""The paper's postfix notation: parsing rules, printing, round trips, errors."""

from __future__ import annotations

import math
import operator

import numpy as np
import pytest
from ga_strategies import exprs
from hypothesis import given, settings
from hypothesis import strategies as st

from ga import Expr, FormatError, Node, X, Y, Z, const
from ga.postfix import is_constant_name, parse_postfix, to_infix, to_postfix

# The paper's section 4, exactly as printed (split where the paper splits the lines).
BREEDER_TORUS = "xx*yy*+zz*+a4a4*a5a5*+-xx*yy*+zz*+a4a4*a5a5*+-*a6a4*a4*a5a5\n*zz*-*--"
RENDERER_TORUS = "xx*yy*+zz*+a1a1*a2a2*+-xx*yy*+zz*+a1a1*a2a2*+-*a3a1*a1*a2a2\n*zz*-*-"
BREEDER_FIRST = "xx*a0*yy*a1*+zz*a2*-a3+"


def torus_truth(x, y, z, a=12.0, b=5.0):
    return (x**2 + y**2 + z**2 - (a**2 + b**2)) ** 2 - 4 * a**2 * (b**2 - z**2)


_PY_OPS = {
    "+": operator.add,
    "-": operator.sub,
    "*": operator.mul,
    "/": operator.truediv,
    "^": operator.pow,
}


def point_eval(expr, x, y, z):
    """Plain-Python stack evaluation (no protection needed at these points)."""
    stack = []
    env = {"x": x, "y": y, "z": z}
    for node in expr.nodes:
        if node.kind == "var":
            stack.append(env[node.name])
        elif node.kind == "const":
            stack.append(node.value)
        elif node.kind == "neg":
            stack.append(-stack.pop())
        else:
            b, a = stack.pop(), stack.pop()
            stack.append(_PY_OPS[node.kind](a, b))
    (result,) = stack
    return result


POINTS = [(0.0, 0.0, 0.0), (17.0, 0.0, 0.0), (3.5, -2.25, 1.0), (-12.0, 5.0, 4.0), (0.1, 9.0, -4.99)]


class TestPaperExamples:
    def test_renderer_torus_is_the_torus(self):
        e = parse_postfix(RENDERER_TORUS, {"a1": 12.0, "a2": 5.0, "a3": 4.0})
        for p in POINTS:
            assert point_eval(e, *p) == pytest.approx(torus_truth(*p), rel=1e-12, abs=1e-9)

    def test_breeder_torus_last_minus_is_negation(self):
        e = parse_postfix(BREEDER_TORUS, {"a4": 12.0, "a5": 5.0, "a6": 4.0})
        assert e.root.kind == "neg"  # rule U: the extra '-' has a single operand
        assert e.nodes[-2].kind == "-"
        for p in POINTS:
            assert point_eval(e, *p) == pytest.approx(-torus_truth(*p), rel=1e-12, abs=1e-9)
        # same surface: the negated subtree is exactly the renderer's torus up to names
        inner = e.subtree(e.size - 2)
        renderer = parse_postfix(RENDERER_TORUS, {"a1": 12.0, "a2": 5.0, "a3": 4.0})
        assert [n.kind for n in inner.nodes] == [n.kind for n in renderer.nodes]

    def test_breeder_first_equation(self):
        e = parse_postfix(BREEDER_FIRST, [3.0, 2.0, 0.9, 1.0])
        for x, y, z in POINTS:
            assert point_eval(e, x, y, z) == pytest.approx(3 * x * x + 2 * y * y - 0.9 * z * z + 1)

    def test_constant_tokens_are_greedy_and_need_no_space(self):
        e = parse_postfix("a1a12+", {"a1": 1.0, "a12": 2.0})
        assert [n.name for n in e.nodes[:2]] == ["a1", "a12"]


class TestRules:
    def test_minus_binary_with_two_operands(self):
        e = parse_postfix("xy-", {})
        assert [n.kind for n in e.nodes] == ["var", "var", "-"]

    def test_minus_unary_with_one_operand(self):
        e = parse_postfix("x-", {})
        assert [n.kind for n in e.nodes] == ["var", "neg"]

    def test_tilde_always_unary(self):
        e = parse_postfix("xy~*", {})
        assert [n.kind for n in e.nodes] == ["var", "var", "neg", "*"]

    def test_whitespace_comments_and_lines(self):
        e = parse_postfix("x x *  # square\n  a1 # radius\n -", {"a1": 2.0})
        assert e == X * X - const("a1", 2.0)

    def test_sequence_constants_and_base(self):
        assert parse_postfix("a0", [7.0]).root.value == 7.0
        assert parse_postfix("a1", [7.0], base=1).root.value == 7.0
        with pytest.raises(FormatError, match="undefined constant a1"):
            parse_postfix("a1", [7.0])

    def test_constant_name_rule(self):
        assert is_constant_name("a0") and is_constant_name("k12")
        for bad in ("a", "x1", "a1b", "1a", "", "a١"):
            assert not is_constant_name(bad)


class TestErrors:
    @pytest.mark.parametrize(
        "text, column, words",
        [
            ("x*", 2, "needs 2 operands"),
            ("+", 1, "needs 2 operands"),
            ("~", 1, "needs 1 operand"),
            ("xyq+", 3, "unknown token 'q+'"),
            ("x$", 2, "unknown token"),
            ("xa9*", 2, "undefined constant a9"),
            ("xy", 3, "leaves 2 operands"),
            ("", 1, "empty expression"),
            ("  # only a comment", 19, "empty expression"),
        ],
    )
    def test_message_names_position(self, text, column, words):
        with pytest.raises(FormatError) as info:
            parse_postfix(text, {"a1": 1.0}, path="f.txt", line=7)
        err = info.value
        assert words in err.message
        assert (err.path, err.line, err.column) == ("f.txt", 7, column)
        assert str(err).startswith(f"f.txt:7:{column}: ")
        assert "\n" not in str(err)

    def test_position_on_later_line(self):
        with pytest.raises(FormatError) as info:
            parse_postfix("xx*\n  yy*+\n z q", {}, line=3, column=5)
        assert (info.value.line, info.value.column) == (5, 4)

    def test_long_garbage_token_is_shortened(self):
        with pytest.raises(FormatError) as info:
            parse_postfix("x" + "Q" * 10_000, {})
        assert len(str(info.value)) < 300


class TestPrinting:
    def test_paper_style(self):
        e = parse_postfix(RENDERER_TORUS, {"a1": 12.0, "a2": 5.0, "a3": 4.0})
        assert to_postfix(e) == RENDERER_TORUS.replace("\n", "")
        assert parse_postfix(to_postfix(e, sep=" "), e.constants) == e

    def test_negation_printed_as_minus_only_when_unambiguous(self):
        assert to_postfix(-X) == "x-"
        assert to_postfix(X * -Y) == "xy~*"
        assert parse_postfix(to_postfix(X * -Y), {}) == X * -Y

    def test_wrap_breaks_only_where_two_operands_pend(self):
        from ga.postfix import PostfixParser

        e = parse_postfix(BREEDER_TORUS, {"a4": 12.0, "a5": 5.0, "a6": 4.0})
        lines = to_postfix(e, width=10).split("\n")
        assert len(lines) > 3
        parser = PostfixParser(e.constants.__getitem__)
        for number, line in enumerate(lines[:-1], 1):
            parser.feed(line, number)
            assert parser.depth >= 2  # so a file reader (rule L) keeps reading
        parser.feed(lines[-1], len(lines))
        assert parser.finish() == e

    def test_unprintable_constant_name(self):
        bad = Expr([Node("const", "radius", 1.0)])
        with pytest.raises(ValueError, match="renamed_constants"):
            to_postfix(bad)
        assert to_postfix(bad.renamed_constants()) == "a1"

    def test_python_literals_are_printable(self):
        e = X * 2.5 + 1
        assert parse_postfix(to_postfix(e), e.constants) == e

    def test_infix_shows_grouping(self):
        a, b, c = const("a1", 1), const("a2", 2), const("a3", 3)
        assert to_infix(a - (b - c)) == "a1 - (a2 - a3)"
        assert to_infix(a - b - c) == "a1 - a2 - a3"
        assert to_infix(a + (b + c)) == "a1 + (a2 + a3)"
        assert to_infix((a + b) * c) == "(a1 + a2)*a3"
        assert to_infix(a ** (b ** c)) == "a1^a2^a3"
        assert to_infix((a**b) ** c) == "(a1^a2)^a3"
        assert to_infix(-(X**b)) == "-x^a2"
        assert to_infix((-X) ** b) == "(-x)^a2"
        assert to_infix(X - (-Y)) == "x - (-y)"
        assert to_infix(-(X + Y)) == "-(x + y)"
        assert to_infix(X * const("a1", -2.0), values=True) == "x*(-2)"
        assert to_infix(X * const("a1", 0.9), values=True) == "x*0.9"

    def test_infix_evaluates_like_the_tree(self):
        # The infix, read by Python (with ^ -> **), gives the tree's value: grouping is right.
        e = parse_postfix(RENDERER_TORUS, {"a1": 12.0, "a2": 5.0, "a3": 4.0})
        code = to_infix(e, values=True).replace("^", "**")
        for p in POINTS:
            assert eval(code, {}, dict(zip("xyz", p))) == pytest.approx(torus_truth(*p))


@settings(max_examples=300, deadline=None)
@given(exprs(finite=False), st.sampled_from(["", " "]), st.sampled_from([None, 1, 8, 40]))
def test_print_parse_round_trip(expr, sep, width):
    text = to_postfix(expr, sep=sep, width=width)
    back = parse_postfix(text, expr.constants)
    assert back == expr
    for a, b in zip(back.nodes, expr.nodes):  # bit-identical values, NaN and -0.0 included
        if a.kind == "const":
            assert math.copysign(1, a.value) == math.copysign(1, b.value)
            assert np.float64(a.value).tobytes() == np.float64(b.value).tobytes()


@settings(max_examples=200, deadline=None)
@given(exprs(finite=True))
def test_infix_round_trip_through_python(expr):
    # Infix by value, read back by Python, equals the tree's own plain evaluation.
    code = to_infix(expr, values=True).replace("^", "**")
    x, y, z = 0.75, -1.5, 2.0
    try:
        want = point_eval(expr, x, y, z)
    except (ZeroDivisionError, OverflowError, ValueError, TypeError):
        return
    if isinstance(want, complex) or not math.isfinite(want):
        return
    got = eval(code, {}, {"x": x, "y": y, "z": z})
    assert got == want or (got != got and want != want)
