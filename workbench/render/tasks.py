"""The one render pipeline: a task, its settings, its result, and the functions that run it.

Every picture the workbench renders in bulk – the ``evolve`` window's generations, ``workbench
render``, ``atlas``, the demo, the lineage thumbnails, the bands of one large volume image – is
an :class:`EquationTask` (or a volume and a camera) run through the same few functions, on
whatever :class:`~workbench.render.executors.Executor` maps them:

* :func:`voxelise_task` – parse the postfix text, sample it on the grid;
* :func:`fit_camera` – the one camera framer (``dsr.Camera.fit`` to the surface's transverse
  cells, the grid's box if there are none);
* :func:`make_scene` – the one scene builder (headlight or shadow-casting key light, samples,
  background colour);
* :func:`render_volume_tile` – ``dsr.render`` into a :class:`TileResult`;
* :func:`run_task` – the one error-capture path: a task that fails on its input becomes a
  :class:`TaskError` naming it; the machine's failures (``MemoryError``, ``OSError``) propagate so
  that an executor may retry them elsewhere.

A :class:`TileResult` keeps its image as an array where it was rendered and travels as PNG bytes
when it is pickled (to or from a Dask worker), decoding them lazily on first use of
:attr:`TileResult.rgba`; the volume it was rendered from stays behind and is voxelised again on
demand (:attr:`TileResult.volume`).  So the same code serves threads and processes, and the
executor is never asked what it is.

Determinism: rendering is a pure function of (task, settings) – no clocks, no random state but
the scene's seeded jitter – so a tile's pixels are the same whichever executor ran it.

See Also
--------
workbench.render.executors : where tasks run (threads, a Dask cluster).
workbench.render.generation : a generation's tiles.
workbench.render.sheet : an equation file's sheet.
dsr.render : the ray caster (Jones, *Direct Surface Rendering of General and Genetically Bred
    Implicit Surfaces*, section 2).

Examples
--------
>>> from workbench.render.tasks import EquationTask, RenderSettings, render_equation_task
>>> tile = render_equation_task(EquationTask("xx*yy*+zz*+a1-", {"a1": 100.0}), RenderSettings(size=(48, 32), grid=16))
>>> tile.rgba.shape, tile.hits > 0, tile.png[:4]
((32, 48, 4), True, b'\\x89PNG')
"""

from __future__ import annotations

import contextlib
import math
import os
import socket
import threading
import time
import traceback
import weakref
from dataclasses import dataclass, field, replace
from typing import Callable, Mapping

import numpy as np

import dsr
from dsr import DEFAULT_DOMAIN, Domain
from ga.derivative import gradient as symbolic_gradient
from ga.evaluate import compile_expr
from ga.poles import COUNTER_KEYS as POLE_COUNTER_KEYS, POLE_FACTOR, pole_programs, pole_sites
from workbench.imaging.png import decode_png, encode_png

__all__ = [
    "METHODS",
    "TASK_METHODS",
    "dsr_method_keywords",
    "refine_inputs",
    "RenderSettings",
    "EquationTask",
    "TileResult",
    "TaskError",
    "ENVIRONMENTAL_ERRORS",
    "as_task",
    "one_line",
    "run_task",
    "kernel_guard",
    "key_light_direction",
    "make_scene",
    "fit_camera",
    "surface_bounds",
    "volume_pole_mask",
    "volume_pole_kinds",
    "pole_render_keywords",
    "voxelise_task",
    "voxelise_expr",
    "render_volume_tile",
    "render_equation_task",
    "render_analytic_task",
    "analytic_gradient",
    "analytic_keywords",
    "render_band_task",
    "render_view_task",
    "row_bands",
]

#: Exceptions that say "this machine had a problem", not "this input is bad": worth a retry
#: elsewhere.  Everything else raised by a task is reported as a :class:`TaskError` for that input.
ENVIRONMENTAL_ERRORS = (MemoryError, OSError)


#: The DSR methods a :class:`RenderSettings` (and every ``--method`` option) accepts.
METHODS = tuple(dsr.METHODS)
#: What a task may ask for: the DSR methods and ``"analytic"`` (the tree itself, no voxels).
TASK_METHODS = METHODS + ("analytic",)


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
    method : one of :data:`TASK_METHODS`, default: "linear"
        DSR accuracy mode (``dsr.render``'s ``method``); ``"refine"`` needs the tree, so only
        equation tasks (:func:`render_equation_task`) refine – a bare volume renders ``linear``;
        ``"analytic"``: equations rendered without voxels by ``dsr.render_analytic`` (the grid then
        only frames the camera).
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
    background : (3,) int in [0, 255], default: (0, 0, 0)
        Opaque colour of pixels that hit nothing (the ``evolve`` window's tiles use
        :data:`workbench.imaging.sheets.TILE_BACKGROUND`).
    """

    size: tuple[int, int] = (200, 200)
    grid: tuple[int, int, int] = (40, 40, 40)
    domain: tuple = DEFAULT_DOMAIN
    iso: float = 0.0
    method: str = "linear"
    samples: int = 1
    shadows: bool = False
    direction: tuple[float, float, float] = (1.0, -1.4, 0.9)
    dtype: str = "float32"
    parallel_projection: bool = False
    background: tuple[int, int, int] = (0, 0, 0)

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
        set_(self, "domain", Domain(self.domain))
        if self.method not in TASK_METHODS:
            raise ValueError(f"method must be one of {', '.join(TASK_METHODS)}, got {self.method!r}")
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
        bg = tuple(int(v) for v in np.asarray(self.background).reshape(-1))
        if len(bg) != 3 or min(bg) < 0 or max(bg) > 255:
            raise ValueError(f"background must be three integers 0-255, got {self.background!r}")
        set_(self, "background", bg)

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
    iso : float, optional
        This surface's own iso-value (a bred individual's); ``None`` uses ``RenderSettings.iso``.
    camera : dsr.Camera, optional
        Render from this camera (a view the user turned) instead of framing the surface.
    volume : dsr.Volume, optional
        The surface voxelised before, to render again without voxelising.  It never travels:
        a pickled task (one sent to another process) drops it and the worker voxelises the
        equation – the same samples (:func:`voxelise_task`).
    """

    postfix: str
    constants: Mapping[str, float] | tuple[float, ...] = ()
    label: str = ""
    domain: tuple | None = None
    iso: float | None = None
    camera: object = None
    volume: object = field(default=None, repr=False, compare=False)

    def __post_init__(self):
        consts = self.constants
        if isinstance(consts, Mapping):
            consts = tuple((str(k), float(v)) for k, v in consts.items())
            object.__setattr__(self, "constants", dict(consts))
        else:
            object.__setattr__(self, "constants", tuple(float(v) for v in consts))
        object.__setattr__(self, "postfix", str(self.postfix))
        if self.domain is not None:
            object.__setattr__(self, "domain", Domain(self.domain))
        if self.iso is not None:
            object.__setattr__(self, "iso", float(self.iso))

    def __getstate__(self):
        state = dict(self.__dict__)
        state["volume"] = None  # shared memory only; across processes the worker voxelises
        return state

    def __setstate__(self, state):
        for key, value in state.items():
            object.__setattr__(self, key, value)

    @classmethod
    def from_expr(cls, expr, label: str = "", domain=None, *, iso=None, camera=None,
                  volume=None) -> "EquationTask":
        """The wire form of a ``ga.Expr`` (constants renamed a1, a2, … if they clash)."""
        from ga.postfix import to_postfix

        if not expr.has_consistent_constants():
            expr = expr.renamed_constants()
        return cls(to_postfix(expr), dict(expr.constants), label, domain, iso, camera, volume)

    def expr(self, *, path: str | None = None):
        """Parse back into a ``ga.Expr`` (raises ``ga.errors.FormatError`` on bad text)."""
        from ga.postfix import parse_postfix

        if isinstance(self.constants, dict):
            return parse_postfix(self.postfix, self.constants, path=path or "<task>")
        return parse_postfix(self.postfix, list(self.constants), path=path or "<task>", base=1)

    def settings_for(self, settings: RenderSettings) -> RenderSettings:
        """``settings`` with this task's own iso-value, if it has one."""
        if self.iso is None or self.iso == settings.iso:
            return settings
        return replace(settings, iso=self.iso)


def _describe(item) -> str:
    postfix = getattr(item, "postfix", None)
    if isinstance(postfix, str):
        return postfix
    text = repr(item)
    return text if len(text) <= 200 else text[:197] + "..."


def one_line(exc: BaseException) -> str:
    """An exception as one line for a person: ``"ValueError: the message"``."""
    text = " ".join(str(exc).split())
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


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

    @classmethod
    def from_exception(cls, index: int, item, exc: BaseException, kind: str = "input",
                       details: str | None = None) -> "TaskError":
        """The record of ``exc`` raised by the task of ``item`` (traceback from ``exc`` unless given)."""
        if details is None:
            details = "".join(traceback.format_exception(exc))
        return cls(int(index), _describe(item), one_line(exc), kind, details)

    def __str__(self) -> str:
        eq = self.equation if len(self.equation) <= 80 else self.equation[:77] + "..."
        return f"surface {self.index + 1} ({eq}): {self.message}"


class TileResult:
    """One rendered tile: its image, counters, camera and hit mask.

    The image is kept as an array where it was rendered and as PNG bytes where it travelled:
    pickling (to or from another process) sends :attr:`png` only, and :attr:`rgba` decodes it
    on first use.  The volume it was rendered from is kept only in the process that voxelised
    it; elsewhere :attr:`volume` voxelises the task again (the same samples).

    Parameters
    ----------
    rgba : ndarray (H, W, 4) uint8, optional
        The shaded image, row 0 at the top.  One of ``rgba`` and ``png`` is required.
    png : bytes, optional
        The same, PNG-encoded (:func:`workbench.imaging.png.encode_png`).
    width, height : int, optional
        Image size (default: the image's).
    counters : dict, optional
        ``dsr.render``'s counters (rays, cells_visited, hits, …).
    voxelise_seconds, render_seconds : float
        Wall time on the worker (zero for a volume voxelised before).
    worker : str
        ``host:pid`` of the process that rendered it.
    camera : dsr.Camera, optional
        The camera it was rendered with.
    hit_mask : ndarray (H, W) bool, optional
        Whether the ray through each pixel centre hit the surface (``None`` when not measured:
        renders of several samples per pixel, where it would cost a ray per pixel).
    index : int, default: 0
        Position in its batch (set by whoever collects the batch).
    error : str, default: ""
        Why the tile is blank, for a tile standing in for a failed task (:meth:`failed`).
    volume : dsr.Volume, optional
        The volume rendered (not pickled).
    source : (EquationTask, RenderSettings), optional
        What to voxelise :attr:`volume` from when it is not here.
    """

    def __init__(self, rgba=None, *, png: bytes | None = None, width: int | None = None,
                 height: int | None = None, counters: dict | None = None, voxelise_seconds: float = 0.0,
                 render_seconds: float = 0.0, worker: str = "", camera=None, hit_mask=None, index: int = 0,
                 error: str = "", volume=None, source=None):
        if rgba is None and png is None:
            raise ValueError("a TileResult needs its image (rgba) or its PNG bytes")
        self._rgba = None if rgba is None else np.asarray(rgba)
        self._png = None if png is None else bytes(png)
        if height is None or width is None:
            height, width = self.rgba.shape[:2]  # decodes a PNG given without its size
        self.width, self.height = int(width), int(height)
        self.counters = dict(counters or {})
        self.voxelise_seconds = float(voxelise_seconds)
        self.render_seconds = float(render_seconds)
        self.worker = str(worker)
        self.camera = camera
        self.hit_mask = None if hit_mask is None else np.asarray(hit_mask, bool)
        self.index = int(index)
        self.error = str(error)
        self._volume = volume
        self._source = source

    @classmethod
    def failed(cls, error: TaskError, width: int, height: int, camera=None) -> "TileResult":
        """A blank (transparent) tile standing in for a failed task; :attr:`error` says why."""
        if camera is not None:
            width, height = camera.width, camera.height
        return cls(np.zeros((int(height), int(width), 4), np.uint8), camera=camera, index=error.index,
                   error=error.message)

    @property
    def rgba(self) -> np.ndarray:
        """The image, (height, width, 4) uint8 (decoded from :attr:`png` on first use)."""
        if self._rgba is None:
            self._rgba = decode_png(self._png)
        return self._rgba

    @property
    def png(self) -> bytes:
        """The image as PNG bytes (encoded on first use; deterministic on one installation)."""
        if self._png is None:
            self._png = encode_png(self._rgba)
        return self._png

    @property
    def hits(self) -> int:
        """Pixels whose centre ray hit the surface (``counters["hits"]``)."""
        return int(self.counters.get("hits", 0))

    @property
    def seconds(self) -> float:
        """Wall time of voxelising plus rendering, on the worker that did it."""
        return self.voxelise_seconds + self.render_seconds

    @property
    def volume(self):
        """The volume rendered; voxelised here from the task the first time it is read if the
        tile was rendered in another process (``None`` for a blank tile)."""
        if self._volume is None and self._source is not None:
            task, settings = self._source
            self._volume = voxelise_task(task, settings)
        return self._volume

    @property
    def voxelised(self):
        """The volume if it is here already, else ``None`` (never voxelises)."""
        return self._volume

    def __getstate__(self):
        state = dict(self.__dict__)
        state["_png"] = self.png  # travels as PNG, decoded on arrival only if looked at
        state["_rgba"] = None
        state["_volume"] = None
        if self.hit_mask is not None:
            state["hit_mask"] = (np.packbits(self.hit_mask), self.hit_mask.shape)
        return state

    def __setstate__(self, state):
        mask = state.get("hit_mask")
        if mask is not None:
            bits, shape = mask
            state["hit_mask"] = np.unpackbits(bits, count=math.prod(shape)).reshape(shape).astype(bool)
        self.__dict__.update(state)

    def __repr__(self):
        return (f"TileResult(index={self.index}, {self.width}x{self.height}, hits={self.hits}, "
                f"seconds={self.seconds:.3f}, error={self.error!r})")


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


# =============================================================================================
# Running a task: the one error-capture path
# =============================================================================================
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
    that rule lives (with the per-task thread cap of :func:`run_task`).
    """
    try:
        import numba

        layer = numba.threading_layer()
    except (ImportError, ValueError):  # ValueError: no parallel kernel has run yet
        return _KERNEL_LOCK
    return _KERNEL_LOCK if layer == "workqueue" else contextlib.nullcontext()


def run_task(fn: Callable, index: int, item, *args, kernel_threads: int | None = None):
    """Run ``fn(item, *args)``; a failure on its input becomes a :class:`TaskError`.

    The one place where a task's exceptions are caught, for every executor.  The machine's
    failures (:data:`ENVIRONMENTAL_ERRORS`) propagate, so that the executor may retry them on
    another worker.

    Parameters
    ----------
    fn : callable
        A module-level function (so that a worker imports it by name).
    index : int
        The item's position in its batch (copied into a :class:`TaskError`).
    item, *args
        ``fn``'s arguments.
    kernel_threads : int, optional
        numba threads the task may use (``None``: numba's default).
    """
    try:
        _set_kernel_threads(kernel_threads)
        return fn(item, *args)
    except ENVIRONMENTAL_ERRORS:
        raise
    except Exception as exc:  # noqa: BLE001 - the whole point: one bad surface must not sink the batch
        return TaskError.from_exception(index, item, exc, "input", traceback.format_exc())


# =============================================================================================
# The one camera framer, the one scene builder, voxelising and rendering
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
    """The ``dsr.Scene`` of a tile: a headlight, or a shadow-casting key light; ``samples``;
    the opaque ``background`` colour."""

    if settings.shadows:
        lights = (dsr.Light.directional(key_light_direction(settings), casts_shadows=True),)
    else:
        lights = (dsr.Light.headlight(),)
    background = tuple(c / 255 for c in settings.background) + (1.0,)
    return dsr.Scene(lights=lights, samples=settings.samples, background=background)


def surface_bounds(volume, iso: float, cell_mask=None):
    """World box of the cells a render can hit: the transverse cells less the ``cell_mask`` ones.

    Parameters
    ----------
    volume : dsr.Volume
    iso : float
    cell_mask : ndarray of bool, shape (nx - 1, ny - 1, nz - 1), optional
        Cells the render never hits (the pole cells of :func:`volume_pole_mask`).

    Returns
    -------
    ((xmin, xmax), (ymin, ymax), (zmin, zmax)) or None
        None when there is no such cell.
    """
    if cell_mask is None:
        return dsr.transverse_bounds(volume, iso)
    cells = np.argwhere(dsr.transverse_cells(volume, iso) & ~cell_mask)
    if not cells.size:
        return None
    lo, hi = cells.min(axis=0), cells.max(axis=0) + 1
    return tuple((float(o + a * s), float(o + b * s)) for o, s, a, b in zip(volume.origin, volume.spacing, lo, hi))


def fit_camera(volume, settings: RenderSettings, cell_mask=None):
    """The camera of a tile: ``dsr.Camera.fit`` to the cells the surface ``settings.iso`` crosses,
    less the ``cell_mask`` (pole) cells – the grid's box if there are none – from
    ``settings.direction``, ``settings.size`` pixels, perspective or parallel.

    Without a mask this is ``dsr.auto_camera``, the framing the studies (``accuracy``,
    ``validate``) use too, so every picture of a surface is framed by the same rule.
    """
    if cell_mask is None:
        return dsr.auto_camera(volume, settings.iso, settings.width, settings.height, direction=settings.direction,
                               parallel_projection=settings.parallel_projection)
    bounds = surface_bounds(volume, settings.iso, cell_mask)
    if bounds is None or not np.all(np.isfinite(np.asarray(bounds, float))):
        bounds = volume.bounds  # nothing to frame: show the (empty) grid
    return dsr.Camera.fit(bounds, settings.width, settings.height, direction=settings.direction,
                          parallel_projection=settings.parallel_projection)


def _same_tree(a, b) -> bool:
    """``a == b`` for the trees of :func:`volume_pole_mask`, without hashing both (a tree parsed
    again is a new object: ``Expr.__eq__`` hashes it, 40 µs for 20 nodes).  Plain tuple
    comparison of the nodes: a NaN constant compares unequal, which only costs the other path."""
    if a is b:
        return True
    na, nb = a.nodes, b.nodes
    return len(na) == len(nb) and all(map(tuple.__eq__, na, nb))


def volume_pole_mask(expr, volume, iso: float, counters: dict | None = None):
    """The pole cells of a volume voxelised from ``expr`` (the rule of :mod:`ga.poles`), or None.

    A volume :func:`voxelise_expr` made from ``expr`` (as :func:`voxelise_task` does) brings what
    the test needs from its voxelisation: f's program, its denominators' spans in it and their
    classes at every sample (:func:`ga.poles.pole_sites`, ``dsr.voxelise(sites=...)``), so the
    compiled test :func:`dsr.poles.pole_cells` evaluates only at the edges it tests, and a tree
    without denominators returns None at once – nothing compiled, nothing evaluated
    (``counters``).  Any other volume of ``expr`` gets the same mask from
    :func:`ga.poles.pole_programs`.

    Parameters
    ----------
    expr : ga.Expr
        The tree ``volume`` was voxelised from.
    volume : dsr.Volume
    iso : float
    counters : dict, optional
        Incremented in place: the keys of :data:`ga.poles.COUNTER_KEYS`.

    Returns
    -------
    ndarray of bool, shape (nx - 1, ny - 1, nz - 1), or None
        For ``dsr.render(cell_mask=...)``.
    """
    mask, _ = _pole_cells(expr, volume, iso, counters, kinds=False)
    return mask


def _pole_cells(expr, volume, iso: float, counters: dict | None, kinds: bool):
    """:func:`volume_pole_mask`'s and :func:`volume_pole_kinds`' one path: the mask (or the
    kinds) and f's program, ``(None, None)`` for a tree without denominators."""
    tally = dict.fromkeys(POLE_COUNTER_KEYS, 0)
    tally["calls"] = 1
    known = _POLE_INPUTS.get(volume)
    if known is not None and _same_tree(known[0], expr):
        _, tape, spans, classes = known
        if tape is None:
            tally["skipped"] = 1
            mask = None
        else:
            tally["denominators"] = len(spans)
            mask = dsr.pole_cells(volume.values, volume.bounds, tape, spans, iso, counters=tally, classes=classes,
                                  kinds=kinds)
    else:
        programs = pole_programs(expr)
        if programs is None:
            tally["skipped"] = 1
            tape = mask = None
        else:
            field, dens = programs
            tally["denominators"] = len(dens)
            tape = dsr.Tape(field)
            mask = dsr.pole_cells(volume.values, volume.bounds, tape, [dsr.Tape(d) for d in dens], iso,
                                  counters=tally, kinds=kinds)
    if counters is not None:
        for key, v in tally.items():
            counters[key] = counters.get(key, 0) + v
    return mask, (tape if mask is not None else None)


def volume_pole_kinds(expr, volume, iso: float, counters: dict | None = None):
    """The cell kinds of a volume voxelised from ``expr`` and f's program, or ``(None, None)``.

    As :func:`volume_pole_mask`, but the kinds (``dsr.pole_cells(..., kinds=True)``: 0 no pole
    edge, 1 pole cell, 2 mixed cell) for the per-hit verification of ``dsr.render(verify=...)``.

    Parameters
    ----------
    expr : ga.Expr
    volume : dsr.Volume
    iso : float
    counters : dict, optional
        Incremented in place: the keys of :data:`ga.poles.COUNTER_KEYS`.

    Returns
    -------
    (ndarray of uint8, shape (nx - 1, ny - 1, nz - 1), dsr.Tape) or (None, None)
        None for a tree without denominators (a walk over its nodes; nothing evaluated).
    """
    return _pole_cells(expr, volume, iso, counters, kinds=True)


#: ``pole_render_keywords``' mark of a cell without a pole edge whose samples reach
#: ``POLE_FACTOR`` × the grid's median ``|f|`` (verified too; see there).
SUSPECT = 3


def pole_render_keywords(kinds, program, method: str, volume=None) -> dict:
    """``dsr.render``'s keywords that make a render honour the poles of its cell ``kinds``.

    ``"linear"`` and ``"exact"``: ``verify=(program, cells)`` – every hit in a pole or mixed cell
    is checked on the true field, a root's kept and a pole's passed through (:mod:`dsr.verify`).
    With ``volume`` (the samples ``kinds`` were computed on) the cells without a pole edge whose
    largest ``|sample|`` exceeds ``ga.poles.POLE_FACTOR`` × the grid's median ``|f|`` are
    verified too (:data:`SUSPECT`): a pole the denominators' class test cannot see (a
    denominator that changes sign twice between samples, or a nested one) still has huge
    samples beside it, and the test on the true field tells it from a steep root.  They are
    flagged weakly (``dsr.render``'s kinds >= 3): a hit there is dropped only where the true
    field shows a pole along the ray, and kept where it shows no sign change at all (a root
    hugging a pole closer than the samples).
    The denominators go with them (``verify``'s third element, :func:`ga.poles.pole_sites` of
    the program): the search along a ray splits its samples at their zeros (a root hugging a pole
    closer than the samples is found), and the hit cells no other flag covers are bounded for a
    pole by interval arithmetic (:mod:`dsr.verify`).
    ``"refine"``: ``cell_mask`` – the pole cells, never hit (refine checks its own hits on the
    program).  No kinds (a tree without denominators): no keywords.
    """
    if kinds is None:
        return {}
    if method not in ("linear", "exact"):
        return {"cell_mask": kinds == dsr.poles.POLE}
    found = pole_sites(_instructions(program))
    cells = kinds
    if volume is not None:
        magnitude = np.abs(np.asarray(volume.values))
        with np.errstate(invalid="ignore"):
            # Every 7th sample is median enough for a threshold, at a seventh of the cost.
            scale = _median(magnitude.ravel(order="K")[::7])
        if math.isfinite(scale) and scale > 0.0:
            big = magnitude > POLE_FACTOR * scale
            if big.any():
                # A cell is suspect when any of its eight samples is (big grown by one sample
                # towards lower indices on each axis, cropped to the cells).
                grown = big.copy()
                for axis in range(3):
                    lo = [slice(None)] * 3
                    hi = [slice(None)] * 3
                    lo[axis], hi[axis] = slice(None, -1), slice(1, None)
                    grown[tuple(lo)] |= grown[tuple(hi)]
                suspect = grown[:-1, :-1, :-1] & (kinds == dsr.poles.NO_POLE)
                if suspect.any():
                    cells = kinds.copy()
                    cells[suspect] = SUSPECT
    return {"verify": (program, cells) if found is None else (program, cells, found)}


def _median(values) -> float:
    """``float(np.median(values))`` of a 1-D array, bit for bit, by one partition at the middle
    (np.median partitions at the two middle ranks: 8× slower on the 9,000 samples of a 40³ grid,
    a tenth of ``pole_render_keywords``' time)."""
    values = np.ascontiguousarray(values)
    n = values.size
    if n == 0 or np.isnan(values).any():
        return math.nan
    k = n // 2
    part = np.partition(values, k)
    if n % 2:
        return float(part[k])
    # The rank below the middle is the largest of the partition's lower part; np.median averages
    # the two in the array's dtype, as here – and, as np.median, overflows to inf for two float32
    # samples near 3.4e38 (a clamped field): the same value, but no warning on the user's terminal.
    with np.errstate(over="ignore"):
        return float(np.mean(np.stack([part[:k].max(), part[k]])))


#: ``dsr.Tape`` opcodes of the operators → their names (variables and constants by their args).
_OPERATOR_NAMES = {code: name for name, code in dsr.tape.OPCODES.items() if code > dsr.tape.OPCODES["const"]}


def _instructions(program):
    """The ``(name, value)`` program a ``dsr.Tape`` was made from (constants as the tape clamped
    them), for :func:`ga.poles.pole_sites`."""
    const = dsr.tape.OPCODES["const"]
    names = ("x", "y", "z")
    out = []
    for code, arg in zip(program.codes.tolist(), program.args.tolist()):
        if code < const:
            out.append((names[int(arg)], None))
        elif code == const:
            out.append(("const", arg))
        else:
            out.append((_OPERATOR_NAMES[code], None))
    return out


def _counters(result) -> dict:
    return {k: (int(v) if isinstance(v, (int, np.integer)) else v) for k, v in dict(result.counters).items()}


def refine_inputs(expr):
    """``dsr.render``'s ``program`` and ``gradient`` for ``method="refine"`` of a tree.

    Returns
    -------
    (dsr.Tape, tuple of three dsr.Tape or None)
        f's program and those of its symbolic partial derivatives (:func:`ga.derivative.gradient`);
        None instead of the derivatives when the tree has none in the node set (a variable in an
        exponent) or they would be too large – refine then shades with the grid's normals.
    """
    program = dsr.Tape(compile_expr(expr).instructions)
    try:
        partials = tuple(dsr.Tape(compile_expr(g).instructions) for g in symbolic_gradient(expr))
    except ValueError:
        partials = None
    return program, partials


def dsr_method_keywords(method: str, expr=None, *, refine=None) -> dict:
    """``dsr.render``'s keywords for ``method``: the one place where a method needs more than its
    name (``refine``: the tree's programs, :func:`refine_inputs` – given as ``refine`` or built
    from ``expr``).

    Raises
    ------
    ValueError
        ``method`` not in :data:`METHODS`; ``"refine"`` with neither ``refine`` nor ``expr`` (a
        bare volume has no tree).
    """
    if method not in METHODS:
        raise ValueError(f"method must be one of {', '.join(METHODS)}, got {method!r}")
    if method == "refine":
        if refine is None:
            if expr is None:
                raise ValueError('method "refine" needs the surface\'s equation; a volume file has none')
            refine = refine_inputs(expr)
        return {"method": "refine", "program": refine[0], "gradient": refine[1]}
    return {"method": method}


def analytic_keywords(expr, domain) -> dict:
    """``dsr.render_analytic``'s keywords for a tree: ``tape`` (f's program), ``gradient``
    (:func:`analytic_gradient`) and ``domain`` (the box searched) – for the live views
    (``workbench inspect --method analytic``, ``add_dsr(method="analytic")``).

    Raises
    ------
    ValueError
        No tree (``expr`` None: a volume file has no equation to render without voxels).
    """
    if expr is None:
        raise ValueError('method "analytic" needs the surface\'s equation; a volume file has none')
    return {"tape": dsr.Tape(compile_expr(expr).instructions), "gradient": analytic_gradient(expr),
            "domain": dsr.Domain(domain)}


def render_volume_tile(volume, settings: RenderSettings, camera=None, *, voxelise_seconds: float = 0.0,
                       source=None, keep_volume: bool = False, cell_mask=None,
                       extra_counters=None, refine=None, verify=None) -> TileResult:
    """Render one volume into a :class:`TileResult` (camera fitted to the surface if not given).

    Parameters
    ----------
    volume : dsr.Volume
    settings : RenderSettings
        Scene, iso-value and (without ``camera``) image size.
    camera : dsr.Camera, optional
        Default :func:`fit_camera`.
    voxelise_seconds : float
        Recorded in the result.
    source : (EquationTask, RenderSettings), optional
        What the volume was voxelised from (for :attr:`TileResult.volume` elsewhere).
    keep_volume : bool, default: False
        Keep a reference to ``volume`` in the result (never pickled).
    cell_mask : ndarray of bool, shape (nx - 1, ny - 1, nz - 1), optional
        Cells never hit (the pole cells, :func:`volume_pole_mask`); also left out of the framing.
    extra_counters : dict, optional
        Added to the tile's counters.
    refine : (program, gradient), optional
        :func:`refine_inputs` of the surface's tree; needed for ``settings.method == "refine"``.
    verify : (dsr.Tape, ndarray of uint8), optional
        ``dsr.render(verify=...)``: f's program and the cell kinds whose hits are checked on it
        (:func:`pole_render_keywords`).
    """

    t0 = time.perf_counter()
    if camera is None:
        camera = fit_camera(volume, settings, cell_mask)
    # The hit mask is free with one sample per pixel (the colour ray is the centre ray); with
    # several it would cost one more ray per pixel, so it is not measured then.
    outputs = ("rgba", "hit_mask") if settings.samples == 1 else ("rgba",)
    with kernel_guard():
        result = dsr.render(volume, camera, make_scene(settings), iso=settings.iso,
                            **dsr_method_keywords(settings.method, refine=refine), outputs=outputs, cell_mask=cell_mask,
                            **({} if verify is None else {"verify": verify}))
    return TileResult(result.rgba, counters={**_counters(result), **(extra_counters or {})}, voxelise_seconds=voxelise_seconds,
                      render_seconds=time.perf_counter() - t0, worker=_worker_id(), camera=camera,
                      hit_mask=result.hit_mask, volume=volume if keep_volume else None, source=source)


#: What :func:`volume_pole_mask` needs of a volume :func:`voxelise_expr` made: ``(expr, tape, spans,
#: classes)``, ``tape`` None for a tree without denominators.  Weak keys: it lives as long as the
#: volume, in the process that voxelised it (a volume shipped elsewhere takes the other path).
_POLE_INPUTS: "weakref.WeakKeyDictionary" = weakref.WeakKeyDictionary()

#: Denominator classes are recorded while voxelising for trees of up to 4 × this many distinct
#: denominators (1 byte per sample per 4; the pole test's own scratch is ~5 bytes per sample);
#: a tree with more gets its mask by evaluating the denominators at the crossing edges' ends.
CLASS_WORDS = 2


def voxelise_expr(expr, grid, domain=DEFAULT_DOMAIN, dtype=np.float32):
    """``dsr.voxelise`` of a tree: its program evaluated in compiled code (:mod:`dsr.tape`), float32
    overflow stored as ±float32 max (:func:`dsr.volume.storage_values`), no warning.

    A tree with denominators (:func:`ga.poles.pole_sites`) has their classes recorded at every
    sample by the same evaluation, for :func:`volume_pole_mask` (kept beside the volume, not in it).

    Parameters
    ----------
    expr : ga.Expr
    grid : int or (nx, ny, nz)
    domain : dsr.Domain or ((xmin, xmax), (ymin, ymax), (zmin, zmax)), default: dsr.DEFAULT_DOMAIN
    dtype : float32 or float64, default: float32

    Returns
    -------
    dsr.Volume
    """
    instructions = compile_expr(expr).instructions
    tape = dsr.Tape(instructions)
    found = pole_sites(instructions)
    if found is None or len(found[1]) > 4 * CLASS_WORDS:
        volume = dsr.voxelise(tape, grid, domain, dtype)
        if found is None:
            _POLE_INPUTS[volume] = (expr, None, (), None)
        return volume
    sites, spans = found
    volume, classes = dsr.voxelise(tape, grid, domain, dtype, sites=sites)
    _POLE_INPUTS[volume] = (expr, tape, spans, classes)
    return volume


def voxelise_task(task: EquationTask, settings: RenderSettings):
    """Parse and voxelise one equation on the grid of ``settings`` → ``dsr.Volume``.

    The box is the task's own ``domain`` if it has one, else ``settings.domain``; the samples are
    ``dsr.voxelise``'s (compiled evaluation of the tree's program, :mod:`dsr.tape`).
    """
    domain = task.domain if task.domain is not None else settings.domain
    return voxelise_expr(task.expr(), settings.grid, domain, np.dtype(settings.dtype))


def render_equation_task(task: EquationTask, settings: RenderSettings, keep_volume: bool = False) -> TileResult:
    """The worker side of every equation render: voxelise (unless the task brings its volume),
    mask the pole cells (:mod:`ga.poles`), frame (unless it brings its camera), render.

    Counters ``pole_cells``, ``pole_points_evaluated`` and ``pole_mask_seconds`` say what the
    mask found and cost (0, 0 and 0.0 for a tree without denominators).

    Parameters
    ----------
    task : EquationTask
        Its own ``iso`` and ``domain`` override the settings'.
    settings : RenderSettings
    keep_volume : bool, default: False
        Keep the volume in the result (the ``evolve`` window's mesh view wants it; a sheet of
        large grids must not hold every volume).  Either way :attr:`TileResult.volume` can
        voxelise it again.
    """
    settings = task.settings_for(settings)
    if settings.method == "analytic":
        return render_analytic_task(task, settings, keep_volume)
    volume, seconds = task.volume, 0.0
    if volume is None:
        t0 = time.perf_counter()
        volume = voxelise_task(task, settings)
        seconds = time.perf_counter() - t0
    source = (replace(task, volume=None, camera=None), settings)
    t1 = time.perf_counter()
    poles: dict = {}
    kinds, program = volume_pole_kinds(task.expr(), volume, settings.iso, poles)
    extra = {"pole_cells": poles["pole_cells"], "pole_points_evaluated": poles["points_evaluated"],
             "pole_mask_seconds": time.perf_counter() - t1}
    refine = refine_inputs(task.expr()) if settings.method == "refine" else None
    keywords = pole_render_keywords(kinds, program, settings.method, volume)
    camera = task.camera
    if camera is None:
        # Framed on the surface without the pole cells, whichever way the render honours them.
        camera = fit_camera(volume, settings, None if kinds is None else kinds == dsr.poles.POLE)
    return render_volume_tile(volume, settings, camera, voxelise_seconds=seconds, source=source,
                              keep_volume=keep_volume, extra_counters=extra, refine=refine, **keywords)


def analytic_gradient(expr):
    """The exact gradient of a tree as three ``dsr.Tape`` programs, or None where it cannot be
    written (a variable in an exponent: ``dsr.render_analytic`` then takes central differences)."""
    try:
        trees = symbolic_gradient(expr)
    except ValueError:
        return None
    return tuple(dsr.Tape(compile_expr(t).instructions) for t in trees)


def render_analytic_task(task: EquationTask, settings: RenderSettings, keep_volume: bool = False) -> TileResult:
    """``method="analytic"``: the equation rendered on its tree (``dsr.render_analytic``), no voxels
    sampled for the picture; the camera is framed as for DSR (:func:`fit_camera` on the
    ``settings.grid`` voxelisation, pole cells left out) unless the task brings its own.
    """
    volume, seconds = task.volume, 0.0
    expr = task.expr()
    camera, mask = task.camera, None
    if camera is None or keep_volume:
        t0 = time.perf_counter()
        volume = volume if volume is not None else voxelise_task(task, settings)
        seconds = time.perf_counter() - t0
        mask = volume_pole_mask(expr, volume, settings.iso)
        camera = camera if camera is not None else fit_camera(volume, settings, mask)
    domain = task.domain if task.domain is not None else settings.domain
    t1 = time.perf_counter()
    outputs = ("rgba", "hit_mask")
    with kernel_guard():
        result = dsr.render_analytic(dsr.Tape(compile_expr(expr).instructions), camera, make_scene(settings),
                                     iso=settings.iso, domain=domain, gradient=analytic_gradient(expr), outputs=outputs)
    return TileResult(result.rgba, counters=_counters(result), voxelise_seconds=seconds,
                      render_seconds=time.perf_counter() - t1, worker=_worker_id(), camera=camera,
                      hit_mask=result.hit_mask, volume=volume if keep_volume else None,
                      source=(replace(task, volume=None, camera=None), settings))


def render_band_task(rows, volume, camera, settings: RenderSettings) -> TileResult:
    """The worker side of ``Executor.render_large``: rows ``(first, stop)`` of one image."""

    t0 = time.perf_counter()
    with kernel_guard():
        result = dsr.render(volume, camera, make_scene(settings), iso=settings.iso, **dsr_method_keywords(settings.method),
                            outputs=("rgba",), rows=tuple(rows))
    return TileResult(result.rgba, counters=_counters(result), render_seconds=time.perf_counter() - t0,
                      worker=_worker_id())


def render_view_task(camera, volume, settings: RenderSettings) -> TileResult:
    """The worker side of ``Executor.render_views``: one camera of a scattered volume."""
    return render_volume_tile(volume, settings, camera)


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
