"""Object order's binning (``dsr._splat_kernels.splat_cells``: its cells listed, their rectangles
in one vectorised pass, then kept and binned) against its one-cell-at-a-time twin
(``dsr._binning_reference``): the same cells in the same order, the same rectangles, depths and
tile lists – on tori and random volumes, float32 and float64, perspective and parallel views from
several sides, bands of rows – and the same refusal when the eye is inside the grid.  The last
test runs the comparisons with ``NUMBA_DISABLE_JIT=1``.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np

import dsr
from dsr import _kernels, _splat_kernels
from dsr._binning_reference import splat_cells_reference

from dsr_testing import random_volume

ROOT = Path(__file__).resolve().parents[2]


def _torus(n, dtype=np.float32):
    return dsr.voxelise(lambda x, y, z: (x * x + y * y + z * z + 144.0 - 25.0) ** 2
                        - 4.0 * 144.0 * (x * x + y * y), n, dtype=dtype)


def _cam(camera):
    eye, forward, half_right, half_up = camera.image_plane()
    return np.concatenate([eye, forward, half_right, half_up,
                           [1.0 if camera.parallel_projection else 0.0]]).astype(np.float64)


def _same(masks, volume, cam, H, W, row0, row1) -> int:
    # the cells binned, -1 when both refuse the view
    args = (np.asarray(volume.origin, np.float64), np.asarray(volume.spacing, np.float64), cam, H, W, row0, row1,
            _splat_kernels.SPLAT_TILE_SHIFT)
    got = _splat_kernels.splat_cells(masks.ravel(order="F"), *masks.shape, 2, *args)
    ref = splat_cells_reference(masks, 4, *args)
    assert bool(got[0]) == ref[0]
    if not ref[0]:
        return -1
    for g, r in zip(got[1:], ref[1:]):
        assert g.dtype == r.dtype and g.shape == r.shape and np.array_equal(g, r)
    return ref[1].shape[0]


def _check(sizes=(14, 21), views=4) -> int:
    """Every case of the module against the twin; the number of cells binned in all."""
    volumes = [_torus(n) for n in sizes] + [_torus(sizes[0] + 3, np.float64),
                                            random_volume(5, shape=(9, 7, 11)),
                                            random_volume(6, shape=(5, 12, 6), dtype=np.float32)]
    directions = [(1.0, -1.4, 0.9), (-0.3, 0.2, -1.0), (0.0, 0.3, 1.0), (-1.0, 0.5, 0.0)][:views]
    binned = 0
    for volume in volumes:
        masks, box = _kernels.occupancy(volume.values, 4, 0.0)
        assert box is not None
        bounds = dsr.transverse_bounds(volume, 0.0)
        for direction in directions:
            for parallel in (False, True):
                camera = dsr.Camera.fit(bounds, 37, 29, direction=direction, parallel_projection=parallel)
                for row0, row1 in ((0, 29), (5, 17)):
                    cells = _same(masks, volume, _cam(camera), 29, 37, row0, row1)
                    assert cells > 0
                    binned += cells
        # the eye inside the grid: some cell is behind it
        centre = np.mean(volume.bounds, axis=1)
        inside = dsr.Camera(position=tuple(map(float, centre)), focal_point=tuple(map(float, centre + 1.0)),
                            width=16, height=12)
        assert _same(masks, volume, _cam(inside), 12, 16, 0, 12) == -1
    return binned


def test_binning_matches_its_twin():
    assert _check() > 1000


def test_binning_runs_without_jit():
    code = ("import sys; sys.path.insert(0, 'tests/dsr'); import test_dsr_binning as t; "
            "print('ok', t._check(sizes=(10,), views=2))")
    env = dict(os.environ, NUMBA_DISABLE_JIT="1", PYTHONPATH=str(ROOT))
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT,
                         env=env, timeout=600)
    assert out.returncode == 0, out.stdout[-3000:] + out.stderr[-3000:]
    assert out.stdout.startswith("ok ") and int(out.stdout.split()[1]) > 0
