"""The per-volume occupancy masks in one pass (``dsr._kernels.occupancy``, a new surface's
preparation) against their NumPy twin (``dsr._reference.occupancy_reference``) and against the
block min/max path (``block_minmax`` + ``block_masks`` + ``cell_box``), which renders of a
volume's later iso values take: the same bits and box on small and nasty volumes (NaN, ±inf,
float32 voxels next to a float64 iso, shapes of one cell and not a multiple of the block, every
block size), serial and parallel.  The last test runs the comparisons with ``NUMBA_DISABLE_JIT=1``.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from dsr import _kernels
from dsr._reference import occupancy_reference

ROOT = Path(__file__).resolve().parents[2]


def _volumes(seed: int, count: int, top: int = 11):
    """Random voxel arrays (F-ordered) with NaN and ±inf sprinkled in, and iso values at, between
    and beside their voxels."""
    rng = np.random.default_rng(seed)
    for trial in range(count):
        shape = tuple(int(x) for x in rng.integers(2, top, 3))
        dtype = np.float32 if trial % 2 else np.float64
        v = rng.normal(size=shape)
        if trial % 3 == 0:
            v[rng.random(shape) < 0.08] = np.nan
        if trial % 4 == 1:
            v[rng.random(shape) < 0.06] = np.inf
            v[rng.random(shape) < 0.06] = -np.inf
        if trial % 5 == 2:
            v = np.round(v * 2.0) / 2.0  # many voxels exactly at the iso values below
        v = np.asfortranarray(v.astype(dtype))
        finite = v[np.isfinite(v)]
        isos = [0.0, 0.5, -0.3]
        if finite.size:
            x = float(finite[0])
            # a voxel's own value, and float64 values just above and below it that round to it
            # in float32 (a float32 comparison would put the voxel on the wrong side)
            isos += [x, x + abs(x) * 2e-9 + 1e-30, x - abs(x) * 2e-9 - 1e-30]
        yield v, isos


def _old_path(values, block, iso):
    bmin, bmax = _kernels.block_minmax(values, block)
    masks = _kernels.block_masks(values, block, bmin, bmax, iso)
    return masks, _kernels.cell_box(masks, block)


def _same(a, b):
    (ma, ba), (mb, bb) = a, b
    assert ma.shape == mb.shape and np.array_equal(ma, mb)
    assert (ba is None) == (bb is None) and (ba is None or np.array_equal(ba, bb))


def _check(seed: int, count: int, top: int = 11) -> int:
    n = 0
    for values, isos in _volumes(seed, count, top):
        for block in (1, 2, 4):
            for iso in isos:
                ref = occupancy_reference(values, iso, block)
                for parallel in (False, True):
                    got = _kernels.occupancy(values, block, iso, parallel=parallel)
                    assert got[0].dtype == np.int64 and got[0].flags.f_contiguous
                    _same(got, ref)
                _same(_old_path(values, block, iso), ref)
                n += int(ref[1] is not None)
    return n


def test_occupancy_matches_its_twin_and_the_block_range_path():
    assert _check(0, 60) > 100  # most cases have transverse cells


def test_occupancy_edge_cases():
    one = np.asfortranarray(np.array([[[-1.0, 1.0], [1.0, 1.0]], [[1.0, 1.0], [1.0, 1.0]]]))
    masks, box = _kernels.occupancy(one, 4, 0.0)
    assert masks.shape == (1, 1, 1) and masks[0, 0, 0] == 1 and list(box) == [0, 0, 0, 1, 1, 1]
    assert _kernels.occupancy(one, 4, 5.0)[1] is None  # nothing above
    assert _kernels.occupancy(one, 4, -5.0)[1] is None  # nothing at or below
    assert _kernels.occupancy(np.full((2, 2, 2), np.nan, order="F"), 2, 0.0)[1] is None
    with_nan = one.copy(order="F")
    with_nan[1, 1, 1] = np.nan  # a NaN voxel: never transverse
    assert _kernels.occupancy(with_nan, 4, 0.0)[1] is None
    # a long thin volume: rows of cells longer than a 64-bit word, the last cell of a row set
    v = np.ones((131, 2, 3), order="F")
    v[130, 0, 0] = -1.0
    v[0, 1, 2] = -1.0
    masks, box = _kernels.occupancy(v, 4, 0.0)
    _same((masks, box), occupancy_reference(v, 0.0, 4))
    assert list(box) == [0, 0, 0, 130, 1, 2]
    with pytest.raises(ValueError):
        _kernels.occupancy(one, 3, 0.0)
    with pytest.raises(ValueError):
        _kernels.occupancy(np.ones((1, 3, 3)), 4, 0.0)


def test_occupancy_runs_without_jit():
    code = ("import sys; sys.path.insert(0, 'tests/dsr'); import test_dsr_occupancy as t; "
            "print('ok', t._check(1, 12, 7)); t.test_occupancy_edge_cases()")
    env = dict(os.environ, NUMBA_DISABLE_JIT="1", PYTHONPATH=str(ROOT))
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT,
                         env=env, timeout=600)
    assert out.returncode == 0, out.stdout[-3000:] + out.stderr[-3000:]
    assert out.stdout.startswith("ok ") and int(out.stdout.split()[1]) > 0
