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



def _surfaces():
    from ga import X, Y, Z, const

    return {
        "two": (X * Y, True),                                                          # two planes
        "stack": (Z * Z * Z * Z - const("a", 50.0) * Z * Z + const("b", 300.0), True),  # four parallel
        "sphere": (X * X + Y * Y + Z * Z - const("r", 400.0), False),
        "gentle": ((X * X + Y * Y) / const("k", 400.0) - Z, False),                    # gently curved
    }


@pytest.mark.parametrize("name", ["two", "stack", "sphere", "gentle"])
def test_the_benchmarks_own_plane_measure(name):
    from bench.breeding import tile_is_planes
    from workbench.evolve.session import Individual
    from workbench.render.generation import render_individual

    expr, planes = _surfaces()[name]
    ind = Individual(expr, ((-29.5, 29.5),) * 3)
    tile = render_individual(ind, grid=24, size=64)
    assert tile_is_planes(tile, ind) is planes


def test_the_benchmarks_own_debris_measure_counts_specks_not_shapes():
    import numpy as np

    from bench.breeding import SPECKS, tile_specks

    picture = np.zeros((100, 100), bool)
    picture[20:80, 20:80] = True                      # the shape
    assert tile_specks(picture) == 0
    picture[5:15, 5:15] = True                        # a second piece, not small: still no speck
    assert tile_specks(picture) == 0
    for r, c in ((90, 10), (92, 50), (95, 95)):       # three one-pixel specks
        picture[r, c] = True
    assert tile_specks(picture) == SPECKS == 3
