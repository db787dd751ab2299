"""Rendering a generation: parallel = serial, tiles as they finish, contact sheets."""

from __future__ import annotations

import numpy as np
import pytest

from ga import X, Y, Z, const
from workbench.generation import (
    composite,
    contact_sheet,
    render_generation,
    tile_note,
    voxelise_individual,
    write_contact_sheet,
)
from workbench.session import Individual


def _inds():
    return [Individual(X * X + Y * Y + Z * Z - const("a1", r2)) for r2 in (100.0, 200.0, -5.0, 400.0, 50.0)]


def test_voxelise_individual_is_dsr_voxelise_bit_for_bit():
    import dsr
    from ga.evaluate import compile_expr

    ind = Individual(X * Y - Z * const("a1", 0.3) + X * X, domain=((-3, 2), (-1, 4), (0, 5)))
    ours = voxelise_individual(ind, 17)
    ref = dsr.voxelise(compile_expr(ind.expr), 17, ind.domain)
    assert ours.values.dtype == np.float32 and ours.values.flags.f_contiguous
    np.testing.assert_array_equal(ours.values, ref.values)
    assert ours.origin == ref.origin and ours.spacing == ref.spacing


def test_parallel_equals_serial_and_tiles_arrive_once_each():
    seen = []
    two = render_generation(_inds(), grid=16, size=48, workers=2, progress=False, on_tile=lambda t: seen.append(t.index))
    one = render_generation(_inds(), grid=16, size=48, workers=1, progress=False)
    assert sorted(seen) == list(range(5))
    assert [t.index for t in two] == list(range(5))
    for a, b in zip(one, two):
        np.testing.assert_array_equal(a.rgba, b.rgba)
    assert tile_note(two[2]) == "no surface" and tile_note(two[0]) == ""
    assert two[0].result.hit_mask.any() and two[0].rgba.shape == (48, 48, 4)


def test_a_failing_surface_does_not_stop_the_generation(monkeypatch):
    import dsr

    real = dsr.render

    def flaky(volume, camera, *a, **k):
        if volume.values.min() > 0:  # only the r² = -5 "sphere" is positive everywhere
            raise RuntimeError("renderer broke")
        return real(volume, camera, *a, **k)

    monkeypatch.setattr(dsr, "render", flaky)
    tiles = render_generation(_inds(), grid=16, size=32, progress=False)
    bad = [t for t in tiles if t.error]
    assert len(bad) == 1 and "renderer broke" in bad[0].error and tile_note(bad[0]) == "render failed"
    assert not bad[0].rgba.any() and all(t.result is not None for t in tiles if not t.error)


def test_contact_sheet_layout_numbers_and_badges(tmp_path):
    tiles = render_generation(_inds(), grid=16, size=40, progress=False)
    plain = contact_sheet([t.rgba for t in tiles], (2, 3), gap=2)
    assert plain.shape == (2 * 40 + 3 * 2, 3 * 40 + 4 * 2, 3)
    # Tile 1 sits at (2, 2); apart from its number (top left) it is the composited image.
    tile1 = plain[2:42, 2:42]
    np.testing.assert_array_equal(tile1[20:, 20:], composite(tiles[0].rgba)[20:, 20:])
    assert np.abs(tile1[:12, :12].astype(int) - composite(tiles[0].rgba)[:12, :12]).max() > 100  # "1"
    badged = contact_sheet([t.rgba for t in tiles], (2, 3), badges={4: 1})
    corner = (slice(44, 60), slice(2 + 42 + 24, 2 + 42 + 40))  # tile 5: row 1, col 1, top right
    assert np.abs(badged[corner].astype(int) - plain[corner]).max() > 100
    assert np.array_equal(badged[:42], plain[:42])  # the first row is untouched
    with pytest.raises(ValueError):
        contact_sheet([t.rgba for t in tiles], (1, 3))
    path = write_contact_sheet(tmp_path / "s.png", tiles, title="generation 0")
    assert open(path, "rb").read(4) == b"\x89PNG"


def test_render_guard_serialises_only_the_unsafe_threading_layer(monkeypatch):
    import contextlib

    import numba

    from workbench import generation

    monkeypatch.setattr(numba, "threading_layer", lambda: "workqueue")
    assert generation._render_guard() is generation._RENDER_LOCK
    monkeypatch.setattr(numba, "threading_layer", lambda: "omp")
    assert isinstance(generation._render_guard(), contextlib.nullcontext)

    def not_yet():
        raise ValueError("Threading layer is not initialized.")

    monkeypatch.setattr(numba, "threading_layer", not_yet)
    assert generation._render_guard() is generation._RENDER_LOCK
