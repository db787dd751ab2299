"""The DDA on the rays that break ray casters: axis-aligned, -0.0 components, along faces and
edges, through vertices, grazing the box, starting inside it or on its faces; kernel against the
reference traversal (sorted plane crossings), which cannot skip a cell by construction."""

import itertools

import numpy as np
import pytest

import dsr
from dsr._reference import _segments, cast_reference
from dsr_testing import assert_matches_reference, kernel_cast, random_volume

N = 6  # grid of N³ voxels, index space [0, N-1]³


def bump(*centers, n=N):
    """-1 everywhere except +1 at some voxels: exactly the cells around them are transverse.

    Two bumps far apart leave empty blocks inside the box of the candidate blocks, which the
    rays must cross without skipping the cell behind them."""
    v = -np.ones((n, n, n))
    for c in centers:
        v[c] = 1.0
    return np.asfortranarray(v)


def nasty_rays():
    """(origin, direction) pairs in index space."""
    rays = []
    inner = [0.0, 1.0, 2.5, 3.0, 5.0]  # on the low face, on planes, mid-cell, on the high face
    for a in range(3):
        for sign in (1.0, -1.0):
            for u, v in itertools.product(inner, inner):
                o = [u, v, u]
                o[a] = -2.0 if sign > 0 else N + 1.0
                d = [0.0, 0.0, 0.0]
                d[a] = sign
                rays.append((o, d))
                d_neg = [-0.0 if x == 0.0 else x for x in d]  # -0.0 components
                rays.append((o, d_neg))
    # Through vertices: all three axes tie at every step.
    rays += [([-1.0, -1.0, -1.0], [1.0, 1.0, 1.0]), ([N, N, N], [-1.0, -1.0, -1.0]),
             ([-1.0, N, -1.0], [1.0, -1.0, 1.0]), ([0.0, 0.0, 0.0], [1.0, 1.0, 1.0])]
    # Along faces through edges: two axes tie, the third is on a plane.
    for z in (0.0, 2.0, 5.0):
        rays += [([-1.0, -1.0, z], [1.0, 1.0, 0.0]), ([-1.0, -1.0, z], [1.0, 1.0, -0.0]),
                 ([N, -1.0, z], [-1.0, 1.0, 0.0])]
    # Grazing: along the box's faces, edges and through a single corner only.
    rays += [([-1.0, 0.0, 2.5], [1.0, 0.0, 0.0]), ([-1.0, 5.0, 5.0], [1.0, 0.0, 0.0]),
             ([-1.0, 1.0, 6.0], [1.0, 0.0, -1.0]), ([-1.0, -1.0, 6.0], [1.0, 1.0, -1.0])]
    # Just outside the box: no hit, no crash.
    rays += [([-1.0, -1e-12, 2.5], [1.0, 0.0, 0.0]), ([-1.0, 5.0 + 1e-12, 2.5], [1.0, -0.0, 0.0])]
    # Tiny components (1/d overflows for the subnormal one).
    rays += [([-1.0, 2.5, 2.5], [1.0, 1e-300, -1e-200]), ([-1.0, 3.0, 2.0], [1.0, 5e-324, -5e-324])]
    # Starting inside the volume, on a face, on a plane, on a vertex.
    rays += [([2.5, 2.5, 2.5], [0.3, -0.7, 0.2]), ([0.0, 2.5, 2.5], [1.0, 0.1, 0.0]),
             ([0.0, 2.5, 2.5], [-1.0, 0.1, 0.0]), ([3.0, 3.0, 3.0], [-1.0, -1.0, 0.0]),
             ([3.0, 2.0, 1.0], [-0.0, 1.0, -0.0]), ([5.0, 5.0, 5.0], [-1.0, -1.0, -1.0])]
    return rays


RAYS = nasty_rays()
BUMPS = [[(2, 3, 3)], [(3, 3, 3)], [(0, 0, 0)], [(5, 5, 5)], [(3, 0, 2)], [(1, 5, 4)],
         [(0, 3, 3), (5, 3, 3)], [(1, 1, 1), (4, 4, 4)], [(3, 0, 3), (3, 5, 3)],
         [(2, 3, 0), (3, 2, 5)], [(1, 4, 1), (4, 1, 4)]]


@pytest.mark.parametrize("exact", [False, True])
@pytest.mark.parametrize("centers", BUMPS)
def test_bump_hits_agree_with_reference(centers, exact):
    values = bump(*centers)
    hits = 0
    for o, d in RAYS:
        t_ref, _ = cast_reference(values, o, d, 0.0, exact)
        for block in (1, 2, 4):
            t, _ = kernel_cast(values, o, d, 0.0, exact, block=block)
            if np.isinf(t_ref):
                assert np.isinf(t), (o, d, block, t)
            else:
                assert t == pytest.approx(t_ref, abs=1e-9), (o, d, block)
        hits += np.isfinite(t_ref)
    assert hits >= 4  # the ray set does reach the bump


@pytest.mark.parametrize("exact", [False, True])
def test_random_field_hits_agree_with_reference(exact):
    values = np.asfortranarray(np.random.default_rng(2).normal(size=(N, N, N)))
    for o, d in RAYS:
        t_ref, _ = cast_reference(values, o, d, 0.1, exact)
        t, _ = kernel_cast(values, o, d, 0.1, exact)
        if np.isinf(t_ref):
            assert np.isinf(t), (o, d)
        else:
            assert t == pytest.approx(t_ref, abs=1e-9), (o, d)


def test_no_cell_skipped_and_loop_bounded():
    # Every cell flagged transverse, no surface: the DDA must walk the ray's whole path.  It
    # visits each cell the reference finds (segments of positive length) and at most one
    # zero-length cell per tie, never more than the loop bound.
    values = np.asfortranarray(-np.ones((N, N, N)))
    cand = np.full((2, 2, 2), -1, np.int64)  # all 64 bits of each 4³ block
    box = np.array([0, 0, 0, N - 1, N - 1, N - 1], np.int64)
    for o, d in RAYS:
        t, cells = kernel_cast(values, o, d, 0.0, block=4, cand=cand, box=box)
        assert np.isinf(t)
        segs = [s for s in _segments(values.shape, np.array(o), np.array(d), np.inf) if s[1] > s[0]]
        assert len(segs) <= cells <= max(len(segs), 1) + 2 * (len(segs) + 1), (o, d)
        assert cells <= 3 * (N - 1) + 3


def test_generic_rays_visit_exactly_the_reference_cells():
    values = np.asfortranarray(-np.ones((N, N, N)))
    cand = np.full((2, 2, 2), -1, np.int64)
    box = np.array([0, 0, 0, N - 1, N - 1, N - 1], np.int64)
    rng = np.random.default_rng(4)
    for _ in range(200):
        o = rng.uniform(-2, N + 1, 3)
        d = rng.normal(size=3)
        _, cells = kernel_cast(values, o, d, 0.0, block=4, cand=cand, box=box)
        segs = _segments(values.shape, o, d, np.inf)
        assert cells == len(segs)


def test_nan_or_inf_direction_components_never_hang():
    values = bump((3, 3, 3))
    for d in ([np.nan, 1.0, 0.0], [np.inf, 1.0, 0.0], [0.0, 0.0, 0.0]):
        t, _ = kernel_cast(values, [-1.0, 3.0, 3.0], d, 0.0)
        assert np.isinf(t)


# -- the same situations through cameras ------------------------------------------------------------
@pytest.fixture(scope="module")
def grid_volume():
    # Unit spacing, origin 0: world = index, so pixel rays can be aimed at planes and vertices.
    return random_volume(8, shape=(N, N, N), origin=(0, 0, 0), spacing=(1, 1, 1))


@pytest.mark.parametrize("direction", [(1, 0, 0), (0, -1, 0), (0, 0, 1), (1, 1, 1), (1, -1, 0)])
def test_parallel_views_along_axes_and_diagonals(grid_volume, direction):
    # 10 pixels across 5 units: pixel centres fall on cell planes, edges and vertices.
    cam = dsr.Camera(position=np.array([2.5, 2.5, 2.5]) + 20 * np.asarray(direction, float),
                     focal_point=(2.5, 2.5, 2.5),
                     view_up=(0, 1, 0) if direction[1] == 0 and direction[0] != 0 else (1, 0, 0),
                     parallel_projection=True, parallel_scale=2.5, width=10, height=10)
    for method in ("linear", "exact"):
        assert_matches_reference(grid_volume, cam, iso=0.1, method=method)


@pytest.mark.parametrize("position", [(0.0, 2.5, 2.5), (2.0, 3.0, 1.0), (5.0, 5.0, 5.0),
                                      (2.5, 2.5, 2.5)])
def test_camera_inside_and_on_faces(grid_volume, position):
    cam = dsr.Camera(position=position, focal_point=(2.7, 1.1, 3.9), view_angle=120,
                     width=9, height=9)
    for method in ("linear", "exact"):
        assert_matches_reference(grid_volume, cam, iso=0.1, method=method)


def test_grazing_perspective_view(grid_volume):
    # Eye in the plane of the top face: the middle row of rays grazes it.
    cam = dsr.Camera(position=(-10.0, 2.5, 5.0), focal_point=(2.5, 2.5, 5.0), view_angle=40,
                     width=8, height=9)
    assert_matches_reference(grid_volume, cam, iso=-0.3)


@pytest.mark.parametrize("method", ["linear", "exact"])
@pytest.mark.parametrize("direction", [(-1.0, 0.0, -0.2), (-1.0, 0.2, 0.0), (1.0, 0.1, -0.3),
                                       (-1.0, -1.0, -1.0), (-0.3, 0.0, -1.0)])
def test_surface_on_a_grid_plane_is_watertight(method, direction):
    # values = i - 4: the iso-surface is the grid plane x = 4, where every voxel equals iso
    # (and so counts as "below").  The ray's exit point from the cells at x in [4, 5] lies on that
    # plane; were it rounded a hair into the cell, F there would be > iso and the span test
    # would see no sign change: a pinhole.  Facet coordinates are therefore exact.
    i = np.arange(9.0)[:, None, None] + np.zeros((9, 9, 9))
    vol = dsr.Volume(i - 4.0)
    d = np.asarray(direction) / np.linalg.norm(direction)
    up = (0.0, 0.0, 1.0) if abs(d[2]) < 0.9 else (0.0, 1.0, 0.0)
    cam = dsr.Camera(position=tuple(np.array([4.0, 4.0, 4.0]) - 30 * d), focal_point=(4.0, 4.0, 4.0),
                     view_up=up, parallel_projection=True, parallel_scale=3.0, width=24, height=24)
    res = assert_matches_reference(vol, cam, method=method)
    o, rd = cam.rays()
    t = (4.0 - o[..., 0]) / rd[..., 0]
    p = o + t[..., None] * rd
    inside = (np.abs(p[..., 1] - 4.0) < 3.9) & (np.abs(p[..., 2] - 4.0) < 3.9)
    assert inside.sum() > 100
    assert res.hit_mask[inside].all()
    np.testing.assert_allclose(res.depth[inside], cam.depth_of(p)[inside], atol=1e-4)


@pytest.mark.parametrize("method", ["linear", "exact"])
@pytest.mark.parametrize("seed", range(3))
def test_integer_fields_with_iso_on_the_voxel_values(method, seed):
    # Voxels in {-1, 0, 1} and iso = 0: F equals iso on many facets, edges and vertices, and the
    # pixel rays of a parallel view along the grid fall on planes: ties everywhere.
    rng = np.random.default_rng(seed)
    vol = dsr.Volume(rng.integers(-1, 2, size=(6, 6, 6)).astype(np.float64))
    for direction in [(-1.0, 0.0, 0.0), (-1.0, -0.5, -0.25), (-1.0, -1.0, 0.0)]:
        d = np.asarray(direction) / np.linalg.norm(direction)
        up = (0.0, 0.0, 1.0)
        cam = dsr.Camera(position=tuple(np.array([2.5, 2.5, 2.5]) - 20 * d), focal_point=(2.5, 2.5, 2.5),
                         view_up=up, parallel_projection=True, parallel_scale=3.0, width=12, height=12)
        assert_matches_reference(vol, cam, method=method)
