"""The evolve window driven off-screen as a person would: clicks and key presses."""

from __future__ import annotations

import json
import os
import stat

import numpy as np
import pytest
import pyvista as pv

from ga import X, Y, Z, const
from workbench.evolve.session import SESSION_FILE, Session, SessionParams

pytestmark = [pytest.mark.gui, pytest.mark.xdist_group("gui")]


def _equations(n):
    # Spheres and ellipsoids of different sizes: every tile shows a surface.
    out = []
    for k in range(n):
        r2 = 60.0 + 25.0 * (k % 7)
        out.append(X * X + const("a2", 1.0 + 0.5 * (k % 3)) * Y * Y + Z * Z - const("a1", r2))
    return out


@pytest.fixture
def app(tmp_path):
    from workbench.evolve.gui import EvolveApp

    session = Session.from_equations(_equations(6), seed=5, directory=tmp_path,
                                     params=SessionParams(population=6, grid=16, tile=60))
    app = EvolveApp(session, window_size=(300, 200), off_screen=True, progress=False, workers=2)
    yield app
    app.close()


def _saved(tmp_path):
    return json.loads((tmp_path / SESSION_FILE).read_text())


def test_layout_and_first_render(app):
    assert app.shape == (2, 3)
    assert app.tile_size() == (100, 100)
    image = app.screenshot()
    assert image.shape == (200, 300, 3)
    # Every tile shows its surface (a bright blob in the middle of each subplot).
    for i in range(6):
        x, y = app.centre_of(i)
        assert image[200 - y, x].max() > 60, f"tile {i} is dark at its centre"


def test_choose_three_breed_back_save(app, tmp_path):
    before = app.screenshot()
    for i in (4, 0, 2):
        app.mouse_click(*app.centre_of(i))
    assert app.selection.ranking == [4, 0, 2]
    assert app.session.current.ranking == [4, 0, 2]
    assert _saved(tmp_path)["generations"][0]["ranking"] == [4, 0, 2]  # autosaved on the click
    after = app.screenshot()
    # The badge (top right of each chosen subplot) changed the pixels there, and only there.
    for i in range(6):
        r, c = divmod(i, 3)
        box = (slice(r * 100 + 2, r * 100 + 22), slice(c * 100 + 75, c * 100 + 98))
        changed = np.abs(after[box].astype(int) - before[box].astype(int)).sum(axis=2) > 60
        assert changed.mean() > 0.1 if i in (4, 0, 2) else changed.mean() == 0, i
    app.mouse_click(*app.centre_of(0))  # unchoose: 2 moves up
    assert app.selection.ranking == [4, 2] and app.selection.badge(2) == 2
    app.mouse_click(*app.centre_of(0))
    assert app.selection.ranking == [4, 2, 0]

    app.key("n")  # breed
    assert app.session.current_id == 1 and len(app.session.generations) == 2
    assert app.selection.ranking == []
    assert len(app.tiles[1]) == 6 and all(t.rgba.shape == (100, 100, 4) for t in app.tiles[1])
    saved = _saved(tmp_path)
    assert saved["current"] == 1 and len(saved["generations"]) == 2  # autosaved on the generation
    sheets = app.flush()  # contact sheets are written in the background
    assert sorted(os.path.basename(p) for p in sheets) == ["gen-0000.png", "gen-0001.png"]
    assert os.path.exists(tmp_path / "generations" / "gen-0000.png")
    assert os.path.exists(tmp_path / "generations" / "gen-0001.png")
    kept = app.session.current.individuals[0]
    assert kept.op == "k5" and kept.expr == app.session.generations[0].individuals[4].expr

    app.mouse_click(*app.centre_of(1))
    app.key("b")  # back: generation 0 with its ranking and badges
    assert app.session.current_id == 0 and app.selection.ranking == [4, 2, 0]
    assert app.session.generations[1].ranking == [1]  # the ranking of 1 was kept
    app.key("f")
    assert app.session.current_id == 1 and app.selection.ranking == [1]
    app.key("b")

    app.key("s")
    loaded = Session.load(tmp_path)
    assert loaded.to_json() == app.session.to_json()
    assert loaded.current_id == 0 and loaded.current.ranking == [4, 2, 0]


def test_breed_without_ranking_says_so(app):
    app.key("n")
    assert app.session.current_id == 0 and len(app.session.generations) == 1
    assert "choose" in app.messages[-1]


def test_drag_turns_all_views_and_chooses_nothing(app):
    start = app.centre_of(1)
    first = app.tiles[0][0].camera.frame()[0]
    app.mouse_drag(start, (start[0] + 40, start[1] + 15))
    assert app.selection.ranking == []
    cams = [app.renderers[i].GetActiveCamera() for i in range(6)]
    dirs = [np.subtract(c.GetFocalPoint(), c.GetPosition()) for c in cams]
    dirs = [d / np.linalg.norm(d) for d in dirs]
    assert not np.allclose(dirs[0], first, atol=1e-3)  # it turned
    for d in dirs[1:]:
        np.testing.assert_allclose(d, dirs[0], atol=1e-9)  # all turned alike
    # The DSR images were re-rendered for the new view.
    np.testing.assert_allclose(app.tiles[0][3].camera.frame()[0], dirs[3], atol=1e-6)


def test_toggle_mesh_view_and_help_and_lineage(app, tmp_path):
    base = app.screenshot()
    app.key("t")
    assert app.mode == "mesh"
    assert all(a is not None and a.GetVisibility() for a in app._mesh_actors[:6])
    mesh_view = app.screenshot()
    # The mesh shows the same surface where DSR did: the silhouettes agree closely.
    lit_dsr, lit_mesh = base.max(axis=2) > 70, mesh_view.max(axis=2) > 70
    assert (lit_dsr & lit_mesh).sum() / max(1, (lit_dsr | lit_mesh).sum()) > 0.8
    app.key("t")
    assert app.mode == "dsr" and not any(a.GetVisibility() for a in app._mesh_actors[:6])
    app.key("h")
    assert app.help_shown and app._help.GetVisibility()
    app.key("h")
    app.mouse_click(*app.centre_of(3))
    app.key("l")
    assert app.lineage_shown
    assert os.path.exists(tmp_path / "lineage" / "gen-0000-004.png")
    shown = app.screenshot()
    assert np.abs(shown.astype(int) - base.astype(int)).mean() > 5
    app.mouse_click(10, 10)  # a click closes the lineage view and chooses nothing
    assert not app.lineage_shown and app.selection.ranking == [3]


def test_export_chosen_writes_mesh_volume_equation(app, tmp_path):
    app.mouse_click(*app.centre_of(5))
    saved = os.umask(0o022)
    try:
        written = app.export_chosen()
    finally:
        os.umask(saved)
    assert len(written) == 1
    # Atomic, by the shared recipe: the usual permissions, no temporary file left beside them.
    assert {stat.S_IMODE(os.stat(p).st_mode) for p in written[0].values()} == {0o644}
    directory = os.path.dirname(written[0]["mesh"])
    assert sorted(os.listdir(directory)) == sorted(os.path.basename(p) for p in written[0].values())
    mesh = pv.read(written[0]["mesh"])
    volume = pv.read(written[0]["volume"])
    assert mesh.n_points > 100 and volume.dimensions == (16, 16, 16)
    from ga.files import read_equation_file

    parsed = read_equation_file(written[0]["equation"])
    assert parsed.equations[0] == app.session.current.individuals[5].expr  # exact round trip
    assert parsed.domain_of(0) == app.session.current.individuals[5].domain


def test_inspect_key_opens_workbench_inspect_on_the_chosen(app, monkeypatch):
    launched = []

    class FakePopen:
        def __init__(self, cmd):
            launched.append(cmd)

    import workbench.evolve.gui as gui

    monkeypatch.setattr(gui.subprocess, "Popen", FakePopen)
    app.key("v")
    assert launched == [] and "choose" in app.messages[-1]
    app.mouse_click(*app.centre_of(1))
    app.key("v")
    (cmd,) = launched
    assert cmd[1:4] == ["-m", "workbench.cli", "inspect"] and cmd[4].endswith("gen-0000-002.txt")
    # The command line is one `workbench inspect` accepts.
    from workbench.cli import build_parser

    args = build_parser().parse_args(cmd[3:])
    assert args.command == "inspect" and os.path.exists(args.source)


def test_favourite_key_marks_and_persists(app, tmp_path):
    app.mouse_click(*app.centre_of(2))
    app.key("m")
    assert app.session.favourites == [(0, 2)]
    assert _saved(tmp_path)["favourites"] == [[0, 2]]


def test_picking_every_subplot_of_a_10x10_grid(tmp_path):
    from workbench.evolve.gui import EvolveApp

    session = Session.from_equations(_equations(100), seed=1,
                                     params=SessionParams(population=100, grid=8, tile=20))
    app = EvolveApp(session, window_size=(500, 400), off_screen=True, progress=False)
    try:
        assert app.shape == (10, 10)
        order = list(np.random.default_rng(0).permutation(100))
        for i in order:
            # Near a corner of the subplot, not only the centre: the borders are where VTK's
            # own picking goes wrong.
            cx, cy = app.centre_of(i)
            app.mouse_click(cx - 22, cy + 17)
        assert app.selection.ranking == order
        for rank, i in enumerate(order[:5], 1):
            assert app._badges[i].GetVisibility() and app._badges[i].GetInput().strip() == str(rank)
    finally:
        app.close()


def test_resumes_exactly(tmp_path):
    from workbench.evolve.gui import EvolveApp

    session = Session.from_equations(_equations(4), seed=2, directory=tmp_path,
                                     params=SessionParams(population=4, grid=12))
    app = EvolveApp(session, window_size=(200, 200), off_screen=True, progress=False)
    app.mouse_click(*app.centre_of(3))
    app.mouse_click(*app.centre_of(1))
    app.key("n")
    app.mouse_click(*app.centre_of(2))
    app.key("q")
    assert app.closed
    resumed = Session.load(tmp_path)
    again = EvolveApp(resumed, window_size=(200, 200), off_screen=True, progress=False)
    try:
        assert again.session.current_id == 1 and again.selection.ranking == [2]
        assert [i.expr for i in again.session.current.individuals] == [i.expr for i in session.current.individuals]
    finally:
        again.close()


# -- the `evolve` command ------------------------------------------------------------------------
def _args(**kw):
    import argparse

    base = dict(population=20, seed=0, session=None, source=None, random=False, grid=40, tile=200, window=None)
    base.update(kw)
    return argparse.Namespace(**base)


def test_evolve_needs_a_display(monkeypatch, capsys):
    from workbench.cli import main

    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    assert main(["evolve", "--population", "4", "--session", "never-created"]) == 2
    err = capsys.readouterr().err.strip()
    assert "no display" in err and len(err.splitlines()) == 1
    assert not os.path.exists("never-created")
    monkeypatch.setenv("DISPLAY", ":987654")  # set, but no X server behind it
    assert main(["evolve", "--population", "4"]) == 2
    assert "cannot open display :987654" in capsys.readouterr().err


def test_evolve_sessions_new_resumed_and_from_file(tmp_path):
    from workbench.errors import WorkbenchError
    from workbench.cli.commands.evolve import open_session

    d = tmp_path / "s"
    session, resumed = open_session(_args(session=str(d), population=6, seed=3))
    assert not resumed and len(session.current) == 6 and (d / SESSION_FILE).exists()
    assert session.current.individuals[0].name == "sphere"  # the classic library first
    session.set_ranking([1])
    session.save()
    again, resumed = open_session(_args(session=str(d), population=99))
    assert resumed and again.to_json() == session.to_json()  # --population ignored on resume
    with pytest.raises(WorkbenchError, match="already holds"):
        open_session(_args(session=str(d), random=True))
    with pytest.raises(WorkbenchError, match="at most 100"):
        open_session(_args(session=str(tmp_path / "big"), population=101))
    paper = os.path.join(os.path.dirname(__file__), "..", "..", "..", "examples", "data", "paper_breeder.txt")
    from_file, _ = open_session(_args(session=str(tmp_path / "f"), source=paper))
    assert len(from_file.current) == 2 and from_file.params.population == 20
    rand, _ = open_session(_args(session=str(tmp_path / "r"), random=True, population=5, seed=1))
    assert len(rand.current) == 5 and all(i.op == "n" for i in rand.current.individuals)


def test_small_first_generation_grows_to_the_population(tmp_path):
    from workbench.evolve.gui import EvolveApp

    session = Session.from_equations(_equations(2), seed=4, params=SessionParams(population=6, grid=12))
    app = EvolveApp(session, window_size=(300, 200), off_screen=True, progress=False)
    try:
        assert app.shape == (2, 3)
        app.mouse_click(*app.centre_of(4))  # an empty subplot: nothing to choose
        assert app.selection.ranking == [] and app.click(*app.centre_of(4)) is None
        app.mouse_click(*app.centre_of(1))
        assert app.selection.ranking == [1]
        app.key("n")
        assert len(app.session.current) == 6 and len(app.tiles[1]) == 6
        assert all(lbl.GetVisibility() for lbl in app._labels[:6])
    finally:
        app.close()


def test_evolve_refuses_a_corrupt_session_in_one_line(tmp_path, monkeypatch, capsys):
    from workbench.cli import main

    monkeypatch.setenv("DISPLAY", ":9999")  # no such display: the session is refused first
    (tmp_path / SESSION_FILE).write_text('{"format": "dsr-workbench-session", "schema_version": 99}')
    assert main(["evolve", "--session", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "newer workbench" in err and SESSION_FILE in err


def test_tile_cache_is_bounded_and_back_re_renders(app, monkeypatch):
    import workbench.evolve.gui as gui

    monkeypatch.setattr(gui, "_CACHED_GENERATIONS", 2)
    for _ in range(3):
        app.mouse_click(*app.centre_of(0))
        app.key("n")
    assert sorted(app.tiles) == [2, 3]
    first = app.session.generations[0]
    app.session.go_to(0)
    app.show_generation()  # evicted: rendered again, same pictures as a fresh render
    from workbench.render.generation import render_generation

    again = render_generation(first.individuals, grid=16, size=(100, 100), progress=False)
    for a, b in zip(app.tiles[0], again):
        np.testing.assert_array_equal(a.rgba, b.rgba)
    assert sorted(app.tiles) == [0, 3]


def test_resize_re_renders_at_the_new_subplot_size(app):
    app.plotter.window_size = (450, 300)
    app.resized()  # what the debounce timer calls once resizing stops
    assert app.tile_size() == (150, 150)
    assert all(t.rgba.shape == (150, 150, 4) for t in app.tiles[0])
    assert app.screenshot().shape == (300, 450, 3)
    # Clicks are mapped with the new size.
    app.mouse_click(*app.centre_of(5))
    assert app.selection.ranking == [5]


def test_window_title_names_the_generation(app):
    assert app.plotter.render_window.GetWindowName() == "workbench evolve - generation 0"
    app.mouse_click(*app.centre_of(0))
    app.key("n")
    assert app.plotter.render_window.GetWindowName().endswith("generation 1")


def test_dragging_keeps_dsr_images_at_reduced_resolution_then_full_on_release(app):
    shown = []
    set_texture = app._set_texture
    app._set_texture = lambda index, rgba: (shown.append((index, rgba.shape[:2])), set_texture(index, rgba))
    start = app.centre_of(4)
    before = app.screenshot()
    inter = app.mouse_drag(start, (start[0] - 50, start[1] + 20), 4, release=False)
    # Mid-drag: DSR images (no meshes) for the turned views, at a fraction of the tile size.
    assert all(a is None or not a.GetVisibility() for a in app._mesh_actors)
    assert all(app.renderers[i].GetTexturedBackground() for i in range(6))
    previews = [(i, hw) for i, hw in shown if hw != (100, 100)]
    assert {i for i, _ in previews} == set(range(6))
    assert all(h <= 50 and w <= 50 for _, (h, w) in previews)
    assert len(app.preview_seconds) >= 1
    mid = app.screenshot()
    assert np.abs(mid.astype(int) - before.astype(int)).mean() > 1  # the pictures turned too
    lit = mid.max(axis=2) > 70
    assert lit.mean() > 0.1  # surfaces, not empty tiles
    shown.clear()
    inter.LeftButtonReleaseEvent()
    # On release: every tile again at full resolution, for the camera it shows now.
    assert sorted(i for i, hw in shown if hw == (100, 100)) == list(range(6))
    for i in range(6):
        cam = app.renderers[i].GetActiveCamera()
        d = np.subtract(cam.GetFocalPoint(), cam.GetPosition())
        np.testing.assert_allclose(app.tiles[0][i].camera.frame()[0], d / np.linalg.norm(d), atol=1e-6)
    assert app.selection.ranking == []


def test_preview_resolution_adapts_to_the_frame_budget(app, monkeypatch):
    import workbench.evolve.gui as gui

    monkeypatch.setattr(gui, "_PREVIEW_BUDGET", 1e-9)  # every frame too slow: coarser
    scales = []
    for _ in range(3):
        app.preview_dsr()
        scales.append(app._preview_scale)
    assert scales == sorted(scales) and scales[-1] > scales[0]
    monkeypatch.setattr(gui, "_PREVIEW_BUDGET", 1e9)  # every frame fast: finer again
    app.preview_dsr()
    assert app._preview_scale < scales[-1]


def test_chosen_tiles_have_a_border_and_the_badge_inside(app):
    for i in (5, 1):
        app.mouse_click(*app.centre_of(i))
    after = app.screenshot().astype(int)
    orange = (after[..., 0] > 190) & (after[..., 1] > 120) & (after[..., 1] < 185) & (after[..., 2] < 70)
    for i in range(6):
        row, col = divmod(i, 3)
        tile = orange[row * 100:(row + 1) * 100, col * 100:(col + 1) * 100]
        edges = [tile[:6, 10:90].any(axis=0), tile[10:90, :6].any(axis=1), tile[10:90, -6:].any(axis=1)]
        if row == 0:  # (the status line covers the bottom row's lower edge)
            edges.append(tile[-6:, 10:90].any(axis=0))
        if i in (5, 1):
            assert all(e.mean() > 0.8 for e in edges), i  # a border all round (less label, status)
            assert tile[6:30, 50:95].mean() > 0.1, i  # the badge: top right, inside the border
        else:
            assert tile.mean() == 0, i
    assert [app._badges[i].GetInput().strip() for i in (5, 1)] == ["1", "2"]
    app.mouse_click(*app.centre_of(5))  # unchosen: its border goes, the other's badge is 1 now
    assert not app._borders[5].GetVisibility() and app._borders[1].GetVisibility()
    assert app._badges[1].GetInput().strip() == "1"


def test_one_meaning_per_key_and_help_lists_every_key():
    from workbench.evolve.gui import KEYS, _help_text
    from workbench.vtk.inspect import HELP_KEYS

    # The keys left to the breeding controls are not taken by the window's own actions.
    ours = {key for key, (method, _) in KEYS.items() if method in ("inspect", "clear", "export_chosen")}
    assert not ours & {"plus", "equal", "minus", "c", "o"}
    # Each action is described once; its other keys are aliases shown on the same help line.
    described = [method for method, text in KEYS.values() if text]
    assert len(described) == len(set(described))
    texts = {method: text for method, text in KEYS.values() if text}
    lines = _help_text().splitlines()
    for key, (method, _) in KEYS.items():
        (line,) = [line for line in lines if line.endswith(": " + texts[method])]
        shown = {"Return": "Enter", "BackSpace": "Backspace", "question": "?"}.get(key, key)
        assert shown in line.split(": ")[0].split(", "), key
    # A key both windows have means the same in both; the inspector's view key is not evolve's.
    inspector = {key: text for key, text in HELP_KEYS}
    assert "i" not in KEYS and "i" in inspector
    for shared in ("h", "q"):
        assert shared in KEYS and shared in inspector


def test_ranking_is_one_based_on_screen_and_zero_based_in_the_api(app, tmp_path):
    for i in (4, 0, 2):
        app.mouse_click(*app.centre_of(i))
    assert "chosen: 5, 1, 3" in app._status.GetInput()
    assert [app._badges[i].GetInput().strip() for i in (4, 0, 2)] == ["1", "2", "3"]
    assert [app._labels[i].GetInput() for i in (4, 0, 2)] == ["5", "1", "3"]
    assert app.session.current.ranking == [4, 0, 2]
    assert _saved(tmp_path)["generations"][0]["ranking"] == [4, 0, 2]


def test_wheel_zoom_shows_dsr_previews_for_the_new_view_then_full_resolution(app):
    shown = []
    set_texture = app._set_texture
    app._set_texture = lambda index, rgba: (shown.append((index, rgba.shape[:2])), set_texture(index, rgba))
    inter = app.plotter.iren.interactor
    inter.Enable()
    x, y = app.centre_of(2)
    inter.SetEventInformation(x, y, 0, 0, "\0", 0, None)
    before = app.renderers[0].GetActiveCamera().GetDistance()
    inter.MouseWheelForwardEvent()
    assert app.renderers[0].GetActiveCamera().GetDistance() < before  # every view zoomed in
    assert {i for i, hw in shown if hw[0] < 100} == set(range(6))  # previews in the same frame
    shown.clear()
    app._on_timer(inter, "TimerEvent")  # the debounce timer fires: full resolution
    assert sorted(i for i, hw in shown if hw == (100, 100)) == list(range(6))
