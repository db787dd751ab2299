"""workbench.studies.accuracy and ``workbench accuracy``: the accuracy-vs-time study, on tiny settings."""

from __future__ import annotations

import math
import os

import numpy as np
import pytest

import workbench.studies.accuracy as acc
from workbench.cli import main


def _same(a, b):
    return a == b or (isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b))


@pytest.fixture(scope="module")
def rows():
    methods = acc.default_methods(sample_distances=(0.5,), levels=(4,), vtk=True)
    return acc.run_accuracy(["sphere"], grids=(10, 24), size=40, methods=methods, repeats=1, progress=False)


def test_every_method_and_grid_is_measured(rows):
    names = {(r["method"], r["grid"]) for r in rows}
    for grid in (10, 24):
        for m in ("dsr-linear", "dsr-exact", "vtk-contour", "vtk-volume@0.5h"):
            assert (m, grid) in names
    assert ("analytic@4", 0) in names
    grid_methods = [m for m in acc.default_methods(sample_distances=(0.5,), levels=(4,)) if m.uses_grid]
    assert len(rows) == 2 * len(grid_methods) + 1
    for r in rows:
        assert set(r) == set(acc.COLUMNS)
        assert r["time_s"] > 0 and r["repeats"] == 1
        assert 0.0 <= r["iou"] <= 1.0
        assert r["missed"] + r["extra"] <= r["true_hits"] + r["hits"]


def test_errors_shrink_with_the_grid_and_the_reference_is_exact(rows):
    by = {(r["method"], r["grid"]): r for r in rows}
    for m in ("dsr-linear", "dsr-exact", "vtk-contour"):
        coarse, fine = by[(m, 10)], by[(m, 24)]
        # world-unit depth error: trilinear interpolation error falls like h²
        assert fine["depth_mean_frac"] < coarse["depth_mean_frac"]
        assert fine["normal_mean_deg"] < coarse["normal_mean_deg"]
        assert fine["iou"] > 0.97
        assert np.isfinite(fine["depth_max_h"]) and fine["depth_p95_h"] <= fine["depth_max_h"]
    ref = by[("analytic@4", 0)]
    assert ref["iou"] == 1.0 and ref["missed"] == ref["extra"] == 0
    assert ref["depth_mean_frac"] < 1e-6


def test_csv_markdown_and_figure(rows, tmp_path):
    paths = acc.write_outputs(rows, tmp_path)
    back = acc.read_csv(paths["csv"])
    assert len(back) == len(rows)
    for a, b in zip(rows, back):
        assert all(_same(a[k], b[k]) for k in acc.COLUMNS), (a, b)
    table = open(paths["markdown"]).read()
    assert table.count("\n| sphere |") == len(rows)
    import matplotlib.image as mpimg

    image = mpimg.imread(paths["figure"])
    assert image.shape[0] > 400 and image.shape[1] > 400
    assert image[..., :3].std() > 0.05  # not a blank canvas


def test_the_new_surface_cost_is_voxelise_plus_render(rows):
    # Both costs in every row; a new surface pays the voxelisation on top of a render (the
    # medians of separate runs, so only the voxelisation itself is a strict lower bound).
    for r in rows:
        if r["grid"]:
            assert 0 < r["voxelise_s"] < r["new_surface_s"], r
            assert r["new_surface_min_s"] <= r["new_surface_s"]
        else:  # no grid: a new surface costs the render
            assert math.isnan(r["voxelise_s"]) and math.isnan(r["h"])
            assert r["new_surface_s"] == r["time_s"] and r["new_surface_min_s"] == r["time_min_s"]
    assert set(acc.TIME_COLUMNS) <= set(acc.COLUMNS)
    assert [c for c, _ in acc.COSTS] == ["time_s", "new_surface_s"]


def test_the_figure_has_new_view_and_new_surface_panels_and_replots_from_the_csv(rows, tmp_path):
    import matplotlib.image as mpimg

    paths = acc.write_outputs(rows, tmp_path)
    first = mpimg.imread(paths["figure"])
    titles = acc.plot_accuracy(acc.read_csv(paths["csv"]), tmp_path / "again.png")
    for metric in ("mean depth error / object size", "mean normal error (degrees)"):
        assert f"sphere: {metric} – new view" in titles and f"sphere: {metric} – new surface" in titles
    assert len(titles) == 2 * 2
    again = mpimg.imread(tmp_path / "again.png")
    assert again.shape == first.shape
    width = first.shape[1]
    for half in (first[:, : width // 2, :3], first[:, width // 2:, :3]):  # both columns are drawn
        assert half.std() > 0.05
    np.testing.assert_array_equal(again, first)  # the CSV holds everything the figure shows
    table = open(paths["markdown"]).read()
    assert "new view ms" in table and "new surface ms" in table


def test_every_dsr_method_is_a_series_and_a_program_method_gets_the_tape(monkeypatch):
    import dsr
    import dsr.rendering

    monkeypatch.setattr(dsr.rendering, "METHODS", ("linear", "exact", "refine", "analytic"))
    methods = acc.default_methods(levels=(3,), vtk=False)
    assert [m.name for m in methods] == ["dsr-linear", "dsr-exact", "dsr-refine", "analytic@3"]
    assert [m.needs_program for m in methods] == [False, False, True, False]
    render = dsr.render
    seen = []

    def render_with_program(volume, camera, scene=None, *, iso=0.0, method="linear", cell_mask=None,
                            program=None, gradient=None, **kw):
        seen.append((method, program, gradient))
        # A stand-in for a method that needs the program: the linear render, given it.
        return render(volume, camera, scene, iso=iso, method="linear" if method == "refine" else method,
                      cell_mask=cell_mask, **kw)

    monkeypatch.setattr(dsr, "render", render_with_program)
    rows = acc.run_accuracy(["sphere"], grids=(12,), size=24, methods=methods[1:3], repeats=2, warmup=1,
                            progress=False)
    assert [r["method"] for r in rows] == ["dsr-exact", "dsr-refine"]
    refine_calls = [(p, g) for m, p, g in seen if m == "refine"]
    assert len(refine_calls) == 1 + 2 + 2  # warm-up, new views, new surfaces
    for program, partials in refine_calls:
        assert isinstance(program, dsr.Tape) and len(program) > 5
        assert len(partials) == 3 and all(isinstance(g, dsr.Tape) for g in partials)
    assert all(p is None and g is None for m, p, g in seen if m == "exact")


def _with_a_pole(name):
    # A sphere divided by x: protected division jumps across x = 0 without a root there, so
    # only the sphere is a surface; a render without the pole mask draws the plane x = 0 too.
    from ga import X, Y, Z, const

    return acc.SurfaceCase(name, (X * X + Y * Y + Z * Z - const("a1", 400.0)) / X, 0.0, ((-30.0, 30.0),) * 3)


def test_the_renders_leave_out_the_pole_cells_as_the_pipeline_does(monkeypatch):
    from workbench.render import volume_pole_mask, voxelise_expr

    case = _with_a_pole("pole")
    volume = voxelise_expr(case.expr, 16, case.domain)
    assert volume_pole_mask(case.expr, volume, 0.0).any()  # the case has pole cells
    monkeypatch.setattr(acc, "surface_case", _with_a_pole)
    methods = [m for m in acc.default_methods(levels=(3,), vtk=True) if m.name in ("dsr-linear", "vtk-contour")]
    rows = acc.run_accuracy(["pole"], grids=(16,), size=32, methods=methods, repeats=1, progress=False)
    assert len(rows) == 2
    for r in rows:
        # Without the mask the plane x = 0 shows through the sphere's middle: at 16³ → 32² DSR
        # then draws 139 pixels the truth does not (IoU 0.60); with it 8 near the plane (IoU 0.96).
        assert r["extra"] <= 0.1 * r["true_hits"] and r["iou"] > 0.9, r


def test_pareto_front():
    t = [1.0, 2.0, 3.0, 0.5, 2.0, np.nan]
    e = [1.0, 0.5, 0.7, 2.0, 0.4, 0.0]
    # 0.5 s / 2.0, 1 s / 1.0, then 2 s / 0.4 (beats 2 s / 0.5); 3 s / 0.7 is dominated
    assert acc.pareto_front(t, e).tolist() == [3, 0, 4]
    assert acc.pareto_front([], []).size == 0


def test_measure_counts_missed_and_extra():
    class R:
        def __init__(self, hit, depth):
            self.hit_mask = np.asarray(hit)
            self.depth = np.where(self.hit_mask, depth, np.nan)
            self.normals = np.where(self.hit_mask[..., None], [0.0, 0.0, 1.0], np.nan)

    truth = R([[True, True], [False, False]], 10.0)
    res = R([[True, False], [True, False]], 10.5)
    m = acc.measure(res, truth, h=0.25, size=5.0)
    assert (m["missed"], m["extra"], m["iou"]) == (1, 1, pytest.approx(1 / 3))
    assert m["depth_mean_h"] == pytest.approx(2.0) and m["depth_mean_frac"] == pytest.approx(0.1)
    assert m["normal_max_deg"] == 0.0


def test_cli_writes_the_three_files(tmp_path, capsys):
    out = tmp_path / "acc"
    code = main(["accuracy", "-o", str(out), "--surfaces", "sphere", "--grids", "8", "--size", "16",
                 "--repeats", "1", "--no-vtk", "--levels", "3", "--quiet"])
    assert code == 0
    for name in ("accuracy.csv", "accuracy.md", "accuracy.png"):
        assert os.path.getsize(out / name) > 100
    assert main(["accuracy", "-o", str(out), "--replot"]) == 0


def test_replot_of_an_empty_or_old_csv_is_one_line_exit_2(tmp_path, capsys):
    (tmp_path / "accuracy.csv").write_text("")
    assert main(["accuracy", "-o", str(tmp_path), "--replot"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "accuracy.csv" in err[0] and "empty file" in err[0]
    # A CSV from before the new-surface columns: named, not a traceback.
    old = [c for c in acc.COLUMNS if not c.startswith("new_surface")]
    (tmp_path / "accuracy.csv").write_text(",".join(old) + "\n")
    assert main(["accuracy", "-o", str(tmp_path), "--replot"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "new_surface_s" in err[0]


def test_cli_bad_input_is_one_line_exit_2(tmp_path, capsys):
    assert main(["accuracy", "-o", str(tmp_path), "--surfaces", "no_such_surface", "--no-vtk"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "no_such_surface" in err[0]
    assert main(["accuracy", "-o", str(tmp_path / "none"), "--replot"]) == 2
    with pytest.raises(SystemExit):
        main(["accuracy", "-o", str(tmp_path), "--grids", "1,x"])
