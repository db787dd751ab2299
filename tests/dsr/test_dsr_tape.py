"""dsr.tape: the compiled postfix interpreter against its NumPy twin, on ordinary and nasty inputs."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import dsr
from dsr import _tape_kernels
from dsr._tape_reference import evaluate_reference
from dsr.tape import Tape, evaluate_tape, voxelise_tape

NASTY = np.array([0.0, -0.0, 1.0, -1.0, 0.5, -2.5, 3.0, 1e-13, -1e-13, 1e-300, 1e300, -1e300,
                  1e308, np.inf, -np.inf, np.nan, 2.0, -3.0, 7.25, 1e-12, -1e-12])


@st.composite
def programs(draw, max_leaves=10):
    """Random valid postfix programs (variables, constants from NASTY, unary and binary ops)."""
    program, depth, leaves = [], 0, draw(st.integers(1, max_leaves))
    while leaves or depth > 1:
        moves = (["leaf"] if leaves else []) + (["neg"] if depth >= 1 else []) \
            + (["+", "-", "*", "/", "^"] if depth >= 2 else [])
        move = draw(st.sampled_from(moves))
        if move == "leaf":
            leaves -= 1
            depth += 1
            if draw(st.booleans()):
                program.append((draw(st.sampled_from("xyz")), None))
            else:
                program.append(("const", float(draw(st.sampled_from(list(NASTY))))))
        elif move == "neg":
            program.append(("neg", None))
        else:
            depth -= 1
            program.append((move, None))
    return program


def _bits(a):
    # NaN payloads may differ; compare NaN-ness, then exact bits elsewhere.
    a = np.asarray(a, dtype=np.float64)
    return np.where(np.isnan(a), np.uint64(0x7FF8000000000000), a.view(np.uint64))


@settings(max_examples=300)
@given(programs(), st.integers(0, 2**32 - 1))
def test_kernel_matches_reference_bit_for_bit(program, seed):
    tape = Tape(program)
    rng = np.random.default_rng(seed)
    n = 97  # not a multiple of the block: the last block is short
    with np.errstate(over="ignore"):
        x, y, z = (rng.choice(NASTY, n) * rng.choice([1.0, 3.7, -0.3], n) for _ in range(3))
    got = evaluate_tape(tape, x, y, z)
    want = evaluate_reference(tape.codes, tape.args, x, y, z)
    np.testing.assert_array_equal(_bits(got), _bits(want))


def test_protected_rules_by_example():
    def run(text_program, x=0.0, y=0.0, z=0.0):
        return float(evaluate_tape(Tape(text_program), x, y, z))

    xy_div = [("x", None), ("y", None), ("/", None)]
    assert run(xy_div, 1.0, 0.0) == 1e12            # |b| < eps -> +eps
    assert run(xy_div, 1.0, -0.0) == -1e12          # -0 -> -eps
    assert run(xy_div, 0.0, 0.0) == 0.0             # 0/0 = 0, not NaN
    power = [("x", None), ("y", None), ("^", None)]
    assert run(power, -2.0, 3.0) == -8.0
    assert run(power, -2.0, 2.0) == 4.0
    assert run(power, -8.0, 1.0 / 3.0) == pytest.approx(-2.0)  # sign-preserving real root
    assert run(power, 0.0, -1.0) == 1e300           # 0^-1 = inf, clamped
    assert run(power, 1.0, np.nan) != run(power, 1.0, np.nan)  # NaN propagates through ^
    square = [("x", None), ("x", None), ("*", None)]
    assert run(square, 1e200) == 1e300              # overflow clamps
    assert run(square, np.inf) == 1e300            # inputs clamp first: inf*inf -> L*L -> L


def test_squares_and_cubes_are_pow_bit_for_bit():
    """``x^2`` and ``x^3`` by multiplication where that provably is ``pow``'s value
    (``_tape_kernels.exact_small_power``), ``pow`` elsewhere: bit for bit the NumPy twin's
    ``np.power`` – also at the inputs where ``pow`` is *not* the product (near a rounding
    midpoint: glibc's ``pow`` is not correctly rounded), at powers of two and their neighbours
    (the binade's edge), the fast path's range ends, signs, zeros, NaN and inf."""
    rng = np.random.default_rng(17)
    x = rng.standard_normal(200_000) * 10.0 ** rng.uniform(-70.0, 70.0, 200_000)
    ax = np.abs(x)
    # exponents as arrays: np.power with the scalar 2.0 squares (the twin's are arrays too)
    hard2 = x[np.power(ax, np.full_like(ax, 2.0)) != ax * ax]
    hard3 = x[np.power(ax, np.full_like(ax, 3.0)) != ax * ax * ax]
    assert hard2.size > 50 and hard3.size > 50  # the inputs where the plain product is wrong
    twos = 2.0 ** np.arange(-60.0, 61.0, 7.0)
    edges = np.concatenate([twos, twos * (1 + 2.0**-52), twos * (1 - 2.0**-53), -twos * (1 + 2.0**-51),
                            [0.0, -0.0, 1e-60, -1e-60, 1.0000001e-60, 1e60, 0.9999999e60, 1e-90, 1e90, 1e-300, 5e-324,
                             1e300, -1e300, np.nan, np.inf, -np.inf]])
    pts = np.concatenate([x[:300], hard2[:300], hard3[:300], edges])
    zero = np.zeros_like(pts)
    for b in (2.0, 3.0, -2.0, 2.5, 1.0, 0.0):
        tape = Tape([("x", None), ("const", b), ("^", None)])
        got = evaluate_tape(tape, pts, zero, zero)
        np.testing.assert_array_equal(_bits(got), _bits(evaluate_reference(tape.codes, tape.args, pts, zero, zero)))
    # an exponent from the stack, mixed per point (two loops: a slot done, a slot left to pow)
    exps = rng.choice([2.0, 3.0, 2.0, -1.0, 0.5, np.nan], pts.size)
    tape = Tape([("x", None), ("y", None), ("^", None)])
    got = evaluate_tape(tape, pts, exps, zero)
    np.testing.assert_array_equal(_bits(got), _bits(evaluate_reference(tape.codes, tape.args, pts, exps, zero)))


def test_grid_matches_points_and_reference():
    rng = np.random.default_rng(3)
    program = [("x", None), ("y", None), ("*", None), ("z", None), ("const", -1.5), ("^", None),
               ("/", None), ("x", None), ("neg", None), ("+", None)]
    tape = Tape(program)
    axes = [np.sort(rng.normal(size=n)) for n in (5, 4, 3)]
    grid = voxelise_tape(tape, axes, np.float64)
    assert grid.flags.f_contiguous and grid.shape == (5, 4, 3)
    X, Y, Z = np.meshgrid(*axes, indexing="ij")
    want = evaluate_reference(tape.codes, tape.args, X.ravel(), Y.ravel(), Z.ravel()).reshape(X.shape)
    np.testing.assert_array_equal(_bits(grid), _bits(want))
    np.testing.assert_array_equal(_bits(evaluate_tape(tape, X, Y, Z)), _bits(want))


def test_float32_storage_clamps_to_float32_max():
    from dsr.volume import storage_values

    tape = Tape([("x", None), ("const", 1e200), ("*", None)])
    axes = [np.array([-1.0, 0.0, 1e-190, 1.0]), np.zeros(2), np.zeros(2)]
    got = voxelise_tape(tape, axes, np.float32)
    want = storage_values(evaluate_tape(tape, axes[0][:, None, None], 0.0, 0.0) + np.zeros((4, 2, 2)), np.float32)
    np.testing.assert_array_equal(got, want)  # the one storage rule of dsr.volume
    big = np.finfo(np.float32).max
    assert got[0, 0, 0] == -big and got[3, 0, 0] == big and got[2, 0, 0] == np.float32(1e10)
    assert np.all(np.isfinite(got))


@pytest.mark.parametrize("program, message", [
    ([], "exactly one value"),
    ([("x", None), ("y", None)], "exactly one value"),
    ([("+", None)], "needs 2 operands"),
    ([("neg", None)], "needs 1 operands"),
    ([("w", None)], "unknown name"),
    (["x"], "pair"),
])
def test_bad_programs_are_refused(program, message):
    with pytest.raises(ValueError, match=message):
        Tape(program)


def test_wrong_types():
    with pytest.raises(TypeError, match="Tape"):
        evaluate_tape([("x", None)], 0.0, 0.0, 0.0)
    with pytest.raises(TypeError, match="real numbers"):
        evaluate_tape(Tape([("x", None)]), np.array(["a"]), 0.0, 0.0)


def test_voxelise_takes_the_compiled_path_for_a_function_with_its_program():
    program = (("x", None), ("x", None), ("*", None), ("y", None), ("+", None), ("const", 3.0), ("-", None))

    class WithProgram:
        instructions = program

        def __call__(self, x, y, z):
            raise AssertionError("a function carrying its program is not called")

    compiled = dsr.voxelise(WithProgram(), (6, 5, 4), ((-2, 2), (-1, 3), (0, 1)))
    plain = dsr.voxelise(lambda x, y, z: x * x + y - 3.0, (6, 5, 4), ((-2, 2), (-1, 3), (0, 1)))
    np.testing.assert_array_equal(compiled.values, plain.values)
    assert compiled.origin == plain.origin and compiled.spacing == plain.spacing


def test_one_compiled_signature_per_entry_point():
    tape = Tape([("x", None)])
    for dtype in (np.float32, np.float64):
        voxelise_tape(tape, [np.zeros(2)] * 3, dtype)
    evaluate_tape(tape, np.zeros(3), 0, 0)
    evaluate_tape(tape, [1, 2], 0.0, 0)  # ints are converted before the kernel
    if hasattr(_tape_kernels.tape_points, "signatures"):  # not under NUMBA_DISABLE_JIT=1
        assert len(_tape_kernels.tape_points.signatures) == 1
        assert len(_tape_kernels.tape_grid.signatures) == 2  # float32 and float64 storage


def _classes_reference(d):
    """The classes of dsr.tape.voxelise_tape(sites=...), from the rule: Z |d| < 1e-12, P, N, NaN."""
    with np.errstate(invalid="ignore"):
        return np.where(np.isnan(d), 3, np.where(np.abs(d) < 1e-12, 0, np.where(d > 0, 1, 2)))


def test_grid_records_the_denominators_classes_and_the_same_values():
    # f = y/(x - 1) + (x*z)^(-1.5) / (x - 1): three denominator operands, two distinct; the
    # grid hits the guard band (x = 1 exactly), NaN (0 * inf) and both signs.
    program = [("y", None), ("x", None), ("const", 1.0), ("-", None), ("/", None),
               ("x", None), ("z", None), ("*", None), ("const", -1.5), ("^", None),
               ("x", None), ("const", 1.0), ("-", None), ("/", None), ("+", None)]
    tape = Tape(program)
    sites = [-1, -1, -1, -1, 0, -1, -1, -1, -1, 1, -1, -1, -1, -1, -1]
    axes = [np.array([-2.0, 0.0, 1.0, 1.0 + 1e-13, 3.0]), np.array([-1.0, 0.0, np.inf]),
            np.array([0.0, -0.5, 2.0, np.nan])]
    for dtype in (np.float32, np.float64):
        plain = voxelise_tape(tape, axes, dtype)
        values, classes = voxelise_tape(tape, axes, dtype, sites=sites)
        np.testing.assert_array_equal(_bits(values), _bits(plain))  # recording changes no value
        assert classes.dtype == np.uint8 and classes.shape == (4, 3, 5, 1) and classes.flags.c_contiguous
        X, Y, Z = (a.ravel() for a in np.meshgrid(*axes, indexing="ij"))
        for q, den in enumerate(([("x", None), ("const", 1.0), ("-", None)],
                                 [("x", None), ("z", None), ("*", None)])):
            d = Tape(den)
            want = _classes_reference(evaluate_reference(d.codes, d.args, X, Y, Z)).reshape(5, 3, 4)
            got = (classes[..., 0] >> (2 * q)) & 3
            np.testing.assert_array_equal(got.transpose(2, 1, 0), want)
        assert {0, 1, 2, 3} <= set(np.unique(classes[..., 0] & 3)) | set(np.unique((classes[..., 0] >> 2) & 3))
    # Five denominators take two words; q = 4 sits in the second.
    five = []
    for c in range(5):
        five += [("const", 1.0), ("x", None), ("const", float(c)), ("-", None), ("/", None)] + ([("+", None)] if c else [])
    tape5 = Tape(five)
    sites5 = [-1] * len(tape5)
    for q, p in enumerate(i for i, (name, _) in enumerate(five) if name == "/"):
        sites5[p] = q
    _, classes = voxelise_tape(tape5, [np.array([-1.0, 0.5, 4.0, 9.0]), np.zeros(2), np.zeros(2)], sites=sites5)
    assert classes.shape == (2, 2, 4, 2)
    np.testing.assert_array_equal(classes[0, 0, :, 1] & 3, [2, 2, 0, 1])  # x - 4 at x = -1, 0.5, 4, 9


def test_bad_sites_are_refused():
    tape = Tape([("x", None), ("y", None), ("/", None)])
    axes = [np.zeros(2)] * 3
    with pytest.raises(ValueError, match="one entry per instruction"):
        voxelise_tape(tape, axes, sites=[0])
    with pytest.raises(ValueError, match="'/' or '\\^'"):
        voxelise_tape(tape, axes, sites=[0, -1, -1])
    with pytest.raises(ValueError, match="'/' or '\\^'"):
        voxelise_tape(tape, axes, sites=[-2, -1, 0])


def test_slice_is_the_subprogram():
    tape = Tape([("x", None), ("y", None), ("const", 2.0), ("*", None), ("neg", None), ("/", None)])
    sub = tape.slice(1, 5)
    want = Tape([("y", None), ("const", 2.0), ("*", None), ("neg", None)])
    np.testing.assert_array_equal(sub.codes, want.codes)
    np.testing.assert_array_equal(sub.args, want.args)
    assert sub.depth == want.depth == 2
    for bad in ((0, 2), (2, 5), (3, 3), (-1, 2), (0, 7)):
        with pytest.raises(ValueError):
            tape.slice(*bad)
