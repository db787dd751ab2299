"""Shared helpers of the dsr tests (not a test module)."""

from __future__ import annotations

import numpy as np

import dsr
from dsr import _kernels
from dsr._reference import render_reference
from dsr.rendering import _acceleration


_ACCEL: dict = {}


def kernel_cast(values, o, d, iso, exact=False, block=4, cand=None, box=None, tlimit=np.inf):
    """The kernel's ray march for one index-space ray: ``(t, cells_visited)``.

    ``cand`` (per-block int64 occupancy masks) and ``box`` default to what ``dsr.render``
    computes; pass them to force the blocks."""
    values = np.asfortranarray(values)
    if cand is None:
        key = (values.tobytes(), values.shape, iso, block)
        if key not in _ACCEL:
            _ACCEL.clear()
            _ACCEL[key] = _acceleration(values, iso, block)
        cand, box = _ACCEL[key]
        if box is None:
            return np.inf, 0
    cand = np.asfortranarray(cand, dtype=np.int64)
    grid = _kernels.grid_tuple(values.shape, cand.shape, block.bit_length() - 1, box)
    t, *_cell, cells, trans, blocks = _kernels.cast(
        values.ravel(order="F"), cand.ravel(order="F"), grid,
        *map(float, o), *map(float, d), 0.0, tlimit, iso, exact)
    return t, cells


def random_volume(seed: int, shape=(6, 5, 7), dtype=np.float64, origin=(-1.0, 0.5, 2.0),
                  spacing=(0.5, 0.7, 1.1)) -> dsr.Volume:
    """A rough random field: many transverse cells, many double crossings."""
    rng = np.random.default_rng(seed)
    return dsr.Volume(rng.normal(size=shape).astype(dtype), origin=origin, spacing=spacing)


def sphere_volume(n: int = 60, radius: float = 20.0, dtype=np.float32) -> dsr.Volume:
    """Signed distance to a sphere at the origin, over the default domain."""
    return dsr.voxelise(lambda x, y, z: np.sqrt(x * x + y * y + z * z) - radius, n, dtype=dtype)


def assert_matches_reference(volume, camera, scene=None, *, iso=0.0, method="linear",
                             rgba_tol=1, depth_tol=1e-5, cell_mask=None):
    """Kernel and NumPy reference agree on every output; returns the kernel's result."""
    got = dsr.render(volume, camera, scene, iso=iso, method=method, cell_mask=cell_mask)
    ref = render_reference(volume, camera, scene, iso=iso, method=method, cell_mask=cell_mask)
    np.testing.assert_array_equal(got.hit_mask, ref["hit_mask"])
    np.testing.assert_array_equal(np.isnan(got.depth), ~ref["hit_mask"])
    scale = max(1.0, float(np.nanmax(np.abs(ref["depth"]), initial=1.0)))
    np.testing.assert_allclose(got.depth, ref["depth"], rtol=0, atol=depth_tol * scale)
    np.testing.assert_allclose(got.normals, ref["normals"], rtol=0, atol=1e-5)
    diff = np.abs(got.rgba.astype(int) - ref["rgba"].astype(int))
    assert diff.max() <= rgba_tol, f"rgba differs by up to {diff.max()}"
    assert got.counters["hits"] == int(ref["hit_mask"].sum())
    return got
