"""dsr.analytic: the interval interpreter contains the point interpreter; the scalar point
evaluator is the tape kernel bit for bit; the compiled first-root search finds what it must."""

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

import dsr
from dsr import _interval_kernels
from dsr.analytic import first_roots, interval_tape, same_operands, tile_order
from dsr.tape import Tape, evaluate_tape

NASTY = [0.0, -0.0, 1.0, -1.0, 0.5, -2.5, 3.0, 2.0, -3.0, 1e-13, -1e-13, 1e-12, 1e300, -1e300,
         np.inf, np.nan, 7.25, 4.0]


@st.composite
def programs(draw, max_leaves=10):
    """Random valid postfix programs; a leaf may repeat the previous operand (u − u, u / u, u · u)."""
    program, starts, leaves = [], [], draw(st.integers(1, max_leaves))
    while leaves or len(starts) > 1:
        moves = (["leaf"] if leaves else []) + (["neg"] if starts else []) \
            + (["+", "-", "*", "/", "^", "copy"] if len(starts) >= 2 else []) + (["copy"] if starts else [])
        move = draw(st.sampled_from(moves))
        if move == "leaf":
            leaves -= 1
            starts.append(len(program))
            if draw(st.booleans()):
                program.append((draw(st.sampled_from("xyz")), None))
            else:
                program.append(("const", float(draw(st.sampled_from(NASTY)))))
        elif move == "neg":
            program.append(("neg", None))
        elif move == "copy":
            # the top operand again, then a binary op on the two copies
            start = starts[-1]
            program.extend(program[start:])
            program.append((draw(st.sampled_from(["-", "/", "*"])), None))
        else:
            starts.pop()
            program.append((move, None))
    return program


def _boxes(rng, n, scale=4.0):
    centre = rng.uniform(-scale, scale, (n, 3)) * rng.choice([1.0, 1e-13, 100.0], (n, 1))
    half = rng.uniform(0, scale, (n, 3)) * rng.choice([0.0, 1e-6, 1e-2, 1.0], (n, 1))
    lo, hi = centre - half, centre + half
    signed = rng.random(n) < 0.1  # boxes starting at -0.0
    lo[signed, 0] = -0.0
    hi[signed, 0] = np.abs(hi[signed, 0])
    return np.stack([lo[:, 0], hi[:, 0], lo[:, 1], hi[:, 1], lo[:, 2], hi[:, 2]], axis=1)


def _sample(rng, boxes, k):
    u = rng.uniform(0, 1, (boxes.shape[0], k, 3))
    u[:, 0], u[:, 1] = 0.0, 1.0  # corners: where bounds are attained
    lo, hi = boxes[:, 0::2], boxes[:, 1::2]
    return np.clip(lo[:, None] + u * (hi - lo)[:, None], lo[:, None], hi[:, None])


@settings(max_examples=300, deadline=None)
@given(programs(), st.integers(0, 2**32 - 1))
def test_interval_bounds_contain_every_computed_value(program, seed):
    tape = Tape(program)
    rng = np.random.default_rng(seed)
    boxes = _boxes(rng, 24)
    lo, hi, may_nan, pz, nz = interval_tape(tape, boxes)
    pts = _sample(rng, boxes, 12)
    vals = evaluate_tape(tape, pts[..., 0], pts[..., 1], pts[..., 2])
    finite = ~np.isnan(vals)
    assert not (finite & ((vals < lo[:, None]) | (vals > hi[:, None]))).any()
    assert not (~finite & ~may_nan[:, None]).any()
    zero = vals == 0
    assert not (zero & np.signbit(vals) & ~nz[:, None]).any()
    assert not (zero & ~np.signbit(vals) & ~pz[:, None]).any()


@settings(max_examples=200, deadline=None)
@given(programs(), st.integers(0, 2**32 - 1))
def test_scalar_point_evaluator_is_the_tape_kernel_bit_for_bit(program, seed):
    tape = Tape(program)
    rng = np.random.default_rng(seed)
    x, y, z = (rng.choice(NASTY, 16) * rng.choice([1.0, 3.7, -0.3], 16) for _ in range(3))
    want = evaluate_tape(tape, x, y, z)
    stack = np.empty(max(tape.depth, 1))
    got = np.array([_interval_kernels.point_value(tape.codes, tape.args, a, b, c, stack) for a, b, c in zip(x, y, z)])
    np.testing.assert_array_equal(np.isnan(got), np.isnan(want))
    ok = ~np.isnan(want)
    np.testing.assert_array_equal(got[ok].view(np.uint64), want[ok].view(np.uint64))


def test_same_operands_are_found_on_the_program_and_tighten_the_bounds():
    x, y = ("x", None), ("y", None)
    # (x*y - x*y) + x*x
    prog = [x, y, ("*", None), x, y, ("*", None), ("-", None), x, x, ("*", None), ("+", None)]
    tape = Tape(prog)
    np.testing.assert_array_equal(np.nonzero(same_operands(tape))[0], [6, 9])
    box = [[-1.0, 2.0, -3.0, 1.0, 0.0, 0.0]]
    lo, hi, *_ = interval_tape(tape, box)
    assert (lo[0], hi[0]) == (0.0, 4.0)  # u - u = 0, x·x on [-1, 2] = [0, 4]
    lo, hi, *_ = interval_tape(tape, box, same=np.zeros(len(tape), bool))
    assert lo[0] < -5 and hi[0] > 5  # without the flags: the naive, wider bounds
    # different constants are different operands
    assert not same_operands(Tape([("const", 1.0), ("const", 2.0), ("-", None)])).any()
    assert not same_operands(Tape([x, ("const", 0.0), ("-", None), x, ("const", -0.0), ("-", None), ("/", None)])).any()


def test_interval_guards_by_example():
    x, y = ("x", None), ("y", None)
    quotient = Tape([x, y, ("/", None)])
    # denominator [1e-13, 1], inside the guard band at its low end: 1/[eps, 1] = [1, 1e12]
    lo, hi, *_ = interval_tape(quotient, [[1.0, 1.0, 1e-13, 1.0, 0.0, 0.0]])
    assert (lo[0], hi[0]) == (1.0, 1e12)
    # a coordinate range holding 0 may hold -0.0 too: both sides of the guard
    lo, hi, *_ = interval_tape(quotient, [[1.0, 1.0, 0.0, 1.0, 0.0, 0.0]])
    assert (lo[0], hi[0]) == (-1e12, 1e12)
    nan = Tape([x, ("const", float("nan")), ("+", None)])
    lo, hi, may_nan, *_ = interval_tape(nan, [[0.0, 1.0, 0.0, 0.0, 0.0, 0.0]])
    assert lo[0] > hi[0] and may_nan[0]


def sphere_tape(r):
    x, y, z = ("x", None), ("y", None), ("z", None)
    return Tape([x, x, ("*", None), y, y, ("*", None), ("+", None), z, z, ("*", None), ("+", None),
                 ("const", r * r), ("-", None)])


def test_first_roots_on_a_sphere_are_exact():
    rng = np.random.default_rng(5)
    n = 300
    o = np.column_stack([rng.uniform(-12, 12, n), rng.uniform(-12, 12, n), np.full(n, 40.0)])
    d = np.tile([0.0, 0.0, -1.0], (n, 1))
    t, c = first_roots(sphere_tape(10.0), o, d, t0=np.full(n, 10.5), t1=np.full(n, 69.5), tile=16)
    q = 100.0 - o[:, 0] ** 2 - o[:, 1] ** 2
    clear = np.abs(q) > 1e-6
    np.testing.assert_array_equal(~np.isnan(t[clear]), q[clear] > 0)
    inside = q > 1e-6
    np.testing.assert_allclose(t[inside], 40.0 - np.sqrt(q[inside]), atol=1e-8)
    assert c["unresolved"] == 0 and c["intervals_evaluated"] > 0


def test_a_shell_thinner_than_any_voxel_is_found_and_a_pole_is_not_a_hit():
    # f = (z - 1)^2 - 1e-8: two crossings 2e-4 apart
    z = ("z", None)
    shell = Tape([z, ("const", 1.0), ("-", None), ("const", 2.0), ("^", None), ("const", 1e-8), ("-", None)])
    o = np.array([[0.3, 0.2, 10.0]])
    d = np.array([[0.0, 0.0, -1.0]])
    t, _ = first_roots(shell, o, d, t0=[0.0], t1=[20.0])
    assert abs(t[0] - (9.0 - 1e-4)) < 1e-9
    # f = 1 / (z - 1): a sign change at z = 1 that is a pole, never a hit
    pole = Tape([("const", 1.0), z, ("const", 1.0), ("-", None), ("/", None)])
    t, c = first_roots(pole, o, d, t0=[0.0], t1=[20.0])
    assert np.isnan(t[0]) and c["poles_rejected"] >= 1


def test_tile_order_is_a_permutation_of_square_tiles():
    order = tile_order(5, 7, 2)
    assert sorted(order.tolist()) == list(range(35))
    rows, cols = np.divmod(order[:4], 7)
    assert set(zip(rows.tolist(), cols.tolist())) == {(0, 0), (0, 1), (1, 0), (1, 1)}


def test_bad_arguments():
    tape = sphere_tape(1.0)
    o = np.zeros((2, 3))
    with pytest.raises(ValueError, match="branching"):
        first_roots(tape, o, o, t0=0.0, t1=1.0, branching=1)
    with pytest.raises(ValueError, match="iso"):
        first_roots(tape, o, o, np.nan, t0=0.0, t1=1.0)
    for floor, budget in ((-1.0, 4), (np.nan, 4), (2.0, 4), (0.1, -1)):
        with pytest.raises(ValueError, match="slab_floor"):
            first_roots(tape, o, o, t0=0.0, t1=1.0, slab_floor=floor, slab_budget=budget)
    with pytest.raises(TypeError, match="Tape"):
        interval_tape([("x", None)], [[0, 1, 0, 1, 0, 1]])
    with pytest.raises(ValueError, match="shape"):
        interval_tape(tape, [[0, 1, 0, 1]])
    with pytest.raises(ValueError, match="same"):
        interval_tape(tape, [[0, 1, 0, 1, 0, 1]], same=[True])
    assert dsr.first_roots is first_roots


def test_compiled_clipping_is_the_numpy_clipping_bit_for_bit():
    from dsr.analytic import clip_rays, clip_rays_compiled

    rng = np.random.default_rng(3)
    o = rng.uniform(-3, 3, (400, 3))
    d = rng.normal(size=(400, 3))
    # nasty directions: zero, -0.0, tiny components; origins on faces and outside
    d[:40, 0] = 0.0
    d[40:80, 1] = -0.0
    d[80:100] = 0.0
    d[100:120, 2] = 1e-300
    o[120:140, 0] = 2.0
    o[140:160] *= 10
    box = ((-2.0, 2.0), (-1.0, 1.5), (0.0, 2.5))
    want = clip_rays(o, d, box)
    got = clip_rays_compiled(o, d, box)
    for g, w in zip(got, want):
        np.testing.assert_array_equal(g.view(np.uint64), w.view(np.uint64))


# -- the batched (instruction-major) interpreters of the tiled search ------------------------------

def _has_int_power(tape):
    from dsr.tape import OPCODES

    codes, args = tape.codes, tape.args
    return any(codes[p] == OPCODES["^"] and codes[p - 1] == OPCODES["const"] and float(args[p - 1]).is_integer()
               and 1 <= args[p - 1] <= 16 for p in range(1, len(codes)))


@settings(max_examples=150, deadline=None)
@given(programs(), st.integers(0, 2**32 - 1), st.sampled_from([1, 3, 16, 64]))
def test_batched_interval_bounds_contain_every_computed_value(program, seed, batch):
    assume(len(program) <= 4000)  # the generator's doublings reach 400,000 instructions
    tape = Tape(program)
    rng = np.random.default_rng(seed)
    boxes = _boxes(rng, 40)
    lo, hi, *_ = interval_tape(tape, boxes, batch=batch)
    pts = _sample(rng, boxes, 12)
    vals = evaluate_tape(tape, pts[..., 0], pts[..., 1], pts[..., 2])
    finite = ~np.isnan(vals)
    assert not (finite & ((vals < lo[:, None]) | (vals > hi[:, None]))).any()
    # The one-box interpreter's bounds, bit for bit, unless an integer power was powered by
    # multiplication (then within its pad: a few ulps).
    want_lo, want_hi, *_ = interval_tape(tape, boxes)
    if not _has_int_power(tape):
        np.testing.assert_array_equal(lo, want_lo)
        np.testing.assert_array_equal(hi, want_hi)
    else:
        np.testing.assert_array_equal(lo > hi, want_lo > want_hi)


def test_batched_integer_powers_are_within_the_pad_and_as_tight():
    # x^4 − 5x² + x³ on boxes around the turning points: binary powering, not libm's pow.
    tape = Tape([("x", None), ("const", 4.0), ("^", None), ("x", None), ("x", None), ("*", None),
                 ("const", 5.0), ("*", None), ("-", None), ("x", None), ("const", 3.0), ("^", None), ("+", None)])
    rng = np.random.default_rng(5)
    c = rng.uniform(-3, 3, 500)
    w = rng.uniform(0, 0.3, 500)
    boxes = np.zeros((500, 6))
    boxes[:, 0], boxes[:, 1] = c - w, c + w
    lo, hi, *_ = interval_tape(tape, boxes, batch=64)
    want_lo, want_hi, *_ = interval_tape(tape, boxes)
    scale = np.abs(want_lo) + np.abs(want_hi) + 1.0
    assert np.max(np.abs(lo - want_lo) / scale) < 1e-13 and np.max(np.abs(hi - want_hi) / scale) < 1e-13
    assert np.any(lo != want_lo)  # not vacuous: the powers were computed differently
    x = c[:, None] + w[:, None] * np.linspace(-1, 1, 33)[None, :]
    f = evaluate_tape(tape, x, 0 * x, 0 * x)
    assert np.all(f >= lo[:, None]) and np.all(f <= hi[:, None])


@settings(max_examples=150, deadline=None)
@given(programs(), st.integers(0, 2**32 - 1), st.sampled_from([1, 5, 64]))
def test_batched_slope_bounds_are_the_one_box_bounds(program, seed, batch):
    # The batch walks the whole program for every box (the one-box slope pass stops at the first
    # non-smooth instruction): the generator's 400,000-instruction doublings are left to the others.
    assume(len(program) <= 4000)
    from dsr.analytic import slope_tape

    tape = Tape(program)
    rng = np.random.default_rng(seed)
    boxes = _boxes(rng, 40)
    dirs = rng.normal(size=(40, 3))
    ok, lo, hi = slope_tape(tape, boxes, dirs, batch=batch)
    want_ok, want_lo, want_hi = slope_tape(tape, boxes, dirs)
    np.testing.assert_array_equal(ok, want_ok)
    if not _has_int_power(tape):
        np.testing.assert_array_equal(lo[ok], want_lo[ok])
        np.testing.assert_array_equal(hi[ok], want_hi[ok])
    else:
        # Powers by multiplication: a few ulps apart, far inside the 1e-9 relative pad.
        scale = np.abs(want_lo[ok]) + np.abs(want_hi[ok]) + 1e-300
        assert np.all(np.abs(lo[ok] - want_lo[ok]) <= 1e-12 * scale)
        assert np.all(np.abs(hi[ok] - want_hi[ok]) <= 1e-12 * scale)


@settings(max_examples=200, deadline=None)
@given(programs(), st.integers(0, 2**32 - 1))
def test_batched_point_evaluator_is_the_tape_kernel_bit_for_bit(program, seed):
    from dsr import _batch_kernels

    tape = Tape(program)
    rng = np.random.default_rng(seed)
    x, y, z = (rng.choice(NASTY, 40) * rng.choice([1.0, 3.7, -0.3], 40) for _ in range(3))
    want = evaluate_tape(tape, x, y, z)
    stack = np.empty((max(tape.depth, 1), 40))
    with np.errstate(all="ignore"):
        _batch_kernels.point_batch(tape.codes, tape.args, 40, x, y, z, stack)
    got = stack[0]
    np.testing.assert_array_equal(np.isnan(got), np.isnan(want))
    ok = ~np.isnan(want)
    np.testing.assert_array_equal(got[ok].view(np.uint64), want[ok].view(np.uint64))


@pytest.mark.parametrize("name", ["torus", "heart", "goursat", "genus2", "chmutov4"])
def test_batched_tile_pass_finds_the_group_by_group_hits_bit_for_bit(name):
    # Breadth-first batches, the ranges written front to back afterwards, lockstep refinement:
    # the same ranges, the same brackets, the same points – the same t and counters.
    from ga.evaluate import compile_expr
    from ga.library import LIBRARY

    s = LIBRARY[name]
    tape = Tape(compile_expr(s.expr).instructions)
    size = max(hi - lo for lo, hi in s.domain)
    cam = dsr.Camera(position=(0.3, 0.2, 2.0 * size), focal_point=(0, 0, 0), view_up=(0, 1, 0), width=48, height=40,
                     parallel_projection=True, parallel_scale=0.4 * size)
    a, ca = dsr.analytic.camera_roots(tape, cam, s.iso, domain=s.domain, batched=True)
    b, cb = dsr.analytic.camera_roots(tape, cam, s.iso, domain=s.domain, batched=False)
    assert np.isfinite(a).sum() > 100
    np.testing.assert_array_equal(a, b)
    assert ca == cb


@settings(max_examples=40, deadline=None)
@given(programs(max_leaves=14), st.integers(0, 2**32 - 1))
def test_batched_tile_pass_is_the_group_by_group_pass_on_random_programs(program, seed):
    assume(len(program) <= 200)  # the search's cost grows with the program: keep the suite fast
    # Divisions (the signed-zero flags), poles, NaN layers, powers of any exponent.
    from dsr.analytic import clip_rays

    tape = Tape(program)
    rng = np.random.default_rng(seed)
    o = rng.uniform(-3, 3, (128, 3)) * np.array([1, 1, 0]) + np.array([0, 0, 9.0])
    d = rng.normal(size=(128, 3)) * 0.05 + np.array([0, 0, -1.0])
    t0, t1 = clip_rays(o, d, ((-3.0, 3.0),) * 3)
    a, ca = first_roots(tape, o, d, 0.5, t0=t0, t1=t1, tile=64, max_steps=3000, batched=True)
    b, cb = first_roots(tape, o, d, 0.5, t0=t0, t1=t1, tile=64, max_steps=3000, batched=False)
    if _has_int_power(tape):
        # Bounds a few ulps apart may settle a slab differently: the same hits, within ε.
        np.testing.assert_array_equal(np.isnan(a), np.isnan(b))
        assert np.all(np.abs(a - b)[~np.isnan(a)] <= 2e-10 * (t1 - t0)[~np.isnan(a)])
    else:
        np.testing.assert_array_equal(a, b)
        assert ca == cb


# -- the interval program: (l + u⁴) − c·u² by the parabola's range ----------------------------------

def _quartic_programs(rng):
    """Programs holding the QUARTIC patterns: u a variable or a sub-program, bare or after a sum,
    c·(u·u) either way round, any sign and size of c."""
    us = [[("x", None)], [("x", None), ("y", None), ("+", None)], [("x", None), ("y", None), ("*", None),
          ("const", 1.5), ("-", None)], [("z", None), ("neg", None)], [("y", None), ("const", 1e40), ("*", None)]]
    for _ in range(40):
        u = us[rng.integers(len(us))]
        c = float(rng.choice([5.0, -3.0, 0.0, 1e-9, 2.5, 7e5, 1e139]) * rng.uniform(0.5, 2.0))
        square = u + u + [("*", None)]
        cu2 = square + [("const", c), ("*", None)] if rng.random() < 0.5 else [("const", c)] + square + [("*", None)]
        quart = u + [("const", 4.0), ("^", None)]
        if rng.random() < 0.5:
            yield quart + cu2 + [("-", None)]
        else:
            ell = [("z", None), ("z", None), ("*", None)] if rng.random() < 0.5 else [("const", float(rng.normal() * 1e3))]
            yield ell + quart + [("+", None)] + cu2 + [("-", None)]


def test_interval_program_bounds_contain_every_computed_value_and_are_tighter():
    from dsr.analytic import OP_QUARTIC, interval_program

    rng = np.random.default_rng(5)
    narrower = 0
    for program in _quartic_programs(rng):
        tape = Tape(program)
        codes, _, _, depth = interval_program(tape)
        assert np.count_nonzero(codes == OP_QUARTIC) == 1 and depth >= tape.depth
        boxes = _boxes(rng, 300, scale=3.0)
        pts = _sample(rng, boxes, 48)  # corners and dense interior points
        v = evaluate_tape(tape, pts[..., 0], pts[..., 1], pts[..., 2])
        lo, hi, nan, _, _ = interval_tape(tape, boxes, tight=True)
        blo, bhi, _, _, _ = interval_tape(tape, boxes, tight=True, batch=64)
        np.testing.assert_array_equal(lo.view(np.uint64), blo.view(np.uint64))  # one rule, two interpreters
        np.testing.assert_array_equal(hi.view(np.uint64), bhi.view(np.uint64))
        ok = ~np.isnan(v)
        inside = (v >= lo[:, None]) & (v <= hi[:, None])
        assert np.all(inside | ~ok), program
        plo, phi, _, _, _ = interval_tape(tape, boxes)
        narrower += int(np.sum((hi - lo) < 0.9 * (phi - plo)))
    assert narrower > 1000


def test_interval_program_on_goursat_and_at_the_vertex():
    from ga.evaluate import compile_expr
    from ga.library import LIBRARY

    from dsr.analytic import OP_QUARTIC, interval_program

    tape = Tape(compile_expr(LIBRARY["goursat"].expr).instructions)
    codes, args, same, _ = interval_program(tape)
    assert np.count_nonzero(codes == OP_QUARTIC) == 3 and len(codes) < len(tape) // 2
    # Around x² = 5/2 (the vertex of s² − 5s): the bound is the range of x⁴ − 5x² and 0 for y, z.
    r = np.sqrt(2.5)
    for w in (1e-3, 0.1, 0.5):
        box = np.array([[r - w, r + w, 0.0, 0.0, 0.0, 0.0]])
        lo, hi, _, _, _ = interval_tape(tape, box, tight=True)
        xs = np.linspace(r - w, r + w, 20001)
        g = xs**4 - 5 * xs**2 + 11.8
        assert lo[0] <= g.min() and hi[0] >= g.max()
        assert lo[0] >= -6.25 + 11.8 - 1e-9 and hi[0] - lo[0] <= 1.001 * (g.max() - g.min()) + 1e-9
        plo, phi, _, _, _ = interval_tape(tape, box)
        assert phi[0] - plo[0] > 5 * (hi[0] - lo[0])
    # Programs without the pattern are passed through.
    sphere = Tape([("x", None), ("x", None), ("*", None), ("const", 1.0), ("-", None)])
    c, a, s, dpt = interval_program(sphere)
    np.testing.assert_array_equal(c, sphere.codes)
    np.testing.assert_array_equal(a.view(np.uint64), sphere.args.view(np.uint64))
    np.testing.assert_array_equal(s, same_operands(sphere))
    assert dpt == sphere.depth


def test_tight_tiled_search_finds_the_plain_searchs_hits():
    from ga.evaluate import compile_expr
    from ga.library import LIBRARY

    s = LIBRARY["goursat"]
    tape = Tape(compile_expr(s.expr).instructions)
    cam = dsr.Camera(position=(7.0, -5.0, 6.0), focal_point=(0, 0, 0), view_up=(0, 0, 1), width=64, height=48)
    from dsr.analytic import _tile_rays, clip_rays_compiled

    o, d = _tile_rays(cam, tile_order(48, 64, 8))
    t0, t1 = clip_rays_compiled(o, d, dsr.Domain(s.domain))
    a, ca = first_roots(tape, o, d, s.iso, t0=t0, t1=t1, tile=64)
    b, cb = first_roots(tape, o, d, s.iso, t0=t0, t1=t1, tile=64, tight=False)
    assert np.isfinite(a).sum() > 500
    np.testing.assert_array_equal(np.isnan(a), np.isnan(b))
    ok = ~np.isnan(a)
    assert np.all(np.abs(a - b)[ok] <= 2e-10 * (t1 - t0)[ok])
    assert ca["intervals_evaluated"] < 0.5 * cb["intervals_evaluated"]


def test_interval_program_runs_without_jit():
    import os
    import subprocess
    import sys
    from pathlib import Path

    from ga.evaluate import compile_expr
    from ga.library import LIBRARY

    root = Path(__file__).resolve().parents[2]
    tape = Tape(compile_expr(LIBRARY["goursat"].expr).instructions)
    boxes = _boxes(np.random.default_rng(3), 50, scale=2.5)
    want = [interval_tape(tape, boxes, tight=True, batch=b)[:2] for b in (0, 16)]
    code = (
        "import sys, numpy as np, dsr\n"
        "from ga.library import LIBRARY\n"
        "from ga.evaluate import compile_expr\n"
        "from dsr.analytic import interval_tape\n"
        "tape = dsr.Tape(compile_expr(LIBRARY['goursat'].expr).instructions)\n"
        "boxes = np.frombuffer(sys.stdin.buffer.read()).reshape(-1, 6)\n"
        "for b in (0, 16):\n"
        "    lo, hi = interval_tape(tape, boxes, tight=True, batch=b)[:2]\n"
        "    sys.stdout.write(lo.tobytes().hex() + ' ' + hi.tobytes().hex() + '\\n')\n"
    )
    env = dict(os.environ, NUMBA_DISABLE_JIT="1", PYTHONPATH=str(root))
    out = subprocess.run([sys.executable, "-c", code], input=boxes.tobytes(), capture_output=True, cwd=root, env=env,
                         timeout=600)
    assert out.returncode == 0, out.stderr[-3000:]
    for line, (lo, hi) in zip(out.stdout.decode().split("\n"), want):
        a, b = line.split()
        np.testing.assert_array_equal(np.frombuffer(bytes.fromhex(a)), lo)
        np.testing.assert_array_equal(np.frombuffer(bytes.fromhex(b)), hi)


# -- the tile pass bounds its own work (docs/accuracy.md, "the defect") ------------------------------

def _stress_tree_620():
    """``workbench stress --seed 0``'s tree 620 (492 nodes) and its analytic 16² camera
    (``auto_camera`` of the 16³ voxelisation at 32², ``.with_size(16, 16)``)."""
    from pathlib import Path

    from ga.evaluate import compile_expr
    from ga.postfix import parse_postfix

    lines = [s for s in (Path(__file__).parent / "data" / "stress_seed0_tree620.txt").read_text().splitlines()
             if not s.startswith("#")]
    constants = {k: float(v) for k, v in (s.split("=") for s in lines[1:])}
    tree = parse_postfix(lines[0], constants)
    assert tree.size == 492
    cam = dsr.Camera(position=(106.75913264314859, -149.46278570040803, 96.08321937883373), focal_point=(0, 0, 0),
                     view_up=(0, 0, 1), view_angle=30.0, width=16, height=16)
    return Tape(compile_expr(tree).instructions), cam


def test_the_tile_pass_bounds_its_work_on_a_tree_whose_bounds_never_decide():
    # Its interval bounds straddle τ on every box, and some 2×2 (and one 4×4) pixel groups hold a
    # single ray that meets the domain: no lateral spread, so every undecided slab was halved to
    # MAX_SLAB_DEPTH – per range handed down, 256 of them: 3,209,346 intervals in the tile pass
    # at 16² (20 s; minutes at MAX_SLAB_DEPTH 24).  Now the lateral floor and the per-group
    # budget bound it: at most 21 groups × budget boxes a tile (42 × batched: an over-budget
    # group is redone group by group, which decides it).
    from dsr import _analytic_kernels
    from dsr.analytic import _tile_rays, clip_rays_compiled

    tape, cam = _stress_tree_620()
    o, d = _tile_rays(cam, tile_order(16, 16, 8))
    t0, t1 = clip_rays_compiled(o, d, dsr.Domain(dsr.DEFAULT_DOMAIN))
    inside = int(np.sum(t1 > t0))
    assert inside == 126
    tiles = 4
    found = {}
    for budget in (None, 300):
        for batched in (True, False):
            # max_steps=0: no ray searches anything – every interval is the tile pass's.
            t, c = first_roots(tape, o, d, 0.0, t0=t0, t1=t1, tile=64, max_steps=0, batched=batched,
                               slab_budget=budget)
            b = _analytic_kernels.SLAB_BUDGET if budget is None else budget
            assert c["intervals_evaluated"] <= tiles * 21 * b * (2 if batched else 1)
            assert c["unresolved"] == inside and np.all(np.isnan(t))
            found[budget, batched] = c["intervals_evaluated"]
    # The stated bound at the defaults: 50,000 intervals at 16² (measured 31,233 batched, 3,209,346
    # before the cure).
    assert found[None, True] <= 50_000 and found[None, False] <= 50_000
    assert found[300, True] < found[None, True] and found[300, False] < found[None, False]
    # The whole search with a per-ray budget: the tile pass's bound plus the rays' own (each step
    # bounds at most 8 children, interval and slope).
    t, c = first_roots(tape, o, d, 0.0, t0=t0, t1=t1, tile=64, max_steps=40)
    assert c["intervals_evaluated"] <= 50_000 + inside * 2 * 8 * 40
    assert c["unresolved"] == inside


@pytest.mark.parametrize("name", ["torus", "heart", "goursat", "klein"])
def test_over_budget_groups_keep_every_hit(name):
    # A budget small enough that most groups run out, and a coarse floor: their parents' ranges go
    # on – more per-ray work, the same hits as the per-ray search within ε; and the batched pass
    # hands an over-budget group to the group-by-group one, so the two give the same t.
    from ga.evaluate import compile_expr
    from ga.library import LIBRARY

    from dsr.analytic import _tile_rays, clip_rays_compiled

    s = LIBRARY[name]
    tape = Tape(compile_expr(s.expr).instructions)
    size = max(hi - lo for lo, hi in s.domain)
    cam = dsr.Camera(position=(0.4 * size, -0.3 * size, 1.8 * size), focal_point=(0, 0, 0), view_up=(0, 1, 0),
                     width=40, height=32)
    o, d = _tile_rays(cam, tile_order(32, 40, 8))
    t0, t1 = clip_rays_compiled(o, d, dsr.Domain(s.domain))
    want, cw = first_roots(tape, o, d, s.iso, t0=t0, t1=t1, tile=64, algorithm="rays")
    assert cw["unresolved"] == 0 and np.isfinite(want).sum() > 100
    width = t1 - t0
    for budget, floor in ((0, 0.0), (5, 0.0), (40, 2.0**-4), (None, 0.25)):
        a, ca = first_roots(tape, o, d, s.iso, t0=t0, t1=t1, tile=64, slab_budget=budget, slab_floor=floor)
        b, cb = first_roots(tape, o, d, s.iso, t0=t0, t1=t1, tile=64, slab_budget=budget, slab_floor=floor,
                            batched=False)
        if name == "goursat":  # its integer powers: bounds a few ulps apart (batched)
            np.testing.assert_array_equal(np.isnan(a), np.isnan(b))
        else:
            np.testing.assert_array_equal(a, b)
        assert ca["unresolved"] == 0
        np.testing.assert_array_equal(np.isnan(a), np.isnan(want))
        hit = ~np.isnan(want)
        assert np.all(np.abs(a - want)[hit] <= 2e-10 * width[hit]), (budget, floor)


@settings(max_examples=20, deadline=None)
@given(programs(max_leaves=14), st.integers(0, 2**32 - 1), st.sampled_from([0, 3, 17, 60]))
def test_over_budget_batched_pass_is_the_group_by_group_pass_on_random_programs(program, seed, budget):
    assume(len(program) <= 200)
    from dsr.analytic import clip_rays

    tape = Tape(program)
    rng = np.random.default_rng(seed)
    o = rng.uniform(-3, 3, (128, 3)) * np.array([1, 1, 0]) + np.array([0, 0, 9.0])
    d = rng.normal(size=(128, 3)) * 0.05 + np.array([0, 0, -1.0])
    d[rng.random(128) < 0.3] = d[0]  # runs of identical rays: groups without lateral spread
    t0, t1 = clip_rays(o, d, ((-3.0, 3.0),) * 3)
    a, ca = first_roots(tape, o, d, 0.5, t0=t0, t1=t1, tile=64, max_steps=1000, slab_budget=budget)
    b, cb = first_roots(tape, o, d, 0.5, t0=t0, t1=t1, tile=64, max_steps=1000, slab_budget=budget, batched=False)
    if _has_int_power(tape):
        np.testing.assert_array_equal(np.isnan(a), np.isnan(b))
        assert np.all(np.abs(a - b)[~np.isnan(a)] <= 2e-10 * (t1 - t0)[~np.isnan(a)])
    else:
        np.testing.assert_array_equal(a, b)
    assert ca["unresolved"] == cb["unresolved"]


@pytest.mark.parametrize("n", [0, 5, 128, 1000, 250_001])
def test_the_counters_totals_are_numpys_column_sums(n):
    # first_roots' totals by rows of 128·k (the long-axis reduction was 6.6 ms at 500²).
    counts = np.random.default_rng(n).integers(0, 2**40, (n, 6))
    got = dsr.analytic._column_totals(counts)
    assert got.dtype == np.int64
    np.testing.assert_array_equal(got, counts.sum(axis=0))


@pytest.mark.parametrize("seed, split, cut", [(0, 0.0, None), (1, 0.3, 1), (2, 0.3, 47), (3, 0.45, 48),
                                              (4, 0.45, 49), (5, 0.6, None), (6, 0.75, None), (7, 0.9, 2000)])
def test_the_settled_slabs_sort_is_front_to_back(seed, split, cut):
    # sort_settled (insertion sort up to 48 slabs, merge sort beyond) orders the batched tile pass's
    # settled slabs by settled_key – group, parent range, place in the range's binary subdivision –
    # which must be the (group, parent range, ta, tb) order the ranges are written in (NumPy's
    # three stable argsorts before): on random subdivisions, halvings between neighbouring floats
    # (zero-width slabs [ta, ta]) included, any subset of them, with the JIT and without it.
    from dsr import _analytic_kernels as ak

    rng = np.random.default_rng(seed)
    slabs = []
    for k in range(4):
        for q in range(3):
            ta, tb = np.sort(rng.uniform(0.0, 10.0, 2))
            first = k == 0 and q == 0
            if first or rng.random() < 0.3:
                tb = np.nextafter(ta, np.inf)  # its halving leaves [ta, ta] and [ta, tb]
            stack = [(ta, tb, 0, 0)]
            while stack:
                a, b, path, depth = stack.pop()
                if depth < ak.MAX_SLAB_DEPTH and (rng.random() < split or (first and depth < 2)):
                    m = 0.5 * (a + b)
                    stack += [(m, b, 2 * path + 1, depth + 1), (a, m, 2 * path, depth + 1)]
                else:
                    slabs.append((k, q, a, b, path, depth))
    rng.shuffle(slabs)
    slabs = slabs[:cut]
    n = len(slabs)
    assert cut is not None or sum(a == b for _, _, a, b, _, _ in slabs) >= 2
    done = np.full((n + 3, 2), np.nan)
    dint = np.full((n + 3, 7), -7, dtype=np.int64)
    for i, (k, q, a, b, path, depth) in enumerate(slabs):
        done[i] = a, b
        dint[i, :4] = k, q, rng.integers(-1, 3), rng.integers(-1, 2)
        dint[i, 5] = ak.settled_key(k, q, path, depth)
    key = np.array([(k, q, a, b) for k, q, a, b, _, _ in slabs]).reshape(-1, 4)
    want = np.lexsort((key[:, 3], key[:, 2], key[:, 1], key[:, 0])) if n else np.zeros(0, dtype=np.int64)
    assert len(set(dint[:n, 5])) == n  # distinct keys: one order
    for sort in (ak.sort_settled, ak.sort_settled.py_func):
        d = dint.copy()
        sort(d, n)
        got = d[:n, 4]
        np.testing.assert_array_equal(got, np.argsort(dint[:n, 5]))  # by key
        np.testing.assert_array_equal(key[got], key[want])  # which is (group, range, ta, tb) order
        np.testing.assert_array_equal(d[:, :4], dint[:, :4])  # nothing else written
        np.testing.assert_array_equal(d[:, 5], dint[:, 5])
        np.testing.assert_array_equal(d[n:, 4], dint[n:, 4])
