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
:func:`add_executor_arguments`.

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
  default) comes back as a :class:`TaskError` instead of failing the batch.  Exceptions that escape
  a task for environmental reasons (``MemoryError``, ``OSError``) are retried ``retries`` times.
* A task that fails on its *input* (a bad equation, a surface that cannot be framed) returns a
  :class:`TaskError` naming the surface and the reason; the rest of the batch completes.

Determinism
-----------
Rendering is a pure function of (equation, settings): no clocks, no random state, PNG encoding
with fixed parameters.  So the PNG bytes of a tile are **identical whichever executor ran it**, on
however many workers, in whatever order (tested).

Using it from a command
-----------------------
A bulk command (``render``, ``atlas``, ``evolve``, ``accuracy``) adds the standard options with
:func:`add_executor_arguments` and gets its executor from :func:`executor_from_args`.  Results
stream back in completion order, so tiles can be written as they arrive (and a resumable command
submits only the tiles it does not have yet)::

    from workbench.render.executor import (EquationTask, RenderSettings, TaskError,
                                    executor_from_args, render_equation_task)

    tasks = [EquationTask.from_expr(e, label=f"#{i + 1}") for i, e in enumerate(exprs)]
    settings = RenderSettings(size=200, grid=40, samples=1)
    with executor_from_args(args) as ex, tqdm(total=len(tasks), file=sys.stderr) as bar:
        for index, result in ex.map(render_equation_task, tasks, args=(settings,), progress=bar):
            if isinstance(result, TaskError):
                print(f"warning: {result}", file=sys.stderr)   # "surface 17 (xx*...): why"
            else:
                save(index, result.png)                          # PNG bytes, deterministic

:meth:`Executor.render_equations` is the same, collected in input order.  Any other pure,
module-level function can be mapped the same way (``ex.map(fn, items, args=(...))``); a large
shared input goes through :meth:`Executor.scatter` first and its handle into ``args``.

Examples
--------
>>> from workbench.render.executor import LocalExecutor, RenderSettings
>>> settings = RenderSettings(size=(48, 32), grid=16)
>>> with LocalExecutor(max_workers=2) as ex:
...     tiles = ex.render_equations([("xx*yy*+zz*+a1-", {"a1": 100.0}), "xx*+"], settings)
>>> tiles[0].rgba().shape, tiles[0].hits > 0
((32, 48, 4), True)
>>> print(tiles[1])
surface 2 (xx*+): FormatError: <task>:1:4: operator '+' needs 2 operands ...
"""

from __future__ import annotations

import abc
import concurrent.futures as _cf
import contextlib
import math
import os
import socket
import threading
import time
import traceback
import weakref
from dataclasses import dataclass, field
from typing import Any, Callable, Iterable, Iterator, Mapping, Sequence

import numpy as np

__all__ = [
    "ENV_SCHEDULER",
    "Executor",
    "LocalExecutor",
    "DaskExecutor",
    "get_executor",
    "add_executor_arguments",
    "executor_from_args",
    "RenderSettings",
    "EquationTask",
    "TileResult",
    "TaskError",
    "as_task",
    "render_equation_task",
    "render_view_task",
    "render_volume_tile",
    "row_bands",
    "fit_camera",
    "make_scene",
    "voxelise_task",
    "kernel_guard",
]

#: Environment variable naming a Dask scheduler address; empty or unset means local threads.
ENV_SCHEDULER = "WORKBENCH_SCHEDULER"

# Exceptions that say "this machine had a problem", not "this input is bad": worth a retry
# elsewhere.  Everything else raised by a task is reported as a TaskError for that input.
_ENVIRONMENTAL = (MemoryError, OSError)


# =============================================================================================
# Task and result records (plain, small, picklable)
# =============================================================================================
@dataclass(frozen=True)
class RenderSettings:
    """How to turn one surface (or one volume) into one image tile.

    Parameters
    ----------
    size : (width, height) int, default: (200, 200)
        Image size in pixels (an int means a square).
    grid : int or (nx, ny, nz), default: 40
        Voxelisation grid for equations (ignored for volumes).
    domain : ((xmin, xmax), (ymin, ymax), (zmin, zmax)), default: dsr.DEFAULT_DOMAIN
        World box voxelised for equations.
    iso : float, default: 0.0
        Iso-value τ of the surface.
    method : {"linear", "exact"}, default: "linear"
        DSR accuracy mode (``dsr.render``'s ``method``).
    samples : int, default: 1
        Samples per pixel.
    shadows : bool, default: False
        Whether the key light casts shadows.
    direction : (3,) float, default: (1, -1.4, 0.9)
        Direction from the surface towards the eye; the camera is fitted to the surface's
        transverse cells (``dsr.Camera.fit``).
    dtype : {"float32", "float64"}, default: "float32"
        Voxel storage type for equations.
    parallel_projection : bool, default: False
        Orthographic camera instead of a perspective one.
    """

    size: tuple[int, int] = (200, 200)
    grid: tuple[int, int, int] = (40, 40, 40)
    domain: tuple = ((-29.5, 29.5), (-29.5, 29.5), (-29.5, 29.5))
    iso: float = 0.0
    method: str = "linear"
    samples: int = 1
    shadows: bool = False
    direction: tuple[float, float, float] = (1.0, -1.4, 0.9)
    dtype: str = "float32"
    parallel_projection: bool = False

    def __post_init__(self):
        set_ = object.__setattr__
        set_(self, "parallel_projection", bool(self.parallel_projection))
        size = (self.size, self.size) if np.isscalar(self.size) else tuple(self.size)
        if len(size) != 2 or min(int(s) for s in size) < 1:
            raise ValueError(f"size must be (width, height) >= 1, got {self.size!r}")
        set_(self, "size", (int(size[0]), int(size[1])))
        grid = (self.grid,) * 3 if np.isscalar(self.grid) else tuple(self.grid)
        if len(grid) != 3 or min(int(g) for g in grid) < 2:
            raise ValueError(f"grid must be three integers >= 2, got {self.grid!r}")
        set_(self, "grid", tuple(int(g) for g in grid))
        dom = np.asarray(self.domain, float).reshape(-1)
        if dom.shape != (6,) or not np.all(np.isfinite(dom)) or not np.all(dom[1::2] > dom[::2]):
            raise ValueError(f"domain must be xmin xmax ymin ymax zmin zmax with min < max, got {self.domain!r}")
        set_(self, "domain", tuple((float(dom[2 * i]), float(dom[2 * i + 1])) for i in range(3)))
        if self.method not in ("linear", "exact"):
            raise ValueError(f"method must be 'linear' or 'exact', got {self.method!r}")
        if int(self.samples) != self.samples or int(self.samples) < 1:
            raise ValueError(f"samples must be a positive integer, got {self.samples!r}")
        set_(self, "samples", int(self.samples))
        set_(self, "iso", float(self.iso))
        if not math.isfinite(self.iso):
            raise ValueError(f"iso must be finite, got {self.iso}")
        set_(self, "shadows", bool(self.shadows))
        set_(self, "direction", tuple(float(v) for v in self.direction))
        if self.dtype not in ("float32", "float64"):
            raise ValueError(f"dtype must be 'float32' or 'float64', got {self.dtype!r}")

    @property
    def width(self) -> int:
        return self.size[0]

    @property
    def height(self) -> int:
        return self.size[1]


@dataclass(frozen=True)
class EquationTask:
    """One surface to render, in its wire form: postfix text plus constant values.

    Parameters
    ----------
    postfix : str
        The equation in the paper's postfix notation (``ga.postfix.to_postfix``).
    constants : mapping of str to float, or sequence of float
        Values of the constants named in ``postfix``: ``{"a1": 12.0, "a2": 5.0}``, or a sequence
        ``[12.0, 5.0]`` read as a1, a2, … (the renderer files' numbering).
    label : str, default: ""
        Free text carried back in errors (e.g. ``"generation 3, #17"``).
    domain : ((xmin, xmax), (ymin, ymax), (zmin, zmax)), optional
        This surface's own voxelisation box (e.g. a library surface's); ``None`` uses the
        batch's ``RenderSettings.domain``.
    """

    postfix: str
    constants: Mapping[str, float] | tuple[float, ...] = ()
    label: str = ""
    domain: tuple | None = None

    def __post_init__(self):
        consts = self.constants
        if isinstance(consts, Mapping):
            consts = tuple((str(k), float(v)) for k, v in consts.items())
            object.__setattr__(self, "constants", dict(consts))
        else:
            object.__setattr__(self, "constants", tuple(float(v) for v in consts))
        object.__setattr__(self, "postfix", str(self.postfix))
        if self.domain is not None:
            dom = np.asarray(self.domain, float).reshape(-1)
            if dom.shape != (6,) or not np.all(np.isfinite(dom)) or not np.all(dom[1::2] > dom[::2]):
                raise ValueError(f"domain must be xmin xmax ymin ymax zmin zmax with min < max, got {self.domain!r}")
            object.__setattr__(self, "domain", tuple((float(dom[2 * i]), float(dom[2 * i + 1])) for i in range(3)))

    @classmethod
    def from_expr(cls, expr, label: str = "", domain=None) -> "EquationTask":
        """The wire form of a ``ga.Expr`` (constants renamed a1, a2, … if they clash)."""
        from ga.postfix import to_postfix

        if not expr.has_consistent_constants():
            expr = expr.renamed_constants()
        return cls(to_postfix(expr), dict(expr.constants), label, domain)

    def expr(self, *, path: str | None = None):
        """Parse back into a ``ga.Expr`` (raises ``ga.errors.FormatError`` on bad text)."""
        from ga.postfix import parse_postfix

        if isinstance(self.constants, dict):
            return parse_postfix(self.postfix, self.constants, path=path or "<task>")
        return parse_postfix(self.postfix, list(self.constants), path=path or "<task>", base=1)


@dataclass(frozen=True)
class TaskError:
    """A task that failed on its input: which one, what it was, and why.

    Attributes
    ----------
    index : int
        Position of the task in the batch (0-based).
    equation : str
        The task's input as text – the postfix equation for a surface.
    message : str
        One line: the exception type and message.
    kind : {"input", "worker"}
        ``"input"`` – the task raised on its input; ``"worker"`` – it kept killing its workers,
        or failed for environmental reasons (``MemoryError``, ``OSError``) on every retry.
    details : str
        The formatted traceback (empty for worker deaths).
    """

    index: int
    equation: str
    message: str
    kind: str = "input"
    details: str = field(default="", repr=False, compare=False)

    def __str__(self) -> str:
        eq = self.equation if len(self.equation) <= 80 else self.equation[:77] + "..."
        return f"surface {self.index + 1} ({eq}): {self.message}"


@dataclass(frozen=True, eq=False)
class TileResult:
    """One rendered tile, as it comes back from a worker.

    Attributes
    ----------
    png : bytes
        The shaded RGBA image, PNG-encoded (deterministic bytes, see :mod:`workbench.render.sheet`).
    width, height : int
        Image size in pixels.
    counters : dict
        ``dsr.render``'s counters (rays, cells_visited, hits, …).
    voxelise_seconds, render_seconds : float
        Wall time on the worker (zero for voxelisation of a scattered volume).
    worker : str
        ``host:pid`` of the process that rendered it.
    """

    png: bytes
    width: int
    height: int
    counters: dict = field(default_factory=dict)
    voxelise_seconds: float = 0.0
    render_seconds: float = 0.0
    worker: str = ""

    def rgba(self) -> np.ndarray:
        """The decoded image, (height, width, 4) uint8."""
        from workbench.render.sheet import decode_png

        return decode_png(self.png)

    @property
    def hits(self) -> int:
        return int(self.counters.get("hits", 0))


def as_task(item) -> EquationTask:
    """Normalise one equation: an :class:`EquationTask`, a ``ga.Expr``, ``(postfix, constants)``
    or a bare postfix string (constants then must be absent)."""
    if isinstance(item, EquationTask):
        return item
    if isinstance(item, str):
        return EquationTask(item, ())
    if isinstance(item, tuple) and len(item) in (2, 3) and isinstance(item[0], str):
        return EquationTask(*item)
    if hasattr(item, "nodes") and hasattr(item, "constants"):
        return EquationTask.from_expr(item)
    raise TypeError(
        f"an equation must be an EquationTask, a ga.Expr, (postfix, constants) or a postfix string, "
        f"not {type(item).__name__}"
    )


def _describe(item) -> str:
    if isinstance(item, EquationTask):
        return item.postfix
    postfix = getattr(item, "postfix", None)
    if isinstance(postfix, str):
        return postfix
    text = repr(item)
    return text if len(text) <= 200 else text[:197] + "..."


def _one_line(exc: BaseException) -> str:
    text = " ".join(str(exc).split())
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


def _set_kernel_threads(n: int | None) -> None:
    # numba.set_num_threads is thread-local: it caps the parallel regions launched from this
    # thread only.  Two tasks running side by side on two cores should each use one core, not
    # both (oversubscribed OpenMP threads spin and wait on each other).
    if n is None:
        return
    import numba

    numba.set_num_threads(max(1, min(int(n), numba.config.NUMBA_NUM_THREADS)))


_KERNEL_LOCK = threading.Lock()


def kernel_guard():
    """A context manager to hold around a parallel numba kernel launch (``dsr.render``).

    numba's ``workqueue`` threading layer (the fallback when neither TBB nor OpenMP is
    available) aborts the process if two threads launch parallel kernels at once; ``omp`` and
    ``tbb`` are safe.  Which layer is in use is only known after the first parallel launch, so
    until then – and always under ``workqueue`` – launches take turns on one process-wide lock;
    otherwise this is a no-op.  Every task that renders uses it, so this is the one place where
    that rule lives (with the per-task thread cap of :class:`LocalExecutor`).
    """
    try:
        import numba

        layer = numba.threading_layer()
    except (ImportError, ValueError):  # ValueError: no parallel kernel has run yet
        return _KERNEL_LOCK
    return _KERNEL_LOCK if layer == "workqueue" else contextlib.nullcontext()


def _guarded(fn: Callable, index: int, item, *args, kernel_threads: int | None = None):
    """Run one task; its input's failures become a TaskError, the machine's failures propagate."""
    try:
        _set_kernel_threads(kernel_threads)
        return fn(item, *args)
    except _ENVIRONMENTAL:
        raise
    except Exception as exc:  # noqa: BLE001 - the whole point: one bad surface must not sink the batch
        return TaskError(index, _describe(item), _one_line(exc), "input", traceback.format_exc())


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
        tasks = [as_task(e) for e in equations]
        return self.run(render_equation_task, tasks, args=(settings or RenderSettings(),), progress=progress)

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
            render_view_task, list(cameras), args=(handle, settings or RenderSettings()), progress=progress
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
        tiles = self.run(render_band_task, parts, args=(handle, camera, settings or RenderSettings()),
                         progress=progress)
        for (first, _), tile in zip(parts, tiles):
            if isinstance(tile, TaskError):
                raise RuntimeError(f"band at row {first} failed: {tile.message}")
        image = np.concatenate([t.rgba() for t in tiles], axis=0)
        if not return_counters:
            return image
        counters: dict = {}
        for tile in tiles:
            for key, value in tile.counters.items():
                counters[key] = value if key == "samples_per_pixel" else counters.get(key, 0) + value
        return image, counters


def row_bands(height: int, bands: int) -> list[tuple[int, int]]:
    """Split ``height`` image rows into ``bands`` nearly equal ``(first, stop)`` bands, top first.

    Parameters
    ----------
    height : int
        Rows of the whole image.
    bands : int
        1 <= bands <= height.
    """
    bands = int(bands)
    if not 1 <= bands <= height:
        raise ValueError(f"bands must be between 1 and the image height {height}, got {bands}")
    edges = np.linspace(0, height, bands + 1).round().astype(int)
    return [(int(a), int(b)) for a, b in zip(edges[:-1], edges[1:])]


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
                result = _guarded(fn, index, item, *args)
                _notify(progress, index, result)
                yield index, result
            return
        pool = self._get_pool()
        cores = os.cpu_count() or 1
        share = max(1, cores // min(self.max_workers, len(items)))
        futures = {
            pool.submit(_guarded, fn, i, item, *args, kernel_threads=share): i for i, item in enumerate(items)
        }
        try:
            for fut in _cf.as_completed(futures):
                index = futures[fut]
                try:
                    result = fut.result()
                except _ENVIRONMENTAL as exc:
                    # No "elsewhere" to retry on for one machine: report it against the input.
                    result = TaskError(index, _describe(items[index]), _one_line(exc), "input",
                                       traceback.format_exc())
                _notify(progress, index, result)
                yield index, result
        finally:
            for fut in futures:
                fut.cancel()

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

    Notes
    -----
    Functions run on the workers must be importable there (this project installed on every
    worker); tasks carry postfix text, not trees, and results come back as PNG bytes.
    """

    name = "dask"

    def __init__(self, address, *, retries: int = 2, timeout: float = 10.0, kernel_threads="auto"):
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
                self.client = Client(address, timeout=timeout, set_as_default=False)
            except Exception as exc:  # noqa: BLE001 - whatever the client raises, one line
                raise ConnectionError(f"cannot reach the Dask scheduler at {address}: {_one_line(exc)}") from None
            self._owns_client = True
        self.retries = int(retries)
        self._kernel_threads = kernel_threads
        # Volumes already on the cluster, keyed weakly so that a dropped volume is released.
        self._scattered: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()

    @property
    def address(self) -> str:
        return self.client.scheduler.address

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
        from distributed import KilledWorker, as_completed

        items = list(items)
        if not items:
            return
        futures = [
            self.client.submit(_guarded, fn, i, item, *args, kernel_threads=self.kernel_threads,
                               retries=self.retries, pure=False)
            for i, item in enumerate(items)
        ]
        index_of = {fut.key: i for i, fut in enumerate(futures)}
        try:
            for fut in as_completed(futures, loop=self.client.loop):
                index = index_of[fut.key]
                try:
                    result = fut.result()
                except KilledWorker as exc:
                    result = TaskError(index, _describe(items[index]),
                                       f"its worker died repeatedly ({_one_line(exc)})", "worker")
                except Exception as exc:  # noqa: BLE001 - retries exhausted: report, keep going
                    kind = "worker" if isinstance(exc, _ENVIRONMENTAL) else "input"
                    result = TaskError(index, _describe(items[index]), _one_line(exc), kind,
                                       "".join(traceback.format_exception(exc)))
                fut.release()
                _notify(progress, index, result)
                yield index, result
        finally:
            self.client.cancel([f for f in futures if not f.done()])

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
                              f"{exc.strerror or _one_line(exc)}") from None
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
            raise ConnectionError(f"cannot reach the Dask scheduler at {normal}: {_one_line(exc)}") from None
    return normal


def add_executor_arguments(parser) -> None:
    """Add ``--scheduler ADDRESS`` and ``--workers N`` to an argparse parser.

    Every command that renders in bulk calls this so that the options read the same everywhere;
    :func:`executor_from_args` turns the parsed values into an executor.
    """
    parser.add_argument(
        "--scheduler", default=None, metavar="ADDRESS",
        help=f"Dask scheduler address, e.g. tcp://scheduler-host:8786 (default: ${ENV_SCHEDULER}, "
             "else local threads). Dask exchanges pickles: the scheduler and its workers are trusted "
             "with running code here, so name only a cluster you control",
    )
    parser.add_argument(
        "--scheduler-timeout", type=float, default=5.0, metavar="SECONDS",
        help="seconds to wait for the scheduler to answer (default 5)",
    )
    parser.add_argument(
        "--workers", type=int, default=None, metavar="N",
        help="local threads (default 2); ignored with a scheduler",
    )


def executor_from_args(args) -> Executor:
    """The executor named by :func:`add_executor_arguments`' options.

    Raises
    ------
    workbench.cli.WorkbenchError
        One line, when the scheduler cannot be reached or ``--workers`` is not positive.
    """
    from workbench.errors import WorkbenchError

    workers = getattr(args, "workers", None)
    if workers is not None and workers < 1:
        raise WorkbenchError(f"--workers must be >= 1, got {workers}")
    try:
        return get_executor(getattr(args, "scheduler", None), max_workers=workers,
                            timeout=5.0 if getattr(args, "scheduler_timeout", None) is None else args.scheduler_timeout)
    except (ConnectionError, RuntimeError) as exc:
        raise WorkbenchError(str(exc)) from None


# =============================================================================================
# Rendering tasks (run on the workers; module-level so that workers import them by name)
# =============================================================================================
def _worker_id() -> str:
    return f"{socket.gethostname()}:{os.getpid()}"


def key_light_direction(settings: RenderSettings) -> tuple[float, float, float]:
    """Direction the shadow-casting key light travels: from above the eye and a little left.

    A headlight casts no visible shadow (every shadow hides behind what casts it), so
    ``shadows=True`` swaps the headlight for this light.
    """
    d = np.asarray(settings.direction, float)
    d = d / np.linalg.norm(d)
    up = np.array([0.0, 0.0, 1.0])
    left = np.cross(up, d)
    n = np.linalg.norm(left)
    left = left / n if n > 0 else np.zeros(3)
    travel = -(d + 0.8 * up + 0.4 * left)
    return tuple(float(v) for v in travel / np.linalg.norm(travel))


def make_scene(settings: RenderSettings):
    """The ``dsr.Scene`` of a tile: a headlight, or a shadow-casting key light; ``samples``."""
    import dsr

    if settings.shadows:
        lights = (dsr.Light.directional(key_light_direction(settings), casts_shadows=True),)
    else:
        lights = (dsr.Light.headlight(),)
    return dsr.Scene(lights=lights, samples=settings.samples)


def fit_camera(volume, settings: RenderSettings):
    """The camera of a tile: ``dsr.Camera.fit`` to the transverse cells (the grid if none)."""
    import dsr

    bounds = dsr.transverse_bounds(volume, settings.iso)
    if bounds is None:
        bounds = volume.bounds  # nothing to frame: show the (empty) grid
    return dsr.Camera.fit(bounds, settings.width, settings.height, direction=settings.direction,
                          parallel_projection=settings.parallel_projection)


def render_volume_tile(volume, settings: RenderSettings, camera=None, *,
                       voxelise_seconds: float = 0.0) -> TileResult:
    """Render one volume into a :class:`TileResult` (camera fitted to the surface if not given)."""
    import dsr

    from workbench.render.sheet import encode_png

    t0 = time.perf_counter()
    if camera is None:
        camera = fit_camera(volume, settings)
    with kernel_guard():
        result = dsr.render(volume, camera, make_scene(settings), iso=settings.iso, method=settings.method,
                             outputs=("rgba",))
    png = encode_png(result.rgba)
    seconds = time.perf_counter() - t0
    counters = {k: (int(v) if isinstance(v, (int, np.integer)) else v) for k, v in dict(result.counters).items()}
    return TileResult(png, camera.width, camera.height, counters, voxelise_seconds, seconds, _worker_id())


#: Grids up to this many points are evaluated in one call (broadcast axes, no Python loop over
#: slabs: 3× faster at 40³); larger grids go slab by slab through ``dsr.voxelise`` to bound memory.
WHOLE_GRID_POINTS = 128**3


def voxelise_task(task: EquationTask, settings: RenderSettings):
    """Parse and voxelise one equation on the grid of ``settings`` → ``dsr.Volume``.

    The box is the task's own ``domain`` if it has one, else ``settings.domain``.  The samples
    are exactly those of ``dsr.voxelise(compile_expr(expr), grid, domain)`` (tested), however
    the grid is evaluated.
    """
    import dsr
    from ga.evaluate import compile_expr

    f = compile_expr(task.expr())
    domain = task.domain if task.domain is not None else settings.domain
    dtype = np.dtype(settings.dtype)
    shape = settings.grid
    if math.prod(shape) > WHOLE_GRID_POINTS:
        return dsr.voxelise(f, shape, domain, dtype)
    # The axes and spacing as dsr.voxelise computes them, so that both give the same volume.
    axes = [np.linspace(lo, hi, n) for (lo, hi), n in zip(domain, shape)]
    with np.errstate(all="ignore"):
        values = f(axes[0][:, None, None], axes[1][None, :, None], axes[2][None, None, :])
    values = np.asarray(np.broadcast_to(values, shape), dtype=dtype, order="F")
    spacing = tuple((hi - lo) / (n - 1) for (lo, hi), n in zip(domain, shape))
    return dsr.Volume(values, origin=tuple(lo for lo, _ in domain), spacing=spacing)


def render_equation_task(task: EquationTask, settings: RenderSettings) -> TileResult:
    """The worker side of :meth:`Executor.render_equations`: parse, voxelise, render, encode."""
    t0 = time.perf_counter()
    volume = voxelise_task(task, settings)
    t1 = time.perf_counter()
    return render_volume_tile(volume, settings, voxelise_seconds=t1 - t0)


def render_band_task(rows, volume, camera, settings: RenderSettings) -> TileResult:
    """The worker side of :meth:`Executor.render_large`: rows ``(first, stop)`` of one image."""
    import dsr

    from workbench.render.sheet import encode_png

    t0 = time.perf_counter()
    with kernel_guard():
        result = dsr.render(volume, camera, make_scene(settings), iso=settings.iso, method=settings.method,
                            outputs=("rgba",), rows=tuple(rows))
    counters = {k: int(v) for k, v in dict(result.counters).items()}
    return TileResult(encode_png(result.rgba), camera.width, rows[1] - rows[0], counters, 0.0,
                      time.perf_counter() - t0, _worker_id())


def render_view_task(camera, volume, settings: RenderSettings) -> TileResult:
    """The worker side of :meth:`Executor.render_views`: one camera of a scattered volume."""
    return render_volume_tile(volume, settings, camera)
