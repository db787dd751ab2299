"""dsr.Volume ↔ pyvista.ImageData and dsr.Camera ↔ vtkCamera, both ways; depth read-back."""

from __future__ import annotations

import math

import numpy as np
import pytest
import pyvista as pv
import vtk
from hypothesis import given, settings
from hypothesis import strategies as st

import dsr
from dsr import Camera, Volume
from workbench.vtk.bridge import (
    apply_camera,
    camera_from_vtk,
    clipping_range,
    imagedata_to_volume,
    volume_to_imagedata,
    zbuffer_to_depth,
)
from workbench.vtk.renderers import render_contour


def _ramp(shape=(3, 4, 5), origin=(1.0, -2.0, 0.5), spacing=(0.5, 1.0, 2.0), dtype=np.float32):
    """f = x + 10 y + 100 z sampled at the grid points: every sample tells where it sits."""
    axes = [o + s * np.arange(n) for o, s, n in zip(origin, spacing, shape)]
    x, y, z = np.meshgrid(*axes, indexing="ij")
    return Volume((x + 10 * y + 100 * z).astype(dtype), origin=origin, spacing=spacing)


# -- volumes -------------------------------------------------------------------------------------
@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_volume_to_imagedata_is_a_view_in_vtk_point_order(dtype):
    vol = _ramp(dtype=dtype)
    grid = volume_to_imagedata(vol)
    assert tuple(grid.dimensions) == vol.shape
    assert tuple(grid.origin) == vol.origin and tuple(grid.spacing) == vol.spacing
    flat = np.asarray(grid.point_data["f"])
    assert np.shares_memory(flat, vol.values)
    # VTK runs x fastest: point p of the grid is at grid.points[p], and its value must be the
    # ramp evaluated there.
    pts = np.asarray(grid.points)
    np.testing.assert_allclose(flat, pts[:, 0] + 10 * pts[:, 1] + 100 * pts[:, 2], rtol=1e-6)
    assert grid.point_data.active_scalars_name == "f"
    # A write through the VTK side is seen by the volume (no copy anywhere).
    flat[1] = -7.0
    assert vol.values[1, 0, 0] == -7.0


def test_imagedata_to_volume_from_an_independently_built_grid():
    shape, origin, spacing = (4, 3, 2), (0.0, 1.0, 2.0), (1.0, 0.5, 0.25)
    grid = pv.ImageData(dimensions=shape, origin=origin, spacing=spacing)
    pts = np.asarray(grid.points)
    grid.point_data["g"] = pts[:, 0] * 1.0 + pts[:, 1] * 10.0 + pts[:, 2] * 100.0
    vol = imagedata_to_volume(grid)
    assert vol.shape == shape and vol.origin == origin and vol.spacing == spacing
    assert np.shares_memory(vol.values, np.asarray(grid.point_data["g"]))
    x, y, z = np.meshgrid(*vol.axes(), indexing="ij")
    np.testing.assert_array_equal(vol.values, x + 10 * y + 100 * z)


def test_round_trip_both_ways_keeps_everything():
    vol = _ramp(shape=(5, 2, 3))
    back = imagedata_to_volume(volume_to_imagedata(vol))
    assert back.shape == vol.shape and back.origin == vol.origin and back.spacing == vol.spacing
    assert np.shares_memory(back.values, vol.values)
    np.testing.assert_array_equal(back.values, vol.values)
    raw = vtk.vtkImageData()
    raw.DeepCopy(volume_to_imagedata(vol))
    np.testing.assert_array_equal(imagedata_to_volume(raw).values, vol.values)


def test_imagedata_to_volume_picks_the_named_array():
    grid = pv.ImageData(dimensions=(2, 2, 2))
    grid.point_data["a"] = np.zeros(8)
    grid.point_data["b"] = np.arange(8.0)
    assert imagedata_to_volume(grid, "b").values[1, 0, 0] == 1.0
    with pytest.raises(ValueError, match="no point array 'c'"):
        imagedata_to_volume(grid, "c")


@pytest.mark.parametrize(
    "make, match",
    [
        (lambda g: g.cell_data.set_array(np.ones(g.n_cells), "c"), "only cell data"),
        (lambda g: g.point_data.set_array(np.ones((g.n_points, 3)), "v"), "3 components"),
        (lambda g: None, "0 point arrays"),
    ],
)
def test_imagedata_to_volume_rejects_non_scalar_images(make, match):
    grid = pv.ImageData(dimensions=(3, 3, 3))
    make(grid)
    with pytest.raises(ValueError, match=match):
        imagedata_to_volume(grid)


def test_imagedata_to_volume_rejects_oblique_and_flat_grids():
    grid = pv.ImageData(dimensions=(3, 3, 3))
    grid.point_data["f"] = np.zeros(27)
    grid.direction_matrix = [[0, 1, 0], [1, 0, 0], [0, 0, 1]]
    with pytest.raises(ValueError, match="oblique"):
        imagedata_to_volume(grid)
    flat = pv.ImageData(dimensions=(3, 3, 1))
    flat.point_data["f"] = np.zeros(9)
    with pytest.raises(ValueError, match="at least 2"):
        imagedata_to_volume(flat)


# -- cameras -------------------------------------------------------------------------------------
_coord = st.floats(-100, 100, allow_nan=False, width=64)


@st.composite
def cameras(draw):
    pos = np.array([draw(_coord) for _ in range(3)])
    offset = np.array([draw(_coord) for _ in range(3)])
    if np.linalg.norm(offset) < 1e-3:
        offset = np.array([1.0, 2.0, 3.0])
    up = np.array([draw(st.floats(-1, 1)) for _ in range(3)])
    if np.linalg.norm(np.cross(offset / np.linalg.norm(offset), up)) < 1e-3:
        up = np.cross(offset, [0.3, 0.5, 0.7])
    up = up / np.linalg.norm(up)  # vtkCamera normalises view-up (see apply_camera's notes)
    return Camera(
        position=pos,
        focal_point=pos + offset,
        view_up=up,
        view_angle=draw(st.floats(1.0, 170.0)),
        width=draw(st.integers(1, 800)),
        height=draw(st.integers(1, 800)),
        parallel_projection=draw(st.booleans()),
        parallel_scale=draw(st.floats(0.01, 100.0)),
    )


@settings(max_examples=60, deadline=None)
@given(cameras())
def test_camera_round_trips_exactly_through_vtk(camera):
    vcam = vtk.vtkCamera()
    apply_camera(camera, vcam)
    back = camera_from_vtk(vcam, camera.width, camera.height)
    assert back.position == camera.position
    assert back.focal_point == camera.focal_point
    assert back.view_angle == camera.view_angle
    assert back.parallel_projection == camera.parallel_projection
    assert back.parallel_scale == camera.parallel_scale
    np.testing.assert_allclose(back.view_up, camera.view_up, rtol=0, atol=4e-16)
    # ... and the rays it casts are the same rays.
    small = camera.with_size(7, 5)
    for a, b in zip(small.rays(), back.with_size(7, 5).rays()):
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-12 * (1 + np.abs(a).max()))


@settings(max_examples=40, deadline=None)
@given(cameras())
def test_vtk_camera_round_trips_exactly_through_dsr(camera):
    vcam = vtk.vtkCamera()
    apply_camera(camera, vcam)
    before = (vcam.GetPosition(), vcam.GetFocalPoint(), vcam.GetViewAngle(),
              vcam.GetParallelProjection(), vcam.GetParallelScale(), vcam.GetClippingRange())
    again = vtk.vtkCamera()
    apply_camera(camera_from_vtk(vcam, camera.width, camera.height), again)
    after = (again.GetPosition(), again.GetFocalPoint(), again.GetViewAngle(),
             again.GetParallelProjection(), again.GetParallelScale(), again.GetClippingRange())
    assert after == before
    # vtkCamera.SetViewUp renormalises whatever it is given, and renormalising a unit vector
    # can move its last bit: view-up agrees to an ulp or two, everything else bit for bit.
    np.testing.assert_allclose(again.GetViewUp(), vcam.GetViewUp(), rtol=0, atol=4.5e-16)


def test_apply_camera_matches_vtk_view_matrix_and_frame():
    cam = Camera(position=(30, -40, 25), focal_point=(1, 2, 3), view_up=(0, 0, 1), view_angle=35)
    vcam = vtk.vtkCamera()
    apply_camera(cam, vcam)
    forward, right, up = cam.frame()
    m = vcam.GetViewTransformMatrix()
    rows = np.array([[m.GetElement(i, j) for j in range(3)] for i in range(3)])
    # VTK's view matrix rows are (right, up, -forward).
    np.testing.assert_allclose(rows, np.stack([right, up, -forward]), atol=1e-12)
    np.testing.assert_allclose(vcam.GetDirectionOfProjection(), forward, atol=1e-12)


def test_camera_from_plotter_and_unsupported_settings():
    plotter = pv.Plotter(off_screen=True, window_size=(64, 48))
    cam = Camera(position=(0, -50, 0), focal_point=(0, 0, 0), width=64, height=48)
    apply_camera(cam, plotter)
    assert plotter.camera_set
    assert camera_from_vtk(plotter, 64, 48) == cam
    vcam = plotter.renderer.GetActiveCamera()
    vcam.SetUseHorizontalViewAngle(True)
    with pytest.raises(ValueError, match="horizontal"):
        camera_from_vtk(vcam, 64, 48)
    vcam.SetUseHorizontalViewAngle(False)
    vcam.SetWindowCenter(0.1, 0.0)
    with pytest.raises(ValueError, match="off-centre"):
        camera_from_vtk(vcam, 64, 48)
    plotter.close()
    with pytest.raises(TypeError):
        apply_camera(cam, "not a camera")


@pytest.mark.parametrize("parallel", [False, True])
def test_clipping_range_contains_the_box(parallel):
    cam = Camera(position=(40, -60, 30), focal_point=(0, 0, 0), parallel_projection=parallel,
                 parallel_scale=20)
    box = ((-10, 12), (-8, 9), (-5, 6))
    near, far = clipping_range(cam, box)
    corners = np.array(np.meshgrid(*box, indexing="ij")).reshape(3, -1).T
    d = cam.depth_of(corners)
    assert near < d.min() and far > d.max()
    assert far - near < 1.01 * (d.max() - d.min())  # tight: depth precision
    if not parallel:
        assert near > 0


# -- depth read-back -----------------------------------------------------------------------------
@pytest.mark.parametrize("parallel", [False, True])
def test_zbuffer_to_depth_on_a_plane_at_known_depth(parallel):
    """A plane facing the camera at distance 30 must read back as depth 30 at every pixel."""
    w = h = 64
    cam = Camera(position=(0, 0, 50), focal_point=(0, 0, 0), view_up=(0, 1, 0), view_angle=30,
                 width=w, height=h, parallel_projection=parallel, parallel_scale=10)
    plane = pv.Plane(center=(0, 0, 20), direction=(0, 0, 1), i_size=200, j_size=200)
    plotter = pv.Plotter(off_screen=True, window_size=(w, h))
    plotter.add_mesh(plane)
    vcam = apply_camera(cam, plotter, bounds=((-10, 10), (-10, 10), (-10, 25)))
    plotter.ren_win.Render()
    z = vtk.vtkFloatArray()
    plotter.ren_win.GetZbufferData(0, 0, w - 1, h - 1, z)
    zbuf = np.asarray(pv.convert_array(z)).reshape(h, w)
    depth = zbuffer_to_depth(zbuf, vcam, cam.aspect)
    plotter.close()
    # 24-bit depth over a ~35-unit range: ≲1e-4 world units.
    np.testing.assert_allclose(depth, 30.0, atol=2e-4)
    assert np.isnan(zbuffer_to_depth(np.ones((2, 2)), vcam, 1.0)).all()


def test_dsr_depth_agrees_with_vtk_depth_buffer_for_the_same_view():
    """Part 7: DSR's depth map and VTK's depth buffer, same camera, same volume.

    A sphere of radius 15 on a 40³ grid: both lie on (approximations of) the trilinear surface,
    within a few hundredths of a voxel of each other – and both within 0.1 h of the true sphere.
    """
    vol = dsr.voxelise(lambda x, y, z: x * x + y * y + z * z - 15.0**2, 40)
    cam = dsr.auto_camera(vol, 0.0, 96, 80)
    ours = dsr.render(vol, cam, iso=0.0, method="exact")
    theirs = render_contour(vol, cam, 0.0, normals=False)
    both = ours.hit_mask & theirs.hit_mask
    assert both.sum() > 0.95 * max(ours.hit_mask.sum(), theirs.hit_mask.sum())
    h = vol.min_spacing
    diff = np.abs(ours.depth[both] - theirs.depth[both]) / h
    assert diff.mean() < 0.03 and np.percentile(diff, 95) < 0.1, (diff.mean(), diff.max())
    # Against the analytic sphere, through the camera's own rays.
    o, d = cam.rays()
    b = np.sum(o * d, -1)
    disc = b * b - (np.sum(o * o, -1) - 15.0**2)
    t = -b - np.sqrt(np.where(disc > 0, disc, np.nan))
    truth = cam.depth_of(o + d * t[..., None])
    ok = both & np.isfinite(truth)
    assert np.abs(theirs.depth[ok] - truth[ok]).mean() / h < 0.1
    assert math.isclose(float(np.nanmin(theirs.depth)), float(np.nanmin(truth)), abs_tol=0.2 * h)


def test_vtk_renders_of_a_volume_without_surface():
    """No crossing at τ: both VTK paths return an empty hit mask over the background."""
    from workbench.vtk.renderers import render_volume_mapper

    vol = dsr.voxelise(lambda x, y, z: x * x + y * y + z * z + 1.0, 16, ((-1, 1),) * 3)
    cam = dsr.auto_camera(vol, 0.0, 48, 40)
    scene = dsr.Scene(background=(0.2, 0.4, 0.6))
    for res in (render_contour(vol, cam, 0.0, scene), render_volume_mapper(vol, cam, 0.0, scene)):
        assert res.rgba.shape == (40, 48, 4) and not res.hit_mask.any()
        assert np.isnan(res.depth).all() and np.isnan(res.normals).all()
        np.testing.assert_allclose(res.rgba[..., :3].reshape(-1, 3).mean(0), (51, 102, 153), atol=1)
    all_nan = Volume(np.full((4, 4, 4), np.nan))
    cam = Camera(position=(10, 10, 10), focal_point=(1.5, 1.5, 1.5), width=16, height=16)
    assert not render_volume_mapper(all_nan, cam, 0.0).hit_mask.any()


def test_loading_npy_needs_no_vtk(tmp_path):
    """Issue 2 part 8: .npy volumes load without VTK (checked in a fresh interpreter)."""
    import subprocess
    import sys

    np.save(tmp_path / "v.npy", np.zeros((3, 4, 5)))
    code = ("import sys; from workbench.vtk.volume_io import load_volume; "
            f"v = load_volume({str(tmp_path / 'v.npy')!r}); "
            "assert v.shape == (3, 4, 5); "
            "bad = [m for m in sys.modules if m.split('.')[0] in ('vtk', 'vtkmodules', 'pyvista')]; "
            "assert not bad, bad")
    subprocess.run([sys.executable, "-c", code], check=True)


@pytest.mark.parametrize("parallel", [False, True])
def test_vtk_camera_moved_in_vtk_gives_the_same_depth_in_dsr(parallel):
    """The other direction of part 7: a camera moved with VTK's own calls (azimuth, elevation,
    roll, zoom), read back by ``camera_from_vtk``, makes DSR see what VTK's depth buffer saw."""
    from workbench.vtk.renderers import _read_zbuffer, contour_plotter

    vol = dsr.voxelise(lambda x, y, z: (x / 14) ** 2 + (y / 10) ** 2 + (z / 7) ** 2 - 1.0, 40)
    w, h = 90, 70
    start = dsr.auto_camera(vol, 0.0, w, h, parallel_projection=parallel)
    plotter, _ = contour_plotter(vol, start, 0.0)
    vcam = plotter.renderer.GetActiveCamera()
    vcam.Azimuth(37.0)
    vcam.Elevation(21.0)
    vcam.Roll(12.0)
    vcam.OrthogonalizeViewUp()
    vcam.Zoom(1.3)
    apply_camera(camera_from_vtk(vcam, w, h), vcam, bounds=vol.bounds)  # tight clipping range
    plotter.ren_win.Render()
    vtk_depth = zbuffer_to_depth(_read_zbuffer(plotter.ren_win, w, h), vcam, w / h)
    cam = camera_from_vtk(vcam, w, h)
    plotter.close()
    ours = dsr.render(vol, cam, method="exact", outputs=("depth", "hit_mask"))
    vtk_hit = np.isfinite(vtk_depth)
    both = ours.hit_mask & vtk_hit
    assert both.sum() > 0.97 * max(ours.hit_mask.sum(), vtk_hit.sum()) > 1000
    diff = np.abs(ours.depth[both] - vtk_depth[both]) / vol.min_spacing
    # The ellipsoid is a separable quadric: both lie on the same planar pieces (see
    # test_agreement), so only float and depth-buffer precision remain.
    assert diff.mean() < 1e-3 and np.percentile(diff, 95) < 5e-3, (diff.mean(), diff.max())
