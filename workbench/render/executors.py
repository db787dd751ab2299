"""Where rendering work runs: local threads by default, a Dask cluster when one is named.

One small interface, :class:`Executor`, for every batch of rendering work – a generation of bred
surfaces, the files of an atlas, an accuracy sweep, several views of one volume, the bands of one
large render (:meth:`Executor.render_large`):

* :class:`LocalExecutor` – a thread pool on this machine, the default; nothing to start.  The DSR
  kernel is compiled by numba with ``nogil=True`` and NumPy's voxelisation releases the GIL in its
  ufunc loops, so two threads keep both cores busy without the cost of pickling anything.
* :class:`DaskExecutor` – a ``distributed`` cluster at a scheduler address (``tcp://host:8786``),
  or an existing ``distributed.Client``.

:func:`get_executor` picks one: an explicit address, else the environment variable
``WORKBENCH_SCHEDULER``, else local threads.  ``workbench render`` takes ``--scheduler ADDRESS``;
every other command that renders in bulk adds the same options with
``workbench.cli.options.add_executor_arguments``.

Data movement
-------------
* Equations travel as **postfix text and constants** (:class:`EquationTask`), a few hundred bytes,
  never as pickled trees; the worker parses and voxelises them itself, so no volume is shipped.
* A volume that exists only as data (a scan) is sent **once** per worker with :meth:`Executor.scatter`
  (``client.scatter(..., broadcast=True)`` on Dask) and the handle is reused by every task.
* Results come back as **PNG bytes** (:class:`TileResult`), typically 10–15× smaller than the
  RGBA array (a 200×200 tile: about 12 kB instead of 160 kB).

Failures
--------
* A task whose *worker dies* (crash, OOM kill, lost machine) is rescheduled by the Dask scheduler on
  another worker; one that keeps killing workers (``distributed.scheduler.allowed-failures``, 3 by
  default) comes back as a :class:`TaskError` instead of failing the batch.  A worker's death counts
  against every task the scheduler had placed on it, the innocent too, so a task given up that way
  is run once more *alone* after the batch: only one that kills a worker on its own is reported.
  Exceptions that escape
  a task for environmental reasons (``MemoryError``, ``OSError``) are retried ``retries`` times.
* A task that fails on its *input* (a bad equation, a surface that cannot be framed) returns a
  :class:`TaskError` naming the surface and the reason; the rest of the batch completes.
* A cluster left with *no worker at all* (every worker dead and none restarted, or a scheduler
  that never had one) would keep a batch waiting for ever: after ``no_workers_timeout`` seconds
  without a worker, the tasks not yet finished come back as :class:`TaskError` (kind
  ``"worker"``), the finished ones having been delivered already.

Determinism
-----------
Rendering is a pure function of (equation, settings): no clocks, no random state, PNG encoding
with fixed parameters.  So the PNG bytes of a tile are **identical whichever executor ran it**, on
however many workers, in whatever order (tested).

Using it from a command
-----------------------
A bulk command (``render``, ``atlas``, ``evolve``, ``accuracy``) adds the standard options with
``workbench.cli.options.add_executor_arguments`` and gets its executor from
``workbench.cli.options.executor_from_args`` (the CLI layer is the one that knows argparse).
Results stream back in completion order, so tiles can be written as they arrive (and a
resumable command submits only the tiles it does not have yet)::

    from workbench.render import EquationTask, RenderSettings, TaskError, get_executor, render_equation_task

    tasks = [EquationTask.from_expr(e, label=f"#{i + 1}") for i, e in enumerate(exprs)]
    settings = RenderSettings(size=200, grid=40, samples=1)
    with get_executor() as ex, tqdm(total=len(tasks), file=sys.stderr) as bar:
        for index, result in ex.map(render_equation_task, tasks, args=(settings,), progress=bar):
            if isinstance(result, TaskError):
                print(f"warning: {result}", file=sys.stderr)   # "surface 17 (xx*...): why"
            else:
                save(index, result.png)                          # PNG bytes, deterministic

:meth:`Executor.render_equations` is the same, collected in input order.  Any other pure,
module-level function can be mapped the same way (``ex.map(fn, items, args=(...))``); a large
shared input goes through :meth:`Executor.scatter` first and its handle into ``args``.  Callers
use an executor only through this interface, never by its type: what they may need to know
(:attr:`Executor.where`, :attr:`Executor.slots`) is part of it.

See Also
--------
workbench.render.tasks : the tasks, their results and the one error-capture path (``run_task``).

References
----------
.. [1] Dask.distributed, *Futures* (``Client.submit``, ``as_completed``, ``scatter``).
   https://distributed.dask.org/en/stable/client.html

Examples
--------
>>> from workbench.render.executors import LocalExecutor
>>> from workbench.render.tasks import RenderSettings
>>> settings = RenderSettings(size=(48, 32), grid=16)
>>> with LocalExecutor(max_workers=2) as ex:
...     tiles = ex.render_equations([("xx*yy*+zz*+a1-", {"a1": 100.0}), "xx*+"], settings)
>>> tiles[0].rgba.shape, tiles[0].hits > 0
((32, 48, 4), True)
>>> print(tiles[1])
surface 2 (xx*+): FormatError: <task>:1:4: operator '+' needs 2 operands ...
"""

from __future__ import annotations

import abc
import concurrent.futures as _cf
import os
import socket
import time
import traceback
import weakref
from dataclasses import replace
from typing import Any, Callable, Iterable, Iterator, Sequence

import numpy as np

from workbench.render import tasks
from workbench.render.tasks import (ENVIRONMENTAL_ERRORS, RenderSettings, TaskError, as_task, one_line, row_bands,
                                    run_task)

__all__ = [
    "ENV_SCHEDULER",
    "Executor",
    "LocalExecutor",
    "DaskExecutor",
    "get_executor",
]

#: Environment variable naming a Dask scheduler address; empty or unset means local threads.
ENV_SCHEDULER = "WORKBENCH_SCHEDULER"


def _notify(progress, index, result) -> None:
    if progress is None:
        return
    update = getattr(progress, "update", None)
    if update is not None:
        update(1)
    else:
        progress(index, result)


# =============================================================================================
# Executors
# =============================================================================================
class Executor(abc.ABC):
    """Runs a batch of independent tasks and hands back each result or :class:`TaskError`.

    Subclasses implement :meth:`map` and :meth:`scatter`; the rendering conveniences
    (:meth:`render_equations`, :meth:`render_views`) are built on those two and so behave the same
    on every executor.  Executors are context managers (``close`` on exit).
    """

    #: Short name for logs and benchmark tables.
    name: str = "executor"

    @property
    def where(self) -> str:
        """Where the tasks run, for people: ``"this machine"``, ``"the Dask cluster at ADDRESS"``."""
        return self.name

    @property
    def slots(self) -> int:
        """How many tasks run at once (threads here, or the cluster's worker threads); a hint for
        splitting one job into enough pieces."""
        return 1

    @abc.abstractmethod
    def map(
        self, fn: Callable, items: Iterable, *, args: Sequence = (), progress=None
    ) -> Iterator[tuple[int, Any]]:
        """Run ``fn(item, *args)`` for every item; yield ``(index, result)`` as each completes.

        Parameters
        ----------
        fn : callable
            A module-level function (workers import it by name) that is a pure function of its
            arguments.
        items : iterable
            Task inputs; each should be small (postfix text, not trees or volumes).
        args : sequence, default: ()
            Extra arguments passed to every call, e.g. :class:`RenderSettings` or a handle from
            :meth:`scatter`.
        progress : tqdm-like or callable, optional
            ``progress.update(1)`` – or ``progress(index, result)`` – after each task.

        Yields
        ------
        (int, object)
            The item's 0-based index and ``fn``'s return value, or a :class:`TaskError` if the task
            failed on its input (or kept killing workers).  Order of completion, not of input;
            every index appears exactly once.
        """

    def run(self, fn: Callable, items: Iterable, *, args: Sequence = (), progress=None) -> list:
        """:meth:`map`, collected in input order."""
        items = list(items)
        out: list = [None] * len(items)
        for index, result in self.map(fn, items, args=args, progress=progress):
            out[index] = result
        return out

    @abc.abstractmethod
    def scatter(self, obj):
        """Place a large object (a volume) where the tasks run, once; returns a handle that
        :meth:`map` accepts in ``args`` in place of the object."""

    def close(self) -> None:
        """Release the executor's resources (threads, the client connection)."""

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    # -- rendering conveniences -------------------------------------------------------------
    def render_equations(
        self, equations: Iterable, settings: RenderSettings | None = None, *, progress=None
    ) -> list:
        """Voxelise and render every equation on the executor's workers.

        Parameters
        ----------
        equations : iterable
            :class:`EquationTask` s, ``ga.Expr`` s, ``(postfix, constants)`` pairs or postfix
            strings (see :func:`as_task`).
        settings : RenderSettings, optional
            Shared by every tile; default ``RenderSettings()``.
        progress : tqdm-like or callable, optional
            Advanced once per finished surface.

        Returns
        -------
        list of TileResult or TaskError
            In input order.
        """
        items = [as_task(e) for e in equations]
        return self.run(tasks.render_equation_task, items, args=(settings or RenderSettings(),), progress=progress)

    def render_views(
        self, volume, cameras: Iterable, settings: RenderSettings | None = None, *, progress=None
    ) -> list:
        """Render one (scanned) volume from several cameras.

        The volume is sent to the workers once (:meth:`scatter`) and stays there for later
        calls with the same volume object; ``volume`` may also be a handle from :meth:`scatter`.

        Returns a list of :class:`TileResult` or :class:`TaskError`, one per camera, in order.
        """
        handle = self.scatter(volume)
        return self.run(
            tasks.render_view_task, list(cameras), args=(handle, settings or RenderSettings()), progress=progress
        )


    def render_large(self, volume, camera, settings: RenderSettings | None = None, *, bands: int = 8,
                     progress=None, return_counters: bool = False):
        """Render one large image of a volume as horizontal bands on the workers, then stitch.

        Every band is the same camera with ``dsr.render(..., rows=(first, stop))``: exactly those
        rows of the whole render, jitter pattern included, for any camera (perspective or
        parallel).  The volume travels once (:meth:`scatter`); each band comes back as PNG.

        Parameters
        ----------
        volume : dsr.Volume or a handle from :meth:`scatter`
            Sent to the workers once.
        camera : dsr.Camera
            The whole image's camera.
        settings : RenderSettings, optional
            Scene options (``samples``, ``shadows``, ``method``, ``iso``); ``size`` is ignored –
            the camera's is used.
        bands : int, default: 8
            Number of bands (at most the image height).
        return_counters : bool, default: False
            Also return the bands' ``dsr.render`` counters, summed.

        Returns
        -------
        ndarray, shape (camera.height, camera.width, 4), uint8
            The same pixels as a single ``dsr.render`` of ``camera`` (tested); with
            ``return_counters``, the tuple ``(image, counters)``.

        Raises
        ------
        RuntimeError
            If a band failed (the message names it).
        """
        handle = self.scatter(volume)
        parts = row_bands(camera.height, bands)
        tiles = self.run(tasks.render_band_task, parts, args=(handle, camera, settings or RenderSettings()),
                         progress=progress)
        for (first, _), tile in zip(parts, tiles):
            if isinstance(tile, TaskError):
                raise RuntimeError(f"band at row {first} failed: {tile.message}")
        image = np.concatenate([t.rgba for t in tiles], axis=0)
        if not return_counters:
            return image
        counters: dict = {}
        for tile in tiles:
            for key, value in tile.counters.items():
                counters[key] = value if key == "samples_per_pixel" else counters.get(key, 0) + value
        return image, counters


class LocalExecutor(Executor):
    """Threads on this machine (the default executor).

    Parameters
    ----------
    max_workers : int, optional
        Thread count; default ``min(2, os.cpu_count())``.  The DSR kernel runs without the GIL,
        so threads use every core.

    Notes
    -----
    Tasks running side by side share the cores: each caps the numba kernels it launches at
    ``cpu_count // workers`` threads (``numba.set_num_threads`` is per thread), so two renders
    on two cores do not fight over four kernel threads.  A batch of one task runs in the
    caller's thread with every core.  Tasks that launch parallel kernels hold
    :func:`kernel_guard` around them (numba's ``workqueue`` layer cannot take two at once).
    """

    name = "local"

    def __init__(self, max_workers: int | None = None):
        if max_workers is None:
            max_workers = min(2, os.cpu_count() or 1)
        if int(max_workers) < 1:
            raise ValueError(f"max_workers must be >= 1, got {max_workers}")
        self.max_workers = int(max_workers)
        self._pool: _cf.ThreadPoolExecutor | None = None

    def _get_pool(self) -> _cf.ThreadPoolExecutor:
        if self._pool is None:
            self._pool = _cf.ThreadPoolExecutor(self.max_workers, thread_name_prefix="workbench")
        return self._pool

    def map(self, fn, items, *, args=(), progress=None):
        items = list(items)
        if not items:
            return
        if self.max_workers == 1 or len(items) == 1:
            # In the caller's thread, with every core for the kernel.
            for index, item in enumerate(items):
                result = run_task(fn, index, item, *args)
                _notify(progress, index, result)
                yield index, result
            return
        pool = self._get_pool()
        cores = os.cpu_count() or 1
        share = max(1, cores // min(self.max_workers, len(items)))
        futures = {
            pool.submit(run_task, fn, i, item, *args, kernel_threads=share): i for i, item in enumerate(items)
        }
        try:
            for fut in _cf.as_completed(futures):
                index = futures[fut]
                try:
                    result = fut.result()
                except ENVIRONMENTAL_ERRORS as exc:
                    # No "elsewhere" to retry on for one machine: report it against the input.
                    result = TaskError.from_exception(index, items[index], exc, "input", traceback.format_exc())
                _notify(progress, index, result)
                yield index, result
        finally:
            for fut in futures:
                fut.cancel()

    @property
    def where(self) -> str:
        return "this machine"

    @property
    def slots(self) -> int:
        return self.max_workers

    def scatter(self, obj):
        return obj  # shared memory: the object itself is the handle

    def close(self):
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None

    def __repr__(self):
        return f"LocalExecutor(max_workers={self.max_workers})"


class DaskExecutor(Executor):
    """A Dask ``distributed`` cluster.

    Parameters
    ----------
    address : str or distributed.Client
        Scheduler address (``"tcp://scheduler-host:8786"``) – the executor then owns the connection and
        closes it – or an existing client, which is left open.
    retries : int, default: 2
        Extra attempts for a task that raised an environmental error (``MemoryError``,
        ``OSError``).  Worker deaths are handled by the scheduler (``allowed-failures``).
    timeout : float, default: 10
        Seconds to wait for the scheduler when connecting.
    kernel_threads : int, None or "auto", default: "auto"
        numba threads each task may use.  ``"auto"``: a host's cores divided by the Dask threads
        on that host (at least 1), so that workers sharing a machine do not oversubscribe it;
        ``None`` leaves numba's default (all cores).
    no_workers_timeout : float or None, default: 60
        Seconds a batch waits while the cluster has no worker at all (time the scheduler has to
        bring dead workers back); then each unfinished task comes back as a :class:`TaskError`
        of kind ``"worker"``.  ``None`` waits for ever.  A cluster whose workers are busy is never
        timed out, however long its tasks take.

    Notes
    -----
    Functions run on the workers must be importable there (this project installed on every
    worker); tasks carry postfix text, not trees, and results come back as PNG bytes.
    """

    name = "dask"

    def __init__(self, address, *, retries: int = 2, timeout: float = 10.0, kernel_threads="auto",
                 no_workers_timeout: float | None = 60.0):
        if no_workers_timeout is not None and not no_workers_timeout > 0:
            raise ValueError(f"no_workers_timeout must be positive seconds or None, not {no_workers_timeout!r}")
        if isinstance(address, str):
            # Fail fast and in one line (issue 16): a bad address, a closed port or a server that
            # is not a Dask scheduler (an HTTP server, which never answers, or one that sends bytes
            # that the comm would read as a frame length of exabytes) is found out by a probe
            # bounded by ``timeout``, before dask is even imported.
            address = _probe_scheduler(address, timeout)
        try:
            from distributed import Client
        except ImportError as exc:  # pragma: no cover - dask is in the test and cluster extras
            raise RuntimeError(
                "a Dask scheduler was named but dask.distributed is not installed "
                "(pip install 'dsr-workbench[cluster]')"
            ) from exc
        if isinstance(address, Client):
            self.client = address
            self._owns_client = False
        else:
            try:
                self.client = Client(str(address), timeout=timeout, set_as_default=False)
            except Exception as exc:  # noqa: BLE001 - whatever the client raises, one line
                raise ConnectionError(f"cannot reach the Dask scheduler at {address}: {_line(exc)}") from None
            self._owns_client = True
        self.retries = int(retries)
        self.no_workers_timeout = no_workers_timeout
        self._kernel_threads = kernel_threads
        # Volumes already on the cluster, keyed weakly so that a dropped volume is released.
        self._scattered: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()

    @property
    def address(self) -> str:
        return self.client.scheduler.address

    @property
    def where(self) -> str:
        return f"the Dask cluster at {self.address}"

    @property
    def slots(self) -> int:
        try:
            workers = self.client.scheduler_info(n_workers=-1)["workers"]
            return max(1, sum(int(info["nthreads"]) for info in workers.values()))
        except Exception:  # noqa: BLE001 - a hint only: a cluster of a few workers
            return 4

    @property
    def kernel_threads(self) -> int | None:
        """numba threads per task: the host's cores shared among the Dask threads on it."""
        if self._kernel_threads == "auto":
            try:
                cpus = self.client.run(os.cpu_count)  # {worker address: cores of its host}
                workers = self.client.scheduler_info(n_workers=-1)["workers"]
                per_host: dict[str, list] = {}
                for addr, info in workers.items():
                    per_host.setdefault(info["host"], []).append((cpus.get(addr) or 1, info["nthreads"]))
                self._kernel_threads = min(
                    max(1, entries[0][0] // sum(n for _, n in entries)) for entries in per_host.values()
                ) if per_host else None
            except Exception:  # noqa: BLE001 - an optimisation only: leave numba's default
                self._kernel_threads = None
        return self._kernel_threads

    def map(self, fn, items, *, args=(), progress=None):
        from distributed import KilledWorker

        items = list(items)
        if not items:
            return
        futures = [
            self.client.submit(run_task, fn, i, item, *args, kernel_threads=self.kernel_threads,
                               retries=self.retries, pure=False)
            for i, item in enumerate(items)
        ]
        index_of = {fut.key: i for i, fut in enumerate(futures)}
        suspects = []  # given up by the scheduler after worker deaths: theirs, or a neighbour's?
        stranded = []  # unfinished when the cluster had been without workers too long
        try:
            for fut in self._completed(futures, stranded):
                index = index_of[fut.key]
                result = self._outcome(fut, index, items[index], KilledWorker)
                fut.release()
                if result is None:
                    suspects.append(index)
                    continue
                _notify(progress, index, result)
                yield index, result
        finally:
            self.client.cancel([f for f in futures if not f.done()])
        for index in sorted(index_of[f.key] for f in stranded):
            result = self._no_workers_error(index, items[index])
            _notify(progress, index, result)
            yield index, result
        for index in suspects:  # one at a time, so that no other task shares a worker with it
            fut = self.client.submit(run_task, fn, index, items[index], *args, kernel_threads=self.kernel_threads,
                                     retries=self.retries, pure=False)
            try:
                if list(self._completed([fut], stranded)):
                    result = self._outcome(fut, index, items[index], KilledWorker, alone=True)
                else:
                    result = self._no_workers_error(index, items[index])
            finally:
                self.client.cancel([fut])
                fut.release()
            _notify(progress, index, result)
            yield index, result

    def _completed(self, futures, stranded: list) -> Iterator:
        """``futures`` as they finish; those left when the cluster has had no worker for
        ``no_workers_timeout`` seconds are appended to ``stranded`` instead.

        ``as_completed`` alone waits for ever on a cluster without workers; here it waits in
        periods of at most 5 s and looks at the workers in between (one scheduler call a period,
        never while results arrive).
        """
        from distributed import as_completed

        remaining = set(futures)
        limit = self.no_workers_timeout
        period = None if limit is None else min(5.0, limit / 2)
        idle_since = None
        while remaining:
            try:
                for fut in as_completed(list(remaining), loop=self.client.loop, timeout=period):
                    remaining.discard(fut)
                    idle_since = None
                    yield fut
            except TimeoutError:
                if self._worker_count() > 0:
                    idle_since = None
                    continue
                now = time.monotonic()
                idle_since = now if idle_since is None else idle_since
                if now - idle_since + period >= limit:
                    stranded.extend(remaining)
                    return

    def _worker_count(self) -> int:
        try:
            return len(self.client.scheduler_info(n_workers=-1)["workers"])
        except Exception:  # noqa: BLE001 - a scheduler that does not answer has no usable worker either
            return 0

    def _no_workers_error(self, index: int, item) -> TaskError:
        lost = TimeoutError(f"{self.where} had no worker for {self.no_workers_timeout:g} s; "
                            "the task was not run (start workers, or raise no_workers_timeout)")
        return TaskError.from_exception(index, item, lost, "worker", "")

    @staticmethod
    def _outcome(fut, index, item, killed_worker, alone: bool = False):
        """The result of a finished task, a :class:`TaskError` for one that failed, or None for
        one the scheduler gave up after worker deaths when it did not run ``alone``."""
        try:
            return fut.result()
        except killed_worker as exc:
            if not alone:
                return None
            result = TaskError.from_exception(index, item, exc, "worker", "")
            return replace(result, message=f"its worker died repeatedly ({result.message})")
        except Exception as exc:  # noqa: BLE001 - retries exhausted: report, keep going
            kind = "worker" if isinstance(exc, ENVIRONMENTAL_ERRORS) else "input"
            return TaskError.from_exception(index, item, exc, kind)

    def scatter(self, obj):
        """Send ``obj`` to every worker once; the same object again gives the same handle.

        Returns a ``distributed.Future`` (passing one in returns it unchanged).  The data stays
        on the workers while the object (or the handle) is alive here.
        """
        from distributed import Future

        if isinstance(obj, Future):
            return obj
        try:
            return self._scattered[obj]
        except (KeyError, TypeError):
            pass
        # broadcast: every worker gets its copy up front, so no task waits on a transfer.
        handle = self.client.scatter(obj, broadcast=True, hash=False)
        try:
            self._scattered[obj] = handle
        except TypeError:  # not weak-referenceable: the caller keeps the handle
            pass
        return handle

    def close(self):
        if self._owns_client:
            self.client.close()

    def __repr__(self):
        return f"DaskExecutor({self.address!r})"


def get_executor(scheduler=None, *, max_workers: int | None = None, timeout: float = 5.0) -> Executor:
    """The executor the user asked for.

    Parameters
    ----------
    scheduler : str, distributed.Client or None
        A Dask scheduler address or client; ``None`` reads :data:`ENV_SCHEDULER`
        (``WORKBENCH_SCHEDULER``); empty, unset or ``"local"`` gives local threads.
    max_workers : int, optional
        Threads for the local executor.
    timeout : float, default: 5
        Seconds to wait for a named scheduler (connecting, and its first message).

    Raises
    ------
    ConnectionError
        If a scheduler is named but cannot be reached (one line, for the CLI).
    """
    if scheduler is None:
        scheduler = os.environ.get(ENV_SCHEDULER, "").strip() or None
    if scheduler is None or (isinstance(scheduler, str) and scheduler.strip().lower() in ("", "local")):
        return LocalExecutor(max_workers)
    if not (isinstance(timeout, (int, float)) and 0 < timeout <= 3600):
        raise ConnectionError(f"the scheduler timeout must be between 0 and 3600 seconds, got {timeout!r}")
    return DaskExecutor(scheduler, timeout=timeout)


def _line(exc: BaseException) -> str:
    return " ".join(str(exc).split()) or type(exc).__name__


#: Largest first message a Dask scheduler sends (its handshake is ~100 bytes).
_HANDSHAKE_LIMIT = 1 << 20


def _probe_scheduler(address, timeout: float) -> str:
    """``address`` normalised (``tcp://host:port``) once a Dask scheduler answers there.

    A TCP connection is opened with ``timeout`` and the scheduler's handshake – it speaks
    first: an 8-byte length, then frames whose count and lengths fit that length – is read
    with the same timeout.  TLS and other transports are only connected to.

    Raises
    ------
    ConnectionError
        One line naming the address: not an address, unreachable, or not a Dask scheduler.
    """
    import struct
    import urllib.parse

    text = str(address).strip()
    shown = text or repr(address)
    scheme, sep, rest = text.partition("://")
    if not sep:
        scheme, rest = "tcp", text
    scheme = scheme.lower()
    try:
        parsed = urllib.parse.urlsplit(f"//{rest}")
        host, port = parsed.hostname, parsed.port
    except ValueError:
        host = port = None
    if scheme not in ("tcp", "tls") or not host or port is None or parsed.path not in ("", "/") \
            or any(c.isspace() for c in text):
        raise ConnectionError(f"--scheduler {shown!r} is not a Dask scheduler address; expected "
                              "tcp://HOST:PORT (or tls://HOST:PORT), e.g. tcp://scheduler-host:8786")
    normal = f"{scheme}://{host if ':' not in host else '[' + host + ']'}:{port}"
    try:
        sock = socket.create_connection((host, port), timeout=timeout)
    except socket.timeout:
        raise ConnectionError(f"cannot reach the Dask scheduler at {normal}: no answer within {timeout:g} s") from None
    except OSError as exc:
        raise ConnectionError(f"cannot reach the Dask scheduler at {normal}: "
                              f"{exc.strerror or _line(exc)}") from None
    with sock:
        if scheme != "tcp":
            return normal
        sock.settimeout(timeout)

        def read(n: int) -> bytes:
            data = b""
            while len(data) < n:
                chunk = sock.recv(n - len(data))
                if not chunk:
                    raise ConnectionError("closed the connection")
                data += chunk
            return data

        try:
            (length,) = struct.unpack("<Q", read(8))
            if not 8 <= length <= _HANDSHAKE_LIMIT:
                raise ValueError
            body = read(length)
            (frames,) = struct.unpack_from("<Q", body)
            if not 1 <= frames <= 64 or 8 * (frames + 1) > length:
                raise ValueError
            sizes = struct.unpack_from(f"<{frames}Q", body, 8)
            if 8 * (frames + 1) + sum(sizes) > length:
                raise ValueError
        except socket.timeout:
            raise ConnectionError(f"{normal} is not a Dask scheduler: it sent nothing within {timeout:g} s "
                                  "(a Dask scheduler greets first; is this an HTTP server, e.g. the dashboard?)") from None
        except (ValueError, struct.error):
            raise ConnectionError(f"{normal} is not a Dask scheduler: its first bytes are not a Dask handshake") from None
        except ConnectionError as exc:
            raise ConnectionError(f"{normal} is not a Dask scheduler: it {exc}") from None
        except OSError as exc:
            raise ConnectionError(f"cannot reach the Dask scheduler at {normal}: {_line(exc)}") from None
    return normal
