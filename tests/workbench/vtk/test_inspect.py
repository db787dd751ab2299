"""workbench inspect: state without a window, then the off-screen window driven by key presses."""

from __future__ import annotations

import os
import stat

import numpy as np
import pytest
import pyvista as pv

import dsr
from workbench.cli import main
from workbench.vtk.export import mesh_report
from workbench.vtk.inspect import EXPORT_KEYS, PRINT_KEY, VIEW_KEY, VIEWS, Inspector, InspectState
from workbench.vtk.validate import resolve_source
from workbench.vtk.volume_io import load_volume

pytestmark = pytest.mark.gui


@pytest.fixture(scope="module")
def torus_source():
    return resolve_source("torus", grid=32)


def press(plotter, key: str) -> None:
    """A key press as the interactor delivers it (PyVista's key events observe KeyPressEvent)."""
    iren = plotter.iren.interactor
    iren.SetKeySym(key)
    iren.SetKeyCode(key if len(key) == 1 else "\0")
    iren.KeyPressEvent()


def test_state_views_cycle_and_wrap(torus_source, tmp_path):
    state = InspectState(torus_source, export_dir=tmp_path)
    assert state.view == "dsr"  # DSR is the live view the window opens on
    assert [state.next_view() for _ in VIEWS] == list(VIEWS[1:]) + ["dsr"]
    assert state.mesh.n_cells > 500
    assert "a1 = 12" in state.constants_text and "x*x" in state.infix


def test_state_pick_reports_coordinates_and_f(torus_source, tmp_path):
    state = InspectState(torus_source, export_dir=tmp_path)
    on_surface = state.mesh.points[len(state.mesh.points) // 3]
    info = state.pick(on_surface)
    assert info.point == pytest.approx(tuple(on_surface))
    # A mesh vertex lies on a grid edge where f interpolates linearly to τ = 0: trilinear f
    # there is 0 up to float32 rounding; the exact f is small next to f's scale (~10⁵ here).
    assert abs(info.f_volume) < 1.0
    assert abs(info.f_exact) < 0.05 * np.abs(state.volume.values).max()
    far = state.pick((0.0, 0.0, 0.0))  # the torus' centre: f = (a²+b²)² - 4a²b² = 14161
    assert far.f_exact == pytest.approx((144 + 25) ** 2 - 4 * 144 * 25)
    assert "f =" in far.text() and "(equation)" in far.text()


@pytest.mark.parametrize("fmt", ["stl", "ply", "obj", "vtp"])
def test_state_exports_the_mesh(torus_source, tmp_path, fmt):
    state = InspectState(torus_source, export_dir=tmp_path)
    path = state.export(fmt)
    assert path == tmp_path / f"torus.{fmt}" and path.is_file()
    back = pv.read(path)
    assert back.n_cells == state.mesh.n_cells
    np.testing.assert_allclose(np.asarray(back.bounds), np.asarray(state.mesh.bounds), atol=1e-4)
    assert os.listdir(tmp_path) == [f"torus.{fmt}"]  # no temporary file left behind


@pytest.mark.parametrize("fmt", sorted(EXPORT_KEYS.values()))
def test_exports_get_the_usual_permissions(torus_source, tmp_path, fmt):
    # The old recipe (mkstemp) made 0600 exports; the shared one follows the umask like open().
    saved = os.umask(0o022)
    try:
        path = InspectState(torus_source, export_dir=tmp_path / "new").export(fmt)
    finally:
        os.umask(saved)
    assert stat.S_IMODE(os.stat(path).st_mode) == 0o644


def test_state_exports_the_volume(torus_source, tmp_path):
    state = InspectState(torus_source, export_dir=tmp_path)
    back = load_volume(state.export("vti"))
    np.testing.assert_array_equal(back.values, state.volume.values)
    assert back.origin == state.volume.origin and back.spacing == state.volume.spacing
    with pytest.raises(ValueError, match="unknown export format"):
        state.export("xyz")


def test_window_keys_switch_views_and_export(torus_source, tmp_path):
    state = InspectState(torus_source, export_dir=tmp_path)
    inspector = Inspector(state, off_screen=True, window_size=(240, 200))
    pl = inspector.plotter
    try:
        pl.show(auto_close=False)
        assert state.view == "dsr"
        assert "DSR" in inspector.status_text.GetText(inspector.status_text.LowerLeft)
        # The window shows the DSR render of the current camera pixel for pixel (away from the
        # text in the corners).
        expected = dsr.render(state.volume, inspector.current_camera(), iso=0.0).rgba[..., :3]
        shown = pl.screenshot(return_img=True)
        band = slice(40, 160)
        assert np.mean(np.all(shown[band] == expected[band], axis=-1)) > 0.995
        press(pl, VIEW_KEY)
        assert state.view == "mesh"
        mesh_frame = pl.screenshot(return_img=True)
        assert not np.array_equal(shown, mesh_frame)
        assert inspector.mesh_actor.GetVisibility() and not inspector.dsr_view.actor.GetVisibility()
        press(pl, VIEW_KEY)
        assert state.view == "vtk-contour"
        press(pl, VIEW_KEY)
        assert state.view == "vtk-volume"
        assert inspector.current_image is not None and inspector.current_image.shape == (200, 240, 4)
        assert "rendered in" in inspector.status_text.GetText(inspector.status_text.LowerLeft)
        press(pl, VIEW_KEY)
        assert state.view == "dsr" and inspector.current_image is None
        assert not inspector.image_actor.GetVisibility() and inspector.dsr_view.actor.GetVisibility()
        assert not inspector.mesh_actor.GetVisibility()
        for key, fmt in EXPORT_KEYS.items():
            press(pl, key)
            assert (tmp_path / f"torus.{fmt}").is_file(), key
        assert "wrote" in inspector.pick_text.GetText(inspector.pick_text.UpperRight)
        press(pl, PRINT_KEY)
        printed = tmp_path / "torus-print.stl"
        report = mesh_report(pv.read(printed))
        assert report.watertight and max(report.extent) == pytest.approx(50.0, rel=1e-5)
        assert "watertight" in inspector.pick_text.GetText(inspector.pick_text.UpperRight)
        assert "x*x" in inspector.equation_text.GetText(inspector.equation_text.UpperLeft)
    finally:
        inspector.close()


def test_volume_mapper_view_says_it_is_working_before_it_blocks(torus_source, tmp_path, monkeypatch):
    state = InspectState(torus_source, export_dir=tmp_path)
    inspector = Inspector(state, off_screen=True, window_size=(160, 120))
    seen = []
    real = state.image

    def image(view, camera):
        # What the window showed when the slow render started.
        seen.append(inspector.status_text.GetText(inspector.status_text.LowerLeft))
        return real(view, camera)

    monkeypatch.setattr(state, "image", image)
    try:
        inspector.plotter.show(auto_close=False)
        while state.view != "vtk-volume":
            press(inspector.plotter, VIEW_KEY)
        said = " ".join(seen[-1].split())
        assert "working: VTK GPU volume mapper" in said and "takes seconds" in said
    finally:
        inspector.close()


def test_live_dsr_follows_a_drag_at_reduced_resolution_then_full(torus_source, tmp_path):
    state = InspectState(torus_source, export_dir=tmp_path)
    inspector = Inspector(state, off_screen=True, window_size=(320, 240))
    pl = inspector.plotter
    try:
        pl.show(auto_close=False)
        view = inspector.dsr_view
        view.interactive_budget = 60.0  # the resolution stays at interactive_scale, whatever the load
        before = pl.screenshot(return_img=True).copy()
        renders = view.renders
        iren = pl.iren.interactor
        iren.InvokeEvent("StartInteractionEvent")
        for step in range(3):  # a drag: three camera moves, one frame each
            pl.camera.azimuth = 10.0 * (step + 1)
            pl.render()
            assert view.result.rgba.shape[:2] == (120, 160)
        assert view.renders == renders + 3
        dragged = pl.screenshot(return_img=True)
        assert np.count_nonzero(np.any(dragged != before, axis=-1)) > 500  # it follows
        iren.InvokeEvent("EndInteractionEvent")
        assert view.result.rgba.shape[:2] == (240, 320)
        expected = dsr.render(state.volume, inspector.current_camera(), iso=0.0).rgba[..., :3]
        shown = pl.screenshot(return_img=True)
        band = slice(40, 170)  # away from the text at the top and bottom
        assert np.mean(np.all(shown[band] == expected[band], axis=-1)) > 0.995
    finally:
        inspector.close()


def test_window_pick_shows_f(torus_source, tmp_path):
    state = InspectState(torus_source, export_dir=tmp_path)
    inspector = Inspector(state, off_screen=True, window_size=(200, 200))
    pl = inspector.plotter
    try:
        pl.show(auto_close=False)
        hit = dsr.render(state.volume, inspector.current_camera(), outputs="hit_mask").hit_mask
        rows, cols = np.nonzero(hit)
        r, c = rows[len(rows) // 2], cols[len(cols) // 2]
        # DSR view: the hit under the mouse.
        info = inspector.pick_pixel(int(c), int(199 - r))  # VTK: y from the bottom
        assert info is not None and "f =" in inspector.pick_text.GetText(inspector.pick_text.UpperRight)
        assert abs(info.f_volume) < 0.02 * np.abs(state.volume.values).max()
        assert inspector.pick_pixel(0, 0) is None  # the corner: background
        # Mesh view: VTK's cell picker on the contour mesh.
        press(pl, VIEW_KEY)
        state.last_pick = None
        pl.iren.picker.Pick(float(c), float(199 - r), 0.0, pl.renderer)
        assert state.last_pick is not None
        assert "f =" in inspector.pick_text.GetText(inspector.pick_text.UpperRight)
        # The picked point is on the contour mesh, so f there is small next to f's scale.
        assert abs(state.last_pick.f_volume) < 0.02 * np.abs(state.volume.values).max()
        assert np.linalg.norm(np.subtract(state.last_pick.point, info.point)) < 2 * max(state.volume.spacing)
    finally:
        inspector.close()


def test_cli_screenshot(tmp_path, capsys):
    out = tmp_path / "shot.png"
    assert main(["inspect", "heart", "--grid", "24", "--size", "160x120", "--view", "dsr",
                 "--screenshot", str(out), "--export-dir", str(tmp_path)]) == 0
    from PIL import Image

    with Image.open(out) as im:
        assert im.size == (160, 120)
        assert np.asarray(im.convert("L")).max() > 100  # something lit is in the frame
    assert "dsr view" in capsys.readouterr().out


def test_cli_bad_source(capsys):
    assert main(["inspect", "no-such-surface", "--screenshot", "x.png"]) == 2
    assert "unknown SOURCE" in capsys.readouterr().err


def test_every_view_leaves_the_pole_cells_of_a_tree_out(tmp_path):
    # Issue 13: 1/((x - 3)(y + z)) has no zero set – no view may draw its two pole planes – and
    # 1/x - y keeps its hyperbola branches but not the pole plane x = 0.
    from ga import X, Y, Z, const
    from workbench.render import voxelise_expr
    from workbench.vtk.validate import Source

    dom = ((-10.0, 10.0),) * 3
    planes = const("a1", 1.0) / ((X - const("a2", 3.0)) * (Y + Z))
    vol = voxelise_expr(planes, 32, dom)
    state = InspectState(Source(label="planes", volume=vol, iso=0.0, expr=planes), export_dir=tmp_path)
    assert state.cell_mask is not None and state.cell_mask.any()
    assert state.mesh.n_cells == 0  # every contour triangle lies in a pole cell
    cam = dsr.Camera.fit(dom, 64, 48, direction=(-1.0, -0.7, -0.5))
    background = dsr.render(vol, cam, iso=0.0, cell_mask=np.ones_like(state.cell_mask)).rgba
    assert dsr.render(vol, cam, iso=0.0).hit_mask.sum() > 500  # unmasked, the planes are drawn
    for view in ("dsr", "vtk-contour"):
        assert np.array_equal(state.image(view, cam)[..., :3], background[..., :3]), view

    branches = const("a1", 1.0) / X - Y
    vol = voxelise_expr(branches, 32, dom)
    # resolve_source brings the mask along; the inspector uses it as it is.
    given = Source(label="branches", volume=vol, iso=0.0, expr=branches,
                   cell_mask=np.zeros(tuple(n - 1 for n in vol.shape), dtype=bool))
    assert InspectState(given, export_dir=tmp_path).cell_mask is given.cell_mask
    state = InspectState(Source(label="branches", volume=vol, iso=0.0, expr=branches), export_dir=tmp_path)
    inspector = Inspector(state, off_screen=True, window_size=(160, 120))
    try:
        inspector.plotter.show(auto_close=False)
        camera = inspector.current_camera()
        live = inspector.dsr_view.result
        masked = dsr.render(vol, camera, iso=0.0, outputs=("rgba", "hit_mask"), cell_mask=state.cell_mask)
        unmasked = dsr.render(vol, camera, iso=0.0, outputs=("rgba", "hit_mask"))
        assert masked.hit_mask.sum() > 200 and (unmasked.hit_mask & ~masked.hit_mask).sum() > 20
        assert np.array_equal(live.rgba, masked.rgba)  # the live view is the masked render
    finally:
        inspector.close()
