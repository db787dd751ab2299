"""The Dask executor on a real two-process LocalCluster on loopback, started by the tests.

Checks issue 8, part 4: images identical to the local path; a worker killed mid-batch still gives
a complete result; a bad equation in the batch is reported and the others render.  All tests share
one cluster (module fixture) and one xdist worker (``xdist_group``), so ``pytest -n 2 --dist
loadgroup`` starts it once.
"""

from __future__ import annotations

import os
import sys
import time

import cloudpickle  # a dependency of distributed
import dask
import distributed  # the test extra installs it: no skipping when it is missing
import pytest

from workbench.render import (
    DaskExecutor,
    EquationTask,
    LocalExecutor,
    RenderSettings,
    TaskError,
    TileResult,
    get_executor,
    render_equation_task,
)

pytestmark = pytest.mark.xdist_group("cluster")

# The kill-switch tasks below are defined in this test module, which the worker processes cannot
# import: ship them by value.
cloudpickle.register_pickle_by_value(sys.modules[__name__])

SETTINGS = RenderSettings(size=(36, 28), grid=16)
TORUS = EquationTask(
    "xx*yy*+zz*+a1a1*a2a2*+-xx*yy*+zz*+a1a1*a2a2*+-*a3a1*a1*a2a2*zz*-*-", {"a1": 12.0, "a2": 5.0, "a3": 4.0}
)
BATCH = [
    EquationTask("xx*yy*+zz*+a1a1*-", {"a1": 12.0}),
    TORUS,
    EquationTask("xx*a1*yy*+zz*a2*+a3-", {"a1": 2.0, "a2": 0.5, "a3": 150.0}),
    EquationTask("xx*yy*a1*+zz*-a2-", {"a1": 0.5, "a2": 40.0}),  # a hyperboloid, open to the walls
    EquationTask("xy*z*a1-", {"a1": 300.0}),
    EquationTask("xx*yy*+a1-zz*a2*+", {"a1": 100.0, "a2": -0.2}),
]


@pytest.fixture(scope="module")
def cluster():
    # One worker death is forgiven per task (the scheduler reschedules it); the second marks the
    # task as a killer, which the executor reports as a TaskError instead of failing the batch.
    with dask.config.set({"distributed.scheduler.allowed-failures": 1}):
        with distributed.LocalCluster(
            n_workers=2, processes=True, threads_per_worker=1, host="127.0.0.1",
            dashboard_address=None, silence_logs=40,
            # No dashboard; the scheduler's small HTTP server on an ephemeral loopback port, so
            # that another cluster on this machine (port 8787) does not matter.
            scheduler_kwargs={"dashboard_address": "127.0.0.1:0"},
        ) as lc, distributed.Client(lc, set_as_default=False) as client:
            client.wait_for_workers(2, timeout=60)
            yield lc, client


@pytest.fixture(scope="module")
def local_tiles():
    with LocalExecutor(2) as ex:
        return ex.render_equations(BATCH, SETTINGS)


def _pngs(results):
    assert all(isinstance(r, TileResult) for r in results), [str(r) for r in results if isinstance(r, TaskError)]
    return [r.png for r in results]


def test_cluster_tiles_are_byte_identical_to_local_threads(cluster, local_tiles):
    _, client = cluster
    ex = DaskExecutor(client)
    tiles = ex.render_equations(BATCH, SETTINGS)
    assert _pngs(tiles) == _pngs(local_tiles)
    workers = {t.worker for t in tiles}
    assert all(w and not w.endswith(f":{os.getpid()}") for w in workers)  # really rendered remotely
    # Two one-thread workers on this machine: each task's kernels get half the cores.
    assert ex.kernel_threads == max(1, (os.cpu_count() or 1) // 2)
    # What a command shows and how it splits a large image: through the interface.
    assert ex.where == f"the Dask cluster at {ex.address}" and ex.slots == 2
    ex.close()  # not ours: the client stays open
    assert client.status == "running"


def test_get_executor_connects_by_address_and_by_environment(cluster, local_tiles, monkeypatch):
    lc, _ = cluster
    monkeypatch.setenv("WORKBENCH_SCHEDULER", lc.scheduler_address)
    with get_executor() as ex:
        assert isinstance(ex, DaskExecutor) and ex.address == lc.scheduler_address
        assert _pngs(ex.render_equations(BATCH[:2], SETTINGS)) == _pngs(local_tiles[:2])
    monkeypatch.delenv("WORKBENCH_SCHEDULER")
    with get_executor(lc.scheduler_address) as ex:
        assert isinstance(ex, DaskExecutor)


def test_a_scattered_volume_reaches_every_worker_once_and_renders_identically(cluster):
    import dsr

    from workbench.render import fit_camera

    _, client = cluster
    vol = dsr.voxelise(lambda x, y, z: x * x + 2 * y * y + z * z - 150.0, 20)
    cams = [fit_camera(vol, RenderSettings(size=24, direction=d)) for d in ((1, 0, 0.3), (0, 1, 0.3), (1, 1, 1))]
    ex = DaskExecutor(client)
    handle = ex.scatter(vol)
    assert len(client.who_has([handle])[handle.key]) == 2  # broadcast to both workers
    from workbench.render import render_view_task

    remote = ex.run(render_view_task, cams, args=(handle, RenderSettings(size=24)))
    with LocalExecutor(1) as lx:
        local = lx.render_views(vol, cams, RenderSettings(size=24))
    assert _pngs(remote) == _pngs(local)
    # Reused, not re-sent: the same volume gives the same handle, and render_views uses it.
    assert ex.scatter(vol) is handle and ex.scatter(handle) is handle
    again = ex.render_views(vol, cams[:1], RenderSettings(size=24))
    assert _pngs(again) == _pngs(local[:1])
    volumes = [k for keys in client.has_what().values() for k in keys if str(k).startswith("Volume-")]
    assert volumes == [handle.key, handle.key]  # one copy per worker, none sent twice


def test_a_large_render_in_bands_on_the_cluster_is_the_local_one(cluster):
    import dsr

    _, client = cluster
    vol = dsr.voxelise(lambda x, y, z: x * x + 2 * y * y + z * z - 150.0, 20)
    cam = dsr.Camera.fit(dsr.transverse_bounds(vol, 0.0), 48, 40)  # perspective: bands of rows
    with LocalExecutor(1) as lx:
        local = lx.render_large(vol, cam, bands=1)
    remote = DaskExecutor(client).render_large(vol, cam, bands=5)
    assert remote.tobytes() == local.tobytes()


def test_a_bad_equation_is_reported_and_the_others_render(cluster, local_tiles):
    _, client = cluster
    batch = BATCH[:2] + [EquationTask("xx*+", {}), EquationTask("xx*a9-", {"a1": 1.0})] + BATCH[2:]
    out = DaskExecutor(client).render_equations(batch, SETTINGS)
    errors = [r for r in out if isinstance(r, TaskError)]
    assert [(e.index, e.equation, e.kind) for e in errors] == [(2, "xx*+", "input"), (3, "xx*a9-", "input")]
    assert "FormatError" in errors[0].message and "a9" in errors[1].message
    good = [r for r in out if not isinstance(r, TaskError)]
    assert _pngs(good) == _pngs(local_tiles)


def test_workbench_render_with_scheduler_writes_the_same_png(cluster, tmp_path, monkeypatch):
    from ga.files import write_equation_file

    from workbench.cli import main

    lc, _ = cluster
    monkeypatch.delenv("WORKBENCH_SCHEDULER", raising=False)
    src = tmp_path / "batch.txt"
    write_equation_file(src, [t.expr() for t in BATCH], grid=16, layout=(2, 3))
    local, remote, by_env = tmp_path / "local.png", tmp_path / "remote.png", tmp_path / "env.png"
    assert main(["render", str(src), "-o", str(local), "--size", "30", "-q"]) == 0
    assert main(["render", str(src), "-o", str(remote), "--size", "30", "-q",
                 "--scheduler", lc.scheduler_address]) == 0
    monkeypatch.setenv("WORKBENCH_SCHEDULER", lc.scheduler_address)
    assert main(["render", str(src), "-o", str(by_env), "--size", "30", "-q"]) == 0
    assert local.read_bytes() == remote.read_bytes() == by_env.read_bytes()


def oserror_once_then_render(task, settings, marker, victim):
    if task.postfix == victim and not os.path.exists(marker):
        open(marker, "w").close()
        raise OSError("disk full (simulated)")
    return render_equation_task(task, settings)


def always_oom(task, settings, victim):
    if task.postfix == victim:
        raise MemoryError("simulated")
    return render_equation_task(task, settings)


def test_environmental_errors_are_retried_and_finally_reported(cluster, local_tiles, tmp_path):
    _, client = cluster
    ex = DaskExecutor(client, retries=2)
    victim = BATCH[4].postfix
    out = ex.run(oserror_once_then_render, BATCH, args=(SETTINGS, str(tmp_path / "once"), victim))
    assert (tmp_path / "once").exists() and _pngs(out) == _pngs(local_tiles)  # the retry succeeded
    out = ex.run(always_oom, BATCH, args=(SETTINGS, victim))
    assert isinstance(out[4], TaskError) and out[4].kind == "worker" and "MemoryError" in out[4].message
    assert _pngs(out[:4] + out[5:]) == _pngs(local_tiles[:4] + local_tiles[5:])


# -- worker deaths (last: they restart worker processes) ----------------------------------------
def kill_once_then_render(task, settings, marker, victim):
    """Kill this worker process the first time the victim equation runs anywhere."""
    if task.postfix == victim:
        try:
            fd = os.open(marker, os.O_CREAT | os.O_EXCL | os.O_WRONLY)
        except FileExistsError:
            pass
        else:
            os.close(fd)
            os._exit(1)  # no exception, no cleanup: the process is simply gone
    return render_equation_task(task, settings)


def always_kill(task, settings, victim):
    if task.postfix == victim:
        os._exit(1)
    return render_equation_task(task, settings)


def test_a_worker_killed_mid_batch_still_gives_the_complete_result(cluster, local_tiles, tmp_path):
    _, client = cluster
    marker = str(tmp_path / "killed")
    victim = BATCH[2].postfix
    out = DaskExecutor(client).run(kill_once_then_render, BATCH, args=(SETTINGS, marker, victim))
    assert os.path.exists(marker)  # a worker really died
    assert _pngs(out) == _pngs(local_tiles)


def test_a_task_that_keeps_killing_workers_is_reported_not_fatal(cluster, local_tiles):
    _, client = cluster
    victim = BATCH[1].postfix
    out = DaskExecutor(client).run(always_kill, BATCH, args=(SETTINGS, victim))
    err = out[1]
    assert isinstance(err, TaskError) and err.kind == "worker" and err.equation == victim
    assert "died" in err.message
    rest = out[:1] + out[2:]
    assert _pngs(rest) == _pngs(local_tiles[:1] + local_tiles[2:])
    client.wait_for_workers(2, timeout=60)  # the nannies bring the workers back


# ---------------------------------------------------------------------------------------------
# The commands that render in bulk, on the cluster (issue 8 part 1: evolve and accuracy)
# ---------------------------------------------------------------------------------------------
def test_a_generation_on_the_cluster_is_the_local_one_and_voxelises_here_on_demand(cluster):
    import numpy as np

    from ga import X, Y, Z, const
    from workbench.render.generation import render_generation, tile_note, voxelise_individual
    from workbench.evolve.session import Individual

    _, client = cluster
    inds = [Individual(X * X + Y * Y + Z * Z - const("a1", r2)) for r2 in (100.0, -5.0, 400.0)]
    seen = []
    remote = render_generation(inds, grid=14, size=(30, 24), executor=DaskExecutor(client), progress=False,
                               on_tile=lambda t: seen.append(t.index))
    local = render_generation(inds, grid=14, size=(30, 24), workers=2, progress=False)
    assert sorted(seen) == [0, 1, 2]
    for r, l in zip(remote, local):
        np.testing.assert_array_equal(r.rgba, l.rgba)
        np.testing.assert_array_equal(r.hit_mask, l.hit_mask)
        assert tile_note(r) == tile_note(l) and r.camera == l.camera
    assert tile_note(remote[1]) == "no surface"
    # No volume came back over the wire; the mesh view's is made here, the same samples.
    assert remote[0].voxelised is None
    np.testing.assert_array_equal(remote[0].volume.values, voxelise_individual(inds[0], 14).values)
    assert remote[0].voxelised is remote[0].volume
    # Re-rendering from turned cameras: workers voxelise again, the pixels still agree.
    cams = [t.camera for t in local]
    again = render_generation(inds, grid=14, cameras=cams, volumes=[t.volume for t in local],
                              executor=DaskExecutor(client), progress=False)
    for a, l in zip(again, local):
        np.testing.assert_array_equal(a.rgba, l.rgba)


def test_the_accuracy_study_on_the_cluster_gives_the_local_error_figures(cluster):
    import math

    import workbench.studies.accuracy as acc

    _, client = cluster
    methods = acc.default_methods(levels=(3,), vtk=False)
    kw = dict(grids=(8, 12), size=24, methods=methods, repeats=1, warmup=0, progress=False)
    local = acc.run_accuracy(["sphere"], **kw)
    remote = acc.run_accuracy(["sphere"], executor=DaskExecutor(client), **kw)
    assert [(r["method"], r["grid"]) for r in remote] == [(r["method"], r["grid"]) for r in local]
    assert len(local) == 1 + 2 * sum(m.uses_grid for m in methods)
    timing = set(acc.TIME_COLUMNS)
    for a, b in zip(local, remote):
        for key in acc.COLUMNS:
            if key in timing:  # the workers' own clocks; NaN (no voxelisation) where local has NaN
                assert b[key] >= 0 or (math.isnan(a[key]) and math.isnan(b[key])), (key, a, b)
            else:
                assert a[key] == b[key] or (math.isnan(a[key]) and math.isnan(b[key])), (key, a, b)
    assert all(r["time_s"] > 0 for r in remote)


def test_the_evolve_window_renders_on_the_cluster_and_meshes_here(cluster, tmp_path):
    import numpy as np

    from ga import X, Y, Z, const
    from workbench.render.generation import render_generation
    from workbench.evolve.gui import EvolveApp
    from workbench.evolve.session import Session, SessionParams

    _, client = cluster
    eqs = [X * X + const("a2", 1.0 + 0.5 * k) * Y * Y + Z * Z - const("a1", 60.0 + 25.0 * k) for k in range(4)]
    session = Session.from_equations(eqs, seed=5, directory=tmp_path,
                                     params=SessionParams(population=4, grid=14, tile=50))
    app = EvolveApp(session, window_size=(200, 100), off_screen=True, progress=False,
                    executor=DaskExecutor(client))
    try:
        local = render_generation(session.current.individuals, grid=14, size=app.tile_size(), workers=2,
                                  progress=False)
        for remote, here in zip(app.tiles[0], local):
            np.testing.assert_array_equal(remote.rgba, here.rgba)
        assert all(t.voxelised is None for t in app.tiles[0])  # nothing voxelised here yet
        image = app.screenshot()
        for i in range(4):  # every tile's surface is drawn (a bright blob in the middle)
            x, y = app.centre_of(i)
            assert image[image.shape[0] - y, x].max() > 60, i
        app.key("t")  # the mesh view needs the volumes: voxelised here, on demand
        assert app.mode == "mesh" and all(a is not None for a in app._mesh_actors[:4])
        assert all(t.voxelised is not None for t in app.tiles[0])
    finally:
        app.close()


def test_workbench_accuracy_with_scheduler_writes_the_local_error_figures(cluster, tmp_path, capsys):
    import math

    import workbench.studies.accuracy as acc
    from workbench.cli import main

    lc, _ = cluster
    argv = ["accuracy", "--surfaces", "sphere", "--grids", "8,12", "--size", "20", "--repeats", "1",
            "--warmup", "0", "--levels", "3", "--no-vtk", "--quiet"]
    assert main(argv + ["-o", str(tmp_path / "local")]) == 0
    assert main(argv + ["-o", str(tmp_path / "remote"), "--scheduler", lc.scheduler_address]) == 0
    err = capsys.readouterr().err
    assert "warning" not in err
    local = acc.read_csv(tmp_path / "local" / "accuracy.csv")
    remote = acc.read_csv(tmp_path / "remote" / "accuracy.csv")
    assert len(local) == len(remote) == 1 + 2 * sum(m.uses_grid for m in acc.default_methods(vtk=False))
    for a, b in zip(local, remote):
        for key in set(acc.COLUMNS) - set(acc.TIME_COLUMNS):
            assert a[key] == b[key] or (math.isnan(a[key]) and math.isnan(b[key])), key


def test_workbench_evolve_with_scheduler_renders_on_the_cluster(cluster, tmp_path, capsys, monkeypatch):
    from workbench.cli import main
    from workbench.evolve.session import Session

    lc, _ = cluster
    monkeypatch.setenv("WORKBENCH_EVOLVE_OFFSCREEN", "1")  # the window renders and closes at once
    argv = ["evolve", "--population", "4", "--grid", "12", "--tile", "40", "--window", "160x80",
            "--session", str(tmp_path / "s"), "--scheduler", lc.scheduler_address]
    assert main(argv) == 0
    err = capsys.readouterr().err
    assert f"rendering on the Dask cluster at {lc.scheduler_address}" in err and "warning" not in err
    assert len(Session.load(str(tmp_path / "s")).current) == 4


# ---------------------------------------------------------------------------------------------
# A cluster left without workers: a batch gives TaskErrors after no_workers_timeout, not a hang
# ---------------------------------------------------------------------------------------------
def sleep_then_render(task, settings, seconds):
    time.sleep(seconds)
    return render_equation_task(task, settings)


def test_a_cluster_without_workers_gives_task_errors_instead_of_waiting_for_ever():
    # A scheduler with no worker (all dead, none restarted): as_completed alone never returns.
    with distributed.LocalCluster(n_workers=0, processes=False, dashboard_address=None,
                                  scheduler_kwargs={"dashboard_address": "127.0.0.1:0"}) as lc, \
            distributed.Client(lc, set_as_default=False) as client:
        ex = DaskExecutor(client, kernel_threads=1, no_workers_timeout=1.0)
        seen = []
        start = time.monotonic()
        out = list(ex.map(render_equation_task, BATCH[:3], args=(SETTINGS,), progress=lambda i, r: seen.append(i)))
        elapsed = time.monotonic() - start
    assert [i for i, _ in out] == [0, 1, 2] and seen == [0, 1, 2]
    for i, err in out:
        assert isinstance(err, TaskError) and err.kind == "worker" and err.equation == BATCH[i].postfix
        assert "had no worker for 1 s" in err.message and "no_workers_timeout" in err.message, err.message
    assert 1.0 <= elapsed < 30.0


def test_busy_workers_are_never_timed_out_however_long_the_tasks(cluster, local_tiles):
    # Tasks longer than no_workers_timeout on a cluster that has its workers: all results come.
    _, client = cluster
    client.wait_for_workers(2, timeout=60)
    ex = DaskExecutor(client, no_workers_timeout=0.4)
    out = dict(ex.map(sleep_then_render, BATCH[:2], args=(SETTINGS, 1.5)))
    assert _pngs([out[0], out[1]]) == _pngs(local_tiles[:2])


@pytest.mark.parametrize("bad", [0, -1.0])
def test_no_workers_timeout_must_be_positive(cluster, bad):
    _, client = cluster
    with pytest.raises(ValueError, match="no_workers_timeout must be positive"):
        DaskExecutor(client, no_workers_timeout=bad)
