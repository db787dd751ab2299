"""Simplification for display: constant folding and identities, values unchanged (ga.simplification)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ga import X, Y, Z, const
from ga.evaluate import evaluate
from ga.postfix import to_postfix
from ga.random_trees import random_expr
from ga.simplification import identity_rules, simplify
from ga.tree import Expr, Node

ZERO, ONE = const("a9", 0.0), const("a8", 1.0)


def test_the_evaluator_honours_the_usual_identities_but_not_the_signed_zero_ones():
    rules = identity_rules()
    for rule in [("-", "right", 0.0, "a"), ("*", "right", 1.0, "a"), ("*", "left", 1.0, "a"),
                 ("/", "right", 1.0, "a"), ("^", "right", 1.0, "a"), ("neg", "", 0.0, "a")]:
        assert rule in rules
    # -0 + 0 = +0 and the protected division tells the two zeros apart:
    at_minus_zero = (np.array([-0.0]), 0.0, 0.0)
    one = const("a1", 1.0)
    assert evaluate(one / (X + ZERO), *at_minus_zero)[0] == -evaluate(one / X, *at_minus_zero)[0]
    assert ("+", "right", 0.0, "a") not in rules and ("+", "left", 0.0, "a") not in rules
    assert ("-", "left", 0.0, "neg") not in rules


@pytest.mark.parametrize(
    "tree, expected",
    [
        (X * ONE, X),
        (ONE * X, X),
        (X + ZERO, X + ZERO),  # kept: see the signed-zero test
        (ZERO + X, ZERO + X),
        (X - ZERO, X),
        (ZERO - X, ZERO - X),
        (X ** ONE, X),
        (X / ONE, X),
        (-(-X), X),
        (-(-(-X)), -X),
        (const("a1", 2.0) * const("a2", 3.0) + X, const("a1", 6.0) + X),
        ((const("a1", 2.0) - const("a2", 2.0)) + Y * (const("a3", 0.5) * const("a4", 2.0)),
         const("a1", 0.0) + Y),
        (-const("a1", 2.0) * X, const("a1", -2.0) * X),
        (X ** (const("a1", 1.0) + const("a2", 2.0)), X ** const("a1", 3.0)),
        (-(-(X * Y)) - ZERO, X * Y),
        (-(-(X / ONE) * ONE), X),
        (X * Y + Z, X * Y + Z),
    ],
)
def test_examples(tree, expected):
    assert simplify(tree) == expected.renamed_constants()


def test_folding_uses_the_protected_semantics():
    # 1 / 0 is protected (1e12), not inf: folded to that finite value
    tree = const("a1", 1.0) / const("a2", 0.0) + X
    got = simplify(tree)
    assert got.size == 3
    assert got.nodes[0].value == float(evaluate(const("a1", 1.0) / const("a2", 0.0), 0.0, 0.0, 0.0))


def planted(rng):
    """A random tree with identities and constant subtrees planted at random places."""
    tree = random_expr(rng, max_height=5)
    for _ in range(int(rng.integers(1, 6))):
        points = [i for i in range(tree.size) if not tree.in_exponent()[i]]
        i = points[int(rng.integers(len(points)))]
        sub = tree.subtree(i)
        c = const("a", float(rng.uniform(-5, 5)))
        choice = int(rng.integers(6))
        sub = [sub * ONE, ZERO + sub, sub - ZERO, -(-sub), sub + c * c, ONE * sub / ONE][choice]
        tree = tree.replace_subtree(i, sub)
    return tree.renamed_constants()


@settings(max_examples=150, deadline=None)
@given(seed=st.integers(0, 2**32 - 1))
def test_values_unchanged_on_random_points(seed):
    rng = np.random.default_rng(seed)
    tree = planted(rng)
    simple = simplify(tree)
    assert simple.size <= tree.size
    assert simple.has_consistent_constants()
    points = [rng.uniform(-30, 30, 400) for _ in range(3)]
    points[0][:3] = 0.0  # the planes where division is protected
    before, after = evaluate(tree, *points), evaluate(simple, *points)
    np.testing.assert_array_equal(after.view(np.int64), before.view(np.int64))  # bit for bit
    assert simplify(simple) == simple  # idempotent


def test_long_chains_do_not_recurse():
    n = 100_000
    nodes = [Node("var", "x")]
    for k in range(n):  # x*1 + 0 * 1 ... : every step an identity
        nodes += [Node("const", "a1", 1.0), Node("*")]
    tree = Expr(nodes)
    assert simplify(tree) == X
    nodes = [Node("var", "x")] + [Node("neg")] * n  # an even number of negations
    assert simplify(Expr(nodes)) == X
    nodes = [Node("const", "a1", 1.0)] * n + [Node("var", "y")] + [Node("*")] * n  # 1*(1*(...*y))
    assert simplify(Expr(nodes)) == Y
    text = to_postfix(simplify(Expr([Node("var", "z")] + [Node("var", "x"), Node("+")] * 1000)))
    assert text.count("+") == 1000
