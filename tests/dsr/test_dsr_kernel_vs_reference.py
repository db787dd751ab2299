"""The numba kernel against the slow NumPy reference (dsr/_reference.py) on small grids."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import dsr
from dsr_testing import assert_matches_reference, random_volume

LIT = dsr.Scene(
    lights=(
        dsr.Light.point((4.0, -3.0, 9.0), colour=(1.0, 0.9, 0.8), casts_shadows=True),
        dsr.Light.directional((0.3, 1.0, -0.5), intensity=0.6, casts_shadows=True),
        dsr.Light.headlight(intensity=0.4),
    ),
    material=dsr.Material(ambient=0.15, diffuse=0.6, specular=0.5, exponent=12.0,
                          colour=(0.9, 0.6, 0.3), back_colour=(0.2, 0.5, 0.9)),
    background=(0.1, 0.2, 0.3, 0.5),
)


@pytest.mark.parametrize("method", ["linear", "exact"])
@pytest.mark.parametrize("dtype", [np.float32, np.float64])
@pytest.mark.parametrize("parallel", [False, True])
def test_random_field_plain(method, dtype, parallel):
    vol = random_volume(3, dtype=dtype)
    cam = dsr.auto_camera(vol, 0.2, 14, 11, direction=(0.6, -1.0, 0.7),
                          parallel_projection=parallel)
    res = assert_matches_reference(vol, cam, iso=0.2, method=method)
    assert 0 < res.counters["hits"] < 14 * 11  # the view holds surface and background


@pytest.mark.parametrize("method", ["linear", "exact"])
def test_random_field_lights_shadows_back_faces(method):
    vol = random_volume(5)
    cam = dsr.auto_camera(vol, 0.0, 12, 10, direction=(-1.0, 0.4, 0.8))
    res = assert_matches_reference(vol, cam, LIT, method=method)
    assert res.counters["shadow_rays"] > 0


@pytest.mark.parametrize("sampling,samples", [("jitter", 4), ("jitter", 3), ("grid", 4)])
def test_supersampling(sampling, samples):
    vol = random_volume(7, shape=(5, 5, 5))
    cam = dsr.auto_camera(vol, 0.0, 9, 8)
    scene = dsr.Scene(samples=samples, sampling=sampling, seed=11)
    res = assert_matches_reference(vol, cam, scene)
    assert res.counters["rays"] == 9 * 8 * (samples + 1)  # + the pixel-centre ray for depth


def test_camera_inside_the_volume():
    vol = random_volume(9, shape=(7, 7, 7), origin=(0, 0, 0), spacing=(1, 1, 1))
    cam = dsr.Camera(position=(3.3, 2.7, 3.1), focal_point=(6, 5, 1), view_angle=100,
                     width=13, height=9)
    for method in ("linear", "exact"):
        res = assert_matches_reference(vol, cam, iso=0.3, method=method)
        assert res.counters["hits"] > 0


def test_smooth_field_anisotropic_spacing():
    vol = dsr.voxelise(lambda x, y, z: x * x + 2 * y * y + 0.5 * z * z - 40 + 3 * np.sin(x),
                       (9, 7, 11), ((-8, 8), (-6, 6), (-10, 10)), dtype=np.float64)
    cam = dsr.auto_camera(vol, 0.0, 15, 12, direction=(1.0, 0.2, 0.3))
    assert_matches_reference(vol, cam, LIT)
    assert_matches_reference(vol, cam, LIT, method="exact")


@settings(max_examples=12, deadline=None)
@given(seed=st.integers(0, 2**31 - 1),
       shape=st.tuples(st.integers(2, 6), st.integers(2, 6), st.integers(2, 6)),
       direction=st.tuples(st.floats(-1, 1), st.floats(-1, 1), st.floats(-1, 1)).filter(
           lambda d: abs(d[0]) + abs(d[1]) > 0.1),
       iso=st.floats(-0.5, 0.5),
       method=st.sampled_from(["linear", "exact"]),
       parallel=st.booleans())
def test_random_views_of_random_fields(seed, shape, direction, iso, method, parallel):
    vol = random_volume(seed, shape=shape)
    cam = dsr.Camera.fit(vol.bounds, 8, 7, direction=direction, parallel_projection=parallel)
    assert_matches_reference(vol, cam, iso=iso, method=method)
