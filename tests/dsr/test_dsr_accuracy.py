"""Against analytic truth: a voxelised sphere, and a ray that crosses the surface twice in a cell."""

import itertools

import numpy as np
import pytest

import dsr
from dsr._reference import cast_reference
from dsr_testing import kernel_cast

R = 20.0


def sphere(kind, n=60):
    if kind == "quadric":
        return dsr.voxelise(lambda x, y, z: x * x + y * y + z * z - R * R, n)
    return dsr.voxelise(lambda x, y, z: np.sqrt(x * x + y * y + z * z) - R, n)


@pytest.mark.parametrize("method", ["linear", "exact"])
@pytest.mark.parametrize("kind", ["quadric", "distance"])
def test_sphere_silhouette_and_depths_orthographic(kind, method):
    vol = sphere(kind)
    h = vol.min_spacing
    eye_z = 100.0
    cam = dsr.Camera(position=(0.3, -0.2, eye_z), focal_point=(0.3, -0.2, 0.0), view_up=(0, 1, 0),
                     parallel_projection=True, parallel_scale=22.0, width=176, height=176)
    res = dsr.render(vol, cam, method=method, outputs=("depth", "hit_mask", "normals"))
    pixel = (2 * 22.0 / 176) ** 2
    area = res.hit_mask.sum() * pixel
    assert area == pytest.approx(np.pi * R * R, rel=0.01)

    origins, _ = cam.rays()
    x, y = origins[..., 0], origins[..., 1]
    rho2 = x * x + y * y
    truth = eye_z - np.sqrt(np.maximum(R * R - rho2, 0.0))
    # The hit points lie within 0.05 voxel of the sphere everywhere, rim included ...
    p = np.stack([x, y, eye_z - res.depth.astype(float)], -1)
    radial_err = np.abs(np.linalg.norm(p[res.hit_mask], axis=-1) - R)
    assert radial_err.max() < 0.05 * h, radial_err.max()
    # ... and so do the depths where the view is not grazing (the depth error of a given radial
    # error grows like 1/cos(slope): judged where the slope is below 64°).
    inner = res.hit_mask & (rho2 < (0.9 * R) ** 2)
    assert inner.sum() > 0.75 * res.hit_mask.sum()
    err = np.abs(res.depth[inner] - truth[inner])
    assert err.max() < 0.05 * h, err.max()
    # normals: the outward radial direction
    radial = p / np.linalg.norm(p, axis=-1, keepdims=True)
    cosang = np.sum(res.normals[inner] * radial[inner], axis=-1)
    assert cosang.min() > np.cos(np.radians(2.0))


def test_sphere_depth_perspective_is_eye_space_distance():
    vol = sphere("distance", 48)
    cam = dsr.Camera(position=(30.0, -70.0, 40.0), focal_point=(0, 0, 0), view_angle=25,
                     width=64, height=48)
    res = dsr.render(vol, cam, outputs=("depth", "hit_mask"))
    o, d = cam.rays()
    # analytic ray-sphere intersection, then Camera.depth_of
    b = np.sum(o * d, -1)
    c = np.sum(o * o, -1) - R * R
    disc = b * b - c
    inside = disc > 0
    t = -b - np.sqrt(np.where(inside, disc, 0.0))
    truth = cam.depth_of(o + t[..., None] * d)
    # pixels well inside the silhouette
    strong = inside & (disc > 0.25 * R * R)
    assert res.hit_mask[strong].all()
    assert not res.hit_mask[~inside].any()
    assert np.abs(res.depth[strong] - truth[strong]).max() < 0.05 * vol.min_spacing


def test_world_points_lie_on_the_sphere():
    vol = sphere("distance", 40)
    cam = dsr.auto_camera(vol, 0.0, 40, 30)
    res = dsr.render(vol, cam, outputs=("depth",))
    pts = res.world_points()
    ok = np.isfinite(res.depth)
    r = np.linalg.norm(pts[ok], axis=-1)
    assert ok.sum() > 100
    assert np.abs(r - R).max() < 0.1 * vol.min_spacing


# -- exact mode: two crossings inside one cell --------------------------------------------------
def saddle_cell():
    # On the diagonal from (0, 1) to (1, 0) in (u, v): f(s) = -8 s² + 8 s - 1 – negative at both
    # ends, positive in the middle: the ray enters and leaves the surface inside the cell.
    v = np.empty((2, 2, 2))
    v[0, 0, :] = 3.0
    v[1, 1, :] = 3.0
    v[1, 0, :] = -1.0
    v[0, 1, :] = -1.0
    return np.asfortranarray(v)


def test_exact_finds_the_double_crossing_linear_misses():
    values = saddle_cell()
    o, d = (-1.0, 2.0, 0.5), (1.0, -1.0, 0.0)  # enters the cell at (0, 1) at t = 1
    s_true = (8.0 - np.sqrt(32.0)) / 16.0
    results = {}
    for exact in (False, True):
        t, _ = kernel_cast(values, o, d, 0.0, exact)
        t_ref, _ = cast_reference(values, o, d, 0.0, exact)
        results[exact] = t
        assert (np.isinf(t) and np.isinf(t_ref)) or t == pytest.approx(t_ref, abs=1e-9)
    assert np.isinf(results[False])
    assert results[True] == pytest.approx(1.0 + s_true, abs=1e-8)


def test_exact_hits_wherever_linear_does_and_more():
    # Sparse isolated bumps: rays passing near a lone "above" voxel often enter and leave the
    # surface inside one cell.  Whenever the span test of ``linear`` sees a sign change the cubic
    # has a root in the same cell, so ``exact`` hits every ray ``linear`` hits (in that cell or
    # an earlier one), and some rays more.
    total_extra = 0
    for seed, direction in itertools.product(range(3), [(1.0, -1.4, 0.9), (0.3, 0.2, 1.0),
                                                        (-0.7, 0.1, 0.2)]):
        rng = np.random.default_rng(seed)
        vol = dsr.Volume(np.where(rng.random((12, 12, 12)) < 0.03, 1.0, -1.0))
        cam = dsr.Camera.fit(vol.bounds, 40, 36, direction=direction)
        lin = dsr.render(vol, cam, method="linear", outputs=("depth", "hit_mask"))
        ex = dsr.render(vol, cam, method="exact", outputs=("depth", "hit_mask"))
        assert not (lin.hit_mask & ~ex.hit_mask).any()
        # exact's hit is in linear's cell or an earlier one: at most a cell diagonal farther
        assert np.all(ex.depth[lin.hit_mask] <= lin.depth[lin.hit_mask] + np.sqrt(3.0))
        total_extra += int((ex.hit_mask & ~lin.hit_mask).sum())
    assert total_extra > 0


def test_exact_and_linear_agree_on_smooth_surfaces():
    vol = sphere("distance", 30)
    cam = dsr.auto_camera(vol, 0.0, 40, 40)
    lin = dsr.render(vol, cam, method="linear", outputs="depth")
    ex = dsr.render(vol, cam, method="exact", outputs="depth")
    both = np.isfinite(lin.depth) & np.isfinite(ex.depth)
    assert both.sum() > 0.95 * np.isfinite(ex.depth).sum()
    assert np.abs(lin.depth[both] - ex.depth[both]).max() < 0.1 * vol.min_spacing


def test_cubic_root_finder_against_dense_sampling():
    # The cell-level root finder (cubic coefficients, chord bound, extrema, refinement) against
    # brute force on random cells and random segments, many of them with two or three roots.
    from dsr import _kernels
    from dsr._reference import _trilinear_many

    rng = np.random.default_rng(7)
    s = np.linspace(0.0, 1.0, 20001)
    found = 0
    for _ in range(400):
        corners = rng.normal(size=(2, 2, 2))
        a, e = rng.random(3), rng.random(3)
        iso = float(rng.normal(scale=0.3))
        g = _trilinear_many(corners, a + s[:, None] * (e - a)) - iso
        side = g > 0
        change = np.flatnonzero(side[1:] != side[:-1])
        c = corners
        got = _kernels._cubic_first_root(c[0, 0, 0], c[1, 0, 0], c[0, 1, 0], c[1, 1, 0],
                                         c[0, 0, 1], c[1, 0, 1], c[0, 1, 1], c[1, 1, 1],
                                         *a, *e, iso)
        if len(change) == 0:
            assert got == -1.0
        else:
            found += 1
            assert s[change[0]] - 1e-9 <= got <= s[change[0] + 1] + 1e-9
    assert found > 50
