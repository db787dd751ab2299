"""Pixel culling by the per-tile boxes of the transverse cells' projected rectangles (and, before
them, the per-row spans of the projected occupied blocks), and the per-tile depth range that rays
march, must change no pixel."""

from __future__ import annotations

import numpy as np
import pytest

import dsr
from dsr import _kernels, rendering

from dsr_testing import random_volume, sphere_volume


def _full_depths(volume, cand, box, cam, H, W):
    t = 1 << _kernels.TILE_SHIFT
    tiles = np.empty(((H + t - 1) // t, (W + t - 1) // t, 6))
    tiles[..., 0::2] = -np.inf  # every depth, column and row
    tiles[..., 1::2] = np.inf
    return tiles


def _cameras(volume):
    (x0, x1), (y0, y1), (z0, z1) = volume.bounds
    centre = ((x0 + x1) / 2, (y0 + y1) / 2, (z0 + z1) / 2)
    yield dsr.Camera.fit(volume.bounds, 23, 17, direction=(1.0, -1.4, 0.9))
    yield dsr.Camera.fit(volume.bounds, 19, 21, direction=(0.0, 0.0, -1.0), view_up=(0, 1, 0),
                         parallel_projection=True)
    # a tight view: the surface's blocks leave the frame (spans clipped at the image's edges)
    yield dsr.Camera.fit(volume.bounds, 16, 16, direction=(-1.0, 0.3, 1.6), margin=0.4)
    # eye inside the volume: block corners behind the eye, nothing can be bounded
    yield dsr.Camera(position=centre, focal_point=(x1, y1, z1), width=15, height=13, view_angle=80.0)


@pytest.mark.parametrize("seed", range(4))
def test_culling_changes_no_pixel(monkeypatch, seed):
    monkeypatch.setattr(rendering, "OBJECT_ORDER", "never")  # the march's culling (not object order's)
    vols = [random_volume(seed, shape=(9, 8, 10)), sphere_volume(16, radius=9.0 + seed)]
    scene = dsr.Scene(samples=4 if seed % 2 else 1, seed=seed, background=(0.1, 0.2, 0.3, 0.4))
    # refine's program: the sphere's zero set (on the random volume it just finds few roots)
    r2 = (9.0 + seed) ** 2
    sphere = dsr.Tape([("x", None), ("x", None), ("*", None), ("y", None), ("y", None), ("*", None), ("+", None),
                       ("z", None), ("z", None), ("*", None), ("+", None), ("const", r2), ("-", None)])
    for vol in vols:
        for cam in _cameras(vol):
            for method in rendering.METHODS:
                extra = {"program": sphere} if method == "refine" else {}
                culled = dsr.render(vol, cam, scene, method=method, **extra)
                with monkeypatch.context() as m:
                    m.setattr(rendering, "_start_depths", _full_depths)
                    full = dsr.render(vol, cam, scene, method=method, **extra)
                assert culled.rgba.tobytes() == full.rgba.tobytes()
                np.testing.assert_array_equal(culled.depth, full.depth)
                np.testing.assert_array_equal(culled.normals, full.normals)
                np.testing.assert_array_equal(culled.hit_mask, full.hit_mask)
                for name in ("rays", "hits", "normals_evaluated"):
                    assert culled.counters[name] == full.counters[name]
                # The contract (issue 15, part 1): cells visited *by the rays that were cast* –
                # culling starts rays at their tile's first transverse cell and casts none where
                # no transverse cell projects, so it never visits more cells than the unculled
                # render, and changes no byte of any output (above).
                assert culled.counters["cells_visited"] <= full.counters["cells_visited"]


def test_row_spans_bound_the_hits_and_cull_most_of_a_small_ball():
    vol = sphere_volume(40, radius=5.0)
    cam = dsr.Camera.fit(vol.bounds, 64, 48)  # the whole grid in view, the ball is small
    cand, box = rendering._volume_acceleration(vol, np.asfortranarray(vol.values), 0.0,
                                               rendering.BLOCK_SIZE)
    eye, forward, half_right, half_up = cam.image_plane()
    camv = np.concatenate([eye, forward, half_right, half_up, [0.0]])
    spans = rendering._row_spans(vol, cand, box, camv, cam.height, cam.width)
    inside = np.zeros((cam.height, cam.width), dtype=bool)
    for r, (c0, c1) in enumerate(spans):
        inside[r, c0:max(c0, c1)] = True
    hits = dsr.render(vol, cam, outputs="hit_mask").hit_mask
    assert hits.any() and not (hits & ~inside).any()
    assert inside.sum() < 0.25 * inside.size


def test_row_spans_give_up_when_a_block_is_behind_the_eye():
    vol = sphere_volume(20, radius=8.0)
    cand, box = rendering._volume_acceleration(vol, np.asfortranarray(vol.values), 0.0,
                                               rendering.BLOCK_SIZE)
    cam = dsr.Camera(position=(0.0, 0.0, 0.0), focal_point=(1.0, 0.0, 0.0), width=8, height=6)
    eye, forward, half_right, half_up = cam.image_plane()
    camv = np.concatenate([eye, forward, half_right, half_up, [0.0]])
    spans = np.empty((6, 2), dtype=np.int64)
    spans[0, 1] = 8
    assert not _kernels.row_spans(cand, 2, box, np.asarray(vol.origin, float),
                                  np.asarray(vol.spacing, float), camv, spans)
    full = rendering._row_spans(vol, cand, box, camv, 6, 8)
    assert (full[:, 0] == 0).all() and (full[:, 1] == 8).all()


@pytest.mark.parametrize("parallel", [False, True])
def test_start_depths_bracket_every_hit_and_skip_empty_blocks(monkeypatch, parallel):
    monkeypatch.setattr(rendering, "OBJECT_ORDER", "never")  # the march's start depths
    vol = sphere_volume(40, radius=16.0)
    cam = dsr.Camera.fit(vol.bounds, 96, 72, direction=(1.0, -0.6, 0.4),
                         parallel_projection=parallel)
    cand, box = rendering._volume_acceleration(vol, np.asfortranarray(vol.values), 0.0,
                                               rendering.BLOCK_SIZE)
    eye, forward, half_right, half_up = cam.image_plane()
    camv = np.concatenate([eye, forward, half_right, half_up, [1.0 if parallel else 0.0]])
    tiles = rendering._start_depths(vol, cand, box, camv, cam.height, cam.width)
    res = dsr.render(vol, cam, outputs=("depth", "hit_mask"))
    t = 1 << _kernels.TILE_SHIFT
    near = np.repeat(np.repeat(tiles[..., 0], t, 0), t, 1)[: cam.height, : cam.width]
    far = np.repeat(np.repeat(tiles[..., 1], t, 0), t, 1)[: cam.height, : cam.width]
    hits = res.hit_mask
    assert hits.sum() > 200
    assert (res.depth[hits] >= near[hits]).all() and (res.depth[hits] <= far[hits]).all()
    # The pixel boxes of the cells' rectangles per tile hold every hit, and leave out pixels of
    # covered tiles (they are what culls those pixels' rays).
    rows, cols = np.indices(hits.shape)
    tr, tc = rows >> _kernels.TILE_SHIFT, cols >> _kernels.TILE_SHIFT
    in_box = ((tiles[tr, tc, 2] <= cols) & (cols < tiles[tr, tc, 3])
              & (tiles[tr, tc, 4] <= rows) & (rows < tiles[tr, tc, 5]))
    assert in_box[hits].all()
    assert (~in_box & (near <= far)).any()
    assert np.isinf(near).any() and np.isfinite(near).any()  # tiles without blocks exist
    # Marching only the tiles' depth ranges never adds work and changes no depth.
    with monkeypatch.context() as m:
        m.setattr(rendering, "_start_depths", _full_depths)
        full = dsr.render(vol, cam, outputs=("depth", "hit_mask"))
    assert res.counters["blocks_skipped"] <= full.counters["blocks_skipped"]
    # The contract above, both ways: never more cells, and the tiles' transverse-cell ranges do
    # cut the march (the equality this replaced held while starts were only block-level).
    assert res.counters["cells_visited"] < full.counters["cells_visited"]
    np.testing.assert_array_equal(res.depth, full.depth)


def test_start_depths_skip_the_empty_blocks_in_front_of_a_small_surface(monkeypatch):
    monkeypatch.setattr(rendering, "OBJECT_ORDER", "never")  # the march's start depths
    # a small ball in the far corner of a big box: most of each ray's march is empty space
    # the tiles' depth range cuts away
    vol = dsr.voxelise(lambda x, y, z: np.minimum(
        (x - 20) ** 2 + (y - 20) ** 2 + (z - 20) ** 2 - 36.0,
        (x + 20) ** 2 + (y + 20) ** 2 + (z + 20) ** 2 - 36.0), 48)
    cam = dsr.Camera.fit(vol.bounds, 64, 64, direction=(1.0, -0.8, 0.3))
    res = dsr.render(vol, cam, outputs="depth")
    with pytest.MonkeyPatch.context() as m:
        m.setattr(rendering, "_start_depths", _full_depths)
        full = dsr.render(vol, cam, outputs="depth")
    np.testing.assert_array_equal(res.depth, full.depth)
    assert np.isfinite(res.depth).sum() > 40
    assert res.counters["blocks_skipped"] < 0.75 * full.counters["blocks_skipped"]


def _first_transverse_entry(cand, shape, o, d):
    # From the NumPy twin's sorted plane crossings (not the DDA): where the ray enters its first
    # transverse cell, per the occupancy bits of the 4³ blocks.
    from dsr import _reference

    for ta, _tb, (i, j, k), _a, _b in _reference._segments(shape, np.asarray(o), np.asarray(d), np.inf):
        if (int(cand[i >> 2, j >> 2, k >> 2]) >> ((i & 3) | ((j & 3) << 2) | ((k & 3) << 4))) & 1:
            return ta
    return None


@pytest.mark.parametrize("exact", [False, True])
def test_a_march_started_at_any_cut_before_the_first_transverse_cell_finds_the_same_hit(exact):
    # What the ray starts rest on (see dsr._kernels._cut): a march started at any parameter up to
    # the ray's first transverse cell walks the full march's cells from there on – same hit, same
    # cell, bit for bit, never more cells.  Rays through grid edges and corners (integer origins,
    # directions of small integers: plane crossings tie exactly) and random ones; starts at random
    # parameters and exactly on plane crossings (the ties of the cut).
    rng = np.random.default_rng(11)
    checked = 0
    for vol in (sphere_volume(22, radius=7.5), random_volume(3, shape=(13, 11, 12))):
        values = np.asfortranarray(vol.values)
        cand, box = rendering._volume_acceleration(vol, values, 0.0, rendering.BLOCK_SIZE)
        grid = _kernels.grid_tuple(values.shape, cand.shape, 2, box)
        flat, cflat = values.ravel(order="F"), cand.ravel(order="F")
        n = np.asarray(values.shape, np.float64)
        for r in range(400):
            if r % 2:
                o = rng.integers(-3, 3, 3).astype(np.float64) + (n - 1) * rng.integers(0, 2, 3)
                d = rng.choice([-2.0, -1.0, -0.5, 0.0, 0.5, 1.0, 2.0], 3)
            else:
                o = rng.uniform(-4.0, n + 3.0)
                d = rng.normal(size=3)
            if not d.any():
                continue
            # aim at the grid's centre half the time, so that most rays meet the surface
            if r % 4 < 2:
                d = (n - 1) / 2 + rng.integers(-2, 3, 3) - o if r % 4 == 1 else d
            full = _kernels.cast(flat, cflat, grid, *o, *d, 0.0, np.inf, 0.0, exact)
            ta = _first_transverse_entry(cand, values.shape, o, d)
            if ta is None:
                continue
            planes = [(p - o[a]) / d[a] for a in range(3) if d[a] != 0.0 for p in range(values.shape[a])]
            starts = [t for t in planes if 0.0 < t <= ta] + list(rng.uniform(0.0, ta, 3)) + [ta]
            for t0 in starts:
                got = _kernels.cast(flat, cflat, grid, *o, *d, t0, np.inf, 0.0, exact)
                assert got[:4] == full[:4], (o, d, t0)
                assert got[4] <= full[4]
                checked += 1
    assert checked > 1000
