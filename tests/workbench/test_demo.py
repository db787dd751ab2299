"""`workbench demo`: the whole workflow writes every file it lists, deterministically."""

from __future__ import annotations

import hashlib
import os

import numpy as np
import pytest

from workbench.cli import main
from workbench.evolve.demo import run_demo, scripted_ranking
from workbench.evolve.session import Session


def _digest(path):
    return hashlib.sha256(open(path, "rb").read()).hexdigest()


@pytest.fixture(scope="module")
def demo(tmp_path_factory):
    out = tmp_path_factory.mktemp("demo")
    return run_demo(str(out), generations=2, population=6, grid=16, tile=64, log=lambda *_: None, progress=False)


def test_demo_writes_everything(demo):
    from PIL import Image

    for path in demo.files():
        assert os.path.getsize(path) > 0, path
    assert len(demo.contact_sheets) == 3
    for sheet in demo.contact_sheets:
        image = np.asarray(Image.open(sheet))
        assert image.shape[0] > 2 * 64 and image.shape[1] > 3 * 64  # 2 x 3 tiles of 64 px and a title
        assert image[..., :3].max() > 100  # surfaces are drawn, not an empty sheet
    session = Session.load(demo.session)
    assert len(session.generations) == 3 and session.current_id == 2
    assert all(g.ranking for g in session.generations)  # every generation was ranked
    assert session.favourites == [demo.favourite]
    assert demo.favourite[1] == session.current.ranking[0]
    import pyvista as pv

    mesh = pv.read(demo.mesh)
    assert mesh.n_points > 100
    assert pv.read(demo.volume).dimensions == (80, 80, 80)
    assert demo.validation.endswith(".png") and demo.validation_metrics["iou"] > 0.9


def test_demo_is_deterministic(demo, tmp_path):
    again = run_demo(str(tmp_path), generations=2, population=6, grid=16, tile=64, log=lambda *_: None,
                     progress=False)
    assert _digest(os.path.join(again.session, "session.json")) == _digest(os.path.join(demo.session, "session.json"))
    for a, b in zip(again.contact_sheets, demo.contact_sheets):
        assert _digest(a) == _digest(b)


def test_scripted_ranking_prefers_moderate_coverage():
    class T:
        def __init__(self, index, frac, error=""):
            self.index, self.error = index, error
            mask = np.zeros((10, 10), bool)
            mask.flat[: int(frac * 100)] = True
            self.hit_mask = mask
            self.rgba = np.zeros((10, 10, 4), np.uint8)

    tiles = [T(0, 0.0), T(1, 0.9), T(2, 0.31), T(3, 0.2), T(4, 0.3, error="boom"), T(5, 0.5)]
    assert scripted_ranking(tiles, 3) == [2, 3, 5]


def test_demo_command(tmp_path, capsys, monkeypatch):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    out = tmp_path / "d"
    code = main(["demo", "-o", str(out), "--generations", "1", "--population", "4", "--grid", "16"])
    assert code == 0
    printed = capsys.readouterr().out
    for name in ("session.json", "gen-0000.png", "gen-0001.png", "favourite-lineage.png", "validate.png", ".ply"):
        assert name in printed
    for line in printed.splitlines():
        if line.startswith("  /"):
            assert os.path.exists(line.strip()), line
    assert main(["demo", "-o", str(out), "--interactive"]) == 2
    assert "no display" in capsys.readouterr().err


def test_breed_session_example_runs(tmp_path, capsys):
    import runpy

    path = os.path.join(os.path.dirname(__file__), "..", "..", "examples", "breed_session.py")
    module = runpy.run_path(path)
    assert module["main"](["--out", str(tmp_path), "--generations", "1"]) == 0
    session = Session.load(tmp_path)
    assert len(session.generations) == 2 and session.favourites
    assert (tmp_path / "lineage.png").exists() and (tmp_path / "generations" / "gen-0001.png").exists()
