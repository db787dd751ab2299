"""Smoke test of ``python -m bench.breeding`` on a tiny budget: rows, judging, table (no timing)."""

from __future__ import annotations

import pytest

from bench.breeding import COLUMNS, Config, format_table, run_config, summarise
from workbench.render import LocalExecutor


@pytest.mark.parametrize("mode", ["default", "paper"])
def test_a_tiny_scripted_session_is_judged(mode, tmp_path):
    with LocalExecutor(max_workers=2) as executor:
        rows = run_config(Config(mode, "library", "first3", 0), generations=1, population=6, grid=16,
                          size=48, executor=executor, sheet=str(tmp_path / "sheet.png"))
    assert len(rows) == 1
    row = rows[0]
    assert set(COLUMNS) <= set(row)
    assert 0 <= row["repeats_iou"] <= 5 and row["distinct"] == 6 - row["repeats_iou"] - row["empty"]
    if mode == "paper":
        assert row["redraws"] == 0  # nothing is screened in paper mode
    assert (tmp_path / "sheet.png").stat().st_size > 0
    table = format_table(summarise(rows), 6, 16, 48, "header")
    assert mode in table and "targets for the default" in table
