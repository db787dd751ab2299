"""Rendering a generation: parallel = serial, tiles as they finish, contact sheets.

The same generation on a Dask cluster is tested in ``test_cluster.py`` (one shared cluster).
"""

from __future__ import annotations

import pickle

import numpy as np
import pytest

from ga import X, Y, Z, const
from workbench.imaging import contact_sheet, decode_png
from workbench.render.generation import (
    composite,
    generation_settings,
    generation_tasks,
    render_generation,
    tile_note,
    voxelise_individual,
    write_contact_sheet,
)
from workbench.render.executors import Executor
from workbench.render.tasks import EquationTask, TaskError, TileResult, render_equation_task, run_task
from workbench.evolve.session import Individual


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
    assert two[0].hit_mask.any() and two[0].rgba.shape == (48, 48, 4)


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
    assert not bad[0].rgba.any() and all(t.hit_mask is not None for t in tiles if not t.error)


def test_contact_sheet_layout_numbers_badges_stars_notes_and_title(tmp_path):
    tiles = render_generation(_inds(), grid=16, size=40, progress=False)
    plain = contact_sheet([t.rgba for t in tiles], (2, 3), gap=2)
    assert plain.shape == (2 * 40 + 2, 3 * 40 + 2 * 2, 3)
    # Tile 1 sits at (0, 0); apart from its number (top left) it is the composited image.
    tile1 = plain[:40, :40]
    np.testing.assert_array_equal(tile1[20:, 20:], composite(tiles[0].rgba, (24, 24, 28))[20:, 20:])
    assert np.abs(tile1[:12, :12].astype(int) - composite(tiles[0].rgba)[:12, :12]).max() > 100  # "1"
    badged = contact_sheet([t.rgba for t in tiles], (2, 3), badges={4: 1})
    corner = (slice(42, 58), slice(42 + 24, 42 + 40))  # tile 5: row 1, col 1, top right
    assert np.abs(badged[corner].astype(int) - plain[corner]).max() > 100
    assert np.array_equal(badged[:42], plain[:42])  # the first row is untouched
    starred = contact_sheet([t.rgba for t in tiles], (2, 3), favourites=[0])
    assert np.abs(starred[26:40, :14].astype(int) - plain[26:40, :14]).max() > 100  # bottom left
    assert np.array_equal(starred[:, 42:], plain[:, 42:])
    noted = contact_sheet([t.rgba for t in tiles], (2, 3), notes={2: "no surface"})
    assert not np.array_equal(noted[15:25, 84:124], plain[15:25, 84:124])
    assert np.array_equal(noted[:, :82], plain[:, :82])
    titled = contact_sheet([t.rgba for t in tiles], (2, 3), title="generation 0")
    assert titled.shape[0] > plain.shape[0] and np.array_equal(titled[-plain.shape[0]:], plain)
    # More tiles than cells: rows are added.
    assert contact_sheet([t.rgba for t in tiles], (1, 3)).shape == plain.shape
    path = write_contact_sheet(tmp_path / "s.png", tiles, title="generation 0", badges={0: 1})
    sheet = decode_png(open(path, "rb").read())
    assert sheet.shape == titled.shape  # grid_shape(5) = 2 x 3
    again = write_contact_sheet(tmp_path / "t.png", tiles, title="generation 0", badges={0: 1})
    assert open(path, "rb").read() == open(again, "rb").read()


def test_the_wire_form_of_a_tile_is_the_local_tile():
    import pickle

    ind = _inds()[0]
    (task,) = generation_tasks([ind])
    whole = render_equation_task(task, generation_settings(16, (40, 30)), True)
    whole.index = 3
    light = pickle.loads(pickle.dumps(whole))  # what a worker in another process sends back
    assert whole.index == light.index == 3 and whole.rgba.shape == (30, 40, 4)
    np.testing.assert_array_equal(decode_png(light.png), whole.rgba)
    np.testing.assert_array_equal(light.rgba, whole.rgba)
    np.testing.assert_array_equal(light.hit_mask, whole.hit_mask)
    assert light.voxelised is None and light.camera == whole.camera
    assert light.counters["hits"] == whole.counters["hits"] > 0
    assert len(pickle.dumps(whole)) < whole.rgba.nbytes / 2  # PNG, not the array or the volume
    # The volume stays behind; where it is asked for it is voxelised again, the same samples.
    np.testing.assert_array_equal(light.volume.values, whole.volume.values)


def test_a_task_carrying_its_volume_sends_the_equation_only():
    import pickle

    ind = _inds()[0]
    volume = voxelise_individual(ind, 16)
    (task,) = generation_tasks([ind], volumes=[volume])
    assert task.volume is volume and pickle.loads(pickle.dumps(task)).volume is None
    here = render_equation_task(task, generation_settings(16, 24), True)
    there = render_equation_task(pickle.loads(pickle.dumps(task)), generation_settings(16, 24), True)
    assert here.voxelise_seconds == 0.0 and here.volume is volume
    np.testing.assert_array_equal(here.rgba, there.rgba)


def test_a_bad_equation_gives_a_blank_tile_that_says_why():
    from workbench.render.executors import LocalExecutor

    settings = generation_settings(8, (20, 10))
    with LocalExecutor(1) as ex:
        ((index, error),) = list(ex.map(render_equation_task, [EquationTask("xx*+", ())], args=(settings, True)))
    assert isinstance(error, TaskError)
    tile = TileResult.failed(error, settings.width, settings.height)
    assert tile.rgba.shape == (10, 20, 4) and not tile.rgba.any()
    assert "FormatError" in tile.error and tile_note(tile) == "render failed"


class _PicklingExecutor(Executor):
    """An executor as another process sees tasks: everything crosses a pickle both ways."""

    name = "remote"

    def map(self, fn, items, *, args=(), progress=None):
        for i, item in enumerate(items):
            item, wire_args = pickle.loads(pickle.dumps((item, tuple(args))))
            yield i, pickle.loads(pickle.dumps(run_task(fn, i, item, *wire_args)))

    def scatter(self, obj):
        return obj


def test_any_executor_renders_a_generation_through_the_interface_alone():
    inds = _inds()
    here = render_generation(inds, grid=16, size=(30, 24), workers=2, progress=False)
    volumes = [t.volume for t in here]
    there = render_generation(inds, grid=16, size=(30, 24), executor=_PicklingExecutor(), progress=False,
                              volumes=volumes)
    for a, b in zip(here, there):
        np.testing.assert_array_equal(a.rgba, b.rgba)
        np.testing.assert_array_equal(a.hit_mask, b.hit_mask)
        assert a.camera == b.camera and tile_note(a) == tile_note(b)
    assert all(t.voxelised is None for t in there)  # the volumes did not travel, either way
    np.testing.assert_array_equal(there[0].volume.values, volumes[0].values)


def test_executors_say_where_and_how_wide_through_the_interface():
    from workbench.render.executors import LocalExecutor

    with LocalExecutor(3) as ex:
        assert ex.slots == 3 and ex.where == "this machine"
    assert _PicklingExecutor().slots == 1
