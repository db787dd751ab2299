"""Library names wherever a command takes a surface, and ``workbench library`` listing them."""

from __future__ import annotations

import argparse
import io

import numpy as np
import pytest
from PIL import Image

from ga import library
from workbench.cli import main
from workbench.cli.sources import library_or_file


def test_library_lists_every_shipped_surface(capsys):
    assert main(["library"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert [line.split()[0] for line in lines] == library.names()
    assert any("hyperboloid" in line and "cut" in line for line in lines)  # unbounded: said so


def test_library_postfix_and_unknown_name(capsys):
    assert main(["library", "torus", "--postfix"]) == 0
    out = capsys.readouterr().out
    assert library.get("torus").postfix in out and "[-20, 20]" in out
    assert main(["library", "tours"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["workbench library: error: no library surface 'tours'; did you mean 'torus'?"]


def test_render_takes_a_library_name(tmp_path, capsys):
    out = tmp_path / "torus.png"
    assert main(["render", "torus", "-o", str(out), "--size", "120", "--grid", "30", "-q"]) == 0
    image = np.asarray(Image.open(out).convert("RGB")).astype(int)
    assert image.shape == (120, 120, 3)
    lit = image.max(axis=2) > 80
    assert 0.1 < lit.mean() < 0.6  # the torus, framed, with a hole
    assert not lit[60, 60]  # ... seen from above its axis at an angle: dark in the middle


def test_library_name_is_its_zero_level_in_its_domain():
    f = library_or_file("steiner")  # iso -1e-9: stored as f - iso = 0
    surface = library.get("steiner")
    assert f.grid == (60, 60, 60) and f.layout == (1, 1) and f.domain == surface.domain
    from ga import compile_expr

    points = np.array([[0.1, 0.2, 0.3], [0.4, -0.1, 0.2]])
    np.testing.assert_allclose(compile_expr(f.equations[0])(*points.T),
                               compile_expr(surface.expr)(*points.T) - surface.iso)


@pytest.mark.parametrize("argv", [["render", "torsu", "-o", "x.png"], ["parse", "torsu"]])
def test_a_misspelt_name_is_one_line_with_the_closest(argv, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(argv) == 2
    (line,) = capsys.readouterr().err.strip().splitlines()
    assert "'torsu': no such file, and not a library surface (did you mean 'torus'?)" in line


def test_a_missing_path_is_no_such_file(capsys, tmp_path):
    assert main(["render", str(tmp_path / "gen.txt"), "-o", str(tmp_path / "x.png")]) == 2
    (line,) = capsys.readouterr().err.strip().splitlines()
    assert "gen.txt: No such file or directory" in line


def test_parse_takes_a_library_name(capsys):
    assert main(["parse", "heart"]) == 0
    out = capsys.readouterr().out
    assert "equation 1:" in out and library.get("heart").postfix.replace(" ", "") in out.replace(" ", "")


def test_evolve_and_serve_start_from_library_names(tmp_path):
    from workbench.cli.commands.evolve import open_session

    args = argparse.Namespace(session=str(tmp_path / "s"), source="torus,heart", random=False, population=6,
                              grid=20, tile=50, seed=2)
    session, resumed = open_session(args)
    assert not resumed and len(session.current) == 6
    assert [ind.name for ind in session.current.individuals[:2]] == ["torus", "heart"]
    assert all(ind.op for ind in session.current.individuals[2:])  # variations of the two
