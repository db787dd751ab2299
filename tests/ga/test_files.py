"""The paper's two file formats: the paper's own examples, round trips, the domain extension,
and every kind of bad input."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest
from ga_strategies import exprs
from hypothesis import given, settings
from hypothesis import strategies as st

from ga import FormatError, evaluate
from ga import files
from ga.description import BreedOp
from ga.files import (
    BreederFile,
    EquationFile,
    format_breeder_file,
    format_equation_file,
    number_constants,
    parse_breeder_text,
    parse_equation_text,
    read_breeder_file,
    read_equation_file,
    read_file,
    sniff_format,
    write_breeder_file,
    write_equation_file,
)

DATA = Path(__file__).resolve().parents[2] / "examples" / "data"
BREEDER = DATA / "paper_breeder.txt"
RENDERER = DATA / "paper_renderer.txt"


def torus_truth(x, y, z, a=12.0, b=5.0):
    return (x**2 + y**2 + z**2 - (a**2 + b**2)) ** 2 - 4 * a**2 * (b**2 - z**2)


def sample_points(n=200, seed=0):
    rng = np.random.default_rng(seed)
    return rng.uniform(-20, 20, (3, n))


def bits(expr):
    return [(n.kind, n.name, np.float64(n.value).tobytes()) for n in expr.nodes]


# -- the paper's examples -------------------------------------------------------------------


class TestPaperFiles:
    def test_breeder_example(self):
        f = read_breeder_file(BREEDER)
        assert isinstance(f, BreederFile)
        assert len(f.equations) == 2
        first, torus = f.equations
        # constants numbered a0.. through the whole file (rule C)
        assert first.constants == {"a0": 3.0, "a1": 2.0, "a2": 0.9, "a3": 1.0}
        assert torus.constants == {"a4": 12.0, "a5": 5.0, "a6": 4.0}
        x, y, z = sample_points()
        np.testing.assert_allclose(evaluate(first, x, y, z), 3 * x**2 + 2 * y**2 - 0.9 * z**2 + 1, rtol=1e-13)
        # rule U: the one extra '-' negates the torus – same surface, inside and outside swapped
        np.testing.assert_allclose(evaluate(torus, x, y, z), -torus_truth(x, y, z), rtol=1e-12, atol=1e-6)
        assert f.description == (BreedOp("m", (2,)), BreedOp("c", (1, 2)))
        assert [str(op) for op in f.description] == ["m2", "c1,2"]
        assert f.domain is None and f.domains == (None, None)

    def test_renderer_example(self):
        f = read_equation_file(RENDERER)
        assert isinstance(f, EquationFile)
        assert f.grid == (60, 60, 60)
        assert f.layout == (10, 10)  # the paper's sheet, holding fewer equations than cells
        (torus,) = f.equations
        assert torus.constants == {"a1": 12.0, "a2": 5.0, "a3": 4.0}
        x, y, z = sample_points()
        np.testing.assert_allclose(evaluate(torus, x, y, z), torus_truth(x, y, z), rtol=1e-12, atol=1e-6)
        # on the surface: (a + b cos v) cos u, ..., b sin v
        u, v = np.meshgrid(np.linspace(0, 6, 7), np.linspace(0, 6, 7))
        px, py, pz = (12 + 5 * np.cos(v)) * np.cos(u), (12 + 5 * np.cos(v)) * np.sin(u), 5 * np.sin(v)
        assert np.max(np.abs(evaluate(torus, px, py, pz))) < 1e-8 * 17**4
        assert f.domain is None

    def test_both_tori_are_the_same_tree_up_to_names_and_the_sign(self):
        breeder_torus = read_breeder_file(BREEDER).equations[1]
        renderer_torus = read_equation_file(RENDERER).equations[0]
        assert breeder_torus.root.kind == "neg"
        inner = breeder_torus.subtree(breeder_torus.size - 2)
        assert [(n.kind, n.value) for n in inner.nodes] == [(n.kind, n.value) for n in renderer_torus.nodes]

    def test_sniff_and_read_file(self):
        assert sniff_format(BREEDER.read_bytes()) == "breeder"
        assert sniff_format(RENDERER.read_bytes()) == "renderer"
        assert isinstance(read_file(BREEDER), BreederFile)
        assert isinstance(read_file(RENDERER), EquationFile)

    @pytest.mark.parametrize("path", [BREEDER, RENDERER])
    def test_paper_files_round_trip(self, path, tmp_path):
        original = read_file(path)
        out = tmp_path / "copy.txt"
        if isinstance(original, BreederFile):
            write_breeder_file(out, original.equations, original.description)
            again = read_breeder_file(out)
            assert again.description == original.description
        else:
            write_equation_file(out, original.equations, grid=original.grid, layout=original.layout)
            again = read_equation_file(out)
            assert (again.grid, again.layout) == (original.grid, original.layout)
        # the paper's files already number constants the way the writers do
        assert again.equations == original.equations
        assert [os.path.basename(p) for p in os.listdir(tmp_path)] == ["copy.txt"]  # no temp files

    def test_renderer_constant_base_override(self):
        text = RENDERER.read_text().replace("a1", "a0").replace("a2", "a1").replace("a3", "a2")
        with pytest.raises(FormatError, match="undefined constant a0"):
            parse_equation_text(text)
        f = parse_equation_text(text, constant_base=0)
        assert f.equations[0].constants == {"a0": 12.0, "a1": 5.0, "a2": 4.0}


class TestContinuationRule:
    def test_final_unary_minus_on_its_own_line(self):
        want = read_breeder_file(BREEDER).equations
        for tail in ("*zz*-*-\n-", "*zz*-*-\n  # a comment line in between\n  -   # negate"):
            f = parse_breeder_text(B.replace("*zz*-*--", tail))
            assert f.equations == want

    def test_binary_operator_after_a_complete_line_underflows(self):
        with pytest.raises(FormatError, match="needs 2 operands but the stack holds 1") as info:
            parse_breeder_text(B.replace("*zz*-*--", "*zz*-*-\n*"), "b.txt")
        assert (info.value.line, info.value.column) == (14, 1)

    def test_negative_number_after_an_equation_is_not_a_continuation(self):
        # '-3' is a (bad) count, not a unary minus continuing equation 1
        with pytest.raises(FormatError, match="number of constants in equation 2") as info:
            parse_equation_text("20 20 20\n1 2\n0\nx\n-3\n0\ny\n")
        assert (info.value.line, info.value.column) == (5, 1)
        f = parse_equation_text("20 20 20\n1 2\n0\nx\n1\n-2.5\nxa1*\n")
        assert f.equations[1].constants == {"a1": -2.5}


# -- round trips ----------------------------------------------------------------------------

finite_exprs = exprs(finite=True, max_leaves=10)
domains = st.lists(
    st.tuples(st.floats(-1e6, 1e6), st.floats(1e-6, 1e6)).map(lambda t: (t[0], t[0] + t[1])),
    min_size=3,
    max_size=3,
).map(tuple)


@settings(max_examples=80, deadline=None)
@given(
    st.lists(finite_exprs, min_size=1, max_size=5),
    st.integers(2, 300) | st.tuples(st.integers(2, 99), st.integers(2, 99), st.integers(2, 99)),
    st.none() | domains,
    st.data(),
    st.booleans(),
)
def test_equation_file_round_trip(equations, grid, domain, data, comments):
    per = data.draw(st.lists(st.none() | domains, min_size=len(equations), max_size=len(equations)))
    text = format_equation_file(equations, grid=grid, domain=domain, domains=per, comments=comments)
    f = parse_equation_text(text)
    want = number_constants(equations, 1)
    assert [bits(e) for e in f.equations] == [bits(e) for e in want]  # bit-identical constants
    assert f.grid == ((grid,) * 3 if isinstance(grid, int) else grid)
    assert f.layout[0] * f.layout[1] >= len(equations)
    assert f.domain == domain and list(f.domains) == per
    assert format_equation_file(f.equations, grid=f.grid, layout=f.layout, domain=f.domain,
                                domains=f.domains, comments=comments) == text


ops = st.one_of(
    st.builds(lambda i: f"m{i}", st.integers(1, 5)),
    st.builds(lambda i: f"k{i}", st.integers(1, 5)),
    st.just("n"),
    st.builds(lambda i, j: f"c{i},{j}", st.integers(1, 5), st.integers(1, 5)),
    st.builds(lambda i, j: f"b{i},{j}", st.integers(1, 5), st.integers(1, 5)),
    st.builds(lambda i, j, w: f"b{i},{j},{w!r}", st.integers(1, 5), st.integers(1, 5), st.floats(-2, 2)),
)


@settings(max_examples=80, deadline=None)
@given(st.lists(finite_exprs, min_size=5, max_size=6), st.lists(ops, max_size=8), st.none() | domains)
def test_breeder_file_round_trip(equations, description, domain):
    text = format_breeder_file(equations, description, domain=domain)
    f = parse_breeder_text(text)
    assert [bits(e) for e in f.equations] == [bits(e) for e in number_constants(equations, 0)]
    assert [str(op) for op in f.description] == [str(files.parse_breed_op(d)) for d in description]
    assert f.domain == domain


def test_write_is_atomic_and_replaces(tmp_path):
    f = read_equation_file(RENDERER)
    target = tmp_path / "gen.txt"
    target.write_text("old")
    write_equation_file(target, f.equations, grid=20, domain=((-20, 20), (-20, 20), (-8, 8)))
    again = read_equation_file(target)
    assert again.grid == (20, 20, 20) and again.domain == ((-20.0, 20.0), (-20.0, 20.0), (-8.0, 8.0))
    assert sorted(os.listdir(tmp_path)) == ["gen.txt"]


def test_writers_validate():
    f = read_equation_file(RENDERER)
    with pytest.raises(ValueError, match="layout"):
        format_equation_file(f.equations * 3, layout=(1, 2))
    with pytest.raises(ValueError, match="grid"):
        format_equation_file(f.equations, grid=1)
    with pytest.raises(ValueError, match="min < max"):
        format_equation_file(f.equations, domain=((1, 0), (0, 1), (0, 1)))
    with pytest.raises(ValueError, match="not finite"):
        from ga import X, const

        format_equation_file([X + const("a1", float("nan"))])
    with pytest.raises(FormatError, match="out of range"):
        format_breeder_file(f.equations, ["c1,2"])
    with pytest.raises(ValueError, match="at least one"):
        format_breeder_file([], [])


def test_number_constants_through_the_file():
    b = read_breeder_file(BREEDER)
    renumbered = number_constants(b.equations, 1)
    assert list(renumbered[0].constants) == ["a1", "a2", "a3", "a4"]
    assert list(renumbered[1].constants) == ["a5", "a6", "a7"]


# -- the domain extension -------------------------------------------------------------------

HEADER = "20 20 20\n"


class TestDomain:
    def test_file_domain_after_grid_line(self):
        f = parse_equation_text(HEADER + "domain -1 1 -2 2 -3 3.5\n1 1\n0\nxx*\n")
        assert f.domain == ((-1.0, 1.0), (-2.0, 2.0), (-3.0, 3.5))
        assert f.domain_of(0) == f.domain

    def test_equation_domain_before_its_count(self):
        text = HEADER + "domain 0 1 0 1 0 1\n1 2\n0\nx\ndomain -5 5 -5 5 -5 5 # this one only\n0\ny\n"
        f = parse_equation_text(text)
        assert f.domains == (None, ((-5.0, 5.0),) * 3)
        assert f.domain_of(0) == ((0.0, 1.0),) * 3
        assert f.domain_of(1) == ((-5.0, 5.0),) * 3

    def test_breeder_file_domain_first(self):
        f = parse_breeder_text("domain -1 1 -1 1 -1 1\n1\n0\nx\n1\nk1\n")
        assert f.domain == ((-1.0, 1.0),) * 3
        assert sniff_format("domain -1 1 -1 1 -1 1\n1\n") == "breeder"

    @pytest.mark.parametrize(
        "text, line, column, words",
        [
            (HEADER + "domain 1 0 0 1 0 1\n1 1\n0\nx\n", 2, 10, "xmax 0.0 must be greater"),
            (HEADER + "domain 0 1 0 1 0\n1 1\n0\nx\n", 2, 17, "has 5 numbers"),
            (HEADER + "domain 0 1 0 1 0 1 9\n1 1\n0\nx\n", 2, 20, "extra '9'"),
            (HEADER + "domain 0 1 0 q 0 1\n1 1\n0\nx\n", 2, 14, "finite number"),
            (HEADER + "domain 0 1 0 1e999 0 1\n1 1\n0\nx\n", 2, 14, "finite number"),
            (HEADER + "1 1\n0\nx\ndomain 0 1 0 1 0 1\n", 5, 19, "end of file"),
            (HEADER + "1 1\ndomain 0 1 0 1 0 1\ndomain 0 1 0 1 0 1\n0\nx\n", 4, 1, "number of constants"),
        ],
    )
    def test_bad_domain_lines(self, text, line, column, words):
        with pytest.raises(FormatError) as info:
            parse_equation_text(text, "d.txt")
        assert words in info.value.message
        assert (info.value.line, info.value.column) == (line, column), str(info.value)


# -- bad input ------------------------------------------------------------------------------

B = BREEDER.read_text()
R = RENDERER.read_text()


def cut_after(text, n_lines):
    return "".join(text.splitlines(keepends=True)[:n_lines])


BREEDER_CASES = [
    # (content, line, column, words)
    ("", 1, 1, "empty file"),
    ("   \n# just a comment\n\n", 1, 1, "empty file"),
    (cut_after(B, 5), 5, 16, "unexpected end of file"),
    (cut_after(B, 12), 12, 60, "equation 2 is incomplete: 4 operands"),
    (cut_after(B, 14), 14, 43, "description line 1 of 2"),
    (B.replace("*zz*-*--", "*zz*-*"), 13, 7, "incomplete: 2 operands"),
    (B.replace("a3+ #", "a3+* #"), 7, 24, "needs 2 operands"),
    (B.replace("a3+ #", "a3+q #"), 7, 24, "unknown token 'q'"),
    (B.replace("a6a4", "a7a4"), 12, 48, "undefined constant a7; equation 2 defines a4..a6"),
    (B.replace("a6a4", "a0a4"), 12, 48, "a0 belongs to equation 1"),
    (B.replace("0.9        #", "zero       #"), 5, 1, "expected the value of constant a2"),
    (B.replace("0.9        #", "0.9.1      #"), 5, 1, "a number such as"),
    (B.replace("0.9        #", "nan        #"), 5, 1, "a number such as"),
    (B.replace("0.9        #", "1e999      #"), 5, 1, "not finite"),
    (B.replace("0.9        #", "0.9 1      #"), 5, 5, "extra '1'"),
    (B.replace("4           # Constants", "3           # Constants"), 6, 1, "does the count of 3 constants"),
    (B.replace("4           # Constants", "-4          # Constants"), 2, 1, "(an integer), found '-4'"),
    (B.replace("2           # Number", "0           # Number"), 1, 1, "number of equations 0 out of range"),
    (B.replace("2           # Number", "two         # Number"), 1, 1, "found 'two'"),
    (B.replace("2           # Equations in", "3           # Equations in"), 16, 44, "description line 3 of 3"),
    (B.replace("2           # Equations in", "1           # Equations in"), 16, 1, "unexpected 'c1,2'"),
    (B.replace("m2 ", "m3 "), 15, 2, "equation number 3 out of range; expected 1..2"),
    (B.replace("m2 ", "q2 "), 15, 1, "unknown breeder operation"),
    (B + "extra\n", 17, 1, "expected the end of the file"),
]


@pytest.mark.parametrize("text, line, column, words", BREEDER_CASES)
def test_bad_breeder_files(text, line, column, words, tmp_path):
    path = tmp_path / "bad.txt"
    path.write_text(text)
    with pytest.raises(FormatError) as info:
        read_breeder_file(path)
    err = info.value
    assert words in err.message, str(err)
    assert (err.line, err.column) == (line, column), str(err)
    assert err.path == str(path)
    assert str(err) == f"{path}:{line}:{column}: {err.message}"
    assert "\n" not in str(err)


RENDERER_CASES = [
    ("60 60\n", 1, 6, "3 integers, found 2"),
    ("60 60 60 60\n", 1, 10, "extra '60'"),
    ("60 60 1\n", 1, 7, "out of range; expected 2..4096"),
    ("60 60 99999\n", 1, 7, "out of range"),
    ("60 60 60\n", 1, 9, "display layout"),
    ("60 60 60\n10 10\n", 2, 6, "equation 1 (its number of constants)"),
    ("60 60 60\n1 1\n0\nx\n0\ny\n", 5, 1, "layout 1x1 shows 1 equation"),
    (R.replace("xx*yy*+zz*+a1a1*a2a2*+-xx", "xx*yy*+zz*+a1a1*a2a2*+-xx$"), 7, 26, "unknown token '$"),
    (R.replace("12           #", "0x1.8p3      #"), 7, 1, None),  # hex floats are numbers: fine
]


@pytest.mark.parametrize("text, line, column, words", RENDERER_CASES)
def test_bad_renderer_files(text, line, column, words):
    if words is None:
        assert parse_equation_text(text).equations[0].constants["a1"] == 12.0
        return
    with pytest.raises(FormatError) as info:
        parse_equation_text(text, "r.txt")
    assert words in info.value.message, str(info.value)
    assert (info.value.line, info.value.column) == (line, column), str(info.value)


def test_binary_garbage():
    png = b"\x89PNG\r\n\x1a\n\x00\x00\x00\rIHDR"
    with pytest.raises(FormatError, match="invalid UTF-8 byte 0x89") as info:
        parse_breeder_text(png, "img.png")
    assert (info.value.line, info.value.column) == (1, 1)
    with pytest.raises(FormatError, match="NUL byte") as info:
        parse_equation_text(b"60 60 60\n1 1\x00\n")
    assert (info.value.line, info.value.column) == (2, 4)
    with pytest.raises(FormatError, match="invalid UTF-8") as info:
        parse_equation_text(b"60 60 60\n1 \xff1\n")
    assert (info.value.line, info.value.column) == (2, 3)


def test_absurdly_long_line():
    line = "x" * (files.MAX_LINE_CHARS + 1)
    with pytest.raises(FormatError, match="characters long") as info:
        parse_breeder_text("1\n0\n" + line + "\n0\n")
    assert info.value.line == 3


def test_file_too_large(monkeypatch, tmp_path):
    monkeypatch.setattr(files, "MAX_FILE_BYTES", 100)
    path = tmp_path / "big.txt"
    path.write_bytes(b"#" * 101)
    with pytest.raises(FormatError, match="at most 100"):
        read_file(path)


def test_sniff_rejects_other_first_lines():
    with pytest.raises(FormatError, match="found 2 items") as info:
        sniff_format("10 10\n")
    assert (info.value.line, info.value.column) == (1, 1)
    with pytest.raises(FormatError, match="empty file"):
        files.parse_text("")


def test_crlf_and_bom_are_text():
    text = "\ufeff" + R.replace("\n", "\r\n")
    f = parse_equation_text(text.encode("utf-8"))
    assert f.equations == read_equation_file(RENDERER).equations


def test_long_chain_file_round_trip(tmp_path):
    from ga import Expr, Node

    chain = Expr([Node("var", "x")] + [Node("neg")] * 100_000)  # one line, no place to break
    deep = Expr([Node("var", "y")] + [Node("var", "x"), Node("const", "a1", 0.5), Node("*"), Node("+")] * 25_000)
    path = tmp_path / "chain.txt"
    write_equation_file(path, [chain, deep])
    f = read_equation_file(path)
    assert f.equations[0] == chain
    assert f.equations[1].size == deep.size == 100_001
    assert f.equations[1] == number_constants([chain, deep], 1)[1]
    assert max(len(line) for line in path.read_text().splitlines()) <= 100_100
