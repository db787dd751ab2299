"""Hard cases that must stay numerically stable (issue 7, part 3).

Each test names the case and the behaviour it must keep – no exception, no NaN or inf pixel, no
endless loop, no missed cell, and the right answer where one exists.  They test the DSR renderer
(``dsr.render``, both methods) and, where the case is about a tree rather than a volume, the
analytic ground truth as well.  Small grids and images throughout.
"""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest

import dsr
from dsr import Camera, Light, Scene, Volume
from ga import X, Y, Z, Expr, Node, const
from ga.evaluate import compile_expr

METHODS = ("linear", "exact")


# -- helpers ------------------------------------------------------------------------------------
def check_sane(res, camera):
    """The invariants every render keeps, whatever the input."""
    h, w = camera.height, camera.width
    assert res.rgba.shape == (h, w, 4) and res.rgba.dtype == np.uint8
    assert res.depth.shape == (h, w) and res.depth.dtype == np.float32
    assert res.hit_mask.shape == (h, w) and res.hit_mask.dtype == bool
    hit = res.hit_mask
    # depth: finite exactly on hits, NaN elsewhere; never inf
    assert np.isfinite(res.depth[hit]).all()
    assert np.isnan(res.depth[~hit]).all()
    if res.normals is not None:
        n = res.normals[hit]
        assert np.isfinite(n).all()
        np.testing.assert_allclose(np.linalg.norm(n, axis=-1), 1.0, atol=1e-4)
        assert np.isnan(res.normals[~hit]).all()
    c = res.counters
    assert all(isinstance(v, int) and v >= 0 for v in c.values())
    assert c["hits"] == int(hit.sum())
    assert c["rays"] >= h * w
    assert c["transverse_cells"] <= c["cells_visited"]
    assert c["normals_evaluated"] <= c["rays"] * max(1, c.get("samples_per_pixel", 1)) + c["shadow_rays"]


def render(volume, camera, iso=0.0, method="linear", scene=None, outputs=None):
    res = dsr.render(volume, camera, scene, iso=iso, method=method, outputs=outputs)
    check_sane(res, camera)
    return res


def grid_volume(fn, n=9, origin=(0.0, 0.0, 0.0), spacing=(1.0, 1.0, 1.0), dtype=np.float64):
    """``values[i, j, k] = fn(i, j, k)`` on index coordinates."""
    shape = (n, n, n) if np.isscalar(n) else tuple(n)
    i, j, k = np.meshgrid(*(np.arange(s, dtype=np.float64) for s in shape), indexing="ij")
    with np.errstate(all="ignore"):
        values = np.asarray(fn(i, j, k), dtype=np.float64) * np.ones(shape)
    return Volume(values.astype(dtype), origin=origin, spacing=spacing)


def ortho(direction, focal, scale, size=32, up=(0.0, 0.0, 1.0), distance=50.0):
    d = np.asarray(direction, float)
    d = d / np.linalg.norm(d)
    position = np.asarray(focal, float) - distance * d
    return Camera(position=tuple(position), focal_point=tuple(focal), view_up=up, width=size, height=size,
                  parallel_projection=True, parallel_scale=scale)


def sphere_volume(n=24, r=0.35, dtype=np.float64, spacing=None):
    """A sphere of radius r·(n-1) voxels centred in an n³ grid (values in voxel units²)."""
    c = (n - 1) / 2.0
    R = r * (n - 1)
    vol = grid_volume(lambda i, j, k: (i - c) ** 2 + (j - c) ** 2 + (k - c) ** 2 - R * R, n, dtype=dtype)
    if spacing is not None:
        vol = Volume(vol.values, origin=(0.0, 0.0, 0.0), spacing=spacing)
    return vol, c, R


# -- τ exactly equal to voxel values -------------------------------------------------------------
@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("direction", [(-1.0, 0.0, 0.0), (-1.0, -0.3, -0.2), (-1.0, -1.0, -1.0)])
def test_iso_equal_to_voxel_values_plane_is_watertight(method, direction):
    # values = i - 4: the plane x = 4 passes exactly through a layer of grid points (value == τ,
    # which counts as "below").  Every ray that crosses the plane inside the grid must hit it:
    # no pinholes along cell edges or at vertices.
    vol = grid_volume(lambda i, j, k: i - 4.0, 9)
    cam = ortho(direction, (4.0, 4.0, 4.0), scale=6.0, size=48)
    res = render(vol, cam, 0.0, method)
    origins, dirs = cam.rays()
    t = (4.0 - origins[..., 0]) / dirs[..., 0]
    p = origins + t[..., None] * dirs
    inside = (np.abs(p[..., 1] - 4.0) < 3.9) & (np.abs(p[..., 2] - 4.0) < 3.9)
    assert res.hit_mask[inside].all(), f"{(~res.hit_mask[inside]).sum()} pinholes"
    # The right answer: the hit lies on the plane (γ = α when F(α) = τ exactly, equation 2).
    depth = cam.depth_of(p)
    np.testing.assert_allclose(res.depth[inside], depth[inside], atol=1e-3)


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("direction", [(-1.0, -0.3, -0.2), (-1.0, 0.0, -0.2), (-1.0, 0.0, -1.0), (-0.2, 0.0, -1.0),
                                       (1.0, 0.0, -0.2), (-1.0, 0.0, 0.2), (-1.0, 0.2, 0.0)])
def test_iso_equal_to_voxel_values_single_rays(method, direction):
    # The watertight case one ray at a time (a minimal reproduction): values i - 4, τ = 0, a ray
    # through (4, 4.5, 7.5) on the plane, from any side, must hit it there.
    vol = grid_volume(lambda i, j, k: i - 4.0, 9)
    target = np.array([4.0, 4.5, 7.5])
    d = np.asarray(direction) / np.linalg.norm(direction)
    up = (0.0, 1.0, 0.0) if abs(d[1]) < 0.9 else (1.0, 0.0, 0.0)
    cam = Camera(position=tuple(target - 50 * d), focal_point=tuple(target), view_up=up, width=1, height=1,
                 parallel_projection=True, parallel_scale=1e-6)
    res = render(vol, cam, 0.0, method)
    assert res.hit_mask[0, 0]
    np.testing.assert_allclose(res.world_points()[0, 0], target, atol=1e-4)


@pytest.mark.parametrize("method", METHODS)
def test_constant_volume_and_all_equal_to_iso_give_background(method):
    cam = ortho((-1.0, -0.4, -0.3), (4.0, 4.0, 4.0), scale=6.0, size=16)
    for value, iso in [(3.0, 0.0), (0.0, 0.0), (-2.5, -2.5), (1e30, 1e30)]:
        vol = grid_volume(lambda i, j, k: np.full_like(i, value), 9)
        res = render(vol, cam, iso, method)
        assert not res.hit_mask.any()
        assert (res.rgba == res.rgba[0, 0]).all()  # one background colour


# -- NaN and ±inf voxels -----------------------------------------------------------------------
@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite_voxels_are_no_surface_cells(method, bad):
    vol, c, R = sphere_volume(20)
    values = vol.values.copy()
    values[:10] = bad  # the half x < 9.5 is poisoned
    poisoned = Volume(values)
    cam = ortho((-1.0, 0.0, 0.0), (c, c, c), scale=10.0, size=32, up=(0.0, 0.0, 1.0))
    res = render(poisoned, cam, 0.0, method)
    clean = render(vol, cam, 0.0, method)
    # Seen from -x the sphere's near half is poisoned: the rays must go on to the far half (or
    # miss), never stop in a poisoned cell.
    hit_points = res.world_points()[res.hit_mask]
    assert (hit_points[:, 0] >= 9.0 - 1e-6).all()
    assert res.hit_mask.sum() <= clean.hit_mask.sum()
    everything_bad = Volume(np.full((6, 6, 6), bad))
    assert not render(everything_bad, cam, 0.0, method).hit_mask.any()


# -- values from 1e-30 to 1e30 -------------------------------------------------------------------
@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("scale", [1e-30, 1e-10, 1.0, 1e10, 1e30])
def test_extreme_magnitudes_float32_and_float64_agree(method, scale):
    # Scaling f by s > 0 does not move the surface: same mask; float32 and float64 paths agree
    # to float32 resolution of the interpolation weights (documented: hits within 1e-3 voxel).
    vol, c, _ = sphere_volume(16)
    cam = ortho((-1.0, -0.5, -0.3), (c, c, c), scale=9.0, size=32)
    ref = render(vol, cam, 0.0, method)
    for dtype in (np.float64, np.float32):
        scaled = Volume((vol.values * scale).astype(dtype))
        res = render(scaled, cam, 0.0, method)
        assert (res.hit_mask == ref.hit_mask).mean() > 0.995
        both = res.hit_mask & ref.hit_mask
        np.testing.assert_allclose(res.depth[both], ref.depth[both], atol=1e-3)


# -- tiny and thin grids -------------------------------------------------------------------------
@pytest.mark.parametrize("method", METHODS)
def test_two_by_two_by_two_grid(method):
    values = -np.ones((2, 2, 2))
    values[1, 1, 1] = 1.0  # one corner above τ: the surface cuts off that corner
    vol = Volume(values)
    cam = ortho((-1.0, -1.0, -1.0), (0.5, 0.5, 0.5), scale=1.0, size=32)
    res = render(vol, cam, 0.0, method)
    assert res.hit_mask.any()


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("shape", [(2, 12, 12), (12, 2, 12), (12, 12, 2)])
def test_thin_grids(method, shape):
    # A plane across the thin axis's neighbours: y + z = 11 (or x + ...): present in every thin grid.
    vol = grid_volume(lambda i, j, k: i + j + k - 0.5 * (sum(shape) - 3), shape)
    centre = tuple((s - 1) / 2 for s in shape)
    cam = ortho((-1.0, -0.7, -0.4), centre, scale=8.0, size=32)
    res = render(vol, cam, 0.0, method)
    assert res.hit_mask.any()


# -- anisotropic and extreme spacing -----------------------------------------------------------
@pytest.mark.parametrize("method", METHODS)
def test_anisotropic_spacing_matches_the_analytic_sphere(method):
    from workbench.studies.analytic import render_analytic

    r = 6.0
    domain = ((-8.0, 8.0), (-8.0, 8.0), (-8.0, 8.0))
    shape = (65, 33, 17)  # spacings 0.25, 0.5, 1
    f = X * X + Y * Y + Z * Z - const("a1", r * r)
    vol = dsr.voxelise(compile_expr(f), shape, domain, dtype=np.float64)
    cam = ortho((-1.0, -0.6, -0.4), (0.0, 0.0, 0.0), scale=8.0, size=40)
    res = render(vol, cam, 0.0, method)
    truth = render_analytic(f, cam, domain=domain)
    # Only silhouette pixels can differ: a sphere of 6 covers ~440 of these pixels, ~75 of which
    # are on the silhouette; interpolation moves it by far less than a pixel (0.4 world units).
    iou = (res.hit_mask & truth.hit_mask).sum() / (res.hit_mask | truth.hit_mask).sum()
    assert iou > 0.97
    both = res.hit_mask & truth.hit_mask
    # Trilinear interpolation of r² with spacing h errs by at most h²/4 in f, i.e. h²/(8r) in
    # position: 1/48 for the coarsest axis (h = 1).
    assert np.median(np.abs(res.depth[both] - truth.depth[both])) < 0.03


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("unit", [1e-6, 1e6])
def test_spacing_1e_minus6_and_1e6_give_the_same_image(method, unit):
    vol, c, _ = sphere_volume(16)
    cam = ortho((-1.0, -0.5, -0.3), (c, c, c), scale=9.0, size=32)
    ref = render(vol, cam, 0.0, method)
    scaled = Volume(vol.values, origin=(0.0, 0.0, 0.0), spacing=(unit, unit, unit))
    cam_s = Camera(
        position=tuple(np.asarray(cam.position) * unit), focal_point=tuple(np.asarray(cam.focal_point) * unit),
        view_up=cam.view_up, width=cam.width, height=cam.height, parallel_projection=True,
        parallel_scale=cam.parallel_scale * unit,
    )
    res = render(scaled, cam_s, 0.0, method)
    assert (res.hit_mask == ref.hit_mask).mean() > 0.998
    both = res.hit_mask & ref.hit_mask
    np.testing.assert_allclose(res.depth[both] / unit, ref.depth[both], rtol=1e-4, atol=1e-3)
    # Shading depends on the normal only: the images agree too.
    diff = np.abs(res.rgba.astype(int) - ref.rgba.astype(int))[both]
    assert np.percentile(diff, 99) <= 2


# -- surface touching the grid's boundary --------------------------------------------------------
@pytest.mark.parametrize("method", METHODS)
def test_surface_touching_the_boundary_has_one_sided_normals(method):
    # The plane x + y = 8 runs into the grid's faces; the normals next to the faces come from
    # one-sided differences and must still be (1, 1, 0)/√2.
    vol = grid_volume(lambda i, j, k: i + j - 8.0, 9)
    cam = ortho((-1.0, -1.0, -0.2), (4.0, 4.0, 4.0), scale=7.0, size=40)
    res = render(vol, cam, 0.0, method)
    assert res.hit_mask.sum() > 200
    n = res.normals[res.hit_mask]
    np.testing.assert_allclose(n, np.tile([2**-0.5, 2**-0.5, 0.0], (len(n), 1)), atol=1e-4)


# -- vanishing gradient at the hit ---------------------------------------------------------------
@pytest.mark.parametrize("method", METHODS)
def test_vanishing_gradient_at_the_hit(method):
    # x² − y² − z² is a double cone with apex at the grid's centre point, where the gradient is 0.
    c = 4.0
    cone = grid_volume(lambda i, j, k: (i - c) ** 2 - (j - c) ** 2 - (k - c) ** 2, 9)
    cam = ortho((-1.0, -1e-9, 0.0), (c, c, c), scale=3.0, size=33)  # centre pixel through the apex
    res = render(cone, cam, 0.0, method)
    assert res.hit_mask[16, 16]
    # The centre of (x²+y²+z²)²: at τ slightly above 0 a tiny sphere around a vanishing gradient.
    quartic = grid_volume(lambda i, j, k: ((i - c) ** 2 + (j - c) ** 2 + (k - c) ** 2) ** 2, 9)
    for iso in (0.0, 1e-6, 0.5):
        render(quartic, cam, iso, method)  # sane: no NaN normal anywhere


# -- F(α) = F(β) -------------------------------------------------------------------------------
@pytest.mark.parametrize("method", METHODS)
def test_equal_values_at_entry_and_exit(method):
    # f = z - 4.5 is constant along x and y: a ray travelling in x or y through a transverse cell
    # has F(α) = F(β); equation 2 must not divide by zero.  Rays at exactly z = 4.5 run inside
    # the surface (F = τ everywhere: "below", no crossing) – a miss, never NaN.
    vol = grid_volume(lambda i, j, k: k - 4.5, 9)
    for z in (4.25, 4.5, 4.0):
        cam = Camera(position=(-20.0, 4.0, z), focal_point=(4.0, 4.0, z), view_up=(0.0, 0.0, 1.0),
                     width=9, height=9, parallel_projection=True, parallel_scale=1e-9)
        res = render(vol, cam, 0.0, method)
        if z != 4.5:  # f − τ = z − 4.5 ≠ 0 all along these rays: nothing to hit
            assert not res.hit_mask.any()


# -- two crossings inside one cell -------------------------------------------------------------
def test_two_crossings_in_one_cell_linear_misses_exact_finds():
    # One cell with the saddle f = (1 − 2x)(1 − 2y): along the diagonal x = y it is (1 − 2t)²,
    # which dips below τ = 0.1 and comes back.  Entry and exit values are both 1 > τ, so the
    # paper's span test sees nothing; the first root of the trilinear interpolant is at
    # t = (1 − √0.1) / 2.
    values = np.empty((2, 2, 2))
    values[0, 0, :], values[1, 0, :], values[0, 1, :], values[1, 1, :] = 1.0, -1.0, -1.0, 1.0
    vol = Volume(values)
    cam = ortho((1.0, 1.0, 0.0), (0.5, 0.5, 0.5), scale=0.3, size=16)
    linear = render(vol, cam, 0.1, "linear")
    exact = render(vol, cam, 0.1, "exact")
    centre = (slice(6, 10), slice(6, 10))
    assert not linear.hit_mask[centre].any()
    assert exact.hit_mask[centre].all()
    assert exact.hit_mask.sum() > linear.hit_mask.sum()
    # The right answer: on the surface, and the *first* of the two crossings (the ray travels
    # towards +x+y, the second crossing is beyond the saddle point x + y = 1).
    for row, col in [(7, 7), (8, 8), (7, 9)]:
        p = exact.world_points()[row, col]
        assert (1 - 2 * p[0]) * (1 - 2 * p[1]) == pytest.approx(0.1, abs=1e-4)
        assert p[0] + p[1] < 1.0


# -- tangent rays, zero components, edges and vertices, grazing, camera placement ----------------
@pytest.mark.parametrize("method", METHODS)
def test_tangent_rays_never_give_nan(method):
    vol, c, R = sphere_volume(24)
    # pixel rows straddling the silhouette: many rays tangent or nearly so
    cam = ortho((-1.0, 0.0, 0.0), (c, c, c + R), scale=0.5, size=33)
    render(vol, cam, 0.0, method)


@pytest.mark.parametrize("method", METHODS)
def test_rays_along_cell_edges_and_through_vertices(method):
    # Orthographic along -z with pixel centres exactly on the grid's vertical lines: every ray
    # runs along cell edges (its x, y direction components are 0 and -0.0) and through vertices.
    # The plane z = 4.5 must be hit by every ray, including those on the grid's faces.
    vol = grid_volume(lambda i, j, k: k - 4.5, 9)
    cam = Camera(position=(4.0, 4.0, 30.0), focal_point=(4.0, 4.0, 0.0), view_up=(0.0, 1.0, 0.0),
                 width=9, height=9, parallel_projection=True, parallel_scale=4.5)
    origins, dirs = cam.rays()
    np.testing.assert_allclose(origins[..., :2], np.round(origins[..., :2]), atol=1e-12)
    assert (dirs[..., :2] == 0).all()  # zero components (some of them -0.0)
    res = render(vol, cam, 0.0, method)
    assert res.hit_mask.all()
    np.testing.assert_allclose(res.depth, 30.0 - 4.5, atol=1e-4)


@pytest.mark.parametrize("method", METHODS)
def test_rays_that_graze_the_volume(method):
    vol = grid_volume(lambda i, j, k: k - 4.5, 9)
    # Rays in the plane of the face y = 8 (and just outside it), travelling along x.
    for y in (8.0, 8.0 + 1e-12, 8.0 - 1e-12, 0.0):
        cam = Camera(position=(-20.0, y, 3.0), focal_point=(4.0, y, 5.0), view_up=(0.0, 0.0, 1.0),
                     width=8, height=8, parallel_projection=True, parallel_scale=1e-6)
        render(vol, cam, 0.0, method)


@pytest.mark.parametrize("method", METHODS)
def test_camera_inside_the_volume_and_on_its_face(method):
    vol, c, R = sphere_volume(20)
    inside = Camera(position=(c, c, c), focal_point=(c + 1.0, c, c), width=24, height=24, view_angle=60.0)
    res = render(vol, inside, 0.0, method)
    assert res.hit_mask.all()  # every ray leaves the sphere
    # depth = distance along the view direction to the sphere: at the centre pixel about R
    assert res.depth[12, 12] == pytest.approx(R, rel=0.02)
    on_face = Camera(position=(0.0, c, c), focal_point=(c, c, c), width=24, height=24, view_angle=60.0)
    res = render(vol, on_face, 0.0, method)
    assert res.hit_mask[12, 12]
    assert res.depth[12, 12] == pytest.approx(c - R, rel=0.02)


# -- shadows ---------------------------------------------------------------------------------
@pytest.mark.parametrize("method", METHODS)
def test_shadow_ray_starting_on_the_surface_has_no_acne(method):
    # A plane cannot shadow itself: with a shadow-casting light the image must equal the one
    # without shadows, pixel for pixel (any self-hit would darken a pixel).
    vol = grid_volume(lambda i, j, k: k - 0.37 * i - 0.21 * j - 2.0, 13)
    light = dict(direction=(0.3, 0.2, -1.0))
    cam = ortho((-0.4, -0.3, -1.0), (6.0, 6.0, 4.5), scale=6.0, size=40, up=(0.0, 1.0, 0.0))
    lit = Scene(lights=(Light.directional(casts_shadows=False, **light),))
    shadowed = Scene(lights=(Light.directional(casts_shadows=True, **light),))
    a = render(vol, cam, 0.0, method, lit)
    b = render(vol, cam, 0.0, method, shadowed)
    assert a.hit_mask.sum() > 400 and b.counters["shadow_rays"] > 0
    np.testing.assert_array_equal(a.rgba, b.rgba)


# -- protected operators in trees ---------------------------------------------------------------
TREES = {
    "division_by_zero": X / (Y - Y) + Z,  # x/0 everywhere: guarded, huge but finite
    "zero_to_negative": (X - X) ** const("a1", -2.0) - Y * const("a2", 1e290),
    "negative_base_fractional": (X - const("a1", 3.0)) ** const("a2", 1.0 / 3.0) + Y * Y - const("a3", 50.0),
    "overflow": (X * X * X * X) ** const("a1", 90.0) - const("a2", 1e200) + Z,
}


@pytest.mark.parametrize("name", sorted(TREES))
def test_protected_operators_render(name):
    from workbench.studies.analytic import render_analytic

    expr = TREES[name]
    domain = ((-10.0, 10.0),) * 3
    vol = dsr.voxelise(compile_expr(expr), 16, domain, dtype=np.float64)
    assert np.isfinite(vol.values).all()
    cam = Camera.fit(domain, 24, 24)
    for method in METHODS:
        render(vol, cam, 0.0, method)
    truth = render_analytic(expr, cam, domain=domain)
    assert np.isfinite(truth.depth[truth.hit_mask]).all()
    assert np.isfinite(truth.normals[truth.hit_mask]).all()


def test_a_100000_node_tree_voxelises_and_renders():
    # A sphere followed by 50,000 "+ a1" / "- a1" steps: the same surface, 100,013 nodes, a chain
    # as deep as it is long.  (The analytic renderer walks such trees too, but at ~1 s per search
    # sweep; ga.derivative's own tests differentiate 100,000-node chains.)
    base = X * X + Y * Y + Z * Z - const("a2", 25.0)
    a = Node("const", "a1", 0.5)
    nodes = list(base.nodes)
    for i in range(50_000):
        nodes += [a, Node("+" if i % 2 == 0 else "-")]
    big = Expr(nodes)
    assert big.size > 100_000 and big.height > 50_000
    domain = ((-8.0, 8.0),) * 3
    vol = dsr.voxelise(compile_expr(big), 8, domain, dtype=np.float64)
    ref = dsr.voxelise(compile_expr(base), 8, domain, dtype=np.float64)
    np.testing.assert_allclose(vol.values, ref.values, atol=1e-9)
    cam = Camera.fit(((-5.0, 5.0),) * 3, 12, 12)
    res = render(vol, cam, 0.0, "exact")
    assert res.hit_mask.any()


def test_bred_tree_with_nan_over_half_the_grid():
    from ga.breed import crossover, mutate

    rng = np.random.default_rng(11)
    torus = (X * X + Y * Y + Z * Z - const("a1", 40.0)) ** const("a2", 2.0) - const("a3", 100.0) * (const("a4", 9.0) - Z * Z)
    sphere = X * X + Y * Y + Z * Z - const("a1", 60.0)
    child, _ = crossover(torus, sphere, rng)
    child = mutate(child, rng)
    domain = ((-10.0, 10.0),) * 3
    vol = dsr.voxelise(compile_expr(child), 20, domain, dtype=np.float64)
    values = vol.values.copy()
    values[:, :, :10] = np.nan  # NaN over half the grid (e.g. a NaN input region)
    half = Volume(values, vol.origin, vol.spacing)
    cam = Camera.fit(domain, 32, 32)
    for method in METHODS:
        res = render(half, cam, 0.0, method)
        if res.hit_mask.any():
            z = res.world_points()[res.hit_mask][:, 2]
            assert (z >= vol.origin[2] + 9 * vol.spacing[2] - 1e-6).all()


# -- no endless loop (in a subprocess with a timeout) ------------------------------------------
def test_nasty_rays_terminate():
    """Edge, vertex, grazing and zero-component rays on a 2×N×N grid finish within a timeout."""
    code = textwrap.dedent(
        """
        import numpy as np, dsr
        v = np.zeros((2, 7, 7)); v[1] = 1.0
        vol = dsr.Volume(v - 0.5)
        for pos, foc in [((-5, 3, 3), (3, 3, 3)), ((0.5, 3, 30), (0.5, 3, 0)), ((1, 6, 30), (1, 6, 0)),
                         ((0, 0, 0), (1, 6, 6)), ((1, 6, 6), (0, 0, 0)), ((0.5, -5, 0), (0.5, 10, 0))]:
            for par in (False, True):
                cam = dsr.Camera(position=pos, focal_point=foc, view_up=(0.3, 0.2, 1.0), width=7,
                                 height=7, parallel_projection=par, parallel_scale=3.0)
                for m in ("linear", "exact"):
                    dsr.render(vol, cam, method=m)
        print("ok")
        """
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300,
                         env={**os.environ})
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.strip() == "ok"


# -- poles and discontinuities (issue 13) -----------------------------------------------------
# A surface is where f crosses τ, not where f jumps through infinity.  Each case: the picture it
# must give, by DSR (both methods, pole cells masked as the workbench does), the analytic
# renderer, and – where it has a say – VTK's contour.
POLE_DOMAIN = ((-10.0, 10.0),) * 3
POLES_NO_ROOT = {
    "pole plane": const("a1", 1.0) / (X - const("a2", 3.0)),
    "two crossing pole planes": const("a1", 1.0) / ((X - const("a2", 3.0)) * (Y + Z)),
    "pole on a sphere": const("a1", 1.0) / (X * X + Y * Y + Z * Z - const("a2", 36.0)),
    "negative power pole": (X - const("a1", 2.0)) ** const("a2", -1.0),
    "removable singularity": (X - const("a1", 1.0)) / (X - const("a1", 1.0)) - const("a2", 0.5),
}
POLES_WITH_ROOT = {
    # name: (f, cells of the pole set to stay clear of: (axis, value) planes)
    "1/x - y": const("a1", 1.0) / X - Y,
    "root through a pole line": Z / (X * Y),
    "negative powers": (X - const("a1", 2.0)) ** const("a2", -1.0) + (Y + const("a3", 1.0)) ** const("a4", -3.0),
}


def _pole_renders(expr, n, size=48, direction=(-1.0, -0.7, -0.5)):
    from workbench.render import volume_pole_mask, voxelise_expr
    from workbench.studies.analytic import render_analytic

    vol = voxelise_expr(expr, n, POLE_DOMAIN)
    mask = volume_pole_mask(expr, vol, 0.0)
    cam = Camera.fit(POLE_DOMAIN, size, size, direction=direction)
    dsr_results = {m: render(vol, cam, 0.0, m) if mask is None else
                   _checked(dsr.render(vol, cam, iso=0.0, method=m, cell_mask=mask), cam) for m in METHODS}
    return vol, mask, cam, dsr_results, render_analytic(expr, cam, domain=POLE_DOMAIN)


def _checked(res, camera):
    check_sane(res, camera)
    return res


def _spurious(res, truth, h):
    """(hits the analytic renderer does not have, hits more than 2 h from its depth)."""
    only = res.hit_mask & ~truth.hit_mask
    both = res.hit_mask & truth.hit_mask
    return int(only.sum()), int((both & (np.abs(res.depth - truth.depth) > 2 * h)).sum())


@pytest.mark.parametrize("n", [40, 41])
@pytest.mark.parametrize("name", sorted(POLES_WITH_ROOT))
def test_a_root_next_to_or_through_a_pole_is_drawn_and_the_pole_is_not(name, n):
    # Measured (48², this view): unmasked DSR draws 330-450 pixels the truth does not have (the
    # pole sheets) for the two cases below; masked, 0-4, and 0-21 more than 2 h off in depth
    # (where a cell holds both a root and a pole, or the branch of 1/x − y nears its asymptote,
    # finer than the grid).
    expr = POLES_WITH_ROOT[name]
    vol, mask, cam, results, truth = _pole_renders(expr, n, direction=(-1.0, -0.25, -0.3))
    h = vol.min_spacing
    assert mask is not None and mask.any()
    assert truth.hit_mask.sum() > 150
    plain = dsr.render(vol, cam, iso=0.0, method="linear")
    if name != "1/x - y":  # from this side the pole sheet of 1/x − y hides behind a branch
        assert _spurious(plain, truth, h)[0] > 0.3 * plain.hit_mask.sum()
    for method, res in results.items():
        only, off = _spurious(res, truth, h)
        assert only <= 0.02 * res.hit_mask.sum(), (method, only)
        assert off <= 0.1 * res.hit_mask.sum(), (method, off)
        if name != "1/x - y":  # the branches near their asymptote are finer than a 40³ grid
            iou = (res.hit_mask & truth.hit_mask).sum() / (res.hit_mask | truth.hit_mask).sum()
            assert iou > 0.8, (method, iou)


def test_one_over_x_minus_y_is_the_two_branches_only():
    expr = POLES_WITH_ROOT["1/x - y"]
    # Seen from above at a slant: the surface is the curves y = 1/x swept along z; every hit
    # must lie near one.
    cam = Camera.fit(POLE_DOMAIN, 64, 64, direction=(-0.4, -0.3, -1.0), view_up=(0.0, 1.0, 0.0),
                     parallel_projection=True)
    from workbench.render import volume_pole_mask, voxelise_expr

    for n in (40, 41):
        vol = voxelise_expr(expr, n, POLE_DOMAIN)
        mask = volume_pole_mask(expr, vol, 0.0)
        for method in METHODS:
            res = dsr.render(vol, cam, iso=0.0, method=method, cell_mask=mask)
            p = res.world_points()[res.hit_mask]
            assert len(p) > 50
            h = vol.spacing[0]
            # On a branch: |x·y − 1| small relative to the slope, i.e. within a cell of it.
            assert (np.abs(p[:, 0]) > h / 2 - 1e-9).all()  # nothing on the pole plane x = 0
            assert np.median(np.abs(p[:, 0] * p[:, 1] - 1.0)) < 0.1


def test_overflow_to_inf_in_float32_next_to_a_real_root():
    import warnings

    from workbench.render import EquationTask, RenderSettings, voxelise_task, voxelise_expr
    from ga import to_postfix

    # x^48 · z − 1: the root z = x^-48 hugs z = 0 for |x| > 1, where x^48 passes float32's
    # 3.4e38 for |x| > 6.4: the samples next to the root overflow float32.
    expr = (X * X * X * X) ** const("a1", 12.0) * Z - const("a2", 1.0)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a NumPy RuntimeWarning would fail the test
        vol = voxelise_expr(expr, 40, POLE_DOMAIN)
        task = EquationTask(to_postfix(expr), dict(expr.constants))
        tile_vol = voxelise_task(task, RenderSettings(grid=(40, 40, 40), domain=POLE_DOMAIN))
    big = float(np.finfo(np.float32).max)
    for v in (vol.values, tile_vol.values):
        assert np.isfinite(v).all() and (v == big).any() and (v == -big).any()  # ±max, sign kept
    np.testing.assert_array_equal(vol.values, tile_vol.values)
    # The root is drawn where the field overflows: seen from above, the plane z ≈ 0 at |x| > 7.
    cam = Camera.fit(POLE_DOMAIN, 48, 48, direction=(0.0, 0.0, -1.0), view_up=(0.0, 1.0, 0.0),
                     parallel_projection=True)
    truth = None
    for method in METHODS:
        res = render(vol, cam, 0.0, method)
        p = res.world_points()[res.hit_mask]
        far = np.abs(p[:, 0]) > 7.0
        assert far.sum() > 100
        assert np.abs(p[far, 2]).max() <= vol.spacing[2] + 1e-9  # within a cell of z = 0
        if truth is None:
            from workbench.studies.analytic import render_analytic

            truth = render_analytic(expr, cam, domain=POLE_DOMAIN)
        both = res.hit_mask & truth.hit_mask
        assert both.sum() > 0.9 * truth.hit_mask.sum()


def test_vtk_contour_drops_the_triangles_of_pole_cells_and_validate_counts_pole_pixels(tmp_path):
    from ga.files import write_equation_file

    from workbench.vtk.renderers import render_contour
    from workbench.vtk.validate import resolve_source, validate

    expr = POLES_NO_ROOT["two crossing pole planes"]
    path = tmp_path / "poles.txt"
    write_equation_file(path, [expr, POLES_WITH_ROOT["1/x - y"]], grid=40, domain=POLE_DOMAIN)
    src = resolve_source(str(path))
    assert src.cell_mask is not None and src.cell_mask.sum() > 1000
    cam = Camera.fit(POLE_DOMAIN, 64, 64, direction=(-1.0, -0.7, -0.5))
    masked = render_contour(src.volume, cam, 0.0, cell_mask=src.cell_mask)
    plain = render_contour(src.volume, cam, 0.0)
    assert plain.counters["triangles"] > 1000 and plain.hit_mask.sum() > 500
    assert masked.counters["triangles"] == 0 and not masked.hit_mask.any()
    assert masked.counters["triangles_dropped"] == plain.counters["triangles"]
    result = validate(src, size=(64, 64), camera=cam)
    px = result.poles["pixels"]
    assert px["dsr"] == 0 and px["contour"] == 0 and px["volume_mapper"] > 100  # marked, not dropped
    # 1/x − y: DSR and the contour agree on the branches once both leave the pole cells out.
    src2 = resolve_source(str(path), index=2)
    result2 = validate(src2, size=(64, 64), camera=cam)
    assert result2.poles["pixels"]["dsr"] == 0 and result2.poles["pixels"]["contour"] == 0
    assert result2.metrics["dsr_vs_contour"]["iou"] > 0.95


def test_render_of_the_hard_cases_file_prints_no_warning(tmp_path):
    # examples/data/poles.txt holds the cases above; `workbench render` of it must not let a
    # NumPy warning reach the terminal (the float32 cast printed one) and must draw no sheet
    # where there is no root (tiles 1, 2, 3 and 7 empty).
    from pathlib import Path

    from ga.files import read_file

    src = Path(__file__).resolve().parents[1] / "examples" / "data" / "poles.txt"
    out = tmp_path / "poles.png"
    proc = subprocess.run([sys.executable, "-m", "workbench.cli", "render", str(src), "-o", str(out), "--size", "64", "-q"],
                          capture_output=True, text=True, timeout=300, env={**os.environ, "PYTHONWARNINGS": "default"})
    assert proc.returncode == 0, proc.stderr
    assert "Warning" not in proc.stderr, proc.stderr
    eq = read_file(src)
    from workbench.render import LocalExecutor, RenderSettings, as_task

    settings = RenderSettings(size=(64, 64), grid=eq.grid, domain=POLE_DOMAIN)
    with LocalExecutor(1) as ex:
        tiles = ex.render_equations([as_task(e) for e in eq.equations], settings)
    hits = [t.hits for t in tiles]
    assert [h == 0 for h in hits] == [True, True, True, False, False, False, True, False]


@pytest.mark.parametrize("n", [40, 41])
@pytest.mark.parametrize("name", sorted(POLES_WITH_ROOT))
def test_per_hit_verification_keeps_the_root_pixels_and_drops_the_pole_pixels(name, n):
    # A cell that holds a root and a pole – the root plane through the pole lines of z/(xy), a
    # branch of 1/x − y beside its asymptote, the negative powers' sheets beside their poles – is
    # decided per hit on the true field (dsr.render(verify=...), as render_equation_task does).
    # Measured (48², this view, against the analytic renderer): 0 pole pixels for every case,
    # n and method (unmasked 0-527, cell-masked 0-12); root pixels of the unmasked render lost
    # 0-5 (masked 0-19); 0-4 hits where the truth has none (pole planes on grid planes at 41³).
    from ga.poles import pole_points
    from workbench.render import pole_render_keywords, volume_pole_kinds, voxelise_expr
    from workbench.studies.analytic import render_analytic

    expr = POLES_WITH_ROOT[name]
    vol = voxelise_expr(expr, n, POLE_DOMAIN)
    kinds, program = volume_pole_kinds(expr, vol, 0.0)
    assert kinds is not None and (kinds == dsr.poles.MIXED).any()
    cam = Camera.fit(POLE_DOMAIN, 48, 48, direction=(-1.0, -0.25, -0.3))
    truth = render_analytic(expr, cam, domain=POLE_DOMAIN)
    h = vol.min_spacing
    scale = float(np.median(np.abs(vol.values)))
    for method in METHODS:
        plain = dsr.render(vol, cam, iso=0.0, method=method)
        res = _checked(dsr.render(vol, cam, iso=0.0, method=method,
                                  **pole_render_keywords(kinds, program, method, vol)), cam)
        assert res.counters["verify_tested"] > 0
        assert pole_points(expr, res.world_points()[res.hit_mask], scale).sum() == 0, method
        seen = truth.hit_mask & plain.hit_mask & (np.abs(plain.depth - truth.depth) <= 2 * h)
        kept = res.hit_mask & (np.abs(res.depth - truth.depth) <= 2 * h)
        assert seen.sum() > 80
        assert (seen & ~kept).sum() <= max(2, 0.02 * seen.sum()), (method, int((seen & ~kept).sum()))
        only, off = _spurious(res, truth, h)
        assert only <= 0.02 * res.hit_mask.sum() and off <= 0.1 * res.hit_mask.sum(), (method, only, off)


@pytest.mark.parametrize("n", [40, 41])
def test_a_root_hugging_a_pole_closer_than_the_samples_is_kept(n):
    # z² + y + 2x − 0.05/(x − y): the root sheet lies 0.05/|z² + y + 2x| from the pole plane
    # x = y – a hundredth of a cell where the rest is ~10 – so the verification's samples along
    # a ray straddle both sign changes and see neither; split at the denominator's zero (its
    # sites handed over by pole_render_keywords) they see the root.  Measured (48², this view,
    # against the analytic renderer): lost 2-9 of 292-385 seen root pixels with the split, 13-43
    # without it (and with the cell mask); 0 pole pixels either way.
    from ga.poles import pole_points
    from workbench.render import pole_render_keywords, volume_pole_kinds, voxelise_expr
    from workbench.studies.analytic import render_analytic

    expr = Z * Z + Y + const("a1", 2.0) * X - const("a2", 0.05) / (X - Y)
    vol = voxelise_expr(expr, n, POLE_DOMAIN)
    kinds, program = volume_pole_kinds(expr, vol, 0.0)
    cam = Camera.fit(POLE_DOMAIN, 48, 48, direction=(-1.0, -0.25, -0.3))
    truth = render_analytic(expr, cam, domain=POLE_DOMAIN)
    h = vol.min_spacing
    scale = float(np.median(np.abs(vol.values)))
    for method in METHODS:
        plain = dsr.render(vol, cam, iso=0.0, method=method)
        keywords = pole_render_keywords(kinds, program, method, vol)
        assert len(keywords["verify"]) == 3  # the denominators go with the program
        res = _checked(dsr.render(vol, cam, iso=0.0, method=method, **keywords), cam)
        without = dsr.render(vol, cam, iso=0.0, method=method, verify=keywords["verify"][:2])
        assert res.counters["verify_splits"] > 0 and without.counters["verify_splits"] == 0
        seen = truth.hit_mask & plain.hit_mask & (np.abs(plain.depth - truth.depth) <= 2 * h)
        assert seen.sum() > 250

        def lost(r):
            return int((seen & ~(r.hit_mask & (np.abs(r.depth - truth.depth) <= 2 * h))).sum())

        assert lost(res) <= 0.03 * seen.sum() and lost(without) >= 2 * lost(res), (method, lost(res), lost(without))
        assert pole_points(expr, res.world_points()[res.hit_mask], scale).sum() == 0, method


def test_a_pole_sheet_behind_a_rejected_pole_is_verified_too():
    # Tree 94 of bench.poles (random_population(100, default_rng(5))): f = 0.83/D, D = −1.34 x (x − y)
    # + 3.44 y/z – a root plane z = 0 (where the inner y/z is a pole, D infinite) and a pole
    # sheet near x = 0 (D's zero).  The grid draws the pole sheet in cells with no pole edge;
    # the verification rejects the first hit and the march lands in the next cell – never hit
    # by the first pass, so its denominators had not been bounded, and its hit was kept
    # unchecked (the sheet drawn almost whole).  The march's cells are bounded too now.
    from ga.poles import pole_points
    from workbench.render import (EquationTask, RenderSettings, fit_camera, pole_render_keywords, volume_pole_kinds,
                                  voxelise_task)

    a = [const(f"a{i}", v) for i, v in enumerate((-8.61, 1.33, -5.9, -0.526, -1.34, 3.44), 1)]
    expr = X / (a[0] / a[1]) * ((a[2] - a[3]) / X) / (X * a[4] * (X - Y) + Y / Z * a[5])
    settings = RenderSettings(size=(100, 100), grid=(40,) * 3)
    vol = voxelise_task(EquationTask.from_expr(expr), settings)
    kinds, program = volume_pole_kinds(expr, vol, 0.0)
    cam = fit_camera(vol, settings)
    scale = float(np.median(np.abs(vol.values.astype(np.float64))))
    plain = dsr.render(vol, cam, iso=0.0, method="linear")
    res = dsr.render(vol, cam, iso=0.0, method="linear", **pole_render_keywords(kinds, program, "linear", vol))

    def sheet(r):
        # Hits on the pole sheet: near x = 0, off the root plane, with |f| of the sheet's O(1).
        wp = r.world_points()[r.hit_mask]
        f = np.abs(compile_expr(expr)(wp[:, 0], wp[:, 1], wp[:, 2]))
        away = np.abs(wp[:, 2]) > 2 * vol.min_spacing  # off the root plane z = 0
        return int(np.count_nonzero((np.abs(wp[:, 0]) < 1.5 * vol.min_spacing) & away & (f > 0.1)))

    # Measured: 581 unmasked, 301 before the march's cells were bounded, 47 after (those left are
    # in cells flagged weakly whose window shows no sign change: kept as roots).
    assert sheet(plain) > 500 and sheet(res) <= 0.1 * sheet(plain), (sheet(plain), sheet(res))
    assert pole_points(expr, res.world_points()[res.hit_mask], scale).sum() == 0


def _bench_tree_render(expr):
    """bench.poles' setting for one tree: 40³ over the default box, 100², linear as
    render_equation_task renders it; (volume, camera, plain render, verified render)."""
    from workbench.render import (EquationTask, RenderSettings, fit_camera, pole_render_keywords, volume_pole_kinds,
                                  voxelise_task)

    settings = RenderSettings(size=(100, 100), grid=(40,) * 3)
    vol = voxelise_task(EquationTask.from_expr(expr), settings)
    kinds, program = volume_pole_kinds(expr, vol, 0.0)
    cam = fit_camera(vol, settings)
    plain = dsr.render(vol, cam, iso=0.0, method="linear")
    res = dsr.render(vol, cam, iso=0.0, method="linear", **pole_render_keywords(kinds, program, "linear", vol))
    return vol, cam, plain, res


def test_a_sample_on_a_protected_zero_over_zero_is_no_root():
    # Tree 75 of bench.poles: f = (−y² + 12.74 z y)/(y² − y)³ = (12.74 z − y)/(y² (y − 1)³) – a
    # double pole on y = 0 (f → ±∞ on both sides, no sign change), where numerator and
    # denominator vanish together and the protected division gives 0/eps = 0 on the plane itself.
    # Samples of the verification's windows landed exactly on y = 0 (rays of this camera), g = 0
    # there was taken as a root at once, and the hit was drawn on the pole (20 pole pixels, 17 of
    # them on y = 0).  An exact 0 is decided by the halving test now: 0 hits on y = 0.
    from ga.poles import pole_points

    a = [const(f"a{i}", v) for i, v in enumerate((2.0, -0.64, -12.1, 3.0), 1)]
    expr = (-(Y ** a[0]) - Z * Y * (a[1] + a[2])) / (-Y + Y ** a[0]) ** a[3]
    vol, _cam, plain, res = _bench_tree_render(expr)
    scale = float(np.median(np.abs(vol.values.astype(np.float64))))
    wp = res.world_points()[res.hit_mask]
    assert res.counters["verify_tested"] > 1000 and res.hit_mask.sum() > 0.5 * plain.hit_mask.sum()
    assert int((np.abs(wp[:, 1]) < 1e-3).sum()) == 0
    # The pole pixels left (3 measured) are roots of the steep sheet 12.74 z = y beside the double
    # pole, where |f| a 1e-5 cell off the root exceeds 1000 × the grid's tiny median (1.9e-4).
    assert pole_points(expr, wp, scale).sum() <= 5


def test_a_root_pair_between_a_sample_and_a_pole_is_found():
    # Tree 16 of bench.poles: f = (x²/(z x) + z³)(x/y − x² − C), C = 11.3² · 39.2: the root sheet
    # z⁴ = −x meets the pole plane y = 0, beside which x/y − x² − C has a root hugging the pole
    # (y = x/(x² + C), a few thousandths).  Rays there cross both roots between a sample and the
    # pole bracket, whose ends have the same sign: nothing was found (20 root pixels lost against
    # the analytic renderer).  Probed towards the pole bracket (dsr._verify_kernels.hugging_root),
    # the pair is seen: 15 lost – those left are roots a cell from the grid's hit, beyond the window.
    from ga.poles import pole_points
    from workbench.studies.analytic import render_analytic

    b = {k: const(k, v) for k, v in {"a1": 2.0, "a2": 3.0, "a3": -11.3, "a4": 26.8, "a5": 12.4}.items()}
    expr = (X ** b["a1"] / (Z * X) - (-(Z ** b["a2"]))) * (X / Y - X ** b["a1"] - b["a3"] ** b["a1"] * (b["a4"] + b["a5"]))
    vol, cam, plain, res = _bench_tree_render(expr)
    truth = render_analytic(expr, cam, 0.0, domain=dsr.DEFAULT_DOMAIN, max_steps=2000, outputs=("depth",))
    h = vol.min_spacing
    seen = truth.hit_mask & plain.hit_mask & (np.abs(plain.depth - truth.depth) <= 2 * h)
    kept = res.hit_mask & (np.abs(res.depth - truth.depth) <= 2 * h)
    assert seen.sum() > 700
    assert int((seen & ~kept).sum()) <= 16, int((seen & ~kept).sum())
    scale = float(np.median(np.abs(vol.values.astype(np.float64))))
    assert pole_points(expr, res.world_points()[res.hit_mask], scale).sum() == 0


def _stress_tree_lost(expr):
    """``workbench stress``'s setting for one tree (16³ over the default box, the auto camera at
    16² for the analytic renderer), ``linear`` as render_equation_task renders it: (true-root
    pixels seen – analytic hits that are roots by the measure, ``ga.poles.ray_hit_kinds``, and hit
    by the plain render within 2 h –, of them lost by the verified render, its pole pixels)."""
    from ga.poles import HIT_ROOT, MEASURE_STEP, field_scale, ray_hit_kinds
    from workbench.cli.commands.stress import pole_pixels
    from workbench.render import pole_render_keywords, volume_pole_kinds, voxelise_expr
    from workbench.studies.analytic import render_analytic

    vol = voxelise_expr(expr, 16, dsr.DEFAULT_DOMAIN)
    kinds, program = volume_pole_kinds(expr, vol, 0.0)
    cam = dsr.auto_camera(vol, 0.0, width=32, height=32).with_size(16, 16)
    truth = render_analytic(expr, cam, 0.0, domain=dsr.DEFAULT_DOMAIN, max_steps=2000)
    h = vol.min_spacing
    plain = dsr.render(vol, cam, iso=0.0, method="linear")
    res = _checked(dsr.render(vol, cam, iso=0.0, method="linear", **pole_render_keywords(kinds, program, "linear", vol)),
                   cam)
    seen = truth.hit_mask & plain.hit_mask & (np.abs(plain.depth - truth.depth) <= 2 * h)
    origins, directions = cam.rays()
    seen &= ray_hit_kinds(expr, origins, directions, cam.frame()[0], truth.depth, seen, MEASURE_STEP * h) == HIT_ROOT
    kept = res.hit_mask & (np.abs(res.depth - truth.depth) <= 2 * h)
    return int(seen.sum()), int((seen & ~kept).sum()), int(pole_pixels(expr, res, vol, field_scale(expr, *vol.axes())).sum())


def test_a_root_at_a_nested_denominators_removable_zero_on_a_sample_is_kept():
    # Stress tree 1320: a1/(a2/y)·a3 = (a1 a3/a2) y – the root plane y = 0 is the inner
    # denominator's zero, a removable singularity of the outer one.  Window samples of some rays
    # landed within 1e-13 of y = 0; the split bracketed y's zero beside such a sample, whose |g|
    # (as tiny as the bracket's) then served as the pole bracket's reference, and the root was
    # called a pole: 5 of 81 root pixels lost.  Not split within a bracket's width of a point now,
    # and the pair's root kept where |g| shrinks at it (dsr._verify_kernels.pole_at): 0 lost.
    expr = const("a1", 1.77) / (const("a2", 23.1) / Y) * const("a3", 1.63)
    seen, lost, poles = _stress_tree_lost(expr)
    assert seen > 60 and lost == 0 and poles == 0, (seen, lost, poles)


def _stress_tree(postfix, constants):
    """A tree of ``workbench stress`` (seed 0) from its ``--per-tree`` line: its pole pixels on
    the stress's own 32² render (16³, the auto camera, ``linear`` as render_equation_task renders
    it) and :func:`_stress_tree_lost`'s ``(seen, lost)`` on the 16² analytic camera."""
    from ga.poles import field_scale
    from ga.postfix import parse_postfix
    from workbench.cli.commands.stress import pole_pixels
    from workbench.render import pole_render_keywords, volume_pole_kinds, voxelise_expr

    expr = parse_postfix(postfix, constants)
    vol = voxelise_expr(expr, 16, dsr.DEFAULT_DOMAIN)
    kinds, program = volume_pole_kinds(expr, vol, 0.0)
    cam = dsr.auto_camera(vol, 0.0, width=32, height=32)
    res = _checked(dsr.render(vol, cam, iso=0.0, method="linear", **pole_render_keywords(kinds, program, "linear", vol)),
                   cam)
    poles = int(pole_pixels(expr, res, vol, field_scale(expr, *vol.axes())).sum())
    seen, lost, _poles16 = _stress_tree_lost(expr)
    return poles, seen, lost


#: Stress trees (``workbench stress``, seed 0) with verified pole pixels or lost roots at the end of
#: stop 7, fixed at stop 8 (docs/poles.md): postfix, constants, (pole pixels, lost roots) before.
STRESS_TREES = {
    # C/(z/(a6 + z) + y^(2 a7)): the outer denominator's pole 0.016 of a cell before z = −a6,
    # where z/(a6 + z) is a pole but f = C (a6 + z)/(z + y^(2 a7)(a6 + z)) has a simple root.  Both
    # sign changes were split out side by side, and a pole bracket beside another was called a
    # pole outright; the march went on and a suspect cell's grid hit two cells on was kept.
    1179: ("a1a2a3^+a4a5^-za6z+/yy*a7^+/", dict(a1=0.909, a2=-5.64, a3=-1.0, a4=-1.57, a5=1.0 / 3.0, a6=17.8,
                                                a7=3.0), (16, 0)),
    # ((a1/(z y))/((z + a2) − a3/z))^a4: three poles along the rays and no root; the grid's hits a
    # cell or two past them, in suspect cells whose windows (on from the rejected one) show nothing.
    7260: ("a1-zy*/za2+a3z/-/a4^", dict(a1=-1.71, a2=20.4, a3=7.76, a4=3.0), (9, 0)),
    # An even power's guard band |D| ~ 1e-16 wide over 1e-4 of a cell, N/eps changing sign
    # in it 1.7e-4 of a cell past another pole: kept as a root by pole_at, whose |g| test it passes.
    6614: ("a1a2a3yx*a4/yy*-zz**a5a6*-*a7a8z/a9+y*x*a10^*+*a11a12xa10^xz+xa13^*yz+a14a15*/*+*a16xx*yy**yy*zz**+zz*"
           "xx**+a6x*y*z*-a17-*+*+*a18xa19^xx/a4*-ya19^+yy*a4*-za19^/xx*yx*+zy*+a20y*-a6-xz*yy*+xx*+a13y*-a6-*a21zz/*"
           "-a4*-a22+*+",
           dict(a1=0.4955482088376094, a2=0.44104443067015076, a3=0.018189086435720037, a4=5.0, a5=1.0875750851983783,
                a6=1.0, a7=0.98181091356428, a8=-1.05, a9=-2.03, a10=3.0, a11=0.5589555693298492,
                a12=0.187403031574769, a13=2.0, a14=-7.63, a15=0.846, a16=0.812596968425231, a17=-1e-09,
                a18=0.5044517911623906, a19=4.0, a20=2.717990027254015, a21=8.0, a22=11.8), (8, 0)),
    8900: ("a1-z-yy*a2*x/-a3+a4a5-~za6^/a7a8a9++xz/ya10+-/+/",
           dict(a1=25.3, a2=5.0, a3=-8.35, a4=-4.56, a5=-0.6, a6=-1.0, a7=26.4, a8=4.134017760029793,
                a9=6.4014681254959305, a10=17.0), (0, 5)),
}


@pytest.mark.parametrize("index", sorted(STRESS_TREES))
def test_the_stress_trees_left_at_stop_7_have_no_pole_pixel_and_lose_no_root(index):
    postfix, constants, (poles_before, lost_before) = STRESS_TREES[index]
    poles, seen, lost = _stress_tree(postfix, constants)
    assert poles == 0 and lost == 0, (index, poles, seen, lost, poles_before, lost_before)
    if lost_before:
        assert seen >= lost_before, (index, seen)
