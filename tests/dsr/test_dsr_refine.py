"""method="refine": DSR's hits finished on the true field (dsr.refine, dsr/_refine_kernels.py).

The kernel is held to its NumPy twin (dsr/_refine_reference.py) bit for bit on small and nasty
inputs; the render is held to closed-form truths (a ray–sphere intersection, its normal).
Also run with NUMBA_DISABLE_JIT=1 (tests/dsr/test_dsr_package.py).
"""

from __future__ import annotations

import numpy as np
import pytest

import dsr
from dsr import _refine_kernels
from dsr._refine_reference import evaluate_program_reference, grid_slopes_reference, refine_reference
from dsr.refine import MAX_INTEGER_POWER, RefineTape, evaluate_refine_tape, refine_hits

# Postfix programs written out by hand: dsr knows no trees.
V, C = (lambda n: (n, None)), (lambda v: ("const", v))
OP = lambda o: (o, None)  # noqa: E731


def sphere_program(radius: float):
    """x² + y² + z² − r²."""
    return dsr.Tape([V("x"), V("x"), OP("*"), V("y"), V("y"), OP("*"), OP("+"), V("z"), V("z"), OP("*"),
                     OP("+"), C(radius * radius), OP("-")])


def sphere_gradient():
    """2x, 2y, 2z."""
    return tuple(dsr.Tape([C(2.0), V(v), OP("*")]) for v in "xyz")


def sphere_field(radius):
    return lambda x, y, z: x * x + y * y + z * z - radius * radius


RECIPROCAL_X = dsr.Tape([C(1.0), V("x"), OP("/")])  # 1/x: a pole at x = 0, no root


def _compare(tape, o, d, t, window=0.5, iso=0.0, tol=1e-9, max_steps=40, slope=None, block=64, accept=None):
    got = refine_hits(tape, o, d, t, iso, window=window, tolerance=tol, max_steps=max_steps, slope=slope,
                      block=block, accept=accept)
    accept = tol if accept is None else accept
    slope = np.full(len(t), np.nan) if slope is None else np.broadcast_to(np.asarray(slope, float), (len(t),))
    program = RefineTape(tape)
    ref = refine_reference(program.codes, program.args, np.asarray(o, float), np.asarray(d, float),
                           np.asarray(t, float), slope, window, iso, tol, accept, max_steps)
    for a, b in zip(got, ref):
        np.testing.assert_array_equal(a, b)
    return got


# -- refine's program: fused leaf operands, integer powers by squaring ---------------------------
NASTY = np.array([0.0, -0.0, 1.0, -1.0, 0.5, -2.0, 3.7, -1e-12, 1e-200, -1e-200, 1e150, -1e150, 1e300, -1e300,
                  1e-160, 7e-80, np.nan, np.inf, -np.inf, 2.0**0.5, -(3.0**0.5)])


def _powers_program(exponent):
    """``x ^ exponent`` (a constant), and fused leaves of every kind around it."""
    body = [V("x"), C(exponent), OP("^"), V("y"), OP("*"), C(0.5), OP("+"), V("z"), OP("/"), C(3.0), OP("-"), V("x"), OP("-")]
    return dsr.Tape(body)


@pytest.mark.parametrize("exponent", [1.0, 2.0, 3.0, 4.0, 7.0, 8.0, 16.0, 17.0, 32.0, 33.0, 2.5, -2.0, 0.0])
def test_refine_tape_matches_its_reference_and_ga_within_the_ulp_bound(exponent):
    rng = np.random.default_rng(int(exponent * 10) + 100)
    tape = _powers_program(exponent)
    program = RefineTape(tape)
    assert len(program) < len(tape) and program.depth <= tape.depth
    integer = exponent == int(exponent) and 1 <= exponent <= MAX_INTEGER_POWER
    assert (8 in program.codes) == integer and (9 in program.codes) == (not integer)
    x = np.concatenate([NASTY, rng.normal(0, 3, 400), rng.uniform(-1e3, 1e3, 100)])
    y, z = rng.permutation(x), rng.permutation(x)
    got = evaluate_refine_tape(program, x, y, z)
    np.testing.assert_array_equal(got, evaluate_program_reference(program.codes, program.args, x, y, z))
    # the power alone against ga's rule (dsr.evaluate_tape is bit-identical to ga.evaluate):
    # n ulps at most for x ^ n, equal when the exponent keeps the libm pow
    power = dsr.Tape([V("x"), C(exponent), OP("^")])
    fast, exact = evaluate_refine_tape(power, x, 0, 0), dsr.evaluate_tape(power, x, 0, 0)
    np.testing.assert_array_equal(np.isnan(fast), np.isnan(exact))
    np.testing.assert_array_equal(np.signbit(fast), np.signbit(exact))
    ok = np.isfinite(exact) & (np.abs(exact) >= np.finfo(float).tiny)  # the normal range
    bound = (exponent if integer else 0) * np.spacing(np.abs(exact[ok]))
    assert np.all(np.abs(fast[ok] - exact[ok]) <= bound)
    if integer and exponent >= 3:
        assert np.any(fast[ok] != exact[ok])  # the bound is not vacuous: squaring does round differently
    sub = np.isfinite(exact) & ~ok  # subnormal and zero results: within n ulps of the smallest subnormal
    assert np.all(np.abs(fast[sub] - exact[sub]) <= max(exponent, 1) * np.finfo(float).smallest_subnormal)
    # every other instruction, fused or not, is bit-identical to the tape's
    plain = dsr.Tape([V("x"), V("y"), OP("*"), C(2.0), OP("-"), V("z"), OP("/"), C(1e-13), OP("/"), OP("neg"),
                      V("y"), OP("+")])
    np.testing.assert_array_equal(evaluate_refine_tape(plain, x, y, z), dsr.evaluate_tape(plain, x, y, z))


def test_refine_tape_of_the_library_is_close_to_ga():
    from ga.evaluate import compile_expr
    from ga.library import LIBRARY

    rng = np.random.default_rng(5)
    for name in ("heart", "goursat", "cube_sphere", "chmutov4", "genus2"):
        s = LIBRARY[name]
        tape = dsr.Tape(compile_expr(s.expr).instructions)
        program = RefineTape(tape)
        assert 8 in program.codes and len(program) < len(tape)
        p = [rng.uniform(lo, hi, 2000) for lo, hi in s.domain]
        got, want = evaluate_refine_tape(program, *p), compile_expr(s.expr)(*p)
        np.testing.assert_array_equal(got, evaluate_program_reference(program.codes, program.args, *p))
        # rounding of a few ulps in the powers, propagated: relative to the terms' size, not to f
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-13 * (1 + np.abs(want).max()))


def test_refine_tape_validates():
    with pytest.raises(TypeError, match="dsr.Tape"):
        RefineTape([("x", None)])
    nan_power = dsr.Tape([V("x"), C(np.nan), OP("^")])  # a NaN exponent keeps the protected pow
    assert list(RefineTape(nan_power).codes) == [0, 9]
    assert np.isnan(evaluate_refine_tape(nan_power, 2.0, 0, 0))


def _rays_at_sphere(n, radius, seed, jitter):
    """Rays from outside towards the sphere, with hit guesses ``jitter`` off the true root."""
    rng = np.random.default_rng(seed)
    target = rng.normal(size=(n, 3))
    target *= 0.6 * radius / np.linalg.norm(target, axis=1, keepdims=True)
    o = rng.normal(size=(n, 3))
    o *= 3 * radius / np.linalg.norm(o, axis=1, keepdims=True)
    d = target - o
    # first root of |o + t d|² = r²
    a, b, c = (d * d).sum(1), 2 * (o * d).sum(1), (o * o).sum(1) - radius**2
    root = (-b - np.sqrt(b * b - 4 * a * c)) / (2 * a)
    return o, d, root, root + rng.uniform(-jitter, jitter, n)


def _true_slope(o, d, t):
    return 2.0 * ((o + t[:, None] * d) * d).sum(1)  # d/dt |o + t d|²


@pytest.mark.parametrize("slope", ["none", "close", "wrong_sign", "zero", "huge"])
def test_kernel_matches_reference_and_finds_the_root(slope):
    o, d, root, guess = _rays_at_sphere(150, 2.0, 1, 0.05)  # 150 rays: three blocks, a partial one
    s = {"none": None, "close": 1.1 * _true_slope(o, d, guess), "wrong_sign": -_true_slope(o, d, guess),
         "zero": 0.0, "huge": 1e300}[slope]
    t, status, evals = _compare(sphere_program(2.0), o, d, guess, window=0.15, slope=s)
    assert (status == 0).all()
    np.testing.assert_allclose(t, root, rtol=0, atol=1e-8)
    assert (evals >= 3).all() and (evals < 25).all()
    if slope == "close":  # a good Newton probe saves evaluations
        _, _, plain = _compare(sphere_program(2.0), o, d, guess, window=0.15)
        assert evals.mean() < plain.mean()
        # an unevaluated last secant step: fewer evaluations, still near the root
        # (accept 1e-3 of the window, the render's 1e-3 cells)
        t2, status2, evals2 = _compare(sphere_program(2.0), o, d, guess, window=0.15, slope=s, accept=1.5e-4)
        assert (status2 == 0).all() and evals2.mean() < evals.mean()
        np.testing.assert_allclose(t2, root, rtol=0, atol=0.1 * 1.5e-4)  # well below accept


def test_nasty_inputs_match_reference():
    tape = sphere_program(1.0)
    o = np.array([[0, 0, -3.0]] * 8)
    d = np.array([[0, 0, 1.0]] * 8)
    d[5] = [0.0, 0.0, np.nan]  # NaN ray: g is NaN everywhere
    o[6] = [5.0, 5.0, -3.0]  # misses the sphere: no sign change, kept
    t = np.array([2.0,  # exactly the root: g == 0
                  2.3, 1.7,  # root before / after the guess
                  2.49,  # root just inside the window's near end
                  3.0,  # window [2.5, 3.5] holds no root: kept
                  2.0, 2.0, 4.0])  # NaN, miss, and the far root (z = 1) from behind
    got_t, status, evals = _compare(tape, o, d, t)
    assert status[0] == 0 and got_t[0] == 2.0 and evals[0] == 1
    np.testing.assert_allclose(got_t[[1, 2, 3]], 2.0, atol=1e-9)
    assert list(status[[4, 5, 6]]) == [1, 1, 1]
    np.testing.assert_array_equal(got_t[[4, 5, 6]], t[[4, 5, 6]])  # kept: DSR's hit unchanged
    np.testing.assert_allclose(got_t[7], 4.0, atol=1e-9)
    # the earlier crossing wins when both sides of the guess change sign
    both = _compare(tape, [[0, 0, -1.05]], [[0, 0, 1.0]], [1.05], window=1.2)[0]
    np.testing.assert_allclose(both, 0.05, atol=1e-9)


def test_pole_is_rejected_not_refined():
    # 1/x changes sign across x = 0 without a root: the bracket is found, |g| grows, rejected.
    o = np.array([[-1.0, 0.3, 0.2], [-1.0, 0.0, 0.0]])
    d = np.array([[1.0, 0.0, 0.0], [1.0, 0.0, 0.0]])
    t, status, _ = _compare(RECIPROCAL_X, o, d, [1.01, 0.97], window=0.1)
    assert list(status) == [2, 2]
    np.testing.assert_array_equal(t, [1.01, 0.97])


def test_step_budget_and_empty_input():
    o, d, root, guess = _rays_at_sphere(5, 2.0, 3, 0.05)
    _, status, evals = _compare(sphere_program(2.0), o, d, guess, max_steps=0)
    assert (status == 1).all() and (evals <= 3).all()  # no step: nothing refined
    t, status, _ = _compare(sphere_program(2.0), o, d, guess, max_steps=2, tol=1e-15)
    # out of steps: the last secant point where |g| is below the bracket's ends, else DSR's hit
    assert set(status) <= {0, 2} and (status == 0).any()
    assert np.all(np.abs(t - root)[status == 0] < np.abs(guess - root)[status == 0])
    np.testing.assert_array_equal(t[status == 2], guess[status == 2])
    out = refine_hits(sphere_program(2.0), np.empty((0, 3)), np.empty((0, 3)), [], window=1, tolerance=1e-9)
    assert all(a.shape == (0,) for a in out)


def test_refine_hits_validates():
    with pytest.raises(TypeError):
        refine_hits("x", [[0, 0, 0]], [[1, 0, 0]], [0], window=1, tolerance=1e-9)
    with pytest.raises(ValueError, match="positive"):
        refine_hits(RECIPROCAL_X, [[0, 0, 0]], [[1, 0, 0]], [0], window=0, tolerance=1e-9)
    with pytest.raises(ValueError, match="length"):
        refine_hits(RECIPROCAL_X, [[0, 0, 0]], [[1, 0, 0]], [0, 1], window=1, tolerance=1e-9)
    with pytest.raises(ValueError, match="max_steps"):
        refine_hits(RECIPROCAL_X, [[0, 0, 0]], [[1, 0, 0]], [0], window=1, tolerance=1e-9, max_steps=-1)
    with pytest.raises(ValueError, match="block"):
        refine_hits(RECIPROCAL_X, [[0, 0, 0]], [[1, 0, 0]], [0], window=1, tolerance=1e-9, block=0)


@pytest.mark.parametrize("parallel", [False, True])
def test_gather_rows_rebuilds_the_camera_rays(parallel):
    vol = dsr.voxelise(sphere_field(R), 10, DOMAIN)
    cam = dsr.auto_camera(vol, 0.0, width=9, height=7, parallel_projection=parallel)
    rng = np.random.default_rng(2)
    first, band = 2, 4  # a band of rows 2..5
    hit = rng.random((band, 9)) < 0.5
    depth = rng.uniform(1, 5, (band, 9)).astype(np.float32)
    params = np.zeros(32)
    params[0:3], params[3:6] = vol.origin, vol.spacing
    eye, forward, right, up = cam.image_plane()
    params[6:19] = np.concatenate([eye, forward, right, up, [float(parallel)]])
    n = int(hit.sum())
    rows, cols = np.empty(n, np.int64), np.empty(n, np.int64)
    o, d, t, along, slope = np.empty((n, 3)), np.empty((n, 3)), np.empty(n), np.empty(n), np.empty(n)
    # two calls over band rows [0, 1) and [1, band): the second writes from index 0 again
    k = _refine_kernels.gather_rows(hit, depth, first, cam.height, params, np.asfortranarray(vol.values), 0.1, 0, 1,
                                    rows, cols, o, d, t, along, slope)
    assert k == hit[0].sum()
    parts = [a[:k].copy() for a in (rows, cols, o, d, t, along, slope)]
    assert _refine_kernels.gather_rows(hit, depth, first, cam.height, params, np.asfortranarray(vol.values), 0.1, 1,
                                       band, rows, cols, o, d, t, along, slope) == n - k
    rows, cols, o, d, t, along, slope = (np.concatenate([a, b[:n - k]]) for a, b in
                                         zip(parts, (rows, cols, o, d, t, along, slope)))
    r, c = np.nonzero(hit)
    np.testing.assert_array_equal(rows, r)
    np.testing.assert_array_equal(cols, c)
    origins, directions = cam.rays()
    np.testing.assert_allclose(o, origins[r + first, c], atol=1e-12)
    # the same line: directions parallel (the caster's are not normalised)
    unit = directions[r + first, c] / np.linalg.norm(directions[r + first, c], axis=1, keepdims=True)
    np.testing.assert_allclose(d / np.linalg.norm(d, axis=1, keepdims=True), unit, atol=1e-12)
    np.testing.assert_allclose(t * along, depth[r, c], rtol=1e-12)
    np.testing.assert_allclose(along, d @ forward, rtol=1e-12)
    np.testing.assert_allclose(slope, grid_slopes_reference(vol.values, np.array(vol.origin), np.array(vol.spacing),
                                                            o, d, t, 0.1), rtol=1e-10, atol=1e-10)


# -- dsr.render(method="refine") ------------------------------------------------------------------
R = 1.0
DOMAIN = ((-1.5, 1.5),) * 3


@pytest.fixture(scope="module")
def sphere():
    vol = dsr.voxelise(sphere_field(R), 16, DOMAIN)
    cam = dsr.auto_camera(vol, 0.0, width=40, height=32)
    return vol, cam


def _true_depth(cam):
    o, d = (a.reshape(-1, 3) for a in cam.rays())
    forward = cam.frame()[0]
    a, b, c = (d * d).sum(1), 2 * (o * d).sum(1), (o * o).sum(1) - R * R
    disc = b * b - 4 * a * c
    t = (-b - np.sqrt(np.where(disc >= 0, disc, np.nan))) / (2 * a)
    return (t * (d @ forward)).reshape(cam.height, cam.width)


def test_refine_depth_and_normals_match_the_closed_form(sphere):
    vol, cam = sphere
    h = vol.min_spacing
    lin = dsr.render(vol, cam, method="linear")
    ref = dsr.render(vol, cam, method="refine", program=sphere_program(R), gradient=sphere_gradient())
    np.testing.assert_array_equal(ref.hit_mask, lin.hit_mask)  # refine moves hits, never adds or drops
    truth = _true_depth(cam)
    hit = ref.hit_mask & np.isfinite(truth)
    err_lin = np.abs(lin.depth - truth)[hit] / h
    err_ref = np.abs(ref.depth - truth)[hit] / h
    assert err_lin.mean() > 1e-3  # the grid's error is real …
    assert err_ref.max() < 1e-4 and err_ref.mean() < 1e-5  # … and refine removes it (float32 depth)
    points = ref.world_points()[ref.hit_mask]
    np.testing.assert_allclose(ref.normals[ref.hit_mask], points / np.linalg.norm(points, axis=1, keepdims=True),
                               atol=1e-5)
    assert np.isnan(ref.normals[~ref.hit_mask]).all() and np.isnan(ref.depth[~ref.hit_mask]).all()
    c = ref.counters
    assert c["refined"] == c["hits"] == int(ref.hit_mask.sum()) and c["refine_kept"] == 0
    assert c["refine_evaluations"] >= 6 * c["hits"]  # three window points, steps, three partials
    # the picture is the same surface, shaded the same way
    diff = np.abs(ref.rgba.astype(int) - lin.rgba.astype(int))
    assert diff.mean() < 2.0 and (ref.rgba[~ref.hit_mask] == lin.rgba[~lin.hit_mask]).all()
    assert (ref.rgba[ref.hit_mask, 3] == 255).all()


def test_no_sign_change_keeps_the_interpolated_hit_and_counts_it(sphere):
    vol, cam = sphere
    lin = dsr.render(vol, cam, method="linear")
    # the program's sphere is far inside the volume's: no root within a cell of any hit
    ref = dsr.render(vol, cam, method="refine", program=sphere_program(0.3), gradient=sphere_gradient())
    np.testing.assert_array_equal(ref.depth, lin.depth)
    assert ref.counters["refine_kept"] == ref.counters["hits"] > 0 and ref.counters["refined"] == 0


def test_grid_normals_without_gradient(sphere):
    vol, cam = sphere
    lin = dsr.render(vol, cam, method="linear")
    ref = dsr.render(vol, cam, method="refine", program=sphere_program(R))
    m = ref.hit_mask
    cos = (ref.normals[m] * lin.normals[m]).sum(-1)
    assert cos.min() > 0.99  # the grid's normal, at a point a few hundredths of a cell away
    assert not np.array_equal(ref.normals[m], lin.normals[m])


def test_samples_shadows_and_bands(sphere):
    vol, cam = sphere
    tape, grad = sphere_program(R), sphere_gradient()
    # supersampled: the colour is linear's, the geometry refined
    scene = dsr.Scene(samples=4)
    lin = dsr.render(vol, cam, scene, method="linear")
    ref = dsr.render(vol, cam, scene, method="refine", program=tape, gradient=grad)
    np.testing.assert_array_equal(ref.rgba, lin.rgba)
    assert not np.array_equal(ref.depth, lin.depth)
    # shadows: a point light behind and above, casting through the grid
    shadows = dsr.Scene(lights=(dsr.Light.point((0.0, 3.0, 3.0), casts_shadows=True), dsr.Light.headlight(intensity=0.3)))
    lin = dsr.render(vol, cam, shadows, method="linear")
    ref = dsr.render(vol, cam, shadows, method="refine", program=tape, gradient=grad)
    assert ref.counters["shadow_rays"] > 0
    assert np.abs(ref.rgba.astype(int) - lin.rgba.astype(int)).mean() < 2.0
    # bands of rows stitch into the whole refined image
    top = dsr.render(vol, cam, shadows, method="refine", program=tape, gradient=grad, rows=(0, 13))
    bottom = dsr.render(vol, cam, shadows, method="refine", program=tape, gradient=grad, rows=(13, cam.height))
    np.testing.assert_array_equal(np.concatenate([top.rgba, bottom.rgba]), ref.rgba)
    np.testing.assert_array_equal(np.concatenate([top.depth, bottom.depth]), ref.depth)


def test_poles_and_cell_mask():
    # f = 1/x over a box around x = 0: the grid sees a "surface" at the pole only.
    vol = dsr.voxelise(lambda x, y, z: 1.0 / x, (7, 6, 6), ((-1.0, 1.0), (-1, 1), (-1, 1)))
    cam = dsr.auto_camera(vol, 0.0, width=24, height=20, direction=(1.0, 0.2, 0.1))
    res = dsr.render(vol, cam, method="refine", program=RECIPROCAL_X)
    assert res.counters["hits"] > 0 and res.counters["refine_rejected"] == res.counters["hits"]
    np.testing.assert_array_equal(res.depth, dsr.render(vol, cam, method="linear").depth)
    mask = dsr.transverse_cells(vol, 0.0)  # the pole cells
    masked = dsr.render(vol, cam, method="refine", program=RECIPROCAL_X, cell_mask=mask)
    assert masked.counters["hits"] == 0 and masked.counters["refined"] == 0


def test_render_validates_program():
    vol = dsr.voxelise(sphere_field(R), 8, DOMAIN)
    cam = dsr.auto_camera(vol, 0.0, width=8, height=8)
    assert "refine" in dsr.METHODS
    with pytest.raises(ValueError, match="program"):
        dsr.render(vol, cam, method="refine")
    with pytest.raises(ValueError, match='method="refine"'):
        dsr.render(vol, cam, method="linear", program=sphere_program(R))
    with pytest.raises(TypeError, match="dsr.Tape"):
        dsr.render(vol, cam, method="refine", program=[("x", None)])
    with pytest.raises(ValueError, match="three"):
        dsr.render(vol, cam, method="refine", program=sphere_program(R), gradient=sphere_gradient()[:2])
    # no surface at this iso: nothing to refine, the counters are there and zero
    empty = dsr.render(vol, cam, iso=100.0, method="refine", program=sphere_program(R))
    assert empty.counters["refined"] == empty.counters["hits"] == 0


def test_refine_kernels_compile_once():
    vol = dsr.voxelise(sphere_field(R), 8, DOMAIN)
    for dtype in (np.float32, np.float64):
        v = dsr.Volume(vol.values.astype(dtype), origin=vol.origin, spacing=vol.spacing)
        for outputs in (None, "depth", ("rgba", "normals")):
            dsr.render(v, dsr.auto_camera(v, 0.0, 6, 5), method="refine", program=sphere_program(R),
                       gradient=sphere_gradient() if outputs else None, outputs=outputs)
    if hasattr(_refine_kernels.refine_rays, "signatures"):  # not under NUMBA_DISABLE_JIT=1
        assert len(_refine_kernels.refine_rays.signatures) == 1
        assert len(_refine_kernels.refine_image.signatures) <= 2  # one per volume dtype
