"""Bands of rows: ``dsr.render(..., rows=(first, stop))`` gives exactly those rows of the whole
render, for any camera – so a large image can be split across workers and stitched."""

from __future__ import annotations

import numpy as np
import pytest

import dsr


def _torus_volume(n=24):
    def torus(x, y, z):
        return (x * x + y * y + z * z - (12.0**2 + 5.0**2)) ** 2 - 4 * 12.0**2 * (5.0**2 - z * z)

    return dsr.voxelise(torus, n, ((-20, 20),) * 3)


@pytest.mark.parametrize("parallel", [False, True])
@pytest.mark.parametrize("samples", [1, 4])
def test_bands_stitch_into_the_whole_render(parallel, samples):
    vol = _torus_volume()
    cam = dsr.auto_camera(vol, width=40, height=37, parallel_projection=parallel)
    scene = dsr.Scene(samples=samples, seed=3)
    whole = dsr.render(vol, cam, scene)
    cuts = [0, 5, 6, 19, 37]
    bands = [dsr.render(vol, cam, scene, rows=(a, b)) for a, b in zip(cuts[:-1], cuts[1:])]
    for name in ("rgba", "depth", "normals", "hit_mask"):
        stitched = np.concatenate([getattr(b, name) for b in bands], axis=0)
        np.testing.assert_array_equal(stitched, getattr(whole, name), err_msg=name)
    assert sum(b.counters["rays"] for b in bands) == whole.counters["rays"]
    assert sum(b.counters["hits"] for b in bands) == whole.counters["hits"] > 0
    band = bands[2]
    np.testing.assert_array_equal(band.world_points(), whole.world_points()[6:19])


@pytest.mark.parametrize("rows", [(0, 0), (-1, 3), (3, 2), (0, 38), (1.5, "x"), (1,)])
def test_bad_bands_are_refused(rows):
    vol = _torus_volume(8)
    cam = dsr.auto_camera(vol, width=10, height=37)
    with pytest.raises(ValueError, match="rows"):
        dsr.render(vol, cam, rows=rows)


@pytest.mark.parametrize("rows", [(0.5, 3), (1, 2.5), (True, 3)])
def test_non_integer_bands_are_refused_not_truncated(rows):
    # int() would silently render rows (0, 3) for (0.5, 3): a band nobody asked for.
    vol = _torus_volume(8)
    cam = dsr.auto_camera(vol, width=10, height=37)
    with pytest.raises(ValueError, match="rows"):
        dsr.render(vol, cam, rows=rows)


def test_band_rows_may_be_numpy_integers():
    vol = _torus_volume(8)
    cam = dsr.auto_camera(vol, width=10, height=37)
    res = dsr.render(vol, cam, rows=np.array([2, 9]))
    assert res.rows == (2, 9) and res.rgba.shape == (7, 10, 4)


def test_a_band_draws_only_its_own_rows_jitter():
    # Bands exist to split a large render; each must not allocate the whole image's jitter
    # (H*W*samples*2 doubles: 4 GiB at 4000x4000 with 16 samples), or bands running side by
    # side need more memory than the whole render.
    import tracemalloc

    vol = _torus_volume(8)
    cam = dsr.auto_camera(vol, width=200, height=200)
    scene = dsr.Scene(samples=16, seed=1)
    whole_jitter = cam.height * cam.width * scene.samples * 2 * 8
    dsr.render(vol, cam, scene, outputs="rgba", rows=(100, 101))  # compile / warm the cache
    tracemalloc.start()
    try:
        dsr.render(vol, cam, scene, outputs="rgba", rows=(100, 101))
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < whole_jitter / 10


@pytest.mark.parametrize("samples", [4, 3])
def test_band_offsets_are_the_rows_of_the_whole_pattern(samples):
    scene = dsr.Scene(samples=samples, seed=9)
    whole = scene.sample_offsets(7, 5)
    band = scene.sample_offsets(7, 5, rows=(2, 6))
    np.testing.assert_array_equal(band, whole[2 * 5 : 6 * 5])
    grid = dsr.Scene(samples=4, sampling="grid")
    np.testing.assert_array_equal(grid.sample_offsets(7, 5, rows=(2, 6)), grid.sample_offsets(7, 5))
