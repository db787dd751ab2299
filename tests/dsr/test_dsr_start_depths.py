"""The start-depth buffer (``dsr._kernels.start_depths``) against its NumPy twin
(``dsr._reference.start_depths_reference``), on small and nasty views; also run with
``NUMBA_DISABLE_JIT=1`` (``tests/dsr/test_dsr_package.py``)."""

from __future__ import annotations

import numpy as np
import pytest

import dsr
from dsr import _kernels, _reference, rendering

from dsr_testing import random_volume, sphere_volume


def _camv(cam):
    eye, forward, half_right, half_up = cam.image_plane()
    return np.concatenate([eye, forward, half_right, half_up,
                           [1.0 if cam.parallel_projection else 0.0]])


def _views(vol):
    (x0, x1), (y0, y1), (z0, z1) = vol.bounds
    centre = ((x0 + x1) / 2, (y0 + y1) / 2, (z0 + z1) / 2)
    yield dsr.Camera.fit(vol.bounds, 23, 17, direction=(1.0, -1.4, 0.9))
    yield dsr.Camera.fit(vol.bounds, 19, 21, direction=(0.0, 0.0, -1.0), view_up=(0, 1, 0),
                         parallel_projection=True)
    # blocks leave the frame on every side
    yield dsr.Camera.fit(vol.bounds, 16, 16, direction=(-1.0, 0.3, 1.6), margin=0.4)
    # axis-aligned view: block faces edge-on, rectangle edges on pixel boundaries
    yield dsr.Camera.fit(vol.bounds, 12, 12, direction=(1.0, 0.0, 0.0), view_up=(0, 0, 1))
    # eye inside the volume: block corners behind the eye, nothing can be bounded
    yield dsr.Camera(position=centre, focal_point=(x1, y1, z1), width=15, height=13, view_angle=80.0)


def _kernel(vol, cand, box, cam, shift):
    H, W = cam.height, cam.width
    t = 1 << shift
    tiles = np.empty(((H + t - 1) // t, (W + t - 1) // t, 2))
    ok = _kernels.start_depths(cand, rendering.BLOCK_SIZE.bit_length() - 1, box,
                               np.asarray(vol.origin, np.float64),
                               np.asarray(vol.spacing, np.float64), _camv(cam), H, W, tiles,
                               shift)
    return ok, tiles


@pytest.mark.parametrize("seed", range(3))
@pytest.mark.parametrize("shift", [0, 1, 3])
def test_start_depths_match_their_numpy_twin(seed, shift):
    vols = [random_volume(seed, shape=(9, 8, 10)), sphere_volume(14, radius=4.0 + seed)]
    bounded = covered = uncovered = 0
    for vol in vols:
        values = np.asfortranarray(vol.values)
        cand, box = rendering._volume_acceleration(vol, values, 0.0, rendering.BLOCK_SIZE)
        if box is None:
            continue
        for cam in _views(vol):
            ok, tiles = _kernel(vol, cand, box, cam, shift)
            ok_ref, ref = _reference.start_depths_reference(
                cand, rendering.BLOCK_SIZE, box, vol.origin, vol.spacing, _camv(cam),
                cam.height, cam.width, shift)
            assert ok == ok_ref
            np.testing.assert_array_equal(tiles, ref)
            bounded += ok
            covered += np.isfinite(tiles[..., 0]).sum() if ok else 0
            uncovered += np.isposinf(tiles[..., 0]).sum() if ok else 0
    # the views exercise both outcomes and both kinds of tile
    assert 0 < bounded < 2 * 5 and covered > 0 and uncovered > 0


def test_start_depths_of_a_volume_without_occupied_blocks_cover_nothing():
    vol = sphere_volume(12, radius=3.0)
    cand = np.zeros((3, 3, 3), dtype=np.int64, order="F")
    cam = dsr.Camera.fit(vol.bounds, 9, 7)
    box = np.array([0, 0, 0, 11, 11, 11], dtype=np.int64)
    ok, tiles = _kernel(vol, cand, box, cam, 0)
    ok_ref, ref = _reference.start_depths_reference(cand, rendering.BLOCK_SIZE, box, vol.origin,
                                                    vol.spacing, _camv(cam), 7, 9, 0)
    assert ok and ok_ref
    assert np.isposinf(tiles[..., 0]).all() and np.isneginf(tiles[..., 1]).all()
    np.testing.assert_array_equal(tiles, ref)


def test_the_eye_inside_gives_up_everywhere():
    vol = sphere_volume(20, radius=8.0)
    cand, box = rendering._volume_acceleration(vol, np.asfortranarray(vol.values), 0.0,
                                               rendering.BLOCK_SIZE)
    cam = dsr.Camera(position=(0.0, 0.0, 0.0), focal_point=(1.0, 0.0, 0.0), width=8, height=6)
    ok, tiles = _kernel(vol, cand, box, cam, 0)
    assert not ok
    assert np.isneginf(tiles[..., 0]).all() and np.isposinf(tiles[..., 1]).all()


# ------------------------------------------------------------------------------------------------
# cell_depths: the same per-tile buffer from the transverse cells (what the renderer uses)
# ------------------------------------------------------------------------------------------------
def _cells_kernel(vol, cand, cam, shift, columns=2):
    H, W = cam.height, cam.width
    t = 1 << shift
    tiles = np.empty(((H + t - 1) // t, (W + t - 1) // t, columns))
    ok = _kernels.cell_depths(cand, rendering.BLOCK_SIZE.bit_length() - 1,
                              np.asarray(vol.origin, np.float64), np.asarray(vol.spacing, np.float64),
                              _camv(cam), H, W, tiles, shift)
    return ok, tiles


@pytest.mark.parametrize("seed", range(3))
@pytest.mark.parametrize("shift", [0, 1, 3])
def test_cell_depths_match_their_numpy_twin(seed, shift):
    vols = [random_volume(seed, shape=(9, 8, 10)), sphere_volume(14, radius=4.0 + seed)]
    bounded = covered = uncovered = 0
    for vol in vols:
        cand, box = rendering._volume_acceleration(vol, np.asfortranarray(vol.values), 0.0,
                                                   rendering.BLOCK_SIZE)
        if box is None:
            continue
        for cam in _views(vol):
            ok, tiles = _cells_kernel(vol, cand, cam, shift)
            ok_ref, ref = _reference.cell_depths_reference(cand, rendering.BLOCK_SIZE, vol.origin,
                                                           vol.spacing, _camv(cam), cam.height,
                                                           cam.width, shift)
            assert ok == ok_ref
            np.testing.assert_array_equal(tiles, ref)
            # with the pixel boxes (what the renderer asks for): the same depths, and the boxes
            ok6, tiles6 = _cells_kernel(vol, cand, cam, shift, columns=6)
            ok6_ref, ref6 = _reference.cell_depths_reference(cand, rendering.BLOCK_SIZE, vol.origin,
                                                             vol.spacing, _camv(cam), cam.height,
                                                             cam.width, shift, boxes=True)
            assert ok6 == ok6_ref == ok
            np.testing.assert_array_equal(tiles6, ref6)
            np.testing.assert_array_equal(tiles6[..., :2], tiles)
            bounded += ok
            covered += np.isfinite(tiles[..., 0]).sum() if ok else 0
            uncovered += np.isposinf(tiles[..., 0]).sum() if ok else 0
    assert 0 < bounded < 2 * 5 and covered > 0 and uncovered > 0


@pytest.mark.parametrize("parallel", [False, True])
def test_every_point_of_a_transverse_cell_projects_into_its_tiles_depth_range(parallel):
    # The property the ray starts rest on, checked on the geometry itself: a point of a
    # transverse cell seen through pixel (r, c) has a depth inside the range of that pixel's tile
    # – corners, edges and random interior points of every cell, anisotropic spacing.
    vol = dsr.voxelise(lambda x, y, z: x * x / 4.0 + y * y + z * z - 9.0, (11, 9, 13),
                       ((-7.0, 7.0), (-4.0, 4.0), (-4.0, 4.0)))
    cand, box = rendering._volume_acceleration(vol, np.asfortranarray(vol.values), 0.0,
                                               rendering.BLOCK_SIZE)
    rng = np.random.default_rng(5)
    for direction in ((1.0, -1.4, 0.9), (0.0, 0.0, -1.0), (-0.3, 1.0, 0.2)):
        cam = dsr.Camera.fit(vol.bounds, 37, 29, direction=direction, parallel_projection=parallel,
                             view_up=(0, 1, 0) if direction[2] == -1.0 else (0, 0, 1))
        for shift in (0, 3):
            ok, tiles = _cells_kernel(vol, cand, cam, shift)
            assert ok
            i, j, k = np.nonzero(_unpacked(cand, vol.shape))
            local = np.concatenate([np.stack(np.meshgrid(*[[0.0, 0.5, 1.0]] * 3), -1).reshape(-1, 3),
                                    rng.random((20, 3))])
            pts = (np.stack([i, j, k], -1)[:, None, :] + local[None]).reshape(-1, 3)
            world = np.asarray(vol.origin) + pts * np.asarray(vol.spacing)
            eye, fwd, hr, hu = cam.image_plane()
            rel = world - eye
            z = rel @ fwd
            x = (rel @ hr) / (hr @ hr)
            y = (rel @ hu) / (hu @ hu)
            if not parallel:
                x, y = x / z, y / z
            col = np.floor(0.5 * cam.width * (x + 1.0)).astype(int)
            row = np.floor(0.5 * cam.height * (1.0 - y)).astype(int)
            inside = (col >= 0) & (col < cam.width) & (row >= 0) & (row < cam.height)
            assert inside.sum() > 100
            t = tiles[row[inside] >> shift, col[inside] >> shift]
            # a corner's depth is the bound itself, computed by another formula here: an ulp's
            # slack (the renderer keeps half a cell)
            ulp = 1e-12 * np.abs(z[inside]).max()
            assert (t[:, 0] <= z[inside] + ulp).all() and (z[inside] <= t[:, 1] + ulp).all()
            assert np.isfinite(t).all()  # bounded: not vacuous


def _unpacked(cand, shape):
    cells = np.zeros(tuple(n - 1 for n in shape), dtype=bool)
    B = rendering.BLOCK_SIZE
    for a, b, c in zip(*np.nonzero(cand)):
        m = int(cand[a, b, c])
        for bit in range(B ** 3):
            if (m >> bit) & 1:
                cells[a * B + (bit % B), b * B + (bit // B) % B, c * B + bit // (B * B)] = True
    return cells


def test_cell_depths_of_a_volume_without_transverse_cells_cover_nothing_and_the_eye_inside_gives_up():
    vol = sphere_volume(12, radius=3.0)
    cam = dsr.Camera.fit(vol.bounds, 9, 7)
    ok, tiles = _cells_kernel(vol, np.zeros((3, 3, 3), dtype=np.int64, order="F"), cam, 0)
    assert ok and np.isposinf(tiles[..., 0]).all() and np.isneginf(tiles[..., 1]).all()
    vol = sphere_volume(20, radius=8.0)
    cand, _box = rendering._volume_acceleration(vol, np.asfortranarray(vol.values), 0.0,
                                                rendering.BLOCK_SIZE)
    cam = dsr.Camera(position=(0.0, 0.0, 0.0), focal_point=(1.0, 0.0, 0.0), width=8, height=6)
    ok, tiles = _cells_kernel(vol, cand, cam, 0)
    assert not ok and np.isneginf(tiles[..., 0]).all() and np.isposinf(tiles[..., 1]).all()
    ok_ref, _ref = _reference.cell_depths_reference(cand, rendering.BLOCK_SIZE, vol.origin, vol.spacing,
                                                    _camv(cam), 6, 8, 0)
    assert not ok_ref
