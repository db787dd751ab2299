"""The PyVista front door: add_dsr follows the camera and is composited by depth; pv.ImageData
is accepted as a volume with its world coordinates; RenderResult shows itself as PNG."""

from __future__ import annotations

import io

import numpy as np
import pytest
import pyvista as pv
import vtk
from vtk.util.numpy_support import vtk_to_numpy

import dsr
from workbench.vtk import add_dsr, as_volume
from workbench.vtk.bridge import camera_from_vtk, imagedata_to_volume
from workbench.vtk.plotting import resolve_volume, window_depth

pytestmark = pytest.mark.gui
pv.OFF_SCREEN = True

RED = np.array([255, 0, 0])


def plotter(size=300) -> pv.Plotter:
    pv.global_theme.multi_samples = 0
    pl = pv.Plotter(off_screen=True, window_size=(size, size))
    pl.disable_anti_aliasing()
    pl.set_background("white")
    return pl


def zbuffer(pl) -> np.ndarray:
    w, h = pl.window_size
    arr = vtk.vtkFloatArray()
    pl.ren_win.GetZbufferData(0, 0, w - 1, h - 1, arr)
    return vtk_to_numpy(arr).reshape(h, w)[::-1]  # row 0 at the top, as DSR's


def is_red(pixels: np.ndarray) -> np.ndarray:
    p = pixels.astype(int)
    return (p[..., 0] > 80) & (p[..., 1] < 40) & (p[..., 2] < 40)


def test_a_mesh_crossing_the_dsr_surface_is_in_front_on_one_side_and_behind_on_the_other():
    # The torus of the library lies in the xy plane; the camera looks down -z.  The rod rises
    # through it: at the left crossing (x < 0) it is below the tube, at the right one above.
    pl = plotter(400)
    view = add_dsr(pl, "torus", grid=40)
    rod = pv.Line((-30.0, 0.0, -20.0), (30.0, 0.0, 20.0)).tube(radius=1.5, n_sides=24)
    pl.add_mesh(rod, color="red", lighting=False)
    pl.camera_position = "xy"
    pl.reset_camera()
    img = pl.screenshot(return_img=True)
    res = view.result
    assert res is not None and res.rgba.shape == (400, 400, 4)

    # Where the rod and the surface share a pixel, which one shows is the one nearer the eye.
    rod_pl = plotter(400)
    rod_pl.add_mesh(rod, color="red", lighting=False)
    rod_pl.camera_position = pl.camera_position
    rod_pl.renderer.GetActiveCamera().SetClippingRange(pl.renderer.GetActiveCamera().GetClippingRange())
    rod_img = rod_pl.screenshot(return_img=True)
    rod_depth = zbuffer(rod_pl)
    rod_pl.close()
    rod_mask = is_red(rod_img)
    zw = window_depth(res.depth, pl.renderer.GetActiveCamera(), 1.0)
    both = rod_mask & np.isfinite(zw)
    cols = np.nonzero(both.any(axis=0))[0]
    left, right = both[:, cols[cols < 200]], both[:, cols[cols >= 200]]
    assert left.sum() > 200 and right.sum() > 200
    dsr_in_front = both & (zw < rod_depth)
    rod_in_front = both & (rod_depth < zw)
    shown_red = is_red(img)
    # Left crossing: the surface is in front and covers the rod; right crossing: the rod shows.
    assert dsr_in_front[:, :200].sum() > 200 and rod_in_front[:, 200:].sum() > 200
    assert not shown_red[dsr_in_front].any()
    assert shown_red[rod_in_front].all()
    # And the depth buffer holds the DSR depth where only the surface is.
    only = np.isfinite(zw) & ~rod_mask
    np.testing.assert_allclose(zbuffer(pl)[only], zw[only], atol=2.0 / (1 << 24))
    pl.close()


def test_the_view_follows_the_camera_and_renders_only_when_it_moves():
    pl = plotter(200)
    view = add_dsr(pl, "torus", grid=32)
    first = pl.screenshot(return_img=True).copy()
    assert view.renders == 1
    pl.render()
    assert view.renders == 1  # same camera, same size: nothing to redo
    pl.camera.azimuth = 40.0
    pl.camera.elevation = 30.0
    pl.render()
    second = pl.screenshot(return_img=True)
    assert view.renders == 2
    assert np.count_nonzero(np.any(first != second, axis=-1)) > 1000
    expected = camera_from_vtk(pl.renderer.GetActiveCamera(), 200, 200)
    assert np.allclose(view.result.camera.position, expected.position)
    # DSR of that camera, rendered alone, is what the window shows where the surface is.
    alone = dsr.render(view.volume, expected, iso=view.iso)
    hit = alone.hit_mask
    assert np.abs(second[hit].astype(int) - alone.rgba[hit, :3].astype(int)).max() <= 1
    pl.close()


def test_dragging_renders_at_reduced_resolution_and_release_at_full():
    pl = plotter(240)
    view = add_dsr(pl, "torus", grid=32, interactive_scale=0.5, interactive_budget=60.0)
    pl.show(auto_close=False)
    iren = pl.iren.interactor
    iren.InvokeEvent("StartInteractionEvent")
    assert view.interacting
    pl.camera.azimuth = 25.0
    pl.render()
    assert view.result.rgba.shape[:2] == (120, 120)
    iren.InvokeEvent("EndInteractionEvent")  # the release renders a full frame by itself
    assert not view.interacting
    assert view.result.rgba.shape[:2] == (240, 240)
    pl.close()


def test_drag_resolution_adapts_to_the_time_budget():
    pl = plotter(240)
    view = add_dsr(pl, "torus", grid=32, interactive_scale=0.5, interactive_budget=1e-7)
    pl.show(auto_close=False)
    view.interacting = True
    sizes = []
    for step in range(8):
        pl.camera.azimuth = 5.0 * (step + 1)
        pl.render()
        sizes.append(view.result.rgba.shape[1])
    assert sizes[0] == 120  # starts at interactive_scale
    assert sizes == sorted(sizes, reverse=True) and sizes[-1] == round(240 * view.min_scale)
    view.interacting = False
    pl.render()
    assert view.result.rgba.shape[:2] == (240, 240)
    pl.close()


def test_the_drag_budget_is_what_the_frame_rate_leaves_after_vtk():
    pl = plotter(200)
    view = add_dsr(pl, "torus", grid=32, interactive_fps=10.0)
    pl.show(auto_close=False)
    pl.camera.azimuth = 10.0
    pl.render()
    assert view.frame_seconds >= view.last_render_seconds > 0.0
    vtk_share = view.frame_seconds - view.last_render_seconds
    assert view.dsr_budget() == pytest.approx(max(0.004, 0.1 - vtk_share))
    view.interactive_budget = 0.5
    assert view.dsr_budget() == 0.5
    pl.close()


def test_the_quad_covers_only_the_hits_rectangle():
    pl = plotter(200)
    view = add_dsr(pl, "torus", grid=32)
    pl.show(auto_close=False)
    hit = np.isfinite(view.result.depth)
    rows, cols = np.nonzero(hit)
    tc = vtk_to_numpy(view.actor.GetMapper().GetInput().GetPointData().GetTCoords())
    assert tc[:, 0].min() == pytest.approx(cols.min() / 200) and tc[:, 0].max() == pytest.approx((cols.max() + 1) / 200)
    assert tc[:, 1].min() == pytest.approx((200 - rows.max() - 1) / 200)
    assert tc[:, 1].max() == pytest.approx((200 - rows.min()) / 200)
    pl.close()


def test_wavelet_keeps_its_world_coordinates():
    wavelet = pv.Wavelet()
    assert wavelet.extent[0] == -10  # the case the bridge used to get wrong
    volume = as_volume(wavelet)
    assert volume.bounds == ((-10.0, 10.0), (-10.0, 10.0), (-10.0, 10.0))
    # Sample (i, j, k) of the volume is VTK's point at the same world position.
    point = np.array([3.0, -7.0, 5.0])
    idx = np.rint((point - np.asarray(volume.origin)) / np.asarray(volume.spacing)).astype(int)
    assert volume.values[tuple(idx)] == pytest.approx(wavelet.point_data["RTData"][wavelet.find_closest_point(point)])
    # DSR's silhouette lies on VTK's contour of the same grid, seen by the same camera.
    iso = 150.0
    pl = plotter(200)
    add_dsr(pl, wavelet, iso=iso)
    pl.camera_position = "xy"
    pl.reset_camera()
    dsr_img = pl.screenshot(return_img=True)
    pos = pl.camera_position
    pl.close()
    ref = plotter(200)
    ref.add_mesh(wavelet.contour([iso]), color="red", lighting=False)
    ref.camera_position = pos
    ref_img = ref.screenshot(return_img=True)
    ref.close()
    a = np.any(dsr_img < 250, axis=-1)
    b = is_red(ref_img)
    iou = (a & b).sum() / (a | b).sum()
    assert iou > 0.95


def test_shifted_extent_vti_loads_at_its_world_position(tmp_path):
    from workbench.vtk.volume_io import load_volume

    image = vtk.vtkImageData()
    image.SetExtent(4, 13, -3, 6, 2, 9)
    image.SetOrigin(1.0, 2.0, 3.0)
    image.SetSpacing(0.5, 0.25, 2.0)
    grid = pv.wrap(image)
    x, y, z = grid.points.T
    grid.point_data["f"] = (x - 4.0) ** 2 + y + z
    path = tmp_path / "shifted.vti"
    grid.save(path)
    volume = load_volume(path)
    assert volume.origin == (1.0 + 4 * 0.5, 2.0 - 3 * 0.25, 3.0 + 2 * 2.0)
    assert volume.bounds == tuple(zip(grid.bounds[::2], grid.bounds[1::2]))
    i, j, k = 3, 5, 2
    world = np.asarray(volume.origin) + np.array([i, j, k]) * np.asarray(volume.spacing)
    assert volume.values[i, j, k] == pytest.approx((world[0] - 4.0) ** 2 + world[1] + world[2])


def test_imagedata_accepted_wherever_a_volume_is(tmp_path):
    wavelet = pv.Wavelet()
    vol, iso, _ = resolve_volume(wavelet, iso=150.0)
    assert vol.shape == (21, 21, 21) and iso == 150.0
    assert as_volume(vol) is vol
    plain = vtk.vtkImageData()
    plain.DeepCopy(wavelet)
    assert as_volume(plain).bounds == vol.bounds
    with pytest.raises(TypeError, match="dsr.Volume, pyvista.ImageData"):
        as_volume(np.zeros((3, 3, 3)))
    with pytest.raises(TypeError, match="workbench.vtk.as_volume"):
        dsr.render(wavelet, dsr.auto_camera(vol, 150.0, width=8, height=8))


def test_render_result_shows_itself_as_png():
    from PIL import Image

    vol = imagedata_to_volume(pv.Wavelet())
    res = dsr.render(vol, dsr.auto_camera(vol, 150.0, width=37, height=23), iso=150.0)
    png = res._repr_png_()
    decoded = np.asarray(Image.open(io.BytesIO(png)))
    assert decoded.shape == (23, 37, 4)
    np.testing.assert_array_equal(decoded, res.rgba)
    depth_only = dsr.render(vol, res.camera, iso=150.0, outputs="depth")
    assert depth_only._repr_png_() is None


def test_vtk_renderers_take_imagedata_too():
    from workbench.vtk.renderers import contour_mesh, render_contour

    wavelet = pv.Wavelet()
    vol = as_volume(wavelet)
    np.testing.assert_allclose(contour_mesh(wavelet, 150.0).bounds, contour_mesh(vol, 150.0).bounds)
    cam = dsr.auto_camera(vol, 150.0, width=48, height=40)
    np.testing.assert_array_equal(render_contour(wavelet, cam, 150.0).rgba, render_contour(vol, cam, 150.0).rgba)
