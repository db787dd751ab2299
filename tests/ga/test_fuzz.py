"""Fuzzing the readers: random bytes and mutated valid files – nothing but FormatError escapes,
and whatever is accepted is a well-formed result that writes back and reads the same."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from ga_strategies import exprs
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from ga import FormatError, evaluate
from ga.description import parse_breed_op
from ga.files import (
    BreederFile,
    EquationFile,
    format_breeder_file,
    format_equation_file,
    parse_breeder_text,
    parse_equation_text,
    parse_text,
)
from ga.postfix import parse_postfix

DATA = Path(__file__).resolve().parents[2] / "examples" / "data"
SEEDS = [
    (DATA / "paper_breeder.txt").read_bytes(),
    (DATA / "paper_renderer.txt").read_bytes(),
    b"domain -2 2 -2 2 -2 2\n1\n1\n1.5\nxx*yy*+zz*+a0-\n3\nk1\nb1,1,0.25\nn\n",
    b"20 20 20\ndomain -1 1 -1 1 -1 1\n2 1\n0\nxy~*\ndomain 0 1 0 1 0 1\n1\n0x1.8p1\nxa1^\n",
]
READERS = [parse_equation_text, parse_breeder_text, parse_text]

# Fragments that are meaningful to the readers, so mutations reach deep into the grammar.
TOKENS = [
    b"\n", b" ", b"#", b"-", b"+", b"*", b"/", b"^", b"~", b"x", b"y", b"z", b"a0", b"a4", b"a99",
    b"0", b"1", b"2", b"60", b"-3", b"0.9", b"1e999", b"nan", b"0x1p3", b"domain", b"domain 0 1 0 1 0 1",
    b"m2", b"c1,2", b"b1,2,0.5", b"k1", b"n", b",", b"\r\n", b"\x00", b"\xff", b"\xc3\xa9", b"\xef\xbb\xbf",
    b"99999999999999", b"a" + b"9" * 30, b"\x1c", "\u00a0".encode(), "\u2028".encode(), "\u0661".encode(),
    b"\t", b"\x0b", b"\r",
]


def check_result(result):
    """Whatever a reader accepts must be usable: evaluable, writable, and read back the same."""
    assert isinstance(result, (EquationFile, BreederFile))
    assert len(result.equations) >= 1
    for expr in result.equations:
        out = evaluate(expr, np.array([0.5, -1.0]), 0.25, 2.0)
        assert out.shape == (2,)
    if isinstance(result, EquationFile):
        text = format_equation_file(result.equations, grid=result.grid, layout=result.layout,
                                    domain=result.domain, domains=result.domains)
        again = parse_equation_text(text)
    else:
        text = format_breeder_file(result.equations, result.description, domain=result.domain,
                                   domains=result.domains)
        again = parse_breeder_text(text)
    assert [[(n.kind, n.value) for n in e.nodes] for e in again.equations] == [
        [(n.kind, n.value) for n in e.nodes] for e in result.equations
    ] or any(v != v for e in result.equations for v in e.constants.values())


def run_reader(reader, data):
    try:
        result = reader(data, "fuzz.txt")
    except FormatError as err:
        text = str(err)
        assert text.startswith("fuzz.txt:") and "\n" not in text
        assert err.line >= 1 and err.column >= 1
        return
    check_result(result)


@settings(max_examples=300, deadline=None)
@given(st.binary(max_size=400), st.sampled_from(READERS))
def test_random_bytes(data, reader):
    run_reader(reader, data)


@st.composite
def mutated(draw):
    data = bytearray(draw(st.sampled_from(SEEDS)))
    for _ in range(draw(st.integers(1, 4))):
        kind = draw(st.sampled_from(["delete", "insert", "replace", "token", "dup_line", "swap_lines", "truncate"]))
        pos = draw(st.integers(0, len(data)))
        if kind == "delete":
            del data[pos : pos + draw(st.integers(1, 8))]
        elif kind == "insert":
            data[pos:pos] = draw(st.binary(min_size=1, max_size=4))
        elif kind == "replace" and pos < len(data):
            data[pos] = draw(st.integers(0, 255))
        elif kind == "token":
            data[pos:pos] = draw(st.sampled_from(TOKENS))
        elif kind in ("dup_line", "swap_lines"):
            lines = bytes(data).split(b"\n")
            i = draw(st.integers(0, len(lines) - 1))
            j = draw(st.integers(0, len(lines) - 1))
            if kind == "dup_line":
                lines.insert(j, lines[i])
            else:
                lines[i], lines[j] = lines[j], lines[i]
            data = bytearray(b"\n".join(lines))
        elif kind == "truncate":
            del data[pos:]
    return bytes(data)


@settings(max_examples=500, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(mutated(), st.sampled_from([parse_text, parse_text, *READERS]))
def test_mutated_valid_files(data, reader):
    run_reader(reader, data)


@settings(max_examples=300, deadline=None)
@given(st.text(alphabet="xyza0123456789+-*/^~# \n\t.e", max_size=60))
def test_postfix_text(text):
    try:
        expr = parse_postfix(text, {f"a{k}": float(k) for k in range(10)})
    except FormatError as err:
        assert err.line >= 1 and err.column >= 1
        return
    assert expr.size >= 1


@settings(max_examples=300, deadline=None)
@given(st.text(max_size=30))
def test_description_lines(text):
    try:
        op = parse_breed_op(text, n_equations=5)
    except FormatError:
        return
    assert parse_breed_op(str(op), n_equations=5) == op


@settings(max_examples=100, deadline=None)
@given(st.lists(exprs(finite=True, max_leaves=6), min_size=1, max_size=3), st.data())
def test_mutated_generated_files(equations, data):
    text = format_breeder_file(equations, ["n", "k1"]).encode()
    pos = data.draw(st.integers(0, len(text)))
    cut = data.draw(st.integers(0, 6))
    mutated_text = text[:pos] + data.draw(st.sampled_from(TOKENS)) + text[pos + cut :]
    run_reader(parse_breeder_text, mutated_text)
