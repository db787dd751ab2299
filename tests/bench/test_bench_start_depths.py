"""``python -m bench.start_depths`` runs, and what it counts is consistent."""

from __future__ import annotations

from bench import start_depths


def test_measure_counts_a_small_case():
    m = start_depths.measure("torus", 20, 48, 40, rays=40, repeats=1)
    assert set(m["raster_ms"]) == {0, 1, 3} and all(v >= 0.0 for v in m["raster_ms"].values())
    assert set(m["cells_raster_ms"]) == {0, 1, 3} and all(v >= 0.0 for v in m["cells_raster_ms"].values())
    assert 0 < m["hits"] <= m["rays"] <= 40
    assert m["cells"] == m["cells_hit"] + m["cells_miss"]
    # a start at the first transverse cell never visits more cells than the full march
    assert 0 < m["ideal"] <= m["cells_hit"]
