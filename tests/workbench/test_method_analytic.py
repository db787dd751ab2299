"""``--method analytic``: dsr.render_analytic, the one pipeline's branch, and ``workbench render``."""

from __future__ import annotations

import numpy as np
import pytest

import dsr
from ga.evaluate import compile_expr
from ga.library import LIBRARY
from workbench.cli import main
from workbench.imaging import decode_png
from workbench.render import EquationTask, RenderSettings, analytic_gradient, render_equation_task
from workbench.studies.analytic import render_analytic as study_render


def _torus_camera(size=32):
    s = LIBRARY["torus"]
    vol = dsr.voxelise(compile_expr(s.expr), 24, s.domain)
    return s, dsr.auto_camera(vol, s.iso, width=size, height=size)


def test_dsr_render_analytic_has_dsr_render_outputs_and_is_the_study_renderer():
    s, cam = _torus_camera()
    tape = dsr.Tape(compile_expr(s.expr).instructions)
    scene = dsr.Scene(background=(0.2, 0.4, 0.6))
    res = dsr.render_analytic(tape, cam, scene, iso=s.iso, domain=s.domain, gradient=analytic_gradient(s.expr))
    assert isinstance(res, dsr.RenderResult) and res.method == "analytic"
    assert res.rgba.shape == (32, 32, 4) and res.depth.shape == (32, 32) and res.normals.shape == (32, 32, 3)
    assert res.hit_mask.sum() > 100 and res.counters["hits"] == res.hit_mask.sum()
    np.testing.assert_array_equal(np.isnan(res.depth), ~res.hit_mask)
    assert np.all(res.rgba[~res.hit_mask][:, :3] == (51, 102, 153))
    study = study_render(s.expr, cam, s.iso, domain=s.domain, scene=scene)
    np.testing.assert_array_equal(res.rgba, study.rgba)
    np.testing.assert_array_equal(res.depth, study.depth)
    np.testing.assert_array_equal(res.normals, study.normals)
    # The hits lie on the surface: f at the world points of the depth buffer is ~0.
    pts = res.world_points()[res.hit_mask]
    assert np.abs(compile_expr(s.expr)(*pts.T)).max() < 1e-2 * np.abs(compile_expr(s.expr)(*(pts * 1.1).T)).max()
    # Central differences where no gradient is given: nearly the same normals.
    cd = dsr.render_analytic(tape, cam, iso=s.iso, domain=s.domain, outputs=("normals",))
    assert cd.rgba is None and cd.depth is None
    np.testing.assert_allclose(cd.normals[res.hit_mask], res.normals[res.hit_mask], atol=1e-3)


def test_dsr_render_analytic_checks_its_arguments():
    s, cam = _torus_camera(8)
    tape = dsr.Tape(compile_expr(s.expr).instructions)
    with pytest.raises(TypeError, match="Tape"):
        dsr.render_analytic(s.expr, cam, domain=s.domain)
    with pytest.raises(ValueError, match="outputs"):
        dsr.render_analytic(tape, cam, domain=s.domain, outputs=("colour",))
    with pytest.raises(TypeError, match="gradient"):
        dsr.render_analytic(tape, cam, domain=s.domain, gradient=(tape,))


def test_the_pipeline_renders_an_equation_analytically():
    task = EquationTask("xx*yy*+zz*+a1-", {"a1": 100.0})
    settings = RenderSettings(size=(40, 30), grid=16, method="analytic")
    tile = render_equation_task(task, settings)
    linear = render_equation_task(task, RenderSettings(size=(40, 30), grid=16))
    assert tile.rgba.shape == (30, 40, 4) and tile.png[:4] == b"\x89PNG"
    assert tile.counters["cells_visited"] == 0 and tile.counters["hits"] > 200
    # Framed by the same rule: the sphere's silhouettes nearly coincide.
    assert np.mean(tile.hit_mask != linear.hit_mask) < 0.05
    with pytest.raises(ValueError, match="analytic"):
        RenderSettings(method="cubic")


def test_workbench_render_method_analytic(tmp_path, capsys):
    out = tmp_path / "torus.png"
    assert main(["render", "torus", "-o", str(out), "--size", "48", "--method", "analytic", "-q"]) == 0
    img = decode_png(out.read_bytes())
    assert img.shape[:2] == (48, 48)
    assert (img[..., :3].max(axis=-1) > 60).sum() > 200  # the surface is there
    vol = tmp_path / "v.npy"
    np.save(vol, np.zeros((4, 4, 4), np.float32))
    assert main(["render", str(vol), "-o", str(tmp_path / "v.png"), "--method", "analytic"]) == 2
    assert "volume has no tree" in capsys.readouterr().err
