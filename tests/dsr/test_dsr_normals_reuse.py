"""The per-hit normal with a cell's differences reused (``dsr._kernels.normal_cached``, issue 15
part 1) has :func:`dsr._kernels.normal_at`'s bits, whatever the order of the hits and the state of
its cache, and agrees with the NumPy twin (``dsr._reference.normals_reference``).

Object order's ``splat_image`` calls it per hit; the march's ``render_image`` keeps
``normal_at`` (the cache measured slower there: docs/performance.md), so a march render and an
object-order render of the same view hold the cache to ``normal_at`` picture by picture – here on
hits in face cells, with NaN and infinite voxels, in float32 and float64 (and in every test of
``tests/dsr/test_dsr_splat.py``).  The kernel-level tests also run with ``NUMBA_DISABLE_JIT=1``
(the last test).
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import numba
import numpy as np
import pytest

import dsr
from dsr import _kernels, rendering
from dsr._reference import normals_reference, render_reference

ROOT = Path(__file__).resolve().parents[2]
SPACING = (0.5, 0.7, 1.1)


def _volume(dtype, nasty, shape=(11, 10, 12), seed=0):
    rng = np.random.default_rng(seed)
    values = rng.normal(size=shape)
    if nasty:
        values[3, 4, 5] = np.nan
        values[6, 2, 7] = np.inf
        values[7, 6, 3] = -np.inf
        values[5, 5, 5] = 1e30
        values[4, 6, 6] = -0.0
        values[2, 3, 8] = 1e-30
    return np.asfortranarray(values.astype(dtype))


def _hit_sequence(shape, n, seed):
    """Hits (cells, cell-local points) in the order a kernel meets them, with the nasty cases:
    runs of hits in one cell, cells of one hit, cells on every grid face, cells whose cache slot
    collides (indices differing by 4), returns to an evicted cell, local points on the cell's
    faces and corners."""
    rng = np.random.default_rng(seed)
    hi = np.array(shape) - 2  # the last cell's index per axis
    cells, local = [], []

    def add(c, count):
        for _ in range(count):
            p = rng.random(3)
            p[rng.random(3) < 0.2] = rng.integers(0, 2)  # on a face or a corner
            cells.append(c)
            local.append(p)

    while len(cells) < n:
        kind = rng.integers(0, 5)
        c = rng.integers(0, hi + 1)
        if kind == 0:
            add(c, int(rng.integers(2, 12)))  # a run in one cell
        elif kind == 1:
            add(c, 1)  # a cell of one hit
        elif kind == 2:
            face = c.copy()
            axis = rng.integers(0, 3)
            face[axis] = (0, 1, hi[axis] - 1, hi[axis])[rng.integers(0, 4)]
            add(face, int(rng.integers(1, 4)))
        elif kind == 3:
            a = np.clip(c, 1, np.maximum(hi - 5, 1))
            b = a + 4  # the same slot (low two bits of each index) when it is inside the grid
            b = np.minimum(b, hi)
            add(a, 2)
            add(b, 2)
            add(a, 2)  # back to the evicted cell
        else:
            if cells:
                add(np.array(cells[int(rng.integers(0, len(cells)))]), 2)  # an earlier cell again
    return np.array(cells[:n], dtype=np.int64), np.array(local[:n])


def _per_hit(values, cells, local):
    flat = values.ravel(order="F")
    return np.array([_kernels.normal_at(values, flat, int(i), int(j), int(k), float(u), float(v),
                                        float(w), *SPACING)
                     for (i, j, k), (u, v, w) in zip(cells, local)])


def _assert_same(got, want, dtype):
    if numba.config.DISABLE_JIT and dtype == np.float32:
        # Plain Python: normal_at's float weight times a float32 difference stays float32 under
        # NumPy's promotion (compiled, both kernels widen it to float64 – the bits above).
        assert (np.isfinite(got) == np.isfinite(want)).all()
        np.testing.assert_allclose(got, want, rtol=1e-5, atol=1e-5 * np.nanmax(np.abs(want[np.isfinite(want)])))
    else:
        assert got.tobytes() == want.tobytes()


def _cached(values, cells, local, dc=None, dkey=None):
    flat = values.ravel(order="F")
    dc = np.full((_kernels.NSLOTS, _kernels.NDIFF), 7.0) if dc is None else dc
    dkey = np.full(_kernels.NSLOTS, -1, dtype=np.int64) if dkey is None else dkey
    out, computed = [], []
    for (i, j, k), (u, v, w) in zip(cells, local):
        gx, gy, gz, miss = _kernels.normal_cached(values, flat, dc, dkey, int(i), int(j), int(k),
                                                  float(u), float(v), float(w), *SPACING)
        out.append((gx, gy, gz))
        computed.append(miss)
    return np.array(out), np.array(computed)


def _expected_misses(shape, cells):
    # The cache's contract: an interior cell's differences are read from the volume on its
    # first hit and when its slot last held another cell; a face cell's every time.
    nx, ny, nz = shape
    keys = {}
    want = []
    for i, j, k in cells.tolist():
        if not (1 <= i < nx - 2 and 1 <= j < ny - 2 and 1 <= k < nz - 2):
            want.append(1)
            continue
        slot = (i & 3) | ((j & 3) << 2) | ((k & 3) << 4)
        key = i + nx * j + nx * ny * k
        want.append(0 if keys.get(slot) == key else 1)
        keys[slot] = key
    return np.array(want)


@pytest.mark.parametrize("dtype", [np.float64, np.float32])
@pytest.mark.parametrize("nasty", [False, True], ids=["finite", "nan_inf"])
def test_cached_normal_is_normal_ats_bits_in_any_order(dtype, nasty):
    values = _volume(dtype, nasty)
    cells, local = _hit_sequence(values.shape, 400, seed=int(nasty) + 2 * (dtype == np.float32))
    got, computed = _cached(values, cells, local)
    want = _per_hit(values, cells, local)
    _assert_same(got, want, dtype)
    assert computed.tolist() == _expected_misses(values.shape, cells).tolist()
    # the sequence exercises what it claims: reuse, misses, face cells, non-finite normals
    assert 0 < computed.sum() < len(cells)
    assert not np.isfinite(got).all() if nasty else np.isfinite(got).all()


def test_every_hit_in_one_cell_reads_its_voxels_once():
    values = _volume(np.float64, False)
    rng = np.random.default_rng(5)
    cells = np.tile([[4, 3, 5]], (64, 1))
    local = rng.random((64, 3))
    local[:8] = [[0, 0, 0], [1, 1, 1], [1, 0, 0], [0, 1, 0], [0, 0, 1], [0.5, 0.5, 0.5], [1, 1, 0], [0, 1, 1]]
    got, computed = _cached(values, cells, local)
    assert computed.tolist() == [1] + [0] * 63
    assert got.tobytes() == _per_hit(values, cells, local).tobytes()


def test_a_stale_cache_slot_is_never_trusted():
    # The cache's rows hold another volume's differences under this volume's keys only if a
    # caller reuses them across volumes – the kernels allocate them per tile row and volume; a
    # slot holding another cell (or garbage under key -1) must be recomputed.
    values = _volume(np.float64, False)
    cells = np.array([[4, 3, 5], [4 + 4, 3, 5], [4, 3, 5]])
    local = np.full((3, 3), 0.25)
    dc = np.full((_kernels.NSLOTS, _kernels.NDIFF), np.nan)
    got, computed = _cached(values, cells, local, dc=dc)
    assert computed.tolist() == [1, 1, 1]
    assert got.tobytes() == _per_hit(values, cells, local).tobytes()
    assert np.isfinite(got).all()


@pytest.mark.parametrize("dtype", [np.float64, np.float32])
def test_cached_normal_matches_the_numpy_twin(dtype):
    values = _volume(dtype, False, shape=(9, 12, 10), seed=4)
    cells, local = _hit_sequence(values.shape, 300, seed=7)
    got, _ = _cached(values, cells, local)
    want = normals_reference(values, SPACING, cells, local)
    # float32 volumes: the kernel's differences are rounded to float32, the twin's are exact
    rtol = 1e-12 if dtype == np.float64 else 1e-6
    scale = np.abs(want).max()
    np.testing.assert_allclose(got, want, rtol=rtol, atol=rtol * scale)


def test_non_finite_normals_are_where_the_twin_has_them():
    values = _volume(np.float64, True)
    cells, local = _hit_sequence(values.shape, 400, seed=11)
    local = np.clip(local, 0.01, 0.99)  # no zero weights: 0 * inf is NaN in one, not the other
    got, _ = _cached(values, cells, local)
    want = normals_reference(values, SPACING, cells, local)
    assert (np.isfinite(got) == np.isfinite(want)).all()
    ok = np.isfinite(want)
    assert (~ok).any() and ok.any()
    np.testing.assert_allclose(got[ok], want[ok], rtol=1e-9, atol=1e-9 * np.abs(want[ok]).max())


def test_a_one_cell_grid_has_only_face_cells():
    values = np.asfortranarray(np.arange(8.0).reshape(2, 2, 2) - 3.5)
    cells = np.zeros((5, 3), dtype=np.int64)
    local = np.random.default_rng(2).random((5, 3))
    got, computed = _cached(values, cells, local)
    assert computed.tolist() == [1] * 5
    assert got.tobytes() == _per_hit(values, cells, local).tobytes()
    np.testing.assert_allclose(got, normals_reference(values, SPACING, cells, local), rtol=1e-12)


# ------------------------------------------------------------------------------------------------
# Whole renders: object order (normal_cached) against the march (normal_at) and the twin
# ------------------------------------------------------------------------------------------------
def _cut_sphere(n, dtype):
    # A sphere larger than the grid: its surface meets every face, so hits fall in face cells
    # (normal_at's general loop) beside interior ones, many hits per cell at this image size.
    vol = dsr.voxelise(lambda x, y, z: x * x + y * y + z * z - 1.2, n,
                       ((-1.0, 1.0), (-1.0, 1.0), (-1.0, 1.0)), dtype=dtype)
    return vol


@pytest.mark.parametrize("dtype", [np.float64, np.float32])
@pytest.mark.parametrize("nasty", [False, True], ids=["finite", "nan_inf"])
def test_renders_by_both_kernels_agree_with_each_other_and_the_twin(monkeypatch, dtype, nasty):
    vol = _cut_sphere(9, dtype)
    if nasty:
        values = np.array(vol.values)
        values[4, 4, 1] = np.nan  # beside the surface: NaN normals (facing the viewer)
        values[2, 6, 7] = np.inf
        vol = dsr.Volume(values.astype(dtype), vol.origin, vol.spacing)
    cam = dsr.Camera.fit(vol.bounds, 64, 48, direction=(0.4, -0.7, 1.0))
    out = {}
    for mode in ("never", "always"):
        monkeypatch.setattr(rendering, "OBJECT_ORDER", mode)
        out[mode] = dsr.render(vol, cam, outputs=("rgba", "depth", "normals", "hit_mask"))
    march, splat = out["never"], out["always"]
    assert march.counters["object_order"] == 0 and splat.counters["object_order"] == 1
    for name in ("rgba", "depth", "normals", "hit_mask"):
        assert getattr(march, name).tobytes() == getattr(splat, name).tobytes(), name
    hit = march.hit_mask
    assert hit.sum() > 500  # ~ 10+ hits per cell hit
    # Hits in face cells and interior cells alike: recompute each hit's normal with the twin
    # from the render's own ray, at the depth the kernel found (float32 depth: a close check).
    ref = render_reference(vol, cam)
    assert (ref["hit_mask"] == hit).mean() > 0.99
    both = hit & ref["hit_mask"]
    finite = both & np.isfinite(ref["normals"]).all(axis=-1)
    np.testing.assert_allclose(march.normals[finite], ref["normals"][finite], atol=2e-3)


def test_kernel_tests_run_without_jit():
    # The kernel-level tests above with numba's JIT off: the helpers stay valid plain Python.
    env = dict(os.environ, NUMBA_DISABLE_JIT="1", PYTHONPATH=str(ROOT))
    out = subprocess.run(
        [sys.executable, "-m", "pytest", "-q", "-x", "-W", "ignore::RuntimeWarning",
         "-k", "not renders and not without_jit", str(Path(__file__).relative_to(ROOT))],
        capture_output=True, text=True, cwd=ROOT, env=env, timeout=600)
    assert out.returncode == 0, out.stdout[-3000:] + out.stderr[-3000:]
    assert re.search(r"\b10 passed", out.stdout) and "skipped" not in out.stdout
