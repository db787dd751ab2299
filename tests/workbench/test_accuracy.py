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
    assert len(rows) == 2 * 4 + 1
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


def test_cli_bad_input_is_one_line_exit_2(tmp_path, capsys):
    assert main(["accuracy", "-o", str(tmp_path), "--surfaces", "no_such_surface", "--no-vtk"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "no_such_surface" in err[0]
    assert main(["accuracy", "-o", str(tmp_path / "none"), "--replot"]) == 2
    with pytest.raises(SystemExit):
        main(["accuracy", "-o", str(tmp_path), "--grids", "1,x"])
