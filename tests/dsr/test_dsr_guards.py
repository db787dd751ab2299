"""NaN / inf guards, with the numba flags that ship (dsr/_numba_config.py)."""

import numpy as np
import pytest

import dsr
from dsr import _numba_config
from dsr_testing import assert_matches_reference, random_volume, sphere_volume


def test_shipped_flags_keep_ieee_semantics():
    assert _numba_config.JIT["fastmath"] is False
    assert _numba_config.JIT["cache"] is True


@pytest.mark.parametrize("method", ["linear", "exact"])
def test_nan_voxels_make_cells_non_transverse(method):
    vol = random_volume(12, shape=(7, 6, 6))
    values = vol.values.copy()
    values[2:4, 1:5, 2] = np.nan
    values[5, 5, 5] = np.nan
    holey = dsr.Volume(values, vol.origin, vol.spacing)
    cam = dsr.auto_camera(holey, 0.0, 12, 12, direction=(0.3, -1.0, 0.4))
    res = assert_matches_reference(holey, cam, method=method)
    full = dsr.render(vol, cam, method=method)
    assert res.counters["hits"] != full.counters["hits"] or not np.array_equal(res.depth, full.depth,
                                                                              equal_nan=True)


def test_all_nan_volume_renders_background():
    vol = dsr.Volume(np.full((5, 5, 5), np.nan))
    cam = dsr.Camera.fit(vol.bounds, 8, 8)
    res = dsr.render(vol, cam)
    assert not res.hit_mask.any() and res.counters["cells_visited"] == 0


@pytest.mark.parametrize("method", ["linear", "exact"])
def test_infinite_voxels(method):
    vol = random_volume(13, shape=(6, 6, 6))
    values = vol.values.copy()
    values[1, 1, 1] = np.inf
    values[4, 2, 3] = -np.inf
    inf_vol = dsr.Volume(values, vol.origin, vol.spacing)
    cam = dsr.auto_camera(inf_vol, 0.0, 12, 12)
    res = assert_matches_reference(inf_vol, cam, method=method)
    finite = np.isfinite(res.depth)
    assert np.isfinite(res.normals[finite]).all()  # NaN gradients fall back, never leak out


def test_nan_gradient_falls_back_to_facing_the_viewer():
    # A NaN voxel just outside the surface's cells poisons the central differences of their
    # voxels (not the transverse test): those hits get the documented fallback normal.
    vol = sphere_volume(20, radius=15.0, dtype=np.float64)
    values = vol.values.copy()
    ktop = np.flatnonzero(dsr.transverse_cells(vol).any(axis=(0, 1)))[-1]
    values[:, :, ktop + 2] = np.nan  # above the top cells' voxels, inside their gradient stencil
    vol2 = dsr.Volume(values, vol.origin, vol.spacing)
    eye = (0.0, 0.0, 60.0)
    cam = dsr.Camera(position=eye, focal_point=(0, 0, 0), view_up=(0, 1, 0),
                     parallel_projection=True, parallel_scale=20.0, width=16, height=16)
    res = dsr.render(vol2, cam)
    assert res.hit_mask.any()
    assert np.isfinite(res.normals[res.hit_mask]).all()
    fallback = np.all(res.normals == np.float32([0, 0, 1]), axis=-1)  # -(0, 0, -1)
    assert fallback.any()
    assert_matches_reference(vol2, cam)
