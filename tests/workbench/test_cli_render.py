"""``workbench render``: the command itself (its PNG codec, text and sheets: tests/workbench/imaging/)."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from workbench.cli import main
from workbench.imaging import ERROR_FILL, contact_sheet, decode_png

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

# The paper's equation-renderer example (section 4), grid reduced from 60³ for speed.
PAPER_TORUS = """\
20 20 20           # Size of voxel data set
1 1                # Equations to be displayed 1x1
3                  # Constants in first equation
12                 # a1
5                  # a2
4                  # a3
xx*yy*+zz*+a1a1*a2a2*+-xx*yy*+zz*+a1a1*a2a2*+-*a3a1*a1*a2a2
*zz*-*-            # Torus
"""


# -- the command: volumes -----------------------------------------------------------------------
def _sphere_npy(path, n=24, r=8.0):
    ax = np.arange(n) - (n - 1) / 2
    x, y, z = np.meshgrid(ax, ax, ax, indexing="ij")
    np.save(path, (x * x + y * y + z * z - r * r).astype(np.float32))


def test_render_a_volume_file(tmp_path, capsys):
    import dsr

    from workbench.render import RenderSettings, fit_camera, make_scene

    src, out = tmp_path / "ball.npy", tmp_path / "ball.png"
    _sphere_npy(src)
    assert main(["render", str(src), "-o", str(out), "--size", "48x32", "-q"]) == 0
    img = decode_png(out.read_bytes())
    assert img.shape == (32, 48, 4)
    vol = dsr.Volume(np.load(src))
    settings = RenderSettings(size=(48, 32))
    expected = dsr.render(vol, fit_camera(vol, settings), make_scene(settings)).rgba
    np.testing.assert_array_equal(img, expected)


def test_a_volume_without_a_surface_at_iso_warns(tmp_path, capsys):
    src, out = tmp_path / "ball.npy", tmp_path / "ball.png"
    _sphere_npy(src)
    assert main(["render", str(src), "-o", str(out), "--size", "16", "--iso", "1e6", "-q"]) == 0
    assert "no surface at iso 1e+06" in capsys.readouterr().err
    assert out.exists()


@pytest.mark.parametrize(
    "argv, message",
    [
        (["--size", "0"], "size must be"),
        (["--grid", "1"], "grid must be"),
        (["--method", "cubic"], "invalid choice"),
        (["--samples", "-2"], "positive integer"),
    ],
)
def test_bad_options_exit_2(tmp_path, capsys, argv, message):
    src = tmp_path / "ball.npy"
    _sphere_npy(src, n=4)
    with pytest.raises(SystemExit) as exc:
        main(["render", str(src), "-o", str(tmp_path / "o.png"), *argv])
    assert exc.value.code == 2
    assert message in capsys.readouterr().err


def test_missing_input_and_output_directory_are_one_line_errors(tmp_path, capsys):
    assert main(["render", str(tmp_path / "nope.txt"), "-o", str(tmp_path / "o.png")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "nope.txt" in err
    src = tmp_path / "ball.npy"
    _sphere_npy(src, n=4)
    assert main(["render", str(src), "-o", str(tmp_path / "no" / "dir" / "o.png")]) == 2
    assert "does not exist" in capsys.readouterr().err


# -- the command: equation files ----------------------------------------------------------------
def _write_paper_torus(tmp_path):
    path = tmp_path / "torus.txt"
    path.write_text(PAPER_TORUS)
    return path


def _library_file(tmp_path, n=5, layout=(2, 3), grid=12):
    from ga.files import write_equation_file
    from ga.postfix import parse_postfix

    exprs = [
        parse_postfix("xx*yy*+zz*+a1a1*-", {"a1": 10.0 + 3 * i}) if i % 2 == 0
        else parse_postfix("xx*a1*yy*+zz*a2*+a3-", {"a1": 2.0, "a2": 0.5 + 0.2 * i, "a3": 150.0})
        for i in range(n)
    ]
    path = tmp_path / "sheet.txt"
    write_equation_file(path, exprs, grid=grid, layout=layout)
    return path, exprs


def test_the_papers_renderer_example_renders_its_torus(tmp_path):
    from workbench.render import EquationTask, LocalExecutor, RenderSettings

    src, out = _write_paper_torus(tmp_path), tmp_path / "torus.png"
    assert main(["render", str(src), "-o", str(out), "--size", "40", "-q"]) == 0
    sheet = decode_png(out.read_bytes())
    assert sheet.shape == (40, 40, 3)
    torus = EquationTask(
        "xx*yy*+zz*+a1a1*a2a2*+-xx*yy*+zz*+a1a1*a2a2*+-*a3a1*a1*a2a2*zz*-*-", {"a1": 12.0, "a2": 5.0, "a3": 4.0}
    )
    with LocalExecutor(1) as ex:
        (tile,) = ex.render_equations([torus], RenderSettings(size=40, grid=20))
    assert tile.hits > 100
    np.testing.assert_array_equal(sheet, contact_sheet([tile.rgba], (1, 1)))


def test_every_equation_lands_in_its_numbered_cell_of_the_files_layout(tmp_path):
    from workbench.render import EquationTask, LocalExecutor, RenderSettings

    src, exprs = _library_file(tmp_path)
    out = tmp_path / "sheet.png"
    assert main(["render", str(src), "-o", str(out), "--size", "32", "-q"]) == 0
    sheet = decode_png(out.read_bytes())
    assert sheet.shape == (2 * 32 + 2, 3 * 32 + 4, 3)
    with LocalExecutor(2) as ex:
        tiles = ex.render_equations([EquationTask.from_expr(e) for e in exprs], RenderSettings(size=32, grid=12))
    assert len({t.png for t in tiles}) == 5
    np.testing.assert_array_equal(sheet, contact_sheet([t.rgba for t in tiles], (2, 3)))
    # Without numbers, each cell is exactly its tile over the sheet's background.
    assert main(["render", str(src), "-o", str(out), "--size", "32", "-q", "--no-numbers"]) == 0
    bare = decode_png(out.read_bytes())
    for i, t in enumerate(tiles):
        r, c = divmod(i, 3)
        cell = bare[r * 34 : r * 34 + 32, c * 34 : c * 34 + 32]
        np.testing.assert_array_equal(cell, contact_sheet([t.rgba], (1, 1), numbers=False))


def test_options_reach_the_renderer(tmp_path):
    src = _write_paper_torus(tmp_path)

    def render(*opts):
        out = tmp_path / "o.png"
        assert main(["render", str(src), "-o", str(out), "--size", "32", "-q", *opts]) == 0
        return out.read_bytes()

    base = render()
    variants = {
        "method": render("--method", "exact"),
        "samples": render("--samples", "4"),
        "shadows": render("--shadows"),
        "grid": render("--grid", "14"),
        "domain": render("--domain", "-20", "20", "-20", "20", "-20", "20"),
        "size": render("--size", "30x20"),
    }
    assert all(v != base for v in variants.values())
    assert decode_png(variants["size"]).shape == (20, 30, 3)
    assert render() == base  # deterministic


def test_a_bad_file_is_one_line_on_stderr_and_exit_2(tmp_path, capsys):
    bad = tmp_path / "bad.txt"
    bad.write_text("20 20 20\n1 1\n1\n5\nxx*+\n")
    assert main(["render", str(bad), "-o", str(tmp_path / "o.png")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and f"{bad}:5:" in err
    assert not (tmp_path / "o.png").exists()


def test_rendering_an_equation_file_imports_neither_vtk_nor_pyvista(tmp_path):
    src, out = _write_paper_torus(tmp_path), tmp_path / "torus.png"
    code = textwrap.dedent(f"""
        import sys
        from workbench.cli import main
        status = main(["render", {str(src)!r}, "-o", {str(out)!r}, "--size", "24"])
        heavy = sorted(m for m in sys.modules if m.split(".")[0] in ("vtk", "vtkmodules", "pyvista", "matplotlib"))
        print("HEAVY", heavy, "STATUS", status)
    """)
    env = {k: v for k, v in os.environ.items() if k != "WORKBENCH_SCHEDULER"}
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, env=env,
                          timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert "HEAVY [] STATUS 0" in proc.stdout
    assert "100%" in proc.stderr and "1/1" in proc.stderr  # the progress bar, on stderr
    assert out.exists()


def test_a_vtk_format_volume_renders_like_the_same_array_as_npy(tmp_path):
    import pyvista as pv

    src = tmp_path / "ball.npy"
    _sphere_npy(src, n=20)
    values = np.load(src)
    grid = pv.ImageData(dimensions=values.shape, origin=(0, 0, 0), spacing=(1, 1, 1))
    grid.point_data["f"] = values.ravel(order="F")
    grid.save(tmp_path / "ball.vti")
    a, b = tmp_path / "a.png", tmp_path / "b.png"
    assert main(["render", str(src), "-o", str(a), "--size", "24", "-q"]) == 0
    assert main(["render", str(tmp_path / "ball.vti"), "-o", str(b), "--size", "24", "-q"]) == 0
    assert a.read_bytes() == b.read_bytes()


def test_a_bad_volume_file_is_exit_2(tmp_path, capsys):
    bad = tmp_path / "flat.npy"
    np.save(bad, np.zeros((4, 4)))
    assert main(["render", str(bad), "-o", str(tmp_path / "o.png")]) == 2
    assert "flat.npy" in capsys.readouterr().err


@pytest.mark.parametrize("module", ["workbench.imaging.text", "workbench.imaging.png", "workbench.imaging.sheets",
                                    "workbench.render.sheet", "workbench.render.executors", "workbench.render.tasks",
                                    "workbench.render.generation"])
def test_docstring_examples_run(module):
    import doctest
    import importlib

    result = doctest.testmod(importlib.import_module(module), optionflags=doctest.ELLIPSIS)
    assert result.attempted > 0 and result.failed == 0


def test_the_python_api_gives_the_commands_sheet(tmp_path):
    from workbench.render import LocalExecutor, RenderSettings
    from workbench.render import render_equation_file

    src, _ = _library_file(tmp_path, n=4, layout=(2, 2), grid=10)
    out = tmp_path / "cli.png"
    assert main(["render", str(src), "-o", str(out), "--size", "24", "-q", "--samples", "2"]) == 0
    with LocalExecutor(2) as ex:
        sheet = render_equation_file(src, RenderSettings(size=24, samples=2), executor=ex)
    assert sheet.errors == [] and len(sheet.tiles) == 4 and sheet.layout == (2, 2)
    assert sheet.png() == out.read_bytes()
    # The file's grid is used unless overridden.
    coarse = render_equation_file(src, RenderSettings(size=24, samples=2), grid=6)
    assert coarse.png() != sheet.png()


def test_a_surface_that_fails_to_render_is_named_marked_and_exit_1(tmp_path, capsys, monkeypatch):
    import workbench.render.tasks as executor

    real = executor.render_equation_task

    def flaky(task, settings):
        if task.label == "#2":
            raise RuntimeError("simulated failure")
        return real(task, settings)

    monkeypatch.setattr(executor, "render_equation_task", flaky)
    src, _ = _library_file(tmp_path, n=3, layout=(1, 3), grid=10)
    out = tmp_path / "o.png"
    assert main(["render", str(src), "-o", str(out), "--size", "24", "--no-numbers"]) == 1
    err = capsys.readouterr().err
    assert "surface 2 (" in err and "RuntimeError: simulated failure" in err and "2 of 3 rendered" in err
    sheet = decode_png(out.read_bytes())
    assert (sheet[2, 26 + 2] == ERROR_FILL).all()  # the second cell is marked, the others rendered
    assert not (sheet[:, :24] == ERROR_FILL).all(axis=-1).any()


def test_parallel_volume_renders_in_bands_equal_a_single_render(tmp_path):
    import dsr

    from workbench.render import RenderSettings, fit_camera, make_scene

    src, out = tmp_path / "ball.npy", tmp_path / "ball.png"
    _sphere_npy(src, n=20)
    assert main(["render", str(src), "-o", str(out), "--size", "40x30", "--parallel", "-q"]) == 0
    vol = dsr.Volume(np.load(src))
    settings = RenderSettings(size=(40, 30), parallel_projection=True)
    cam = fit_camera(vol, settings)
    assert cam.parallel_projection
    np.testing.assert_array_equal(decode_png(out.read_bytes()), dsr.render(vol, cam, make_scene(settings)).rgba)
    # Equation files take the flag too: an orthographic sheet differs from the perspective one.
    eq = _write_paper_torus(tmp_path)
    a, b = tmp_path / "a.png", tmp_path / "b.png"
    assert main(["render", str(eq), "-o", str(a), "--size", "24", "-q"]) == 0
    assert main(["render", str(eq), "-o", str(b), "--size", "24", "-q", "--parallel"]) == 0
    assert a.read_bytes() != b.read_bytes()
