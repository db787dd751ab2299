"""``dsr.render(cell_mask=...)``: flagged cells are never hit, and no mask costs nothing."""

import numpy as np
import pytest

import dsr
from dsr_testing import assert_matches_reference, random_volume, sphere_volume

LIT = dsr.Scene(
    lights=(dsr.Light.point((4.0, -3.0, 9.0), casts_shadows=True),
            dsr.Light.directional((0.3, 1.0, -0.5), intensity=0.6, casts_shadows=True)),
    material=dsr.Material(specular=0.4, back_colour=(0.2, 0.5, 0.9)),
)


def _cells(vol):
    return tuple(n - 1 for n in vol.shape)


@pytest.mark.parametrize("method", ["linear", "exact"])
@pytest.mark.parametrize("seed", [1, 2])
def test_kernel_matches_reference_with_a_random_mask(method, seed):
    vol = random_volume(seed)
    mask = np.random.default_rng(seed + 10).random(_cells(vol)) < 0.4
    cam = dsr.auto_camera(vol, 0.0, 13, 11, direction=(-1.0, 0.4, 0.8))
    res = assert_matches_reference(vol, cam, LIT, method=method, cell_mask=mask)
    assert res.counters["masked_cells"] > 0
    assert res.counters["masked_cells_tested"] >= res.counters["masked_cells"]
    assert res.counters["shadow_rays"] > 0
    # The mask changed the picture (else the test would prove nothing).
    assert not np.array_equal(res.depth, dsr.render(vol, cam, LIT, method=method).depth,
                              equal_nan=True)


def test_sphere_with_half_its_cells_masked_shows_only_the_other_half():
    vol = sphere_volume(40, dtype=np.float64)
    half = _cells(vol)[0] // 2
    mask = np.zeros(_cells(vol), dtype=bool)
    mask[:half] = True  # every cell with x index below half: the x < 0 hemisphere
    x_half = vol.origin[0] + half * vol.spacing[0]
    kept, removed = [], []
    for direction in [(0.0, 1.0, 0.2), (-1.0, 0.3, 0.2), (1.0, 0.3, 0.2)]:
        cam = dsr.auto_camera(vol, 0.0, 80, 80, direction=direction)
        full = dsr.render(vol, cam)
        got = dsr.render(vol, cam, cell_mask=mask)
        pts = got.world_points()[got.hit_mask]
        assert len(pts) > 200
        assert pts[:, 0].min() >= x_half - 1e-9 * vol.spacing[0]
        # Pixels that saw the unmasked half in the whole sphere see the same point now.
        full_x = full.world_points()[..., 0]
        seen = full_x > x_half + vol.spacing[0]
        np.testing.assert_array_equal(got.depth[seen], full.depth[seen])
        kept.append(int(seen.sum()))
        removed.append(int((full_x < x_half - vol.spacing[0]).sum()))
    # Both happened: views of the kept half, and views where the masked half was in front
    # (the rays now pass through it and meet the inside of the far half).
    assert max(kept) > 1000 and max(removed) > 1000, (kept, removed)


def test_no_mask_costs_nothing_and_an_empty_mask_changes_nothing():
    vol = sphere_volume(30)
    cam = dsr.auto_camera(vol, 0.0, 40, 30)
    plain = dsr.render(vol, cam)
    assert plain.counters["masked_cells_tested"] == 0
    assert plain.counters["masked_cells"] == 0
    empty = dsr.render(vol, cam, cell_mask=np.zeros(_cells(vol), dtype=np.uint8))
    for name in ("rgba", "depth", "normals", "hit_mask"):
        np.testing.assert_array_equal(getattr(empty, name), getattr(plain, name))
    assert empty.counters["masked_cells_tested"] > 0  # the transverse cells were looked up
    assert empty.counters["masked_cells"] == 0
    # A masked render leaves the per-volume cache alone: the next plain render is unchanged.
    dsr.render(vol, cam, cell_mask=np.ones(_cells(vol), dtype=bool))
    again = dsr.render(vol, cam)
    np.testing.assert_array_equal(again.rgba, plain.rgba)


def test_everything_masked_is_background_and_uint8_nonzero_means_masked():
    vol = sphere_volume(20)
    cam = dsr.auto_camera(vol, 0.0, 24, 20)
    scene = dsr.Scene(background=(0.2, 0.4, 0.6, 1.0))
    res = dsr.render(vol, cam, scene, cell_mask=np.full(_cells(vol), 7, dtype=np.uint8))
    assert not res.hit_mask.any()
    assert np.isnan(res.depth).all()
    assert (res.rgba == np.array([51, 102, 153, 255], np.uint8)).all()
    assert res.counters["masked_cells"] == res.counters["masked_cells_tested"] > 0


def test_band_of_a_masked_render_matches_the_whole():
    vol = sphere_volume(30)
    mask = np.zeros(_cells(vol), dtype=bool)
    mask[:, :, 10:] = True
    cam = dsr.auto_camera(vol, 0.0, 30, 24, direction=(0.3, -1.0, 0.6))
    whole = dsr.render(vol, cam, cell_mask=mask)
    band = dsr.render(vol, cam, cell_mask=mask, rows=(5, 17))
    np.testing.assert_array_equal(band.rgba, whole.rgba[5:17])


@pytest.mark.parametrize("mask,error", [
    (np.zeros((3, 3, 3), dtype=bool), ValueError),  # not the cells' shape
    ("volume-shaped", ValueError),  # the voxels' shape, not the cells'
    (np.zeros((9, 9, 9), dtype=np.float64), TypeError),
    (np.zeros((9, 9, 9), dtype=np.int32), TypeError),
])
def test_bad_masks_are_refused(mask, error):
    vol = sphere_volume(10)
    if isinstance(mask, str):
        mask = np.zeros(vol.shape, dtype=bool)
    with pytest.raises(error, match="cell_mask"):
        dsr.render(vol, dsr.auto_camera(vol, 0.0, 8, 8), cell_mask=mask)
