"""Smoke test of ``python -m bench.evolve_drag`` on a tiny grid (timings are never asserted)."""

from __future__ import annotations

import math

import pytest

from bench import evolve_drag

pytestmark = [pytest.mark.gui, pytest.mark.xdist_group("gui")]


def test_evolve_drag_measures_every_phase(capsys):
    r = evolve_drag.measure(population=4, grid=16, tile=60, frames=3)
    for key in ("drag_dsr", "preview_dsr_only", "release", "drag_mesh"):
        assert r[key] > 0 and math.isfinite(r[key]), key
    assert r["preview_dsr_only"] <= r["drag_dsr"]  # the previews are part of the frame
    assert r["scale"] in (2, 3, 4, 6, 8)
    assert evolve_drag.main(["--population", "4", "--grid", "16", "--tile", "60", "--frames", "3"]) == 0
    out = capsys.readouterr().out
    assert "frames/s" in out and "release" in out
