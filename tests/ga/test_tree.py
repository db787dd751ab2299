"""Expression trees: queries, structure, editing, exact comparison, and 100,000-node chains."""

from __future__ import annotations

import copy
import math
import pickle
import subprocess
import sys

import numpy as np
import pytest
from ga_strategies import exprs
from hypothesis import given, settings

from ga import Expr, Node, X, Y, Z, const, evaluate, var
from ga.files import format_breeder_file, parse_breeder_text
from ga.postfix import parse_postfix, to_infix, to_postfix

A1 = const("a1", 1.0)
SPHERE = X * X + Y * Y + Z * Z - A1 * A1


class TestQueries:
    def test_size_height_variables_constants(self):
        assert SPHERE.size == len(SPHERE) == 15
        assert SPHERE.height == 5
        assert SPHERE.variables == {"x", "y", "z"}
        assert SPHERE.constants == {"a1": 1.0}
        assert (X * const("a2", 2.0)).variables == {"x"}
        assert const("a1", 3.0).height == 1
        assert (-X).height == 2

    def test_constants_in_order_of_first_use(self):
        e = parse_postfix("a3xa1*+a3+", {"a1": 1.0, "a3": 3.0})
        assert list(e.constants) == ["a3", "a1"]

    def test_inconsistent_constants(self):
        e = const("a1", 1.0) + const("a1", 2.0)
        assert not e.has_consistent_constants()
        with pytest.raises(ValueError, match="two values"):
            e.constants
        r = e.renamed_constants()
        assert r.constants == {"a1": 1.0, "a2": 2.0}
        assert (const("q7", 5.0) * const("b2", 5.0)).renamed_constants(start=0).constants == {"a0": 5.0}

    def test_structure(self):
        # x y * z -  ->  nodes 0:x 1:y 2:* 3:z 4:-
        e = (X * Y) - Z
        assert e.starts == (0, 1, 0, 3, 0)
        assert e.children(4) == (2, 3)
        assert e.children(2) == (0, 1)
        assert e.children(0) == ()
        assert e.children(-1) == (2, 3)
        assert e.parents() == (2, 2, 4, 4, -1)
        assert e.depths() == (2, 2, 1, 1, 0)
        assert e.subtree(2) == X * Y
        with pytest.raises(IndexError):
            e.children(5)

    def test_in_exponent(self):
        e = X ** (Y + A1) * Z
        flags = e.in_exponent()
        # x y a1 + ^ z *
        assert flags == (False, True, True, True, False, False, False)

    def test_editing_returns_new_trees(self):
        e = X * Y
        f = e.replace_subtree(1, Z + A1)
        assert f == X * (Z + A1)
        assert e == X * Y  # unchanged
        g = e.replace_node(2, Node("+"))
        assert g == X + Y
        with pytest.raises(ValueError, match="cannot replace"):
            e.replace_node(2, Node("neg"))

    def test_copy_is_independent_and_equal(self):
        e = SPHERE
        for c in (e.copy(), copy.copy(e), copy.deepcopy(e)):
            assert c == e and hash(c) == hash(e)
            edited = c.replace_node(0, Node("var", "z"))
            assert edited != e and c == e  # editing a copy never touches the original

    def test_validation(self):
        with pytest.raises(ValueError, match="needs 2 operand"):
            Expr([Node("var", "x"), Node("+")])
        with pytest.raises(ValueError, match="leaves 2 values"):
            Expr([Node("var", "x"), Node("var", "y")])
        with pytest.raises(ValueError, match="x, y or z"):
            Expr([Node("var", "w")])
        with pytest.raises(ValueError, match="unknown kind"):
            Expr([Node("sin")])
        with pytest.raises(TypeError):
            Expr([("var", "x")])
        with pytest.raises(ValueError):
            var("t")

    def test_literals_get_printable_consistent_names(self):
        e = X * 2.5 + Y * 2.5 - 1
        assert e.has_consistent_constants()
        assert len(e.constants) == 2  # equal literals share a name
        assert parse_postfix(to_postfix(e), e.constants) == e
        with pytest.raises(TypeError):
            X + "1"


def test_repr():
    assert repr(X * Y) == "Expr('xy*', size=3)"
    assert repr(Expr([Node("const", "radius", 1.0)])) == "Expr('radius', size=1)"
    assert repr(const("a1", 1.0) + const("a1", 2.0)) == "Expr('a1a1+', size=3)"
    long = Expr([Node("var", "x")] + [Node("neg")] * 1000)
    assert len(repr(long)) < 120


class TestExactComparison:
    def test_constants_compare_by_bits(self):
        assert const("a1", 0.0) != const("a1", -0.0)
        assert const("a1", math.nan) == const("a1", math.nan)
        assert hash(const("a1", math.nan)) == hash(const("a1", math.nan))
        assert const("a1", 0.1) != const("a1", np.nextafter(0.1, 1))
        assert const("a1", 1.0) != const("a2", 1.0)

    def test_structure_matters(self):
        assert X - Y != Y - X
        assert (X + Y) + Z != X + (Y + Z)
        assert -(-X) != X

    def test_not_equal_to_other_types(self):
        assert (X == "x") is False
        assert X != 1


class TestPickle:
    def test_round_trip(self):
        e = SPHERE
        assert pickle.loads(pickle.dumps(e)) == e

    def test_hash_is_not_carried_across_processes(self):
        # A tree pickled in one process (with its hash cached) must equal the same tree in
        # another process, whose string hashes differ (PYTHONHASHSEED).
        e = SPHERE
        hash(e)
        blob = pickle.dumps(e).hex()
        code = (
            "import pickle, sys\n"
            "from ga import X, Y, Z, const\n"
            "a = const('a1', 1.0)\n"
            "e = X * X + Y * Y + Z * Z - a * a\n"
            f"f = pickle.loads(bytes.fromhex('{blob}'))\n"
            "sys.exit(0 if f == e and hash(f) == hash(e) else 1)\n"
        )
        env = {"PYTHONHASHSEED": "12345"}
        import os

        env = {**os.environ, **env}
        assert subprocess.run([sys.executable, "-c", code], env=env).returncode == 0


# -- the 100,000-node chains ---------------------------------------------------------------

N = 100_000


def _left_chain() -> Expr:
    # ((((x + a1) * y) - a1) ...): depth ~N/2, stack depth 2
    nodes = [Node("var", "x")]
    ops = ["+", "*", "-", "/"]
    for k in range((N - 1) // 2):
        nodes.append(Node("const", "a1", 1.0) if k % 2 else Node("var", "y"))
        nodes.append(Node(ops[k % 4]))
    return Expr(nodes)


def _neg_chain() -> Expr:
    return Expr([Node("var", "z")] + [Node("neg")] * (N - 1))


@pytest.mark.parametrize("make", [_left_chain, _neg_chain], ids=["binary", "negation"])
def test_long_chain_everything_without_recursion(make):
    limit = sys.getrecursionlimit()
    sys.setrecursionlimit(200)  # any recursive walk would fail loudly
    try:
        e = make()
        assert e.size >= N - 1
        assert e.height >= N // 2
        # print and parse
        text = to_postfix(e)
        back = parse_postfix(text, {"a1": 1.0})
        # compare and hash
        assert back == e and hash(back) == hash(e)
        assert back.replace_node(0, Node("var", "z" if e.nodes[0].name != "z" else "x")) != e
        # copy
        assert copy.deepcopy(e) == e and e.copy() == e
        # structure queries
        assert len(e.starts) == e.size and e.starts[-1] == 0
        assert e.depths()[0] == e.height - 1
        assert len(e.parents()) == e.size
        assert not any(e.in_exponent())
        assert sum(e.subtree(c).size for c in e.children(-1)) == e.size - 1
        # infix
        infix = to_infix(e)
        assert len(infix) >= N and infix.count("(") == infix.count(")")
        # evaluate
        out = evaluate(e, np.array([0.5, 2.0]), np.array([1.5, -1.0]), np.array([1.0, -3.0]))
        assert out.shape == (2,) and np.all(np.isfinite(out))
        # serialise: a genetic-breeder file and pickle
        f = parse_breeder_text(format_breeder_file([e], ["k1"]))
        assert [(n.kind, n.value) for n in f.equations[0].nodes] == [(n.kind, n.value) for n in e.nodes]
        assert pickle.loads(pickle.dumps(e)) == e
    finally:
        sys.setrecursionlimit(limit)


def test_neg_chain_value():
    e = _neg_chain()
    assert float(evaluate(e, 0.0, 0.0, 3.0)) == (3.0 if (N - 1) % 2 == 0 else -3.0)


@settings(max_examples=200, deadline=None)
@given(exprs(finite=False))
def test_structure_invariants(e):
    starts, parents = e.starts, e.parents()
    for i in range(e.size):
        sub = e.subtree(i)
        assert sub.nodes == e.nodes[starts[i] : i + 1]
        for c in e.children(i):
            assert parents[c] == i
    assert e.replace_subtree(e.size - 1, X) == X
    assert e.subtree(e.size - 1) == e
    assert e.height == max(e.depths()) + 1


def test_ga_imports_numpy_only():
    code = (
        "import sys, ga, ga.files, ga.library\n"
        "heavy = ('dsr', 'vtk', 'vtkmodules', 'pyvista', 'workbench', 'numba', 'skimage', 'matplotlib')\n"
        "bad = sorted(m for m in sys.modules if m.split('.')[0] in heavy)\n"
        "print(bad)\n"
        "sys.exit(1 if bad else 0)\n"
    )
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stdout + result.stderr


@pytest.mark.parametrize("module", ["ga.tree", "ga.postfix", "ga.evaluate", "ga.files", "ga.description", "ga.library"])
def test_docstring_examples(module):
    import doctest
    import importlib

    result = doctest.testmod(importlib.import_module(module), optionflags=doctest.NORMALIZE_WHITESPACE)
    assert result.attempted > 0 and result.failed == 0
