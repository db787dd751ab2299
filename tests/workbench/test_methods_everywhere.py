"""Every render method wherever a surface is shown (issue 15, parts 3 and 4): ``evolve --method``
carried by the session into its generations, ``inspect --method analytic`` (the live view on the
tree, no grid), ``add_dsr(method="refine" | "analytic")``, and one-line refusals for a volume."""

from __future__ import annotations

import json

import numpy as np
import pytest
import pyvista as pv

import dsr
from workbench.cli import main
from workbench.evolve.session import SESSION_FILE, Session, SessionParams
from workbench.render import TASK_METHODS, render_generation
from workbench.vtk import add_dsr
from workbench.vtk.inspect import Inspector, InspectState
from workbench.vtk.validate import resolve_source

pytestmark = pytest.mark.gui

def _volume_file(tmp_path):
    path = tmp_path / "ball.npy"
    ax = np.arange(10) - 4.5
    x, y, z = np.meshgrid(ax, ax, ax, indexing="ij")
    np.save(path, (x * x + y * y + z * z - 9.0).astype(np.float32))
    return path


# -- evolve ---------------------------------------------------------------------------------------
def test_session_method_round_trips_and_old_files_load(tmp_path):
    session = Session.from_library(seed=1, params=SessionParams(population=4, method="refine"), directory=tmp_path)
    session.save()
    data = json.loads((tmp_path / SESSION_FILE).read_text())
    assert data["params"]["method"] == "refine"
    assert Session.load(str(tmp_path)).params.method == "refine"
    # a session written before the field existed renders linear
    del data["params"]["method"]
    (tmp_path / SESSION_FILE).write_text(json.dumps(data))
    assert Session.load(str(tmp_path)).params.method == "linear"
    data["params"]["method"] = "cubic"
    (tmp_path / SESSION_FILE).write_text(json.dumps(data))
    with pytest.raises(Exception, match="method must be one of"):
        Session.load(str(tmp_path))
    with pytest.raises(ValueError, match="method must be one of"):
        SessionParams(method="cubic")


def test_generation_renders_by_the_session_method(tmp_path):
    session = Session.from_library(["sphere", "torus"], seed=2, params=SessionParams(population=2, grid=12))
    individuals = session.current.individuals
    tiles = {m: render_generation(individuals, grid=12, size=40, progress=False, method=m) for m in TASK_METHODS}
    for m, (tile, _) in tiles.items():
        assert not tile.error and tile.hit_mask.any(), m
    assert tiles["refine"][0].counters["refined"] > 0 and "refined" not in tiles["linear"][0].counters
    assert "cells_visited" in tiles["linear"][0].counters
    # analytic needs no grid: the same surface, not the same pixels
    assert not np.array_equal(tiles["analytic"][0].rgba, tiles["linear"][0].rgba)
    with pytest.raises(ValueError, match="method"):
        render_generation(individuals, grid=12, size=40, progress=False, method="cubic")


def test_evolve_cli_method_new_and_resumed(tmp_path, monkeypatch, capsys):
    from workbench.cli import build_parser
    from workbench.cli.commands.evolve import open_session

    monkeypatch.setenv("WORKBENCH_EVOLVE_OFFSCREEN", "1")  # the window renders one frame and closes
    argv = ["evolve", "--population", "4", "--grid", "12", "--tile", "40", "--window", "160x80",
            "--session", str(tmp_path / "s")]
    assert main(argv + ["--method", "analytic"]) == 0
    assert Session.load(str(tmp_path / "s")).params.method == "analytic"
    # (the window's process keeps the session's lock: resuming is checked on open_session)
    parser = build_parser()
    session, resumed = open_session(parser.parse_args(argv))
    assert resumed and session.params.method == "analytic"  # no --method: the session keeps its own
    session, _ = open_session(parser.parse_args(argv + ["--method", "refine"]))
    assert session.params.method == "refine"  # given: it wins
    session, resumed = open_session(parser.parse_args(argv[:-1] + [str(tmp_path / "t")]))
    assert not resumed and session.params.method == "linear"
    with pytest.raises(SystemExit) as exit_:
        main(argv + ["--method", "cubic"])
    assert exit_.value.code == 2 and "invalid choice" in capsys.readouterr().err


def test_gui_key_cycles_the_method_and_rerenders(tmp_path):
    from workbench.evolve.gui import KEYS, EvolveApp

    assert KEYS["d"][0] == "cycle_method"
    session = Session.from_library(["sphere", "torus"], seed=3, directory=tmp_path,
                                   params=SessionParams(population=2, grid=12, tile=40))
    app = EvolveApp(session, window_size=(160, 80), off_screen=True, progress=False, workers=1)
    try:
        app.show_generation()
        before = [t.rgba.copy() for t in app.tiles[session.current_id]]
        seen = [app.cycle_method() for _ in TASK_METHODS]
        assert seen == list(TASK_METHODS[1:]) + [TASK_METHODS[0]]  # exact, refine, analytic, linear
        assert "render method: linear" in app._status.GetInput()
        app._update_status()
        assert "view: dsr (linear)" in app._status.GetInput()
        assert app.cycle_method() == "exact" and app.cycle_method() == "refine"
        tiles = app.tiles[session.current_id]
        assert all(t.counters["refined"] > 0 for t in tiles)  # re-rendered by refine
        assert any(not np.array_equal(a, t.rgba) for a, t in zip(before, tiles))
        assert json.loads((tmp_path / SESSION_FILE).read_text())["params"]["method"] == "refine"
    finally:
        app.close()


# -- inspect --------------------------------------------------------------------------------------
def test_inspect_analytic_live_view_renders_on_the_tree(tmp_path):
    state = InspectState(resolve_source("torus", grid=16), export_dir=tmp_path, method="analytic")
    inspector = Inspector(state, off_screen=True, window_size=(160, 120))
    try:
        inspector.plotter.show(auto_close=False)
        res = inspector.dsr_view.result
        assert res is not None and res.hit_mask is None and np.isfinite(res.depth).any()
        assert "cells_visited" not in res.counters or res.counters["cells_visited"] == 0  # no grid marched
        # the hits are on the true torus, not on the 16³ grid's
        from ga import compile_expr

        points = res.world_points()[np.isfinite(res.depth)]
        f = compile_expr(state.source.expr)(*points.T)
        scale = np.abs(compile_expr(state.source.expr)(*(points * 1.1).T)).mean()
        assert np.abs(f).max() < 1e-3 * scale
        shot = inspector.screenshot(str(tmp_path / "analytic.png"))
        assert "method analytic" in inspector.status_text.GetText(0)
    finally:
        inspector.close()
    from PIL import Image

    with Image.open(shot) as im:
        pixels = np.asarray(im.convert("L"))
    assert pixels.max() > 100 and (pixels > 60).mean() > 0.05  # a lit surface fills part of the frame
    # the image views of the state: analytic for dsr, the volume's for the VTK ones
    camera = dsr.auto_camera(state.volume, state.iso, width=48, height=40)
    analytic, contour = state.image("dsr", camera), state.image("vtk-contour", camera)
    assert analytic.shape == contour.shape == (40, 48, 4) and (analytic[..., 3] > 0).any()


def test_inspect_cli_analytic_screenshot_and_volume_refusals(tmp_path, capsys):
    out = tmp_path / "shot.png"
    assert main(["inspect", "heart", "--grid", "16", "--size", "96x80", "--view", "dsr", "--method", "analytic",
                 "--screenshot", str(out), "--export-dir", str(tmp_path)]) == 0
    assert out.exists()
    src = _volume_file(tmp_path)
    for method in ("refine", "analytic"):
        assert main(["inspect", str(src), "--iso", "0", "--method", method, "--screenshot",
                     str(tmp_path / "v.png")]) == 2
        err = capsys.readouterr().err.strip()
        assert err.count("\n") == 0 and method in err and "volume" in err and "Traceback" not in err


# -- add_dsr --------------------------------------------------------------------------------------
@pytest.mark.parametrize("method", ["refine", "analytic"])
@pytest.mark.parametrize("kind", ["name", "tree"])
def test_add_dsr_renders_trees_by_every_method(method, kind):
    from ga import library

    source = "sphere" if kind == "name" else library.get("torus").expr
    pl = pv.Plotter(off_screen=True, window_size=(80, 64))
    try:
        view = add_dsr(pl, source, method=method, grid=12)
        pl.screenshot(return_img=True)
        assert view.renders >= 1 and np.isfinite(view.result.depth).any()
        assert view.result.counters.get("refined", 0) > 0 if method == "refine" else "refined" not in view.result.counters
    finally:
        pl.close()


def test_add_dsr_refuses_tree_methods_for_a_volume():
    vol = dsr.voxelise(lambda x, y, z: x * x + y * y + z * z - 100.0, 10)
    pl = pv.Plotter(off_screen=True, window_size=(40, 40))
    try:
        for method in ("refine", "analytic"):
            with pytest.raises(ValueError, match="equation"):
                add_dsr(pl, vol, method=method)
        with pytest.raises(ValueError, match="method must be one of"):
            add_dsr(pl, vol, method="cubic")
    finally:
        pl.close()
