"""What accuracy costs in time: every renderer against the voxel-free ground truth.

For each surface and grid size, every method renders the same view at the same image size, and
is compared with :func:`workbench.studies.analytic.render_analytic` – the first root of f − τ along
each ray, found on the expression tree itself (no voxels), with exact normals:

==================  ==========================================================================
``dsr-<method>``    ``dsr.render(method=<method>)``, one series per ``dsr.rendering.METHODS``
                    (today ``linear``: the paper's span test and equation 2; ``exact``: first
                    root of the trilinear interpolant).  A method that needs the field's
                    program (anything but ``linear`` and ``exact``, e.g. ``refine``) gets the
                    tree's ``dsr.Tape`` (``program=``, and ``gradient=`` the tapes of its
                    symbolic partial derivatives where ``dsr.render`` takes them); a grid-free
                    one (``analytic``) is the ``analytic@L`` series instead.
``vtk-contour``     flying-edges contour + off-screen OpenGL render + read-back (a *new*
                    surface: the contour is part of the time)
``vtk-volume@s``    ``vtkGPUVolumeRayCastMapper`` in iso-surface mode, sample distance s·h
``analytic@L``      the compiled analytic renderer itself with a search of ``L`` levels (leaves
                    of 1/8^L of the ray's path): its cost.  Every found root is refined to 1e-10,
                    so its error sits at the floor of the figure; ``L`` only sets how thin a
                    feature is guaranteed to be found (see :mod:`workbench.studies.analytic`)
==================  ==========================================================================

The volumes are the pipeline's (:func:`workbench.render.voxelise_expr`: the tree's program in
compiled code) and every DSR and contour render leaves out the pole cells of
:func:`workbench.render.volume_pole_mask`, as ``render_equation_task`` does, so that what is
measured here is what ``render``, ``breed`` and ``evolve`` draw.

Measured per method and grid
----------------------------
* **new view** (``time_s``) – the median of ``repeats`` timed renders after one warm-up call
  (numba compilation, OpenGL context), in the same process on the same machine, of a volume
  that exists already: what turning an inspected surface costs;
* **new surface** (``new_surface_s``) – the median of ``repeats`` timed runs of the whole
  pipeline for a surface not seen before: voxelise (``voxelise_s``, its median part), the pole
  mask, render – what breeding pays per individual, and where a fine grid stops being cheap.
  The analytic renderer needs no grid: its new-surface cost is its render cost;
* **depth error** where both the method and the truth hit: mean, 95th percentile and maximum of
  ``|depth − depth_true|``, in units of the grid spacing h and as a fraction of the object's size
  (the diagonal of the bounding box of the true hit points);
* **normal error** – the angle between the normals in degrees (mean, 95th percentile, max);
* **silhouette** – IoU of the hit masks; ``missed`` pixels (truth hits, method does not) and
  ``extra`` pixels (method hits, truth does not).

Outputs: ``accuracy.csv`` (one row per surface × method × grid), ``accuracy.md`` (the table) and
``accuracy.png`` (log–log error against time, one line per method, points labelled by grid size,
the Pareto front of each panel marked; the new-view panels on the left, the new-surface panels
beside them on the right).
"""

from __future__ import annotations

import csv
import inspect
import io
import math
import os
import statistics
import threading
import time
import warnings
from dataclasses import dataclass, field

import numpy as np

import dsr
import dsr.rendering
from ga import X, Y, Z, const
from ga.derivative import gradient as symbolic_gradient
from ga.evaluate import compile_expr
from workbench.render import LocalExecutor, TaskError, surface_bounds, volume_pole_mask, voxelise_expr
from workbench.studies.analytic import render_analytic

__all__ = [
    "Method",
    "SurfaceCase",
    "default_methods",
    "default_surfaces",
    "surface_case",
    "run_accuracy",
    "Measurement",
    "truth_task",
    "measurement_task",
    "pareto_front",
    "write_csv",
    "write_markdown",
    "plot_accuracy",
    "write_outputs",
    "read_csv",
    "measure",
    "COLUMNS",
    "TIME_COLUMNS",
    "COSTS",
]

#: CSV columns, in order.
COLUMNS = (
    "surface", "method", "family", "grid", "h", "time_s", "time_min_s", "repeats", "voxelise_s",
    "new_surface_s", "new_surface_min_s",
    "iou", "missed", "extra", "hits", "true_hits",
    "depth_mean_h", "depth_p95_h", "depth_max_h",
    "depth_mean_frac", "depth_p95_frac", "depth_max_frac",
    "normal_mean_deg", "normal_p95_deg", "normal_max_deg",
)

#: The columns that are clocks (the worker's own; everything else is the same on every machine).
TIME_COLUMNS = ("time_s", "time_min_s", "voxelise_s", "new_surface_s", "new_surface_min_s")

#: The two costs the figure sets side by side: ``(column, axis label)``.
COSTS = (
    ("time_s", "new view: render an existing volume (s, median)"),
    ("new_surface_s", "new surface: voxelise + pole mask + render (s, median)"),
)

# DSR methods that need nothing but the volume; any other name in METHODS gets the program.
_VOLUME_ONLY = frozenset({"linear", "exact"})
# Names in METHODS that need no grid: measured as the analytic@L series, not per grid.
_GRID_FREE = frozenset({"analytic"})


@dataclass(frozen=True)
class Method:
    """One renderer configuration.

    Parameters
    ----------
    name : str
        Unique label, e.g. ``"vtk-volume@0.25"``.
    family : str
        The line it belongs to in the figure: ``"dsr-linear"``, ``"dsr-exact"``,
        ``"vtk-contour"``, ``"vtk-volume@0.25"``, ``"analytic"``.
    kind : {"dsr", "vtk-contour", "vtk-volume", "analytic"}
    param : float, int or str, optional
        DSR method name, VTK sample distance in units of h, or the analytic search's levels.
    """

    name: str
    family: str
    kind: str
    param: object = None

    @property
    def uses_grid(self) -> bool:
        return self.kind != "analytic"

    @property
    def needs_program(self) -> bool:
        """True for a DSR method that finishes on the tree (``refine``): it gets the tree's
        ``dsr.Tape`` (and its gradient's, if ``dsr.render`` takes them)."""
        return self.kind == "dsr" and self.param not in _VOLUME_ONLY

    @property
    def uses_pole_mask(self) -> bool:
        """The renderers that take ``cell_mask`` (the volume mapper draws what it samples)."""
        return self.kind in ("dsr", "vtk-contour")


def default_methods(sample_distances=(0.5, 0.25, 0.1), levels=(4, 6, 8), vtk: bool = True):
    """The methods of the study: one DSR series per name in ``dsr.rendering.METHODS`` (the grid-free
    ``analytic`` excepted: it is the ``analytic@L`` series), VTK contour and volume mapper,
    the compiled analytic renderer at each of ``levels``."""
    methods = [Method(f"dsr-{m}", f"dsr-{m}", "dsr", m) for m in dsr.rendering.METHODS
               if m not in _GRID_FREE]  # looked up now: a method added to dsr is a series by itself
    if vtk:
        methods.append(Method("vtk-contour", "vtk-contour", "vtk-contour"))
        for s in sample_distances:
            name = f"vtk-volume@{s:g}h"
            methods.append(Method(name, name, "vtk-volume", float(s)))
    for level in levels:
        methods.append(Method(f"analytic@{int(level)}", "analytic", "analytic", int(level)))
    return methods


@dataclass
class SurfaceCase:
    """A surface to measure: its tree, iso value, domain and the camera every method uses."""

    name: str
    expr: object
    iso: float
    domain: tuple
    camera: object = None
    truth: object = None
    size: float = math.nan
    extra: dict = field(default_factory=dict)


# Fallbacks while ga.library is not there: the paper's torus and heart, and a sphere.
def _builtin_surfaces():
    a, b = const("a1", 12.0), const("a2", 5.0)
    r2 = X * X + Y * Y + Z * Z
    torus = (r2 - (a * a + b * b)) * (r2 - (a * a + b * b)) - const("a3", 4.0) * a * a * (b * b - Z * Z)
    z3 = Z * Z * Z
    heart = (
        -((const("a1", 2.0) * X * X + Y * Y + Z * Z - const("a2", 1.0)) ** const("a3", 3.0))
        - const("a4", 0.1) * X * X * z3
        - Y * Y * z3
    )
    sphere = r2 - const("a1", 20.0**2)
    big = dsr.DEFAULT_DOMAIN
    return {
        "torus": (torus, 0.0, big),
        "heart": (heart, 0.0, ((-1.5, 1.5),) * 3),
        "sphere": (sphere, 0.0, big),
    }


def default_surfaces() -> tuple[str, ...]:
    """The surfaces measured when none are named: the paper's torus and heart."""
    return ("torus", "heart")


def surface_case(name: str) -> SurfaceCase:
    """Look a surface up in ``ga.library`` (or the built-in torus, heart and sphere)."""
    try:
        from ga import library  # the foundation's module, when present

        entry = library.get(name)
        return SurfaceCase(name, entry.expr, float(entry.iso), tuple(map(tuple, entry.domain)))
    except (ImportError, AttributeError):
        pass
    except KeyError:
        if name not in _builtin_surfaces():
            raise
    builtins = _builtin_surfaces()
    if name not in builtins:
        raise KeyError(f"unknown surface {name!r}; known: {', '.join(sorted(builtins))}")
    expr, iso, domain = builtins[name]
    return SurfaceCase(name, expr, iso, domain)


def _prepare(case: SurfaceCase, size: int, scene) -> None:
    """Camera framed on the surface (transverse cells of a 60³ grid, less its pole cells, as the
    pipeline frames) and the ground truth."""
    vol = voxelise_expr(case.expr, 60, case.domain)
    bounds = surface_bounds(vol, case.iso, volume_pole_mask(case.expr, vol, case.iso))
    case.camera = dsr.Camera.fit(vol.bounds if bounds is None else bounds, size, size)
    case.truth = render_analytic(case.expr, case.camera, case.iso, domain=case.domain, scene=scene)
    pts = case.truth.points[case.truth.hit_mask]
    case.size = float(np.linalg.norm(pts.max(axis=0) - pts.min(axis=0))) if len(pts) else math.nan


def _program_of(expr) -> dict:
    """``dsr.render``'s keywords for a method that finishes on the tree (``refine``): the field's
    ``program`` (a ``dsr.Tape``) and, if ``dsr.render`` takes it, the ``gradient`` – the programs
    of the symbolic partial derivatives (:func:`ga.derivative.gradient`), None when the tree has
    none in the node set or they would be too large (the renderer then shades with the grid's
    normals).  The same inputs as the pipeline's, built here so that a new surface pays them."""
    parameters = inspect.signature(dsr.render).parameters
    keywords = {}
    if "program" in parameters:
        keywords["program"] = dsr.Tape(compile_expr(expr).instructions)
    if "gradient" in parameters:
        try:
            keywords["gradient"] = tuple(dsr.Tape(compile_expr(g).instructions) for g in symbolic_gradient(expr))
        except ValueError:
            keywords["gradient"] = None
    return keywords


def _call(method: Method, case: SurfaceCase, volume, scene, mask=None, program=None):
    """One render by ``method``; ``mask`` the pole cells, ``program`` the keywords of
    :func:`_program_of` (for a method that needs them)."""
    if method.kind == "dsr":
        extra = {}
        if method.needs_program:
            extra = program if program is not None else _program_of(case.expr)
        return dsr.render(volume, case.camera, scene, iso=case.iso, method=method.param, cell_mask=mask, **extra)
    if method.kind == "vtk-contour":
        from workbench.vtk.renderers import render_contour

        return render_contour(volume, case.camera, case.iso, scene, cell_mask=mask)
    if method.kind == "vtk-volume":
        from workbench.vtk.renderers import render_volume_mapper

        return render_volume_mapper(volume, case.camera, case.iso, scene,
                                    sample_distance=method.param * volume.min_spacing)
    if method.kind == "analytic":
        return render_analytic(case.expr, case.camera, case.iso, domain=case.domain, scene=scene,
                               levels=method.param)
    raise ValueError(f"unknown method kind {method.kind!r}")


def _timed(method, case, volume, scene, repeats: int, warmup: int, mask=None, program=None):
    """A new view: ``repeats`` timed renders of the given volume after ``warmup`` untimed ones."""
    for _ in range(warmup):
        _call(method, case, volume, scene, mask, program)
    times = []
    result = None
    for _ in range(repeats):
        t0 = time.perf_counter()
        result = _call(method, case, volume, scene, mask, program)
        times.append(time.perf_counter() - t0)
    return result, times


def _timed_new_surface(method, case, n: int, scene, repeats: int):
    """A new surface: ``repeats`` timed runs of voxelise + pole mask + render, as
    ``render_equation_task`` does them (the camera is the study's: every grid sees one view).

    Returns ``(total times, voxelise times)`` in seconds.
    """
    totals, voxelising = [], []
    for _ in range(repeats):
        t0 = time.perf_counter()
        volume = voxelise_expr(case.expr, n, case.domain)
        t1 = time.perf_counter()
        mask = volume_pole_mask(case.expr, volume, case.iso) if method.uses_pole_mask else None
        program = _program_of(case.expr) if method.needs_program else None
        _call(method, case, volume, scene, mask, program)
        totals.append(time.perf_counter() - t0)
        voxelising.append(t1 - t0)
        del volume, mask  # the next run allocates its own, as a new individual would
    return totals, voxelising


def measure(result, truth, h: float, size: float) -> dict:
    """Error measures of one rendering against the ground truth (see the module notes)."""
    hit, true_hit = np.asarray(result.hit_mask, bool), np.asarray(truth.hit_mask, bool)
    union = np.count_nonzero(hit | true_hit)
    out = {
        "iou": 1.0 if union == 0 else np.count_nonzero(hit & true_hit) / union,
        "missed": int(np.count_nonzero(true_hit & ~hit)),
        "extra": int(np.count_nonzero(hit & ~true_hit)),
        "hits": int(np.count_nonzero(hit)),
        "true_hits": int(np.count_nonzero(true_hit)),
    }
    d = np.asarray(result.depth, np.float64)
    dt = np.asarray(truth.depth, np.float64)
    both = hit & true_hit & np.isfinite(d) & np.isfinite(dt)
    err = np.abs(d - dt)[both]
    for stat, fn in (("mean", np.mean), ("p95", lambda v: np.percentile(v, 95)), ("max", np.max)):
        value = float(fn(err)) if err.size else math.nan
        out[f"depth_{stat}_h"] = value / h if h == h else math.nan
        out[f"depth_{stat}_frac"] = value / size
    n = getattr(result, "normals", None)
    ang = np.empty(0)
    if n is not None:
        n = np.asarray(n, np.float64)
        nt = np.asarray(truth.normals, np.float64)
        ok = both & np.isfinite(n).all(-1) & np.isfinite(nt).all(-1)
        a, b = n[ok], nt[ok]
        with np.errstate(invalid="ignore", divide="ignore"):
            a = a / np.linalg.norm(a, axis=-1, keepdims=True)
            b = b / np.linalg.norm(b, axis=-1, keepdims=True)
        # Orientation-free: renderers differ in which way a normal points.
        ang = np.degrees(np.arccos(np.clip(np.abs(np.sum(a * b, -1)), 0.0, 1.0)))
        ang = ang[np.isfinite(ang)]
    for stat, fn in (("mean", np.mean), ("p95", lambda v: np.percentile(v, 95)), ("max", np.max)):
        out[f"normal_{stat}_deg"] = float(fn(ang)) if ang.size else math.nan
    return out


@dataclass(frozen=True)
class Measurement:
    """One task of the study, as it travels to a worker: a surface name, a method, a grid.

    ``grid`` is 0 for methods that use no grid (the analytic renderer).
    """

    surface: str
    method: Method
    grid: int = 0


class GroundTruths:
    """``{surface name: (camera, truth, object size)}`` as one object, so that
    ``Executor.scatter`` sends it whole (Dask scatters a bare dict value by value)."""

    def __init__(self, truths: dict):
        self.truths = dict(truths)

    def __getitem__(self, name):
        return self.truths[name]


def truth_task(name: str, size: int, scene):
    """The worker side of the study's first stage: ``(camera, truth, object size)`` of a surface."""
    case = surface_case(name)
    _prepare(case, size, scene)
    return case.camera, case.truth, case.size


# Volumes voxelised on this worker, reused by the next measurement on the same surface and grid
# (the methods of one grid follow each other in the task list): {(surface, grid): (volume, pole mask)}.
_VOLUMES: dict = {}
_VOLUMES_LOCK = threading.Lock()
_VOLUMES_KEPT = 2


def _volume_of(case: SurfaceCase, n: int):
    """``(volume, pole mask)`` of a surface at grid ``n``, voxelised once per worker."""
    key = (case.name, int(n))
    with _VOLUMES_LOCK:
        if key in _VOLUMES:
            return _VOLUMES[key]
    volume = voxelise_expr(case.expr, n, case.domain)
    entry = (volume, volume_pole_mask(case.expr, volume, case.iso))
    with _VOLUMES_LOCK:
        _VOLUMES[key] = entry
        while len(_VOLUMES) > _VOLUMES_KEPT:
            del _VOLUMES[next(iter(_VOLUMES))]
    return entry


def measurement_task(task: Measurement, truths, scene, repeats: int, warmup: int) -> dict:
    """The worker side of one measurement: voxelise (or reuse), time a new view and a new
    surface by the method, measure its error.

    Parameters
    ----------
    task : Measurement
    truths : GroundTruths or a handle from ``Executor.scatter``
        ``{surface name: (camera, truth, object size)}`` from :func:`truth_task`.
    scene, repeats, warmup
        As for :func:`run_accuracy`.

    Returns
    -------
    dict
        One row (keys :data:`COLUMNS`); the times are this worker's.
    """
    case = surface_case(task.surface)  # by name: the tree is built here, not shipped
    case.camera, case.truth, case.size = truths[task.surface]
    if not task.method.uses_grid:
        result, times = _timed(task.method, case, None, scene, repeats, warmup)
        # No grid: a new surface costs what a new view does.
        return _row(case, task.method, 0, math.nan, times, times, [math.nan],
                    measure(result, case.truth, math.nan, case.size))
    volume, mask = _volume_of(case, task.grid)
    h = volume.min_spacing
    program = _program_of(case.expr) if task.method.needs_program else None
    result, times = _timed(task.method, case, volume, scene, repeats, warmup, mask if task.method.uses_pole_mask
                           else None, program)
    errors = measure(result, case.truth, h, case.size)
    del result
    totals, voxelising = _timed_new_surface(task.method, case, task.grid, scene, repeats)
    return _row(case, task.method, task.grid, h, times, totals, voxelising, errors)


def run_accuracy(
    surfaces=None,
    grids=(20, 40, 60, 120, 240),
    size: int = 200,
    methods=None,
    *,
    repeats: int = 3,
    warmup: int = 1,
    scene=None,
    progress: bool = True,
    executor=None,
) -> list[dict]:
    """Measure every method on every surface and grid.

    Parameters
    ----------
    surfaces : sequence of str, optional
        Names for :func:`surface_case`; :func:`default_surfaces` by default.
    grids : sequence of int, default: (20, 40, 60, 120, 240)
        Grid sizes n (n³ samples over the surface's domain).
    size : int, default: 200
        Image width and height in pixels.
    methods : sequence of Method, optional
        :func:`default_methods` by default.
    repeats, warmup : int, default: 3, 1
        Timed calls (the median is reported) after untimed warm-up calls.
    scene : dsr.Scene, optional
        Passed to every renderer (default: one headlight, no shadows).
    progress : bool, default: True
        A tqdm progress bar on stderr.
    executor : workbench.render.executors.Executor, optional
        Where the measurements run (left open).  Default: one after the other in this thread
        (``LocalExecutor(max_workers=1)``), so that no measurement shares the cores with
        another.  On a :class:`~workbench.render.executors.DaskExecutor` the ground truth of each
        surface is computed on a worker, scattered to all of them, and every (surface, grid,
        method) measurement is a task: **its times are those of the worker that ran it** (with
        whatever else that machine was doing) – compare times from one executor only.  The
        error figures do not depend on where a measurement ran (tested).

    Returns
    -------
    list of dict
        One row per surface × method × grid (analytic methods: one row per surface, grid 0),
        with the keys of :data:`COLUMNS`, in the order: per surface, the grid-free methods, then
        per grid the grid methods.

    Raises
    ------
    RuntimeError
        If the ground truth of a surface cannot be computed.  A single measurement that fails
        is left out with a warning naming it; the others are still returned.
    """
    from tqdm.auto import tqdm

    surfaces = list(surfaces or default_surfaces())
    grids = [int(g) for g in grids]
    if not grids or min(grids) < 2:
        raise ValueError(f"grid sizes must be >= 2, got {grids}")
    if repeats < 1 or warmup < 0:
        raise ValueError("repeats must be >= 1 and warmup >= 0")
    methods = list(methods or default_methods())
    for name in surfaces:
        surface_case(name)  # unknown names fail here, before any work is sent out
    grid_methods = [m for m in methods if m.uses_grid]
    other = [m for m in methods if not m.uses_grid]
    tasks = []
    for name in surfaces:
        tasks += [Measurement(name, m, 0) for m in other]
        tasks += [Measurement(name, m, n) for n in grids for m in grid_methods]
    own = executor is None
    if own:
        executor = LocalExecutor(max_workers=1)
    rows: list[dict] = []
    try:
        with tqdm(total=len(surfaces) + len(tasks), desc="accuracy", unit="run", disable=not progress,
                  leave=False) as bar:
            bar.set_postfix_str("ground truth")
            truths = {}
            for i, out in executor.map(truth_task, surfaces, args=(size, scene), progress=bar):
                if isinstance(out, TaskError):
                    raise RuntimeError(f"ground truth of {surfaces[i]!r} failed: {out.message}")
                truths[surfaces[i]] = out
            handle = executor.scatter(GroundTruths(truths))  # once per worker, not once per task

            def show(index, result):
                t = tasks[index]
                bar.set_postfix_str(f"{t.surface}: {t.method.name}" + (f" {t.grid}³" if t.grid else ""))
                bar.update()

            results = executor.run(measurement_task, tasks, args=(handle, scene, repeats, warmup),
                                   progress=show)
    finally:
        if own:
            executor.close()
        with _VOLUMES_LOCK:  # this process's cache (a worker's lives as long as the worker)
            _VOLUMES.clear()
    for task, row in zip(tasks, results):
        if isinstance(row, TaskError):
            where = f"{task.surface} {task.method.name}" + (f" at {task.grid}³" if task.grid else "")
            warnings.warn(f"accuracy: {where} failed and is left out: {row.message}", RuntimeWarning,
                          stacklevel=2)
        else:
            rows.append(row)
    return rows


def _row(case, method, grid, h, times, new_surface, voxelising, errors) -> dict:
    row = {
        "surface": case.name,
        "method": method.name,
        "family": method.family,
        "grid": int(grid),
        "h": float(h),
        "time_s": float(statistics.median(times)),
        "time_min_s": float(min(times)),
        "repeats": len(times),
        "voxelise_s": float(statistics.median(voxelising)),
        "new_surface_s": float(statistics.median(new_surface)),
        "new_surface_min_s": float(min(new_surface)),
    }
    row.update(errors)
    return {k: row.get(k, math.nan) for k in COLUMNS}


def pareto_front(times, errors) -> np.ndarray:
    """Indices of the points no other point beats in both time and error, by increasing time.

    A point is on the front when every faster point has a larger error (ties in time: the
    smaller error wins).  NaN points are never on it.
    """
    t = np.asarray(times, float)
    e = np.asarray(errors, float)
    ok = np.nonzero(np.isfinite(t) & np.isfinite(e))[0]
    order = ok[np.lexsort((e[ok], t[ok]))]
    front = []
    best = math.inf
    for i in order:
        if e[i] < best:
            front.append(i)
            best = e[i]
    return np.asarray(front, dtype=int)


def _fmt(value, digits=3) -> str:
    if isinstance(value, (int, np.integer)):
        return str(int(value))
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "–"
    if value == 0 or 1e-3 <= abs(value) < 1e4:
        return f"{value:.{digits}g}"
    return f"{value:.2e}"


def write_csv(rows, path) -> None:
    """One row per measurement, columns :data:`COLUMNS` (written atomically)."""
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=COLUMNS, lineterminator="\n")
    writer.writeheader()
    for row in rows:
        writer.writerow({k: _cell(v) for k, v in row.items()})
    _write_text(path, buf.getvalue())


def _cell(value):
    if isinstance(value, (float, np.floating)):
        return repr(float(value))  # shortest round-tripping form, 'nan' for NaN
    if isinstance(value, (int, np.integer)) and not isinstance(value, bool):
        return int(value)
    return value


_TEXT_COLUMNS = ("surface", "method", "family")
_INT_COLUMNS = ("grid", "repeats", "missed", "extra", "hits", "true_hits")


def read_csv(path) -> list[dict]:
    """Rows written by :func:`write_csv`, with their types (for re-plotting a run).

    Raises
    ------
    ga.errors.FormatError
        An empty file, a header without the columns of :data:`COLUMNS`, a row with a bad value
        (naming its line), or no rows at all: there is nothing to plot.
    """
    from ga.errors import FormatError

    path = os.fspath(path)
    rows = []
    with open(path, newline="") as fh:
        reader = csv.DictReader(fh)
        if reader.fieldnames is None:
            raise FormatError("empty file; expected the CSV that `workbench accuracy` writes", path)
        missing = [key for key in COLUMNS if key not in reader.fieldnames]
        if missing:
            raise FormatError(f"not an accuracy CSV: no column {', '.join(missing[:3])}", path, 1, 1)
        for raw in reader:
            row = {}
            for key in COLUMNS:
                value = raw[key]
                try:
                    row[key] = value if key in _TEXT_COLUMNS else int(value) if key in _INT_COLUMNS else float(value)
                except (TypeError, ValueError):
                    raise FormatError(f"column {key}: not a number: {value!r}", path, reader.line_num) from None
            rows.append(row)
    if not rows:
        raise FormatError("no measurements (only a header); run `workbench accuracy` without --replot", path)
    return rows


def write_markdown(rows, path, *, title="Accuracy against the analytic ground truth") -> None:
    """The table: per surface, every method and grid with time and the main error measures."""
    head = ("surface", "method", "grid", "new view ms", "new surface ms", "depth mean h", "depth p95 h", "depth max h",
            "depth mean % size", "normal mean °", "normal p95 °", "IoU", "missed", "extra")
    lines = [f"# {title}", "", "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in rows:
        frac = r["depth_mean_frac"] * 100 if r["depth_mean_frac"] == r["depth_mean_frac"] else math.nan
        cells = (
            r["surface"], r["method"], str(r["grid"]) if r["grid"] else "–", _fmt(r["time_s"] * 1e3),
            _fmt(r["new_surface_s"] * 1e3),
            _fmt(r["depth_mean_h"]), _fmt(r["depth_p95_h"]), _fmt(r["depth_max_h"]), _fmt(frac),
            _fmt(r["normal_mean_deg"]), _fmt(r["normal_p95_deg"]), f"{r['iou']:.4f}", str(r["missed"]),
            str(r["extra"]),
        )
        lines.append("| " + " | ".join(cells) + " |")
    lines += ["", "new view: median of repeats after warm-up, the volume already voxelised; new surface: "
              "median of repeats of voxelise + pole mask + render (grid-free methods: their render); "
              "depth errors where both hit, in grid spacings h and as % of the object's size; normals in "
              "degrees."]
    _write_text(path, "\n".join(lines) + "\n")


def _write_text(path, text: str) -> None:
    try:
        from ga.atomic import atomic_write_text
    except ImportError:  # pragma: no cover - ga.atomic is part of the package
        with open(path, "w") as fh:
            fh.write(text)
        return
    atomic_write_text(path, text)


def plot_accuracy(rows, path, *, metrics=(("depth_mean_frac", "mean depth error / object size"),
                                          ("normal_mean_deg", "mean normal error (degrees)")),
                  costs=COSTS) -> list[str]:
    """Log–log error against time: one row of panels per surface and metric, one column per cost.

    The columns are :data:`COSTS`: on the left a *new view* (render an existing volume), beside
    it a *new surface* (voxelise + pole mask + render), on one time axis so that the shift from
    one to the other – small for a coarse grid, the voxelisation for a fine one – reads across.
    One line per method, points labelled by grid size.  The analytic renderer is the reference
    (error 0 by construction): it is drawn on the bottom edge of each panel, labelled by its
    search levels, with a dotted vertical line at its fastest time – a grid method right of that
    line costs more than the exact answer.  The Pareto front of each panel – the points nothing
    else beats in both time and error – is a grey step line with ringed points.

    Parameters
    ----------
    rows : sequence of dict
        Rows of :func:`run_accuracy` or :func:`read_csv`.
    path : str or path-like
        The PNG written (atomically).
    metrics : sequence of (column, label)
        The error measures, one row of panels each per surface.
    costs : sequence of (column, label), default: :data:`COSTS`
        The time columns, one column of panels each.

    Returns
    -------
    list of str
        The panels' titles, row by row (``"<surface>: <metric> – <cost>"``).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import LogLocator, NullFormatter

    surfaces = list(dict.fromkeys(r["surface"] for r in rows))
    families = list(dict.fromkeys(r["family"] for r in rows))
    cmap = plt.get_cmap("tab10")
    colours = {f: cmap(i % 10) for i, f in enumerate(families)}
    markers = {f: "osD^v<>phX"[i % 10] for i, f in enumerate(families)}
    panel_rows = [(surface, metric) for surface in surfaces for metric in metrics]
    fig, axes = plt.subplots(len(panel_rows), len(costs), figsize=(6.4 * len(costs), 4.2 * len(panel_rows)),
                             squeeze=False, sharex=True)
    times_all = [r[c] for r in rows for c, _ in costs if np.isfinite(r[c]) and r[c] > 0]
    titles: list[str] = []
    for row_i, (surface, (key, label)) in enumerate(panel_rows):
        srows = [r for r in rows if r["surface"] == surface]
        measured = [r[key] for r in srows if r["grid"] and np.isfinite(r[key]) and r[key] > 0]
        floor = 0.4 * min(measured) if measured else 1e-9

        def shown(r):
            # The reference's own error is 0 (or rounding): draw it on the floor.
            return floor if not r["grid"] else r[key]

        for col, (cost, cost_label) in enumerate(costs):
            ax = axes[row_i][col]
            for fam in families:
                fr = [r for r in srows if r["family"] == fam and np.isfinite(r[key]) and np.isfinite(r[cost])]
                if not fr:
                    continue
                fr.sort(key=lambda r: (r["grid"], r[cost]))
                t = np.array([r[cost] for r in fr])
                e = np.array([shown(r) for r in fr])
                name = fam if fr[0]["grid"] else f"{fam} (reference, error 0; needs no grid)"
                ax.plot(t, e, marker=markers[fam], color=colours[fam], label=name, lw=1.4, ms=5,
                        clip_on=False)
                for r, ti, ei in zip(fr, t, e):
                    text = str(r["grid"]) if r["grid"] else "L" + r["method"].split("@")[1]
                    ax.annotate(text, (ti, ei), textcoords="offset points", xytext=(4, 3), fontsize=7,
                                color=colours[fam])
            exact = [r[cost] for r in srows if not r["grid"] and np.isfinite(r[cost])]
            if exact:
                ax.axvline(min(exact), color=colours.get("analytic", "0.3"), ls=":", lw=1.2, zorder=0,
                           label="fastest analytic render")
            ok = [r for r in srows if np.isfinite(r[key]) and np.isfinite(r[cost])]
            t_all = np.array([r[cost] for r in ok])
            e_all = np.array([shown(r) for r in ok])
            front = pareto_front(t_all, e_all)
            if front.size:
                ax.step(t_all[front], e_all[front], where="post", color="0.4", lw=2.5, alpha=0.35, zorder=0,
                        label="Pareto front")
                ax.scatter(t_all[front], e_all[front], s=110, facecolors="none", edgecolors="0.3", lw=1.2,
                           zorder=3, clip_on=False)
            ax.set_xscale("log")
            ax.set_yscale("log")
            ax.set_ylim(bottom=floor)
            ax.xaxis.set_minor_formatter(NullFormatter())
            ax.xaxis.set_major_locator(LogLocator(base=10))
            ax.tick_params(labelbottom=True)
            ax.set_xlabel(cost_label)
            ax.set_ylabel(label)
            titles.append(f"{surface}: {label} – {cost_label.split(':')[0]}")
            ax.set_title(titles[-1], fontsize=10)
            ax.grid(True, which="both", alpha=0.25)
        # Both costs of one surface and metric on one error axis, so that a point moves only sideways.
        lows, highs = zip(*(axes[row_i][c].get_ylim() for c in range(len(costs))))
        for c in range(len(costs)):
            axes[row_i][c].set_ylim(min(lows), max(highs))
    if times_all:
        axes[0][0].set_xlim(0.7 * min(times_all), 1.5 * max(times_all))
    # One legend for all panels, under them, so that it hides no point.
    handles: dict = {}
    for ax in axes.ravel():
        for handle, text in zip(*ax.get_legend_handles_labels()):
            handles.setdefault(text, handle)
    fig.suptitle("Error against the analytic ground truth vs time – left: a new view of an existing volume; "
                 "right: a new surface (point labels: grid size n³)", fontsize=11)
    bottom = 0.9 / fig.get_figheight()  # the legend's rows, in figure fractions
    fig.tight_layout(rect=(0, bottom, 1, 0.99))
    fig.legend(list(handles.values()), list(handles.keys()), loc="lower center", ncol=min(4, len(handles)),
               fontsize=8, frameon=False)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=100)
    plt.close(fig)
    try:
        from ga.atomic import atomic_write_bytes
    except ImportError:  # pragma: no cover
        with open(path, "wb") as fh:
            fh.write(buf.getvalue())
        return titles
    atomic_write_bytes(path, buf.getvalue())
    return titles


def write_outputs(rows, directory) -> dict:
    """Write ``accuracy.csv``, ``accuracy.md`` and ``accuracy.png`` into ``directory``."""
    os.makedirs(directory, exist_ok=True)
    paths = {
        "csv": os.path.join(directory, "accuracy.csv"),
        "markdown": os.path.join(directory, "accuracy.md"),
        "figure": os.path.join(directory, "accuracy.png"),
    }
    write_csv(rows, paths["csv"])
    write_markdown(rows, paths["markdown"])
    plot_accuracy(rows, paths["figure"])
    return paths
