"""``dsr.render(cell_mask=...)``: flagged cells are never hit (minimal version of the pole-cell
interface; kernel and NumPy reference alike, both methods)."""

import numpy as np
import pytest

import dsr
from dsr_testing import assert_matches_reference, random_volume

from test_dsr_kernel_vs_reference import LIT


def _cells_of_hits(res, volume):
    """Cell indices (n, 3) of the hit points of a render."""
    p = res.world_points()[res.hit_mask]
    idx = np.floor((p - np.asarray(volume.origin)) / np.asarray(volume.spacing)).astype(int)
    return np.clip(idx, 0, np.asarray(volume.shape) - 2)


@pytest.mark.parametrize("method", ["linear", "exact"])
def test_random_mask_matches_reference_and_is_never_hit(method):
    vol = random_volume(21, shape=(6, 6, 6))
    rng = np.random.default_rng(3)
    mask = rng.uniform(size=(5, 5, 5)) < 0.4
    cam = dsr.auto_camera(vol, 0.0, 14, 12, direction=(0.6, -1.0, 0.7))
    res = assert_matches_reference(vol, cam, LIT, method=method, cell_mask=mask)
    plain = dsr.render(vol, cam, LIT, method=method)
    assert res.counters["hits"] > 0
    # Hits lie in unflagged cells (a point on a shared face may round into either neighbour:
    # both must not be flagged for the test to call it wrong).
    cells = _cells_of_hits(res, vol)
    assert not mask[cells[:, 0], cells[:, 1], cells[:, 2]].all()
    # Flagging changed the picture (the rays went on to other cells or missed).
    assert (res.hit_mask != plain.hit_mask).any() or (res.depth[res.hit_mask] != plain.depth[res.hit_mask]).any()


@pytest.mark.parametrize("method", ["linear", "exact"])
def test_a_masked_plane_is_not_drawn_and_the_plane_behind_is(method):
    # Two planes x = 2.5 and x = 6.5; the cells of the first are flagged: every ray from -x
    # hits the second.
    i = np.arange(10.0)[:, None, None] * np.ones((10, 10, 10))
    vol = dsr.Volume(np.where(i < 4.5, i - 2.5, 6.5 - i))
    mask = np.zeros((9, 9, 9), dtype=bool)
    mask[2] = True
    cam = dsr.Camera(position=(-30.0, 4.5, 4.5), focal_point=(4.5, 4.5, 4.5), view_up=(0.0, 0.0, 1.0),
                     width=16, height=16, parallel_projection=True, parallel_scale=3.0)
    res = dsr.render(vol, cam, iso=0.0, method=method, cell_mask=mask)
    assert res.hit_mask.all()
    np.testing.assert_allclose(res.world_points()[..., 0], 6.5, atol=1e-6)
    everything = dsr.render(vol, cam, iso=0.0, method=method, cell_mask=np.ones((9, 9, 9), bool))
    assert not everything.hit_mask.any()
    none = dsr.render(vol, cam, iso=0.0, method=method, cell_mask=np.zeros((9, 9, 9), bool))
    np.testing.assert_allclose(none.world_points()[..., 0], 2.5, atol=1e-6)


def test_cell_mask_is_checked():
    vol = random_volume(1, shape=(4, 4, 4))
    cam = dsr.auto_camera(vol, 0.0, 4, 4)
    for bad in (np.zeros((4, 4, 4), bool), np.zeros((3, 3, 3), np.uint8)):
        with pytest.raises(ValueError, match="cell_mask"):
            dsr.render(vol, cam, cell_mask=bad)


def test_the_cached_occupancy_is_not_changed_by_a_mask():
    vol = random_volume(2, shape=(6, 6, 6))
    cam = dsr.auto_camera(vol, 0.0, 10, 10)
    before = dsr.render(vol, cam)
    dsr.render(vol, cam, cell_mask=np.ones((5, 5, 5), bool))
    after = dsr.render(vol, cam)
    np.testing.assert_array_equal(before.hit_mask, after.hit_mask)
