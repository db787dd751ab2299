"""Scene / Light / Material validation, the camera's VTK conventions, framing, render arguments."""

import math

import numpy as np
import pytest

import dsr
from dsr_testing import sphere_volume


# -- scene -----------------------------------------------------------------------------------------
def test_light_constructors_and_normalisation():
    d = dsr.Light.directional((0, 0, -5))
    assert d.direction == (0.0, 0.0, -1.0)
    p = dsr.Light.point((1, 2, 3), intensity=2, casts_shadows=1)
    assert p.position == (1.0, 2.0, 3.0) and p.intensity == 2.0 and p.casts_shadows is True
    assert dsr.Light.headlight().kind == "headlight"


@pytest.mark.parametrize("kwargs", [
    dict(kind="spot"), dict(kind="directional"), dict(kind="point"),
    dict(kind="directional", direction=(0, 0, 0)), dict(kind="headlight", direction=(0, 0, 1)),
    dict(kind="headlight", position=(0, 0, 1)), dict(colour=(1.5, 0, 0)), dict(colour=(1, 1)),
    dict(intensity=-1), dict(intensity=np.nan), dict(kind="point", position=(0, np.inf, 0)),
])
def test_light_rejects_bad_arguments(kwargs):
    with pytest.raises(ValueError):
        dsr.Light(**kwargs)


@pytest.mark.parametrize("kwargs", [dict(ambient=-0.1), dict(diffuse=np.inf), dict(exponent=-1),
                                    dict(colour=(0.5, 0.5)), dict(back_colour=(2, 0, 0)),
                                    dict(specular_colour=(0, 0, -1))])
def test_material_rejects_bad_arguments(kwargs):
    with pytest.raises(ValueError):
        dsr.Material(**kwargs)


def test_material_back_colour_defaults_to_colour():
    m = dsr.Material(colour=(0.1, 0.2, 0.3))
    assert m.back_colour == (0.1, 0.2, 0.3)


@pytest.mark.parametrize("kwargs,exc", [
    (dict(samples=0), ValueError), (dict(samples=2.5), ValueError),
    (dict(sampling="random"), ValueError), (dict(sampling="grid", samples=3), ValueError),
    (dict(background=(0, 0)), ValueError), (dict(background=(0, 0, 2)), ValueError),
    (dict(shadow_bias=0), ValueError), (dict(lights=("headlight",)), TypeError),
    (dict(material="shiny"), TypeError),
])
def test_scene_rejects_bad_arguments(kwargs, exc):
    with pytest.raises(exc):
        dsr.Scene(**kwargs)


def test_scene_seed_from_a_generator_is_reproducible():
    a = dsr.Scene(samples=4, seed=np.random.default_rng(42))
    b = dsr.Scene(samples=4, seed=np.random.default_rng(42))
    assert a.seed == b.seed and isinstance(a.seed, int)
    np.testing.assert_array_equal(a.sample_offsets(2, 3), b.sample_offsets(2, 3))
    with pytest.raises(ValueError):
        dsr.Scene(seed=1.5)


def test_scene_background_gets_opaque_alpha():
    assert dsr.Scene(background=(0.2, 0.4, 0.6)).background == (0.2, 0.4, 0.6, 1.0)


@pytest.mark.parametrize("samples,sampling", [(1, "jitter"), (4, "grid"), (9, "grid"),
                                              (4, "jitter"), (5, "jitter")])
def test_sample_offsets(samples, sampling):
    scene = dsr.Scene(samples=samples, sampling=sampling, seed=3)
    off = scene.sample_offsets(3, 5)
    assert off.shape[1:] == (samples, 2) and off.dtype == np.float64
    assert off.shape[0] in (1, 15)
    assert np.all((off >= 0) & (off < 1))
    if samples == 1:
        np.testing.assert_array_equal(off, [[[0.5, 0.5]]])
    if sampling == "grid":
        m = math.isqrt(samples)
        np.testing.assert_allclose(np.sort(np.unique(off[0, :, 0])), (np.arange(m) + 0.5) / m)
    if sampling == "jitter" and samples == 4:  # stratified: one sample per quadrant
        quadrant = (off * 2).astype(int)
        for p in range(15):
            assert len({tuple(q) for q in quadrant[p]}) == 4
    np.testing.assert_array_equal(off, scene.sample_offsets(3, 5))  # seeded


# -- camera ------------------------------------------------------------------------------------------
def test_camera_frame_is_orthonormal_and_right_handed():
    cam = dsr.Camera(position=(3, -4, 5), focal_point=(0, 1, 0), view_up=(0.2, 0, 1))
    f, r, u = cam.frame()
    np.testing.assert_allclose(np.array([f, r, u]) @ np.array([f, r, u]).T, np.eye(3), atol=1e-12)
    np.testing.assert_allclose(np.cross(r, u), -f, atol=1e-12)  # VTK: right x up = -dop
    np.testing.assert_allclose(f, np.subtract((0, 1, 0), (3, -4, 5)) / np.linalg.norm((3, -5, 5)),
                               atol=1e-12)


def test_camera_pixel_centres_and_vertical_view_angle():
    cam = dsr.Camera(position=(0, 0, 10), focal_point=(0, 0, 0), view_up=(0, 1, 0), view_angle=60,
                     width=4, height=2)
    o, d = cam.rays()
    assert o.shape == d.shape == (2, 4, 3)
    np.testing.assert_allclose(np.linalg.norm(d, axis=-1), 1.0)
    # row 0 is the top: its rays point up (+y); column 0 is the left (-x)
    assert np.all(d[0, :, 1] > 0) and np.all(d[1, :, 1] < 0) and np.all(d[:, 0, 0] < 0)
    # pixel centres at +0.5: the top row centre is at v = 1 - 0.5 * 2/2 = 0.5 of the half-height
    t = math.tan(math.radians(30))
    np.testing.assert_allclose(d[0, 0, 1] / -d[0, 0, 2], 0.5 * t)
    np.testing.assert_allclose(d[0, 0, 0] / -d[0, 0, 2], -0.75 * t * 2)  # aspect 2, u = -0.75


def test_camera_parallel_projection_and_depth():
    cam = dsr.Camera(position=(0, 0, 10), focal_point=(0, 0, 0), view_up=(0, 1, 0),
                     parallel_projection=True, parallel_scale=3, width=6, height=3)
    o, d = cam.rays()
    np.testing.assert_allclose(d, np.broadcast_to([0, 0, -1], d.shape))
    np.testing.assert_allclose(o[0, 0], [-5.0, 2.0, 10.0])  # u = -5/6 * 6, v = 2/3 * 3
    assert cam.depth_of(np.array([1.0, 2.0, 4.0])) == pytest.approx(6.0)


@pytest.mark.parametrize("kwargs", [dict(focal_point=(0, 0, 10)), dict(view_up=(0, 0, 2)),
                                    dict(view_angle=0), dict(view_angle=180), dict(width=0),
                                    dict(parallel_scale=-1), dict(position=(np.nan, 0, 0))])
def test_camera_rejects_bad_arguments(kwargs):
    base = dict(position=(0, 0, 10), focal_point=(0, 0, 0), view_up=(0, 1, 0))
    with pytest.raises(ValueError):
        dsr.Camera(**{**base, **kwargs})


def test_camera_fit_frames_the_box():
    box = ((-1, 3), (0, 2), (5, 6))
    for parallel in (False, True):
        cam = dsr.Camera.fit(box, 60, 40, parallel_projection=parallel)
        np.testing.assert_allclose(cam.focal_point, [1, 1, 5.5])
        corners = np.array(np.meshgrid(*box, indexing="ij")).reshape(3, -1).T
        f, r, u = cam.frame()
        rel = corners - np.asarray(cam.position)
        z = rel @ f
        assert np.all(z > 0)
        if parallel:
            x, y = rel @ r, rel @ u
            assert np.all(np.abs(y) <= cam.parallel_scale)
            assert np.all(np.abs(x) <= cam.parallel_scale * cam.aspect)
        else:
            x, y = (rel @ r) / z, (rel @ u) / z
            t = math.tan(math.radians(cam.view_angle / 2))
            assert np.all(np.abs(y) <= t) and np.all(np.abs(x) <= t * cam.aspect)


# -- framing -----------------------------------------------------------------------------------------
def test_transverse_bounds_of_a_sphere():
    vol = sphere_volume(40, radius=10.0)
    bounds = np.asarray(dsr.transverse_bounds(vol))
    h = vol.min_spacing
    for lo, hi in bounds:
        assert -10 - h <= lo <= -10 and 10 <= hi <= 10 + h


def test_transverse_cells_matches_the_definition():
    rng = np.random.default_rng(0)
    v = rng.normal(size=(4, 5, 3))
    v[0, 0, 0] = np.nan
    mask = dsr.transverse_cells(dsr.Volume(v), 0.1)
    for i, j, k in np.ndindex(*mask.shape):
        c = v[i:i + 2, j:j + 2, k:k + 2]
        expected = not np.isnan(c).any() and (c > 0.1).any() and (c <= 0.1).any()
        assert mask[i, j, k] == expected


@pytest.mark.parametrize("seed", range(6))
def test_transverse_bounds_is_the_box_of_the_transverse_cells(seed):
    rng = np.random.default_rng(seed)
    shape = tuple(rng.integers(2, 14, 3))
    v = rng.normal(size=shape) + rng.uniform(-2.5, 2.5)  # sometimes only a corner is transverse
    v[rng.random(shape) < 0.05] = np.nan
    vol = dsr.Volume(v, origin=(1.0, -2.0, 0.5), spacing=(0.5, 2.0, 1.5))
    mask = dsr.transverse_cells(vol, 0.0)
    got = dsr.transverse_bounds(vol, 0.0)
    if not mask.any():
        assert got is None
        return
    expected = []
    for axis in range(3):
        idx = np.flatnonzero(mask.any(axis=tuple(a for a in range(3) if a != axis)))
        o, h = vol.origin[axis], vol.spacing[axis]
        expected.append((o + idx[0] * h, o + (idx[-1] + 1) * h))
    np.testing.assert_allclose(got, expected)


def test_transverse_bounds_none_without_surface_and_auto_camera_fallback():
    vol = dsr.Volume(np.ones((4, 4, 4)))
    assert dsr.transverse_bounds(vol) is None
    cam = dsr.auto_camera(vol, 0.0, 10, 10)
    np.testing.assert_allclose(cam.focal_point, [1.5, 1.5, 1.5])


def test_auto_camera_frames_a_small_off_centre_surface():
    vol = dsr.voxelise(lambda x, y, z: np.sqrt((x - 15) ** 2 + (y + 10) ** 2 + z**2) - 4.0, 40)
    cam = dsr.auto_camera(vol, 0.0, 40, 40)
    res = dsr.render(vol, cam, outputs="hit_mask")
    whole = dsr.render(vol, dsr.Camera.fit(vol.bounds, 40, 40), outputs="hit_mask")
    assert res.hit_mask.sum() > 8 * whole.hit_mask.sum()
    assert res.hit_mask.sum() > 0.1 * 40 * 40  # the bounding sphere of its box fills the view


# -- render arguments ---------------------------------------------------------------------------
@pytest.mark.parametrize("kwargs,exc", [
    (dict(method="cubic"), ValueError), (dict(iso=np.nan), ValueError),
    (dict(outputs=("rgba", "colour")), ValueError), (dict(outputs=()), ValueError),
    (dict(scene="default"), TypeError),
])
def test_render_rejects_bad_arguments(kwargs, exc):
    vol = sphere_volume(8)
    cam = dsr.Camera.fit(vol.bounds, 4, 4)
    with pytest.raises(exc):
        dsr.render(vol, cam, **kwargs)


def test_render_rejects_wrong_types():
    vol = sphere_volume(8)
    cam = dsr.Camera.fit(vol.bounds, 4, 4)
    with pytest.raises(TypeError):
        dsr.render(vol.values, cam)
    with pytest.raises(TypeError):
        dsr.render(vol, (0, 0, 1))


def test_render_result_shapes_and_types():
    vol = sphere_volume(16, radius=15.0)
    cam = dsr.auto_camera(vol, 0.0, 7, 5)
    res = dsr.render(vol, cam)
    assert res.rgba.shape == (5, 7, 4) and res.rgba.dtype == np.uint8
    assert res.depth.shape == (5, 7) and res.depth.dtype == np.float32
    assert res.normals.shape == (5, 7, 3) and res.normals.dtype == np.float32
    assert res.hit_mask.shape == (5, 7) and res.hit_mask.dtype == bool
    assert res.camera is cam and res.method == "linear" and res.iso == 0.0 and res.elapsed > 0
    assert np.isnan(res.normals[~res.hit_mask]).all()
    assert np.isfinite(res.normals[res.hit_mask]).all()
