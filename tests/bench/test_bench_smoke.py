"""Smoke test of ``python -m bench``: the table, CSV and figure code run on a tiny budget.

The figures of a tiny run mean nothing (timings are never asserted); what is checked is the
structure: every section reports, ratios are ours / reference, the files are written and agree
with the rows.
"""

from __future__ import annotations

import csv
import math
import os

import numpy as np
import pytest

from bench import suite
from bench.suite import COLUMNS, SECTIONS, TINY, Row, compare, format_table, read_results, run_suite


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("bench-results")
    lines = []
    rows = run_suite(TINY, out=str(out), echo=lambda *a, **k: lines.append(" ".join(map(str, a))))
    return rows, out, lines


def test_every_section_reports_and_none_failed(tiny_run):
    rows, _, lines = tiny_run
    assert [r for r in rows if r.what.startswith("FAILED")] == []
    assert {r.section for r in rows} >= set(SECTIONS) - {"render"}
    assert any(r.section == "render" for r in rows)
    assert any(line.startswith("[atlas]") for line in lines)  # progress went to echo
    for r in rows:
        if r.ours is not None:
            assert r.ours > 0 and math.isfinite(r.ours)
        if r.ratio is not None:
            assert r.ratio == pytest.approx(r.ours / r.reference)


def test_paper_atlas_and_scaling_rows_have_their_references(tiny_run):
    rows, _, _ = tiny_run
    paper = [r for r in rows if r.section == "paper"]
    assert len(paper) == len(TINY.paper_points) + 1
    assert all(r.vs == "paper" and r.ratio is not None for r in paper)
    assert [r.reference for r in paper[:-1]] == [p[3] for p in TINY.paper_points]
    assert paper[-1].reference == TINY.generation_n * suite.PAPER_20_200
    atlas = [r for r in rows if r.section == "atlas"]
    assert len(atlas) == 3 and "LocalCluster" in atlas[2].what
    assert atlas[1].reference == atlas[0].ours and atlas[2].reference == atlas[0].ours
    assert all("tiles/s" in r.note for r in atlas)
    points = [r for r in rows if r.section == "scaling" and r.ours is not None]
    assert len(points) == len(TINY.scaling_grids) + len(TINY.scaling_sizes)
    assert all(r.vs == "VTK" and r.reference > 0 for r in points)
    slopes = [r for r in rows if r.section == "scaling" and r.ours is None]
    assert len(slopes) == 2 and all("dsr" in r.note for r in slopes)


def test_the_table_has_one_line_per_row_under_its_header(tiny_run):
    rows, _, _ = tiny_run
    lines = format_table(rows).splitlines()
    assert len(lines) == len(rows) + 2
    assert lines[0].split() == ["section", "what", "ours", "vs", "reference", "ratio", "target", "met", "load", "note"]
    assert set(lines[1]) == {"-"}
    for row, line in zip(rows, lines[2:]):
        assert line.startswith(row.section) and row.what in line
        if row.ratio is not None:
            assert f"{row.ratio:.3g}×" in line


def test_results_are_written_as_csv_and_png(tiny_run):
    rows, out, _ = tiny_run
    with open(out / "bench.csv", newline="") as fh:
        table = list(csv.reader(fh))
    assert tuple(table[0]) == COLUMNS and len(table) == len(rows) + 1
    for row, line in zip(rows, table[1:]):
        assert line[0] == row.section and line[1] == row.what
        if row.ours is not None:
            assert float(line[2]) == row.ours  # full precision
    text = (out / "bench.txt").read_text()
    assert text.startswith("# python -m bench (tiny)") and format_table(rows) in text
    with open(out / "scaling.csv", newline="") as fh:
        points = list(csv.DictReader(fh))
    assert len(points) == len(TINY.scaling_grids) + len(TINY.scaling_sizes)
    assert {p["sweep"] for p in points} == {"grid", "image"}
    import matplotlib.image

    image = matplotlib.image.imread(str(out / "scaling.png"))
    assert image.shape[0] > 300 and image.shape[1] > 600
    assert np.ptp(image[..., :3]) > 0.5  # something is drawn


def test_a_failing_section_is_one_row_and_the_others_still_run(monkeypatch, tmp_path):
    def broken(ctx):
        raise RuntimeError("no such thing")

    monkeypatch.setitem(SECTIONS, "evaluate", broken)
    rows = run_suite(TINY, only=["evaluate", "trees"], out=str(tmp_path))
    assert (rows[0].section, rows[0].what) == ("evaluate", "FAILED: RuntimeError: no such thing")
    assert rows[0].ours is None and rows[0].load >= 0
    assert [r.section for r in rows[1:]] == ["trees", "trees"]
    with pytest.raises(ValueError, match="unknown section"):
        run_suite(TINY, only=["nonesuch"], out=None)
    with pytest.raises(SystemExit) as exc:
        suite.main(["--only", "nonesuch", "--out", str(tmp_path)])
    assert exc.value.code == 2
    assert os.path.exists(tmp_path / "bench.csv")


def test_results_read_back_and_compare_with_an_earlier_run(tiny_run, tmp_path, capsys):
    rows, out, _ = tiny_run
    back = read_results(str(out / "bench.csv"))
    assert [(r.section, r.what, r.ours, r.reference, r.met) for r in back] == \
        [(r.section, r.what, r.ours, r.reference, r.met) for r in rows]
    assert all(b.load == pytest.approx(r.load, abs=0.005) for b, r in zip(back, rows))
    slower = [Row(r.section, r.what, None if r.ours is None else 2 * r.ours) for r in rows]
    lines = compare(back, slower).splitlines()
    timed = [r for r in rows if r.ours is not None]
    assert len(lines) == len(timed) + 2 and all(line.endswith("2.00×") for line in lines[2:])
    assert suite.main(["--compare", str(out / "bench.csv"), "--no-run", "--out", str(out)]) == 0
    printed = capsys.readouterr().out.splitlines()
    assert len(printed) == len(timed) + 2 and all(line.endswith("1.00×") for line in printed[2:])
