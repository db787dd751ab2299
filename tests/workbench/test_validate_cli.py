"""``workbench validate``: outputs, exit statuses, every kind of SOURCE."""

from __future__ import annotations

import json
import os

import numpy as np
import pytest

from workbench.cli import main


def _run(tmp_path, *argv):
    out = tmp_path / "out"
    return main(["validate", *argv, "-o", str(out)]), out


def test_torus_passes_and_writes_png_and_reports(tmp_path, capsys):
    status, out = _run(tmp_path, "torus", "--size", "200")
    assert status == 0, capsys.readouterr().err
    from PIL import Image

    with Image.open(out / "validate.png") as im:
        assert im.size[0] > 1000 and im.size[1] > 600  # 2 × 4 panels with colour bars
    report = json.loads((out / "report.json").read_text())
    assert report["passed"] is True and report["failures"] == []
    assert report["source"] == "torus" and report["grid"] == [60, 60, 60]
    m = report["metrics"]["dsr_vs_contour"]
    assert m["iou"] > 0.999 and m["depth_mean_h"] < 0.02
    assert report["metrics"]["dsr_vs_volume_mapper"]["iou"] > 0.99
    assert report["thresholds"]["min_iou"] == 0.98
    md = (out / "report.md").read_text()
    assert "PASS" in md and "validate.png" in md and "| iou |" in md
    assert "torus: DSR vs contour IoU" in capsys.readouterr().out


def test_wrong_dsr_fails_with_exit_1(tmp_path, capsys):
    # τ + 3000 moves the torus' surface by about 1 h (|grad f| ≈ 2–8·10³ per unit, h = 0.68).
    status, out = _run(tmp_path, "torus", "--size", "160", "--dsr-iso-offset", "3000")
    assert status == 1
    err = capsys.readouterr().err
    assert "below threshold" in err and "iou" in err
    report = json.loads((out / "report.json").read_text())
    assert report["passed"] is False and report["dsr_iso_offset"] == 3000
    assert (out / "validate.png").is_file()
    assert "FAIL" in (out / "report.md").read_text()


def test_thresholds_come_from_flags(tmp_path):
    # An impossible SSIM demand makes an honest DSR fail; a loose one lets a wrong one pass.
    status, out = _run(tmp_path, "sphere", "--grid", "24", "--size", "96", "--min-ssim", "1.01")
    assert status == 1
    assert json.loads((out / "report.json").read_text())["thresholds"]["min_ssim"] == 1.01
    status, _ = _run(tmp_path, "sphere", "--grid", "24", "--size", "96", "--dsr-iso-offset", "0.02",
                     "--min-iou", "0", "--max-depth-mean", "100", "--max-depth-p95", "100",
                     "--max-normal-mean", "90", "--min-ssim", "0")
    assert status == 0


def test_equation_file_source_with_index(tmp_path):
    from ga import library
    from ga.files import write_equation_file

    eq = tmp_path / "eqs.txt"
    write_equation_file(eq, [library.get("sphere").expr, library.get("torus").expr],
                        grid=(30, 30, 30), layout=(1, 2), domain=library.get("torus").domain)
    status, out = _run(tmp_path, str(eq), "--index", "2", "--size", "128")
    assert status == 0
    report = json.loads((out / "report.json").read_text())
    assert report["source"] == "eqs.txt#2" and report["grid"] == [30, 30, 30]
    assert main(["validate", str(eq), "--index", "3", "-o", str(tmp_path / "x")]) == 2


def test_volume_file_source_needs_iso(tmp_path, capsys):
    import dsr

    vol = dsr.voxelise(lambda x, y, z: x * x + y * y + z * z, 24, ((-1, 1),) * 3)
    path = tmp_path / "ball.npy"
    np.save(path, vol.values)
    assert main(["validate", str(path), "-o", str(tmp_path / "a")]) == 2
    assert "--iso" in capsys.readouterr().err
    status, out = _run(tmp_path, str(path), "--iso", "0.5", "--size", "128")
    assert status == 0
    assert json.loads((out / "report.json").read_text())["iso"] == 0.5
    status, out = _run(tmp_path, str(path), "--iso", "60", "--size", "64")  # above every value
    assert status == 1
    assert "no surface" in json.loads((out / "report.json").read_text())["failures"][0]


def test_scanned_volume_source(tmp_path):
    from nibabel.testing import data_path

    status, out = _run(tmp_path, os.path.join(data_path, "anatomical.nii"), "--iso", "8000",
                       "--method", "exact", "--size", "128",
                       # scanned data: flying edges' facets stray from the trilinear surface
                       # (test_agreement.test_scanned_mri_agrees: IoU 0.976 here at 128², depth
                       # 0.27 h, normals 7°); loosen those limits, keep SSIM's
                       "--min-iou", "0.96", "--max-depth-mean", "0.4", "--max-depth-p95", "1.5",
                       "--max-normal-mean", "8")
    assert status == 0, json.loads((out / "report.json").read_text())["failures"]


def test_bad_inputs_exit_2(tmp_path, capsys):
    assert main(["validate", "not-a-surface", "-o", str(tmp_path)]) == 2
    bad = tmp_path / "bad.txt"
    bad.write_text("60 60 60\n1 1\n1\n12\nxx*q+\n")
    assert main(["validate", str(bad), "-o", str(tmp_path / "b")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 2 and "bad.txt:" in err  # one line per failure, names the file
    with pytest.raises(SystemExit):
        main(["validate", "torus", "-o", str(tmp_path), "--size", "0"])
