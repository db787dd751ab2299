"""The executor interface on local threads: results, errors, progress, determinism."""

from __future__ import annotations

import os
import threading
import time

import numpy as np
import pytest

from workbench.render import (
    ENV_SCHEDULER,
    DaskExecutor,
    EquationTask,
    LocalExecutor,
    RenderSettings,
    TaskError,
    TileResult,
    as_task,
    get_executor,
)

SPHERE = EquationTask("xx*yy*+zz*+a1a1*-", {"a1": 12.0})
TORUS = EquationTask(
    "xx*yy*+zz*+a1a1*a2a2*+-xx*yy*+zz*+a1a1*a2a2*+-*a3a1*a1*a2a2*zz*-*-", {"a1": 12.0, "a2": 5.0, "a3": 4.0}
)
ELLIPSOID = EquationTask("xx*a1*yy*+zz*a2*+a3-", {"a1": 2.0, "a2": 0.5, "a3": 150.0})


def square(x):
    return x * x


def fail_on_three(x):
    if x == 3:
        raise ValueError("three is not allowed")
    return x + 100


def slow_identity(x):
    time.sleep(0.01 * (x % 3))
    return x


# -- generic map ------------------------------------------------------------------------------
@pytest.mark.parametrize("workers", [1, 2])
def test_map_yields_every_index_once_with_its_result(workers):
    with LocalExecutor(max_workers=workers) as ex:
        got = list(ex.map(slow_identity, range(12)))
    assert sorted(i for i, _ in got) == list(range(12))
    assert all(i == r for i, r in got)


def test_run_collects_in_input_order_with_extra_args():
    def add(x, y):
        return x + y

    with LocalExecutor(2) as ex:
        assert ex.run(add, [5, 1, 3], args=(10,)) == [15, 11, 13]


def test_a_failing_task_is_reported_and_the_rest_complete():
    with LocalExecutor(2) as ex:
        out = ex.run(fail_on_three, range(6))
    err = out[3]
    assert isinstance(err, TaskError)
    assert err.index == 3 and err.kind == "input"
    assert "ValueError" in err.message and "three is not allowed" in err.message
    assert "fail_on_three" in err.details  # the traceback travels for debugging
    assert [r for i, r in enumerate(out) if i != 3] == [100, 101, 102, 104, 105]


def test_progress_accepts_tqdm_like_objects_and_callables():
    class Bar:
        n = 0

        def update(self, k):
            self.n += k

    bar = Bar()
    seen = []
    with LocalExecutor(2) as ex:
        ex.run(square, range(7), progress=bar)
        ex.run(square, range(4), progress=lambda i, r: seen.append((i, r)))
    assert bar.n == 7
    assert sorted(seen) == [(0, 0), (1, 1), (2, 4), (3, 9)]


def test_local_executor_really_runs_tasks_concurrently():
    barrier = threading.Barrier(2, timeout=5)

    def meet(_):
        barrier.wait()  # deadlocks (then times out) unless two tasks run at once
        return True

    with LocalExecutor(2) as ex:
        assert ex.run(meet, range(2)) == [True, True]


def test_empty_batch():
    with LocalExecutor(2) as ex:
        assert ex.run(square, []) == []


def test_local_scatter_is_the_object_itself():
    obj = np.arange(5)
    with LocalExecutor() as ex:
        assert ex.scatter(obj) is obj


# -- choosing an executor ----------------------------------------------------------------------
def test_get_executor_defaults_to_local_threads(monkeypatch):
    monkeypatch.delenv(ENV_SCHEDULER, raising=False)
    ex = get_executor()
    assert isinstance(ex, LocalExecutor)
    monkeypatch.setenv(ENV_SCHEDULER, "local")
    assert isinstance(get_executor(), LocalExecutor)
    monkeypatch.setenv(ENV_SCHEDULER, "  ")
    assert isinstance(get_executor(max_workers=1), LocalExecutor)
    assert get_executor(max_workers=1).max_workers == 1


def test_get_executor_reads_the_environment_and_reports_unreachable_schedulers(monkeypatch):
    # Port 9 (discard) on loopback: nothing listens there, so the connection is refused.
    monkeypatch.setenv(ENV_SCHEDULER, "tcp://127.0.0.1:9")
    t0 = time.perf_counter()
    with pytest.raises(ConnectionError, match="127.0.0.1:9"):
        get_executor(timeout=1.0)
    assert time.perf_counter() - t0 < 20


def test_local_executor_validates_max_workers():
    with pytest.raises(ValueError):
        LocalExecutor(0)


# -- records -----------------------------------------------------------------------------------
def test_render_settings_defaults_are_the_renderers():
    import dsr

    assert RenderSettings().domain == tuple(tuple(map(float, ax)) for ax in dsr.DEFAULT_DOMAIN)


def test_render_settings_normalise_and_validate():
    s = RenderSettings(size=64, grid=20, domain=[-1, 1, -2, 2, -3, 3])
    assert s.size == (64, 64) and s.grid == (20, 20, 20)
    assert s.domain == ((-1.0, 1.0), (-2.0, 2.0), (-3.0, 3.0))
    for bad in (dict(size=0), dict(grid=1), dict(method="cubic"), dict(samples=0),
                dict(domain=[1, 0, 0, 1, 0, 1]), dict(iso=float("nan")), dict(dtype="int8")):
        with pytest.raises(ValueError):
            RenderSettings(**bad)


def test_task_error_names_the_surface():
    err = TaskError(4, "xx*+", "FormatError: <task>:1:4: '+' needs two operands")
    assert str(err).startswith("surface 5 (xx*+): FormatError")


def test_equation_tasks_travel_as_text_and_parse_back_exactly():
    from ga.postfix import parse_postfix

    expr = parse_postfix(TORUS.postfix, TORUS.constants)
    task = as_task(expr)
    assert isinstance(task.postfix, str) and task.constants == {"a1": 12.0, "a2": 5.0, "a3": 4.0}
    assert task.expr() == expr
    # A sequence of constants is read as a1, a2, ... (the renderer files' numbering).
    assert EquationTask(TORUS.postfix, (12.0, 5.0, 4.0)).expr() == expr
    assert as_task(("xx*a1-", {"a1": 2.0})).expr() == parse_postfix("xx*a1-", {"a1": 2.0})
    with pytest.raises(TypeError):
        as_task(3.0)


# -- rendering through the executor ------------------------------------------------------------
SMALL = RenderSettings(size=(40, 32), grid=16)


def test_a_tile_is_exactly_what_dsr_renders_for_the_voxelised_equation():
    import dsr
    from ga.evaluate import compile_expr

    from workbench.render import fit_camera, make_scene

    with LocalExecutor(2) as ex:
        (tile,) = ex.render_equations([TORUS], SMALL)
    assert isinstance(tile, TileResult) and (tile.width, tile.height) == (40, 32)
    vol = dsr.voxelise(compile_expr(TORUS.expr()), 16, SMALL.domain)
    cam = fit_camera(vol, SMALL)
    direct = dsr.render(vol, cam, make_scene(SMALL), iso=0.0).rgba
    np.testing.assert_array_equal(tile.rgba, direct)
    assert tile.hits == int(np.count_nonzero(dsr.render(vol, cam, outputs="hit_mask").hit_mask))
    assert tile.hits > 50  # the torus is framed, not lost in a corner


def test_tiles_are_byte_identical_for_any_thread_count_and_order():
    batch = [SPHERE, TORUS, ELLIPSOID, TORUS]
    with LocalExecutor(1) as one, LocalExecutor(2) as two:
        a = one.render_equations(batch, SMALL)
        b = two.render_equations(batch[::-1], SMALL)[::-1]
    assert [t.png for t in a] == [t.png for t in b]
    assert a[1].png == a[3].png and a[0].png != a[1].png


def test_settings_change_the_pictures():
    base = RenderSettings(size=32, grid=16)
    variants = [base, RenderSettings(size=32, grid=16, samples=4), RenderSettings(size=32, grid=16, shadows=True),
                RenderSettings(size=32, grid=16, method="exact")]
    with LocalExecutor(2) as ex:
        tiles = [ex.render_equations([TORUS], s)[0] for s in variants]
    assert tiles[1].counters["samples_per_pixel"] == 4
    assert tiles[2].counters["shadow_rays"] > 0 and tiles[0].counters["shadow_rays"] == 0
    assert len({t.png for t in tiles[:3]}) == 3


def test_a_bad_equation_is_reported_by_surface_and_the_others_render():
    batch = [SPHERE, ("xx*+", {}), ("xx*a7-", {"a1": 1.0}), TORUS]
    with LocalExecutor(2) as ex:
        out = ex.render_equations(batch, SMALL)
    assert isinstance(out[0], TileResult) and isinstance(out[3], TileResult)
    bad_syntax, bad_const = out[1], out[2]
    assert isinstance(bad_syntax, TaskError) and bad_syntax.index == 1
    assert bad_syntax.equation == "xx*+" and "FormatError" in bad_syntax.message
    assert isinstance(bad_const, TaskError) and "a7" in bad_const.message
    assert str(bad_const).startswith("surface 3 (xx*a7-)")


def test_render_views_of_one_volume():
    import dsr

    from workbench.render import fit_camera, make_scene

    vol = dsr.voxelise(lambda x, y, z: x * x + 2 * y * y + z * z - 150.0, 20)
    cams = [fit_camera(vol, RenderSettings(size=24, direction=d)) for d in ((1, 0, 0.3), (0, 1, 0.3), (1, 1, 1))]
    with LocalExecutor(2) as ex:
        tiles = ex.render_views(vol, cams, RenderSettings(size=24))
    for cam, tile in zip(cams, tiles):
        np.testing.assert_array_equal(tile.rgba, dsr.render(vol, cam, make_scene(RenderSettings())).rgba)


def test_executor_arguments_for_commands(monkeypatch):
    import argparse

    from workbench.errors import WorkbenchError
    from workbench.cli.options import add_executor_arguments, executor_from_args

    monkeypatch.delenv(ENV_SCHEDULER, raising=False)
    parser = argparse.ArgumentParser()
    add_executor_arguments(parser)
    ex = executor_from_args(parser.parse_args(["--workers", "3"]))
    assert isinstance(ex, LocalExecutor) and ex.max_workers == 3
    with pytest.raises(WorkbenchError, match="--workers"):
        executor_from_args(parser.parse_args(["--workers", "0"]))


def test_a_task_may_carry_its_own_domain():
    small_box = ((-15.0, 15.0),) * 3
    with LocalExecutor(1) as ex:
        own, shared = ex.render_equations(
            [EquationTask(SPHERE.postfix, SPHERE.constants, domain=small_box), SPHERE],
            RenderSettings(size=32, grid=12),
        )
        explicit = ex.render_equations([SPHERE], RenderSettings(size=32, grid=12, domain=small_box))[0]
    assert own.png == explicit.png != shared.png
    with pytest.raises(ValueError):
        EquationTask("x", {}, domain=(1, 0, 0, 1, 0, 1))


def _kernel_threads(_):
    import numba

    return numba.get_num_threads()


def test_side_by_side_tasks_share_the_cores_for_their_kernels():
    import numba

    cores = min(os.cpu_count() or 1, numba.config.NUMBA_NUM_THREADS)
    with LocalExecutor(2) as ex:
        assert set(ex.run(_kernel_threads, range(4))) == {max(1, cores // 2)}
        assert ex.run(_kernel_threads, [0]) == [numba.get_num_threads()]  # one task: every core


@pytest.mark.parametrize("grid", [(9, 7, 5), (130, 130, 130)])
def test_worker_voxelisation_equals_dsr_voxelise(grid):
    import dsr
    from ga.evaluate import compile_expr

    from dsr.volume import WHOLE_GRID_POINTS
    from workbench.render import voxelise_task

    settings = RenderSettings(grid=grid, domain=((-20, 18), (-17, 19), (-9, 9.5)))
    assert (np.prod(grid) > WHOLE_GRID_POINTS) == (grid[0] == 130)  # both paths covered
    for task in (TORUS, EquationTask("a1", {"a1": 2.5})):  # a constant broadcasts to the grid
        mine = voxelise_task(task, settings)
        ref = dsr.voxelise(compile_expr(task.expr()), grid, settings.domain)
        assert mine.values.flags.f_contiguous and mine.values.dtype == ref.values.dtype
        np.testing.assert_array_equal(mine.values, ref.values)
        assert mine.origin == ref.origin and mine.spacing == ref.spacing


def test_abandoning_a_batch_cancels_the_rest_and_the_executor_stays_usable():
    started = []

    def slow(x):
        started.append(x)
        time.sleep(0.05)
        return x

    with LocalExecutor(2) as ex:
        for _index, _result in ex.map(slow, range(40)):
            break  # the generator closes: queued tasks are cancelled
        time.sleep(0.2)
        assert len(started) < 20
        assert ex.run(square, [3]) == [9]


@pytest.mark.parametrize("parallel", [True, False])
def test_a_large_render_in_bands_is_the_single_render(parallel):
    import dsr

    from workbench.render import make_scene, row_bands

    vol = dsr.voxelise(lambda x, y, z: x * x + 2 * y * y + z * z - 150.0 + 3 * np.sin(x / 3), 24)
    cam = dsr.Camera.fit(dsr.transverse_bounds(vol, 0.0), 64, 50, parallel_projection=parallel)
    settings = RenderSettings(shadows=True, samples=4)
    single = dsr.render(vol, cam, make_scene(settings), outputs=("rgba",))
    with LocalExecutor(2) as ex:
        stitched, counters = ex.render_large(vol, cam, settings, bands=7, return_counters=True)
    np.testing.assert_array_equal(stitched, single.rgba)
    assert counters["rays"] == single.counters["rays"] and counters["samples_per_pixel"] == 4
    bands = row_bands(50, 7)
    assert bands[0][0] == 0 and bands[-1][1] == 50 and len(bands) == 7
    assert all(a < b and b == c for (a, b), (c, _) in zip(bands, bands[1:]))
    with pytest.raises(ValueError, match="bands"):
        row_bands(50, 51)


def test_kernel_guard_serialises_only_the_unsafe_threading_layer(monkeypatch):
    import contextlib

    import numba

    import workbench.render.tasks as executor

    monkeypatch.setattr(numba, "threading_layer", lambda: "workqueue")
    assert executor.kernel_guard() is executor._KERNEL_LOCK
    monkeypatch.setattr(numba, "threading_layer", lambda: "omp")
    assert isinstance(executor.kernel_guard(), contextlib.nullcontext)

    def not_yet():
        raise ValueError("Threading layer is not initialized.")

    monkeypatch.setattr(numba, "threading_layer", not_yet)
    assert executor.kernel_guard() is executor._KERNEL_LOCK
