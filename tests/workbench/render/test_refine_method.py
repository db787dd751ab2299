"""method="refine" through the pipeline and the command line (dsr's own tests: tests/dsr/test_dsr_refine.py)."""

from __future__ import annotations

import argparse

import numpy as np
import pytest

import dsr
from ga import library
from workbench.cli import build_parser, main
from workbench.cli.options import METHODS as CLI_METHODS
from workbench.cli.options import TASK_METHODS as CLI_TASK_METHODS
from workbench.imaging import decode_png
from workbench.render import (METHODS, TASK_METHODS, EquationTask, RenderSettings, dsr_method_keywords, refine_inputs,
                              render_equation_task, render_volume_tile, voxelise_expr)

SPHERE = EquationTask("xx*yy*+zz*+a1-", {"a1": 100.0})


def test_one_method_list_everywhere():
    assert METHODS == tuple(dsr.METHODS) == CLI_METHODS and "refine" in METHODS
    assert TASK_METHODS == CLI_TASK_METHODS == METHODS + ("analytic",)
    parser = build_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    for command in ("atlas", "validate"):
        (method,) = [a for a in sub.choices[command]._actions if "--method" in a.option_strings]
        assert tuple(method.choices) == METHODS, command
    # render, evolve and serve draw equations through render_equation_task, which also renders
    # them on the tree; inspect's live view calls dsr.render_analytic
    for command in ("render", "inspect", "evolve", "serve"):
        (method,) = [a for a in sub.choices[command]._actions if "--method" in a.option_strings]
        assert tuple(method.choices) == TASK_METHODS, command


def test_settings_accept_refine_and_reject_others():
    assert RenderSettings(method="refine").method == "refine"
    with pytest.raises(ValueError, match="refine"):
        RenderSettings(method="cubic")


def test_equation_task_is_refined():
    settings = RenderSettings(size=(40, 32), grid=12)
    lin = render_equation_task(SPHERE, settings)
    ref = render_equation_task(SPHERE, RenderSettings(size=(40, 32), grid=12, method="refine"))
    assert ref.counters["refined"] == ref.counters["hits"] == lin.counters["hits"] > 0
    assert "refined" not in lin.counters
    diff = np.abs(ref.rgba.astype(int) - lin.rgba.astype(int))
    assert 0 < diff.mean() < 3  # the same sphere, its shading from the true normals


def test_bare_volume_cannot_refine():
    vol = voxelise_expr(SPHERE.expr(), 10)
    with pytest.raises(ValueError, match="equation"):
        render_volume_tile(vol, RenderSettings(size=16, method="refine"))
    with pytest.raises(ValueError, match="method must be"):
        dsr_method_keywords("cubic")
    assert dsr_method_keywords("exact") == {"method": "exact"}


def test_refine_inputs_are_the_program_and_its_gradient():
    expr = library.get("torus").expr
    program, gradient = refine_inputs(expr)
    rng = np.random.default_rng(0)
    p = rng.uniform(-15, 15, (50, 3))
    from ga.evaluate import compile_expr

    np.testing.assert_array_equal(dsr.evaluate_tape(program, *p.T), compile_expr(expr)(*p.T))
    h = 1e-5
    for axis, tape in enumerate(gradient):
        e = np.zeros(3)
        e[axis] = h
        numeric = (compile_expr(expr)(*(p + e).T) - compile_expr(expr)(*(p - e).T)) / (2 * h)
        np.testing.assert_allclose(dsr.evaluate_tape(tape, *p.T), numeric, rtol=1e-5, atol=1e-3)


def test_cli_render_refine(tmp_path):
    out, lin = tmp_path / "r.png", tmp_path / "l.png"
    assert main(["render", "sphere", "-o", str(out), "--size", "32", "-q", "--method", "refine"]) == 0
    assert main(["render", "sphere", "-o", str(lin), "--size", "32", "-q"]) == 0
    a, b = decode_png(out.read_bytes()), decode_png(lin.read_bytes())
    assert a.shape == b.shape and not np.array_equal(a, b)


def test_cli_refine_of_a_volume_file_is_one_line_exit_2(tmp_path, capsys):
    src = tmp_path / "ball.npy"
    ax = np.arange(8) - 3.5
    x, y, z = np.meshgrid(ax, ax, ax, indexing="ij")
    np.save(src, (x * x + y * y + z * z - 9.0).astype(np.float32))
    assert main(["render", str(src), "-o", str(tmp_path / "o.png"), "--method", "refine"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "refine" in err and "volume" in err
