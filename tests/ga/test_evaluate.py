"""Protected, chunked evaluation: each documented rule, agreement with a per-point reference,
memory bound, and use as a voxeliser function."""

from __future__ import annotations

import math
import tracemalloc
import warnings

import numpy as np
import pytest
from ga_strategies import exprs
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from ga import Expr, Node, X, Y, Z, compile_expr, const, evaluate
from ga.evaluate import DIVISION_EPSILON as EPS
from ga.evaluate import LIMIT
from ga.postfix import parse_postfix

# -- an obviously-correct reference: one point at a time, plain Python floats ----------------


def _clamp(v: float) -> float:
    return v if math.isnan(v) else max(-LIMIT, min(LIMIT, v))


def _ref_binary(op: str, a: float, b: float) -> float:
    if op == "+":
        r = a + b
    elif op == "-":
        r = a - b
    elif op == "*":
        r = a * b
    elif op == "/":
        d = b if not abs(b) < EPS else math.copysign(EPS, b)
        r = a / d
    else:
        if math.isnan(a) or math.isnan(b):
            return math.nan
        try:
            r = math.pow(abs(a), b)
        except OverflowError:
            r = math.inf
        except (ZeroDivisionError, ValueError):  # 0 ** negative
            r = math.inf
        if math.copysign(1.0, a) < 0 and math.fmod(b, 2.0) != 0.0:
            r = -r
    return _clamp(r)


def reference(expr: Expr, x: float, y: float, z: float) -> float:
    env = {"x": _clamp(x), "y": _clamp(y), "z": _clamp(z)}
    stack: list[float] = []
    for node in expr.nodes:
        if node.kind == "var":
            stack.append(env[node.name])
        elif node.kind == "const":
            stack.append(_clamp(node.value))
        elif node.kind == "neg":
            stack.append(-stack.pop())
        else:
            b = stack.pop()
            stack.append(_ref_binary(node.kind, stack.pop(), b))
    return stack[0]


def ev(text, x=0.0, y=0.0, z=0.0, **constants):
    return evaluate(parse_postfix(text, constants), x, y, z)


def same(a, b):
    a, b = np.asarray(a, float), np.asarray(b, float)
    return a.shape == b.shape and np.array_equal(a, b, equal_nan=True)


# -- the rules ------------------------------------------------------------------------------


class TestDivision:
    def test_exact_when_denominator_not_tiny(self):
        x = np.array([1.0, -3.0, 7.5])
        assert same(ev("xy/", x, 2.0), x / 2.0)
        assert same(ev("xy/", 1.0, EPS), 1.0 / EPS)

    def test_zero_over_zero_is_zero(self):
        assert ev("xy/", 0.0, 0.0) == 0.0
        assert ev("xx-xx-/", 3.0) == 0.0  # (x - x)/(x - x)

    def test_tiny_denominator_is_signed_eps(self):
        y = np.array([0.0, -0.0, 1e-300, -1e-300, EPS / 2, -EPS / 2])
        want = np.array([1, -1, 1, -1, 1, -1]) / EPS
        assert same(ev("xy/", 1.0, y), want)

    def test_overflowing_quotient_clamps(self):
        assert ev("xy/", 1e299, 1e-20) == LIMIT
        assert ev("xy/", -1e299, 1e-20) == -LIMIT


class TestPower:
    def test_integer_exponent_keeps_sign(self):
        x = np.array([-2.0, -0.5, 3.0])
        assert same(ev("xa0^", x, a0=3.0), x**3)
        assert same(ev("xa0^", x, a0=2.0), x**2)
        assert same(ev("xa0^", x, a0=-1.0), 1 / x)

    def test_negative_base_fractional_exponent_is_sign_preserving(self):
        out = ev("xa0^", np.array([-8.0, 8.0, -0.25]), a0=1 / 3)
        assert np.allclose(out, [-2.0, 2.0, -np.cbrt(0.25)], rtol=1e-15)
        assert ev("xa0^", -4.0, a0=0.5) == -2.0

    def test_zero_to_negative_clamps(self):
        assert ev("xa0^", 0.0, a0=-1.0) == LIMIT
        assert ev("xa0^", -0.0, a0=-1.0) == -LIMIT  # IEEE sign of 1/-0
        assert ev("xa0^", -0.0, a0=-2.0) == LIMIT
        assert ev("xa0^", 0.0, a0=-0.5) == LIMIT

    def test_zero_to_zero_is_one(self):
        assert ev("xx^", 0.0) == 1.0

    def test_overflow_clamps(self):
        assert ev("xa0^", 10.0, a0=400.0) == LIMIT
        assert ev("xa0^", -10.0, a0=401.0) == -LIMIT
        assert ev("xa0^", -10.0, a0=400.5) == -LIMIT

    def test_variable_exponent(self):
        x = np.array([-2.0, -2.0, -2.0, 0.0, 2.0])
        y = np.array([2.0, 3.0, 0.5, 0.0, -1.0])
        assert same(ev("xy^", x, y), [4.0, -8.0, -math.sqrt(2), 1.0, 0.5])


class TestClampAndNaN:
    def test_products_clamp(self):
        assert ev("xx*", 1e200) == LIMIT
        assert ev("xx*-", 1e200) == -LIMIT
        assert ev("xy+", 1e300, 1e300) == LIMIT

    def test_infinite_inputs_clamp_so_no_nan_appears(self):
        out = ev("xx-", np.array([np.inf, -np.inf, 1e308]))
        assert same(out, [0.0, 0.0, 0.0])
        assert ev("x", np.inf) == LIMIT

    def test_infinite_constant_clamps(self):
        assert ev("a0x*", 0.0, a0=np.inf) == 0.0

    def test_nan_input_propagates_everywhere_used(self):
        x = np.array([np.nan, 1.0])
        for text in ("xa0+", "xa0*", "xa0/", "a0x/", "xa0^", "a0x^", "x-"):
            out = ev(text, x, a0=0.0)
            assert np.isnan(out[0]) and np.isfinite(out[1]), text
        assert np.isnan(ev("a0x^", np.nan, a0=1.0))  # IEEE says pow(1, nan) = 1
        assert np.isnan(ev("xa0^", np.nan, a0=0.0))  # IEEE says pow(nan, 0) = 1
        assert ev("ya0+", np.nan, 1.0, a0=0.0) == 1.0  # unused NaN does not matter

    def test_no_warning_and_no_raise_even_under_errstate_raise(self):
        e = parse_postfix("xy/xa0^*yy*y*x/+z-", {"a0": -0.5})
        x = np.array([0.0, -0.0, -1.0, np.inf, np.nan, 1e300])
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            with np.errstate(all="raise"):
                out = evaluate(e, x, 0.0, x)
                state = np.geterr()
        assert state["divide"] == "raise"  # evaluation restored the caller's state
        assert np.all(np.isfinite(out[~np.isnan(x)]))


# -- agreement with the reference, chunking, broadcasting -----------------------------------

NASTY = [0.0, -0.0, 1.0, -1.0, 0.5, -2.5, 3.0, 1e-13, -1e-300, 1e150, -1e300, np.inf, -np.inf, np.nan]


@settings(max_examples=250, deadline=None)
@given(
    exprs(finite=False, max_leaves=10),
    st.lists(st.tuples(*[st.sampled_from(NASTY) | st.floats(-50, 50)] * 3), min_size=1, max_size=12),
    st.sampled_from([1, 3, 64]),
)
def test_matches_reference_and_never_raises(expr, points, chunk):
    x, y, z = (np.array(c, dtype=float) for c in zip(*points))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        got = evaluate(expr, x, y, z, chunk_size=chunk)
    want = np.array([reference(expr, *p) for p in points])
    assert got.dtype == np.float64 and got.shape == x.shape
    assert np.array_equal(np.isnan(got), np.isnan(want))
    ok = ~np.isnan(want)
    np.testing.assert_allclose(got[ok], want[ok], rtol=1e-9, atol=0)
    # Finite wherever no NaN went in (all NaN must come from NaN input or NaN constants).
    if not any(n.kind == "const" and math.isnan(n.value) for n in expr.nodes):
        clean = ~(np.isnan(x) | np.isnan(y) | np.isnan(z))
        assert np.all(np.isfinite(got[clean]))


@settings(max_examples=60, deadline=None)
@given(exprs(finite=True, max_leaves=16), st.integers(1, 50))
def test_chunk_size_does_not_change_results(expr, chunk):
    rng = np.random.default_rng(3)
    x, y, z = rng.uniform(-3, 3, (3, 5, 7, 3))
    assert same(evaluate(expr, x, y, z, chunk_size=chunk), evaluate(expr, x, y, z))


def test_broadcast_axes_equal_meshgrid():
    e = parse_postfix("xx*yy*+zz*+a1-xy*z*+", {"a1": 1.0})
    ax, ay, az = np.linspace(-1, 1, 6), np.linspace(0, 2, 5), np.linspace(-3, 1, 4)
    grid = np.meshgrid(ax, ay, az, indexing="ij")
    broadcast = evaluate(e, ax[:, None, None], ay[None, :, None], az[None, None, :], chunk_size=7)
    assert broadcast.shape == (6, 5, 4)
    assert same(broadcast, evaluate(e, *grid))
    assert same(broadcast, grid[0] ** 2 + grid[1] ** 2 + grid[2] ** 2 - 1 + grid[0] * grid[1] * grid[2])


def test_scalars_ints_and_empty_inputs():
    e = X * Y + Z
    assert evaluate(e, 2, 3, 4).shape == ()
    assert evaluate(e, 2, 3, 4) == 10.0
    assert evaluate(e, np.zeros((0, 3)), 1.0, 1.0).shape == (0, 3)
    assert same(evaluate(const("a1", 2.5), np.zeros(3), 0, 0), [2.5] * 3)  # no variables


def test_bad_types_raise_type_error():
    with pytest.raises(TypeError):
        evaluate("xx*", 1, 2, 3)
    with pytest.raises(TypeError):
        evaluate(X, np.array([1j]), 0, 0)
    with pytest.raises(ValueError):
        evaluate(X, np.zeros(3), np.zeros(4), 0)


def test_constant_subtrees_are_folded():
    # a6 a4 * a4 * (the torus's 4a^2) is folded into one constant instruction
    f = compile_expr(parse_postfix("xa0a1*a1*+", {"a0": 4.0, "a1": 12.0}))
    assert len(f._program) == 3
    assert f(1.0, 0, 0) == 577.0


# -- memory ---------------------------------------------------------------------------------


def _right_deep(n_leaves: int) -> Expr:
    # x (x (x ... + ) + ) +: the stack holds every leaf before the first operator, so a
    # one-array-per-node evaluator needs n_leaves full-size arrays at once.
    leaves = [Node("var", "xyz"[i % 3]) for i in range(n_leaves)]
    return Expr(leaves + [Node("+")] * (n_leaves - 1))


def test_default_chunk_respects_the_buffer_budget():
    from ga.evaluate import BUFFER_BUDGET

    deep = compile_expr(_right_deep(100))
    assert (deep.max_depth + 3) * deep.chunk_size * 8 <= BUFFER_BUDGET
    assert compile_expr(X).chunk_size >= compile_expr(_right_deep(100)).chunk_size


def test_memory_stays_near_one_output_array():
    e = _right_deep(100)  # 199 nodes, stack depth 100
    assert e.size == 199
    n = 48
    axis = np.linspace(-1.0, 1.0, n)
    x, y, z = np.meshgrid(axis, axis, axis, indexing="ij")
    output_bytes = x.nbytes
    tracemalloc.start()
    try:
        out = evaluate(e, x, y, z, chunk_size=2048)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert np.allclose(out, 34 * x + 33 * y + 33 * z)
    # one output + 100 stack buffers of 2048 points (1.6 MB) – far below 100 full arrays (88 MB)
    assert peak < output_bytes + 3 * 1024**2, peak
    assert peak < 3 * output_bytes


# -- as a voxeliser function ----------------------------------------------------------------


def test_compile_expr_feeds_dsr_voxelise():
    import dsr
    sphere = parse_postfix("xx*yy*+zz*+a1-", {"a1": 1.0})
    f = compile_expr(sphere)
    vol = dsr.voxelise(f, 12, ((-1.5, 1.5),) * 3)
    xs, ys, zs = np.meshgrid(*vol.axes(), indexing="ij")
    assert np.allclose(vol.values, xs**2 + ys**2 + zs**2 - 1, atol=1e-6)
    assert vol.values.min() < 0 < vol.values.max()


def test_long_chain_evaluates():
    nodes = [Node("var", "x")] + [Node("neg")] * 100_000 + [Node("var", "y"), Node("+")]
    e = Expr(nodes)
    assert evaluate(e, np.array([1.0, 2.0]), 3.0, 0.0).tolist() == [4.0, 5.0]
