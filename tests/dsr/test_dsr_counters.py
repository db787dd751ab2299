"""A render simulates only what its scene and outputs ask for – proved by the counters."""

import numpy as np
import pytest

import dsr
from dsr_testing import sphere_volume

H, W = 24, 32


@pytest.fixture(scope="module")
def vol():
    return sphere_volume(24, radius=14.0)


@pytest.fixture(scope="module")
def cam(vol):
    return dsr.auto_camera(vol, 0.0, W, H, margin=0.7)


def test_plain_render_counters_are_consistent(vol, cam):
    res = dsr.render(vol, cam)
    c = res.counters
    assert c["rays"] == H * W and c["samples_per_pixel"] == 1
    assert c["hits"] == int(res.hit_mask.sum()) > 0
    assert c["hits"] < H * W  # some background
    assert c["normals_evaluated"] == c["hits"]
    assert c["cells_visited"] >= c["transverse_cells"] >= c["hits"]
    assert c["shadow_rays"] == 0
    assert all(isinstance(v, int) for v in c.values())


@pytest.mark.parametrize("outputs", ["depth", "hit_mask", ("depth", "hit_mask")])
def test_depth_or_mask_only_evaluates_no_normals(vol, cam, outputs):
    full = dsr.render(vol, cam)
    res = dsr.render(vol, cam, outputs=outputs)
    assert res.counters["normals_evaluated"] == 0
    assert res.counters["specular_terms"] == 0
    assert res.counters["hits"] == full.counters["hits"]
    assert res.rgba is None and res.normals is None
    if res.depth is not None:
        np.testing.assert_array_equal(res.depth, full.depth)
    if res.hit_mask is not None:
        np.testing.assert_array_equal(res.hit_mask, full.hit_mask)


def test_normals_only_evaluates_one_normal_per_hit_and_no_shading(vol, cam):
    lit = dsr.Scene(lights=(dsr.Light.headlight(casts_shadows=True),))
    res = dsr.render(vol, cam, lit, outputs="normals")
    assert res.counters["normals_evaluated"] == res.counters["hits"] > 0
    assert res.counters["shadow_rays"] == 0 and res.counters["specular_terms"] == 0
    np.testing.assert_allclose(np.linalg.norm(res.normals[np.isfinite(res.normals[..., 0])], axis=-1),
                               1.0, atol=1e-5)


def test_shadow_rays_only_for_shadow_casting_lights(vol, cam):
    key, fill = (-1.4, -1.0, 0.0), (1.0, 1.0, -1.0)  # key lights half the visible ball
    no_shadows = dsr.render(vol, cam, dsr.Scene(lights=(dsr.Light.directional(key),
                                                        dsr.Light.directional(fill))))
    assert no_shadows.counters["shadow_rays"] == 0
    one = dsr.render(vol, cam, dsr.Scene(lights=(dsr.Light.directional(key, casts_shadows=True),
                                                 dsr.Light.directional(fill))))
    both = dsr.render(vol, cam, dsr.Scene(lights=(dsr.Light.directional(key, casts_shadows=True),
                                                  dsr.Light.directional(fill, casts_shadows=True))))
    hits = no_shadows.counters["hits"]
    # one shadow ray per hit lit by a shadow-casting light: fewer than the hits (the far side of
    # the sphere is unlit), and the second light adds its own
    assert 0 < one.counters["shadow_rays"] < hits
    assert one.counters["shadow_rays"] < both.counters["shadow_rays"] <= 2 * hits
    # a convex surface casts no shadow on itself: the same picture
    np.testing.assert_array_equal(one.rgba, no_shadows.rgba)


def test_shadows_darken_and_never_brighten():
    # A small ball between a point light and a big ball shadows the big one.
    def f(x, y, z):
        big = np.sqrt(x * x + y * y + z * z) - 12.0
        small = np.sqrt(x * x + y * y + (z - 19.0) ** 2) - 4.0
        return np.minimum(big, small)

    vol = dsr.voxelise(f, 40, dtype=np.float32)
    cam = dsr.Camera.fit(((-15, 15), (-15, 15), (-15, 25)), 40, 40, direction=(1.0, 0.0, 0.3))
    light = dict(position=(0.0, 0.0, 40.0))
    plain = dsr.render(vol, cam, dsr.Scene(lights=(dsr.Light.point(**light),)))
    shadowed = dsr.render(vol, cam, dsr.Scene(lights=(dsr.Light.point(**light, casts_shadows=True),)))
    diff = shadowed.rgba[..., :3].astype(int) - plain.rgba[..., :3].astype(int)
    assert diff.max() <= 0
    assert (diff.sum(axis=-1) < -30).sum() >= 5  # a visible shadow


def test_no_specular_term_when_its_coefficient_is_zero(vol, cam):
    matte = dsr.Scene(material=dsr.Material(specular=0.0))
    shiny = dsr.Scene(material=dsr.Material(specular=0.8))
    m = dsr.render(vol, cam, matte)
    s = dsr.render(vol, cam, shiny)
    assert m.counters["specular_terms"] == 0
    assert s.counters["specular_terms"] > 0
    assert (s.rgba.astype(int) - m.rgba.astype(int)).max() > 40  # the highlight is there


@pytest.mark.parametrize("samples", [1, 2, 4, 9])
def test_samples_per_pixel_cost_exactly_their_rays(vol, cam, samples):
    scene = dsr.Scene(samples=samples)
    full = dsr.render(vol, cam, scene)
    colour_only = dsr.render(vol, cam, scene, outputs="rgba")
    extra = 1 if samples > 1 else 0  # the pixel-centre ray that gives depth and normals
    assert full.counters["rays"] == H * W * (samples + extra)
    assert colour_only.counters["rays"] == H * W * samples
    assert full.counters["samples_per_pixel"] == samples
    np.testing.assert_array_equal(full.rgba, colour_only.rgba)


def test_supersampling_is_deterministic_and_antialiases(vol, cam):
    clear = (0.0, 0.0, 0.0, 0.0)
    scene = dsr.Scene(samples=4, seed=5, background=clear)
    a = dsr.render(vol, cam, scene).rgba
    b = dsr.render(vol, cam, scene).rgba
    assert a.tobytes() == b.tobytes()
    c = dsr.render(vol, cam, dsr.Scene(samples=4, seed=6, background=clear)).rgba
    assert a.tobytes() != c.tobytes()
    one = dsr.render(vol, cam, dsr.Scene(background=clear)).rgba
    # one sample: alpha is coverage 0 or 1; four: silhouette pixels are partly covered
    assert set(np.unique(one[..., 3]).tolist()) == {0, 255}
    partial = (a[..., 3] > 0) & (a[..., 3] < 255)
    assert partial.sum() > 10
    assert set(np.unique(a[..., 3]).tolist()) <= {0, 64, 128, 191, 255}


def test_empty_space_is_skipped_and_missing_rays_are_culled():
    vol = sphere_volume(60, radius=6.0)
    cam = dsr.Camera.fit(vol.bounds, 40, 40)  # whole grid in view, the ball is small
    res = dsr.render(vol, cam)
    c = res.counters
    assert c["blocks_skipped"] > 0
    # most rays never reach the ball's blocks: far fewer cells than a full march would visit
    assert c["cells_visited"] < 10 * c["rays"]


def test_no_surface_casts_nothing(vol, cam):
    res = dsr.render(vol, cam, iso=1e6)
    assert res.counters["cells_visited"] == 0 and res.counters["hits"] == 0
    assert not res.hit_mask.any() and np.isnan(res.depth).all()
    assert np.all(res.rgba == [0, 0, 0, 255])


def test_the_per_volume_preparation_is_computed_once(monkeypatch):
    # A new surface: the masks in one pass over the voxels (occupancy), no block min/max; a
    # second iso value of the same volume: the block min/max, once, then masks of bracketing
    # blocks only; a volume and iso value seen before: nothing.
    from dsr import _kernels, rendering

    rendering.clear_cache()
    calls = []
    real_occupancy, real_minmax = _kernels.occupancy, _kernels.block_minmax
    monkeypatch.setattr(_kernels, "occupancy", lambda *a, **k: calls.append("occ") or real_occupancy(*a, **k))
    monkeypatch.setattr(_kernels, "block_minmax", lambda v, b: calls.append("minmax") or real_minmax(v, b))
    vol = sphere_volume(12, radius=12.0)
    cam = dsr.auto_camera(vol, 0.0, 8, 8)
    first = dsr.render(vol, cam)
    assert calls == ["occ"]
    dsr.render(vol, cam.with_size(6, 5))  # new view, same iso: cached
    assert calls == ["occ"]
    at_half = dsr.render(vol, cam.with_size(6, 5), iso=0.5)  # new iso: the block ranges, once
    assert calls == ["occ", "minmax"]
    dsr.render(vol, cam, iso=-0.5)
    dsr.render(vol, cam)
    assert calls == ["occ", "minmax"]
    same_data = dsr.Volume(vol.values, vol.origin, vol.spacing)  # a new volume: computed anew
    again = dsr.render(same_data, cam)
    assert calls == ["occ", "minmax", "occ"]
    half_again = dsr.render(dsr.Volume(vol.values, vol.origin, vol.spacing), cam.with_size(6, 5), iso=0.5)
    rendering.clear_cache()
    dsr.render(vol, cam)
    assert calls == ["occ", "minmax", "occ", "occ", "occ"]
    np.testing.assert_array_equal(first.rgba, again.rgba)
    # the two ways to the masks draw the same picture
    np.testing.assert_array_equal(at_half.rgba, half_again.rgba)
    np.testing.assert_array_equal(at_half.depth, half_again.depth)


def test_concurrent_renders_of_one_volume_at_different_iso_values():
    # The per-volume cache is shared by threads: each render must use its own iso's masks.
    from concurrent.futures import ThreadPoolExecutor

    vol = sphere_volume(20, radius=12.0)
    cam = dsr.auto_camera(vol, 0.0, 12, 12, margin=1.5)
    isos = [-6.0, -3.0, 0.0, 3.0, 6.0] * 4
    expected = {iso: dsr.render(dsr.Volume(vol.values, vol.origin, vol.spacing), cam, iso=iso,
                                outputs="depth").depth for iso in set(isos)}
    with ThreadPoolExecutor(4) as pool:
        results = list(pool.map(lambda iso: dsr.render(vol, cam, iso=iso, outputs="depth").depth,
                                isos))
    for iso, depth in zip(isos, results):
        np.testing.assert_array_equal(depth, expected[iso])


@pytest.mark.parametrize("threads", [1, 2, 64])
def test_thread_count_does_not_change_the_picture(vol, cam, threads):
    scene = dsr.Scene(samples=4, lights=(dsr.Light.directional((-1.4, -1.0, 0.0), casts_shadows=True),))
    ref = dsr.render(vol, cam, scene)
    res = dsr.render(vol, cam, scene, threads=threads)
    assert res.rgba.tobytes() == ref.rgba.tobytes()
    np.testing.assert_array_equal(res.depth, ref.depth)
    assert res.counters == ref.counters


@pytest.mark.parametrize("threads", [0, -1, 1.5])
def test_bad_thread_counts(vol, cam, threads):
    with pytest.raises(ValueError):
        dsr.render(vol, cam, threads=threads)


@pytest.mark.parametrize("threads", [1.0, 2.0, np.int64(2)])
def test_integral_thread_counts_that_pass_validation_render(vol, cam, threads):
    # 2.0 passes the "positive integer" check; it must not then crash inside numba.
    ref = dsr.render(vol, cam, threads=int(threads))
    res = dsr.render(vol, cam, threads=threads)
    assert res.rgba.tobytes() == ref.rgba.tobytes()
