"""workbench.studies.analytic: the voxel-free ground truth, and the interval bounds it relies on."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from dsr import Camera
from ga import X, Y, Z, const
from ga.evaluate import evaluate
from ga.library import LIBRARY
from ga.random_trees import random_expr
from workbench.studies.analytic import clip_rays, first_roots, render_analytic, render_expr
from workbench.studies.interval import check_containment, interval_evaluate

BOX = ((-29.5, 29.5),) * 3


def sphere(r):
    return X * X + Y * Y + Z * Z - const("a1", r * r)


def ortho_down(width=64, height=64, scale=12.0, z=40.0):
    return Camera(
        position=(0.0, 0.0, z), focal_point=(0.0, 0.0, 0.0), view_up=(0.0, 1.0, 0.0),
        width=width, height=height, parallel_projection=True, parallel_scale=scale,
    )


def test_sphere_orthographic_depth_and_normals_are_exact():
    cam = ortho_down()
    res = render_analytic(sphere(10.0), cam, domain=BOX)
    o, _ = cam.rays()
    q = 100.0 - o[..., 0] ** 2 - o[..., 1] ** 2
    inside = q > 1e-6
    np.testing.assert_array_equal(res.hit_mask[inside], True)
    assert not res.hit_mask[q < -1e-6].any()
    expected_t = 40.0 - np.sqrt(np.where(inside, q, 0.0))
    np.testing.assert_allclose(res.t[inside], expected_t[inside], rtol=0, atol=1e-8)
    # depth is float32 eye-space depth: same as t for this camera
    np.testing.assert_allclose(res.depth[inside], expected_t[inside], rtol=1e-6)
    assert np.isnan(res.depth[~res.hit_mask]).all()
    n = res.normals[res.hit_mask]
    p = res.points[res.hit_mask]
    np.testing.assert_allclose(n, p / np.linalg.norm(p, axis=1, keepdims=True), atol=1e-6)
    assert res.counters["rays"] == 64 * 64
    assert res.counters["hits"] == int(res.hit_mask.sum())
    assert res.counters["normals_symbolic"] == 1
    assert res.counters["unresolved"] == 0
    assert res.rgba.dtype == np.uint8 and res.rgba.shape == (64, 64, 4)


def test_perspective_hits_lie_on_the_surface():
    f = (X * X + Y * Y + Z * Z - const("a1", 50.0)) * (X - const("a2", 30.0))  # sphere, plane outside
    cam = Camera.fit(((-8, 8),) * 3, 48, 40)
    res = render_analytic(f, cam, domain=BOX)
    assert res.hit_mask.sum() > 200
    p = res.points[res.hit_mask]
    np.testing.assert_allclose(np.linalg.norm(p, axis=1), np.sqrt(50.0), rtol=1e-9)
    np.testing.assert_allclose(res.depth[res.hit_mask], cam.depth_of(p), rtol=1e-6)


def naive_march(expr, origins, directions, t0, t1, step):
    """A fixed-step sign-change march: what the analytic renderer must do better than."""
    n = origins.shape[0]
    hit = np.zeros(n, dtype=bool)
    t = t0.copy()
    prev = evaluate(expr, *(origins + t[:, None] * directions).T) > 0
    while True:
        t = t + step
        live = t <= t1
        if not live.any():
            return hit
        cur = evaluate(expr, *(origins + t[:, None] * directions).T) > 0
        hit |= live & (cur != prev)
        prev = cur


def test_thin_shell_that_a_fixed_step_misses_is_found():
    # (r^2 - 100)^2 - w^2 < 0 is a shell of thickness ~ w / r = 5e-4 around r = 10; a march with
    # half-voxel steps (0.5) crosses it without ever sampling inside.
    w = 0.01
    shell = (X * X + Y * Y + Z * Z - const("a1", 100.0)) ** const("a2", 2.0) - const("a3", w * w)
    cam = ortho_down(48, 48)
    res = render_analytic(shell, cam, domain=BOX)
    o, d = cam.rays()
    o, d = o.reshape(-1, 3), d.reshape(-1, 3)
    radius2 = o[:, 0] ** 2 + o[:, 1] ** 2
    expected = radius2 < 100.0 - 0.01
    hit = res.hit_mask.reshape(-1)
    np.testing.assert_array_equal(hit[expected], True)
    assert not hit[radius2 > 100.0 + 0.02].any()
    # The first crossing is the outer face of the shell: r^2 = 100 + w.
    p = res.points.reshape(-1, 3)[expected]
    np.testing.assert_allclose(np.sum(p * p, axis=1), 100.0 + w, rtol=1e-9)
    t0, t1 = clip_rays(o, d, BOX)
    naive = naive_march(shell, o, d, t0, t1, step=0.5)
    assert naive[expected].mean() < 0.25  # the naive march misses most of the shell
    assert res.counters["unresolved"] == 0


def test_two_roots_inside_one_step():
    # (x - 1)(x - 1 - 1e-4) changes sign twice within 1e-4: a slab thinner than any voxel.
    a = const("a1", 1.0)
    b = const("a2", 1.0 + 1e-4)
    f = (X - a) * (X - b)
    origins = np.array([[-20.0, 0.3, 0.1], [20.0, -0.2, 0.5], [-20.0, 5.0, 5.0]])
    directions = np.array([[1.0, 0.0, 0.0], [-1.0, 0.0, 0.0], [1.0, 1e-3, 0.0]])
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    t0, t1 = clip_rays(origins, directions, BOX)
    t, counters = first_roots(f, origins, directions, 0.0, t0=t0, t1=t1)
    hits = origins + t[:, None] * directions
    np.testing.assert_allclose(hits[:, 0], [1.0, 1.0 + 1e-4, 1.0], atol=1e-9)
    assert counters["unresolved"] == 0


def test_no_surface_gives_background_without_nan():
    cam = ortho_down(16, 16)
    for f, iso in [(X * 0.0 + 1.0, 0.0), (X * 0.0 + 2.0, 2.0), (X * X + 1.0, 0.0)]:
        res = render_analytic(f, cam, iso, domain=BOX)
        assert not res.hit_mask.any()
        assert np.isnan(res.depth).all() and np.isnan(res.normals).all()
        assert (res.rgba[..., 3] == 255).all()


def test_camera_inside_the_domain_sees_the_sphere_from_inside():
    cam = Camera(position=(0.0, 0.0, 0.0), focal_point=(1.0, 0.0, 0.0), width=16, height=16, view_angle=60.0)
    res = render_analytic(sphere(5.0), cam, domain=BOX)
    assert res.hit_mask.all()
    np.testing.assert_allclose(np.linalg.norm(res.points.reshape(-1, 3), axis=1), 5.0, rtol=1e-9)


def test_tangent_and_vanishing_gradient_never_give_nan():
    # f = x^3 has a root with zero gradient at x = 0: the normal falls back to -direction.
    cam = Camera(position=(20.0, 0.0, 0.0), focal_point=(0.0, 0.0, 0.0), width=8, height=8)
    res = render_analytic(X * X * X, cam, domain=BOX)
    assert res.hit_mask.all()
    assert np.isfinite(res.normals).all()
    # (x^2 + y^2 + z^2)^2 touches 0 only at the origin, without a sign change: a miss.
    f = (X * X + Y * Y + Z * Z) ** const("a1", 2.0)
    res = render_analytic(f, cam, domain=BOX)
    assert not res.hit_mask.any() and res.counters["unresolved"] == 0
    # A ray tangent to a sphere: a miss or a hit, never a NaN where the mask says hit.
    cam = ortho_down(33, 33, scale=10.0)
    res = render_analytic(sphere(10.0), cam, domain=BOX)
    assert np.isfinite(res.depth[res.hit_mask]).all() and np.isfinite(res.normals[res.hit_mask]).all()


def test_clip_rays_zero_and_negative_zero_components():
    o = np.array([[0.0, 0.0, 40.0], [40.0, 40.0, 0.0], [0.0, 30.0, 40.0], [0.0, 0.0, 0.0]])
    d = np.array([[0.0, -0.0, -1.0], [-0.0, 0.0, 1.0], [-0.0, 0.0, -1.0], [1.0, 0.0, 0.0]])
    t0, t1 = clip_rays(o, d, BOX)
    assert (t0[0], t1[0]) == (40.0 - 29.5, 40.0 + 29.5)
    assert t0[1] > t1[1] and t0[2] > t1[2]  # outside the slabs of their flat axes
    assert (t0[3], t1[3]) == (0.0, 29.5)  # eye inside the box


def test_bad_arguments():
    cam = ortho_down(4, 4)
    with pytest.raises(ValueError, match="domain"):
        render_analytic(sphere(1.0), cam, domain=((1, 0), (0, 1), (0, 1)))
    with pytest.raises(ValueError, match="outputs"):
        render_analytic(sphere(1.0), cam, domain=BOX, outputs=("colour",))
    with pytest.raises(ValueError, match="iso"):
        render_analytic(sphere(1.0), cam, np.nan, domain=BOX)


def test_depth_only_render_computes_no_normals():
    res = render_analytic(sphere(10.0), ortho_down(16, 16), domain=BOX, outputs=("depth",))
    assert res.hit_mask.any() and res.counters["normals_evaluated"] == 0
    assert np.isnan(res.normals).all()


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2**32 - 1))
def test_interval_bounds_contain_every_value(seed):
    rng = np.random.default_rng(seed)
    expr = random_expr(rng, max_height=6, power_probability=0.3, exponents=(2.0, 3.0, 0.5, 1.0 / 3.0, -1.0, -2.0))
    idx, values, lo, hi = check_containment(expr, rng, n_boxes=48, samples=12, scale=float(rng.choice([1.0, 30.0])))
    assert idx.size == 0, (idx, values[:1], lo[:1], hi[:1])


def test_interval_guards_of_the_protected_operators():
    # x / y with y's interval holding 0: finite bounds (the guard divides by +-eps).
    lo, hi, _ = interval_evaluate(X / Y, [1.0], [2.0], [-1.0], [1.0], [0.0], [0.0])
    assert np.isfinite(lo).all() and np.isfinite(hi).all() and hi[0] >= 2e12 and lo[0] <= -2e12
    # sign-preserving cube root of a negative interval
    lo, hi, _ = interval_evaluate(X ** const("a1", 1.0 / 3.0), [-8.0], [-1.0], [0.0], [0.0], [0.0], [0.0])
    assert lo[0] <= -2.0 <= -1.0 <= hi[0] < -0.99
    # NaN coordinates: empty bounds, may be NaN
    lo, hi, nan = interval_evaluate(X + Y, [np.nan], [np.nan], [0.0], [1.0], [0.0], [0.0])
    assert lo[0] > hi[0] and nan[0]


def test_render_expr_selects_the_analytic_method():
    f = sphere(10.0)
    cam = ortho_down(40, 40)
    results = {m: render_expr(f, cam, method=m, domain=BOX, grid=60) for m in ("linear", "exact", "analytic")}
    truth = results["analytic"]
    assert truth.counters["cells_visited"] == 0  # no grid was marched
    for m in ("linear", "exact"):
        r = results[m]
        iou = (r.hit_mask & truth.hit_mask).sum() / (r.hit_mask | truth.hit_mask).sum()
        assert iou > 0.97
        both = r.hit_mask & truth.hit_mask
        assert np.median(np.abs(r.depth[both] - truth.depth[both])) < 0.1  # h = 1 at 60³ of ±29.5
    with pytest.raises(ValueError, match="method"):
        render_expr(f, cam, method="cubic")


@pytest.mark.parametrize("name", sorted(LIBRARY))
def test_every_library_surface_agrees_with_dsr(name):
    # Two independent methods – DSR exact on a 64³ grid and the voxel-free search – must see the
    # same surface.  Measured at 80³ / 40×40: IoU >= 0.968 (Steiner's surface, whose self-
    # intersections are thinner than a voxel), median depth difference <= 0.09 h (heart's crease).
    import dsr
    from ga.evaluate import compile_expr


    s = LIBRARY[name]
    vol = dsr.voxelise(compile_expr(s.expr), 64, s.domain, dtype=np.float64)
    cam = dsr.auto_camera(vol, s.iso, width=40, height=40)
    voxels = dsr.render(vol, cam, iso=s.iso, method="exact")
    truth = render_analytic(s.expr, cam, s.iso, domain=s.domain)
    assert truth.counters["unresolved"] == 0
    union = (voxels.hit_mask | truth.hit_mask).sum()
    assert union > 100
    assert (voxels.hit_mask & truth.hit_mask).sum() / union > 0.95
    both = voxels.hit_mask & truth.hit_mask
    assert np.median(np.abs(voxels.depth[both] - truth.depth[both])) < 0.15 * vol.min_spacing


def test_identical_operands_are_exact_and_flat_fields_end_the_search():
    lo, hi, _ = interval_evaluate((X - X) * Y + (Z * Z) / (Z * Z), [-3.0], [3.0], [-2.0], [5.0], [1.0], [2.0])
    assert (lo[0], hi[0]) == (1.0, 1.0)
    # f = (x - x)·y is exactly τ = 0 everywhere: no crossing, and the search ends at once instead
    # of subdividing every ray to its budget.
    res = render_analytic((X - X) * Y, ortho_down(12, 12), domain=BOX)
    assert not res.hit_mask.any()
    assert res.counters["unresolved"] == 0 and res.counters["iterations"] <= 2
