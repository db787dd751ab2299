"""ga.derivative: symbolic derivatives against central finite differences and exact values."""

from __future__ import annotations

import importlib

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ga import X, Y, Z, Expr, Node, const
from ga.derivative import derivative, gradient
from ga.evaluate import DIVISION_EPSILON, evaluate
from ga.library import LIBRARY
from ga.postfix import parse_postfix
from ga.random_trees import random_expr

TORUS = parse_postfix(
    "xx*yy*+zz*+a1a1*a2a2*+-xx*yy*+zz*+a1a1*a2a2*+-*a3a1*a1*a2a2*zz*-*-", {"a1": 12.0, "a2": 5.0, "a3": 4.0}
)
_Z3 = Z * Z * Z
HEART = (
    -((const("a1", 2.0) * X * X + Y * Y + Z * Z - const("a2", 1.0)) ** const("a3", 3.0))
    - const("a4", 0.1) * X * X * _Z3
    - Y * Y * _Z3
)
SURFACES = {
    "sphere": X * X + Y * Y + Z * Z - const("a1", 1.0),
    "torus": TORUS,
    "heart": HEART,
    "hyperboloid": const("a1", 3.0) * X * X + const("a2", 2.0) * Y * Y - const("a3", 0.9) * Z * Z + const("a4", 1.0),
    "cube_root_blend": (X * Y - Z) ** const("a1", 1.0 / 3.0) + X / (Y * Y + const("a2", 0.5)),
    "negative_power": (X * X + Y * Y + const("a1", 0.1)) ** const("a2", -1.5) - Z,
}


def central_difference(expr, p, axis, h):
    plus, minus = p.copy(), p.copy()
    plus[axis] += h
    minus[axis] -= h
    return (evaluate(expr, *plus) - evaluate(expr, *minus)) / (2 * h)


def guards_inactive(expr, points):
    """True at the points where no protected guard of ga.evaluate is active in any node.

    Inside the division guard (|denominator| < eps) the derivative is documented to differ from
    the protected function's (ga.derivative, "Protected semantics"); near the clamp the function
    is flat.  Those points are not compared.
    """
    ok = np.ones(points.shape[1], dtype=bool)
    for i, node in enumerate(expr.nodes):
        value = evaluate(expr.subtree(i), *points)
        ok &= np.abs(value) < 1e250
        if node.kind == "/":
            denominator = evaluate(expr.subtree(expr.children(i)[1]), *points)
            ok &= np.abs(denominator) > 1e3 * DIVISION_EPSILON
    return ok


def check_against_fd(expr, points, rel=2e-5):
    """Compare at the points where finite differences are themselves trustworthy.

    A point is trusted when no guard is active (:func:`guards_inactive`) and the central
    differences at h and h/2 agree (the function is smooth there: no kink within h).  Returns
    the number of trusted comparisons.
    """
    trusted = 0
    points = points[:, guards_inactive(expr, points)]
    for axis, var in enumerate("xyz"):
        exact = evaluate(derivative(expr, var), *points)
        scale = 1e-5 * (1.0 + np.abs(points).max(axis=0))
        fd1 = central_difference(expr, points, axis, scale)
        fd2 = central_difference(expr, points, axis, scale / 2)
        size = 1.0 + np.abs(fd2)
        smooth = np.isfinite(fd1) & np.isfinite(fd2) & (np.abs(fd1 - fd2) < 1e-6 * size)
        smooth &= np.abs(fd2) < 1e12
        err = np.abs(exact - fd2) / size
        bad = smooth & ~(err < rel)
        assert not bad.any(), (var, points[:, bad][:, :3], exact[bad][:3], fd2[bad][:3])
        trusted += int(smooth.sum())
    return trusted


@pytest.mark.parametrize("name", sorted(SURFACES))
def test_classic_surfaces_match_finite_differences(name):
    rng = np.random.default_rng(7)
    points = rng.uniform(-3, 3, size=(3, 400))
    assert check_against_fd(SURFACES[name], points) > 0.9 * 3 * 400


@pytest.mark.parametrize("name", sorted(LIBRARY))
def test_library_surfaces_match_finite_differences(name):
    surface = LIBRARY[name]
    rng = np.random.default_rng(11)
    lo, hi = np.asarray(surface.domain, dtype=float).T
    points = rng.uniform(lo[:, None], hi[:, None], size=(3, 300))
    assert check_against_fd(surface.expr, points) > 0.9 * 3 * 300


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**32 - 1))
def test_random_trees_match_finite_differences(seed):
    rng = np.random.default_rng(seed)
    expr = random_expr(rng, max_height=6, power_probability=0.25, exponents=(2.0, 3.0, 0.5, 1.0 / 3.0, -1.0))
    points = rng.uniform(-5, 5, size=(3, 64))
    check_against_fd(expr, points)


def test_exact_values():
    a = const("a1", 3.0)
    assert evaluate(derivative(X, "x"), 0.0, 0.0, 0.0) == 1.0
    assert evaluate(derivative(X, "y"), 0.0, 0.0, 0.0) == 0.0
    f = a * X * X * Y + Z
    p = np.array([[1.5, -2.0], [0.5, 4.0], [7.0, 1.0]])
    np.testing.assert_allclose(evaluate(derivative(f, "x"), *p), 6.0 * p[0] * p[1])
    np.testing.assert_allclose(evaluate(derivative(f, "y"), *p), 3.0 * p[0] ** 2)
    np.testing.assert_allclose(evaluate(derivative(f, "z"), *p), 1.0)
    gx, gy, gz = gradient(f)
    assert gx == derivative(f, "x") and gz == derivative(f, "z")


def test_zero_terms_and_unit_factors_are_pruned():
    f = const("a1", 2.0) * X + const("a2", 5.0) * Y
    assert derivative(f, "x").size == 1  # just a1
    assert derivative(-X, "x").size == 1  # the constant -1
    assert evaluate(derivative(-X, "x"), 0.0, 0.0, 0.0) == -1.0
    assert derivative(Y * Z, "x").size == 1


def test_result_prints_and_keeps_input_unchanged():
    from ga.postfix import to_postfix

    before = TORUS.nodes
    d = derivative(TORUS, "z")
    assert TORUS.nodes == before
    text = to_postfix(d)  # constants renamed a1, a2, ... so the result is printable
    back = parse_postfix(text, d.constants)
    assert back == d


def test_protected_power_negative_base_follows_sign_preserving_rule():
    # ga.evaluate: (-8)^(1/3) = -2 (sign-preserving), so d/dx x^(1/3) = (1/3)|x|^(-2/3) > 0.
    f = X ** const("a1", 1.0 / 3.0)
    assert evaluate(f, -8.0, 0.0, 0.0) == pytest.approx(-2.0)
    d = derivative(f, "x")
    assert evaluate(d, -8.0, 0.0, 0.0) == pytest.approx(1.0 / 12.0)
    assert evaluate(d, 8.0, 0.0, 0.0) == pytest.approx(1.0 / 12.0)
    # Integer exponents: the real power's derivative for either sign of the base.
    for c in (2.0, 3.0, -1.0, -2.0):
        d = derivative(X ** const("a1", c), "x")
        for x in (-1.7, 2.3):
            assert evaluate(d, x, 0.0, 0.0) == pytest.approx(c * x ** (c - 1))
    # x^0 is 1 everywhere (0^0 = 1 included): derivative exactly zero.
    assert derivative(X ** const("a1", 0.0), "x").size == 1


def test_protected_division_stays_finite_at_the_guard():
    f = X / Y
    dx, dy = derivative(f, "x"), derivative(f, "y")
    # At y = 0 the protected quotient divides by +eps: the derivative does the same.
    assert evaluate(dx, 2.0, 0.0, 0.0) == pytest.approx(1.0 / DIVISION_EPSILON)
    assert np.isfinite(evaluate(dy, 2.0, 0.0, 0.0))
    # Away from the guard: exact.
    assert evaluate(dy, 2.0, 4.0, 0.0) == pytest.approx(-2.0 / 16.0)


def test_nan_input_gives_nan():
    assert np.isnan(evaluate(derivative(X * X, "x"), np.nan, 0.0, 0.0))


def test_exponent_depending_on_the_variable_is_refused():
    with pytest.raises(ValueError, match="logarithm"):
        derivative(Y ** X, "x")
    # ... but differentiating by another variable is fine: d/dy y^x = x y^(x-1).
    d = derivative(Y ** X, "y")
    assert evaluate(d, 3.0, 2.0, 0.0) == pytest.approx(3.0 * 2.0**2)


def test_bad_arguments():
    with pytest.raises(ValueError, match="var must be"):
        derivative(X, "w")
    with pytest.raises(TypeError):
        derivative("xx*", "x")


def _chain(n_ops: int, ops, leaves) -> Expr:
    nodes = [Node("var", "x")]
    for i in range(n_ops):
        leaf = leaves[i % len(leaves)]
        op = ops[i % len(ops)]
        if op == "neg":
            nodes.append(Node("neg"))
        else:
            nodes += [leaf, Node(op)]
    return Expr(nodes)


def test_100000_node_chains_do_not_recurse():
    a = Node("const", "a1", 1.25)
    y = Node("var", "y")
    x = Node("var", "x")
    # ((x + x) * a1 - y) ... : a long left-deep chain whose derivative stays linear in size
    # (x-dependent leaves only under + and -; products and quotients by constants).
    ops, leaves = ["+", "*", "-", "neg", "/"], [x, a, y, None, a]
    chain = _chain(60_000, ops, leaves)
    assert chain.size >= 100_000
    d = derivative(chain, "x")
    assert d.size > 1000
    p = np.array([[0.3], [1.1], [0.2]])
    value = evaluate(d, *p)
    assert np.isfinite(value).all()
    # Same tree, short: check against finite differences so the long one is the same code path.
    short = _chain(60, ops, leaves)
    check_against_fd(short, np.random.default_rng(3).uniform(0.5, 2.0, size=(3, 50)))
    negs = Expr([Node("var", "x")] + [Node("neg")] * 100_000)
    assert evaluate(derivative(negs, "x"), 0.0, 0.0, 0.0) == 1.0  # an even number of negations


def test_quadratic_derivative_is_refused_not_built(monkeypatch):
    # The module, not the function ga.derivative that shadows it at package level.
    monkeypatch.setattr(importlib.import_module("ga.derivative"), "MAX_DERIVATIVE_NODES", 10_000)
    chain = _chain(1000, ["*"], [Node("var", "x")])  # x^1001 as a chain: derivative ~ n^2/2
    with pytest.raises(ValueError, match="more than"):
        derivative(chain, "x")
    small = _chain(20, ["*"], [Node("var", "x")])
    assert evaluate(derivative(small, "x"), 1.0, 0.0, 0.0) == pytest.approx(21.0)
