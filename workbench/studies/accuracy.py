"""What accuracy costs in time: every renderer against the voxel-free ground truth.

For each surface and grid size, every method renders the same view at the same image size, and
is compared with :func:`workbench.studies.analytic.render_analytic` – the first root of f − τ along each
ray, found on the expression tree itself (no voxels), with exact normals:

==================  ==========================================================================
``dsr-linear``      ``dsr.render(method="linear")``: the paper's span test and equation 2
``dsr-exact``       ``dsr.render(method="exact")``: first root of the trilinear interpolant
``vtk-contour``     flying-edges contour + off-screen OpenGL render + read-back (a *new*
                    surface: the contour is part of the time)
``vtk-volume@s``    ``vtkGPUVolumeRayCastMapper`` in iso-surface mode, sample distance s·h
``analytic@L``      the analytic renderer itself with a search of ``L`` levels (leaves of
                    1/8^L of the ray's path): its cost.  Every found root is refined to 1e-10,
                    so its error sits at the floor of the figure; ``L`` only sets how thin a
                    feature is guaranteed to be found (see :mod:`workbench.studies.analytic`)
==================  ==========================================================================

Measured per method and grid
----------------------------
* **time** – the median of ``repeats`` timed calls after one warm-up call (numba compilation,
  OpenGL context), in the same process on the same machine; the volume exists already
  (voxelisation is timed separately, ``voxelise_s``, and is the same for every voxel method);
* **depth error** where both the method and the truth hit: mean, 95th percentile and maximum of
  ``|depth − depth_true|``, in units of the grid spacing h and as a fraction of the object's size
  (the diagonal of the bounding box of the true hit points);
* **normal error** – the angle between the normals in degrees (mean, 95th percentile, max);
* **silhouette** – IoU of the hit masks; ``missed`` pixels (truth hits, method does not) and
  ``extra`` pixels (method hits, truth does not).

Outputs: ``accuracy.csv`` (one row per surface × method × grid), ``accuracy.md`` (the table) and
``accuracy.png`` (log–log error against time, one line per method, points labelled by grid size,
the Pareto front of each panel marked).
"""

from __future__ import annotations

import csv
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
from ga import X, Y, Z, const
from ga.evaluate import compile_expr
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
]

#: CSV columns, in order.
COLUMNS = (
    "surface", "method", "family", "grid", "h", "time_s", "time_min_s", "repeats", "voxelise_s",
    "iou", "missed", "extra", "hits", "true_hits",
    "depth_mean_h", "depth_p95_h", "depth_max_h",
    "depth_mean_frac", "depth_p95_frac", "depth_max_frac",
    "normal_mean_deg", "normal_p95_deg", "normal_max_deg",
)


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


def default_methods(sample_distances=(0.5, 0.25, 0.1), levels=(4, 6, 8), vtk: bool = True):
    """The methods of the study: DSR linear and exact, VTK contour and volume mapper, analytic."""
    methods = [Method("dsr-linear", "dsr-linear", "dsr", "linear"), Method("dsr-exact", "dsr-exact", "dsr", "exact")]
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
    """Camera framed on the surface (transverse cells of a 60³ grid) and the ground truth."""
    vol = dsr.voxelise(compile_expr(case.expr), 60, case.domain)
    case.camera = dsr.auto_camera(vol, case.iso, width=size, height=size)
    case.truth = render_analytic(case.expr, case.camera, case.iso, domain=case.domain, scene=scene)
    pts = case.truth.points[case.truth.hit_mask]
    case.size = float(np.linalg.norm(pts.max(axis=0) - pts.min(axis=0))) if len(pts) else math.nan


def _call(method: Method, case: SurfaceCase, volume, scene):
    if method.kind == "dsr":
        return dsr.render(volume, case.camera, scene, iso=case.iso, method=method.param)
    if method.kind == "vtk-contour":
        from workbench.vtk.renderers import render_contour

        return render_contour(volume, case.camera, case.iso, scene)
    if method.kind == "vtk-volume":
        from workbench.vtk.renderers import render_volume_mapper

        return render_volume_mapper(volume, case.camera, case.iso, scene,
                                    sample_distance=method.param * volume.min_spacing)
    if method.kind == "analytic":
        from workbench.studies.analytic import render_analytic

        return render_analytic(case.expr, case.camera, case.iso, domain=case.domain, scene=scene,
                               levels=method.param)
    raise ValueError(f"unknown method kind {method.kind!r}")


def _timed(method, case, volume, scene, repeats: int, warmup: int):
    for _ in range(warmup):
        _call(method, case, volume, scene)
    times = []
    result = None
    for _ in range(repeats):
        t0 = time.perf_counter()
        result = _call(method, case, volume, scene)
        times.append(time.perf_counter() - t0)
    return result, times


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
# (the methods of one grid follow each other in the task list): {(surface, grid): (volume, s)}.
_VOLUMES: dict = {}
_VOLUMES_LOCK = threading.Lock()
_VOLUMES_KEPT = 2


def _volume_of(case: SurfaceCase, n: int):
    key = (case.name, int(n))
    with _VOLUMES_LOCK:
        if key in _VOLUMES:
            return _VOLUMES[key]
    t0 = time.perf_counter()
    volume = dsr.voxelise(compile_expr(case.expr), n, case.domain)
    entry = (volume, time.perf_counter() - t0)
    with _VOLUMES_LOCK:
        _VOLUMES[key] = entry
        while len(_VOLUMES) > _VOLUMES_KEPT:
            del _VOLUMES[next(iter(_VOLUMES))]
    return entry


def measurement_task(task: Measurement, truths, scene, repeats: int, warmup: int) -> dict:
    """The worker side of one measurement: voxelise (or reuse), time the method, measure it.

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
        return _row(case, task.method, 0, math.nan, times, math.nan,
                    measure(result, case.truth, math.nan, case.size))
    volume, vox = _volume_of(case, task.grid)
    h = volume.min_spacing
    result, times = _timed(task.method, case, volume, scene, repeats, warmup)
    return _row(case, task.method, task.grid, h, times, vox, measure(result, case.truth, h, case.size))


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

    from workbench.render import LocalExecutor, TaskError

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


def _row(case, method, grid, h, times, vox, errors) -> dict:
    row = {
        "surface": case.name,
        "method": method.name,
        "family": method.family,
        "grid": int(grid),
        "h": float(h),
        "time_s": float(statistics.median(times)),
        "time_min_s": float(min(times)),
        "repeats": len(times),
        "voxelise_s": float(vox),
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
    head = ("surface", "method", "grid", "time ms", "depth mean h", "depth p95 h", "depth max h",
            "depth mean % size", "normal mean °", "normal p95 °", "IoU", "missed", "extra")
    lines = [f"# {title}", "", "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in rows:
        frac = r["depth_mean_frac"] * 100 if r["depth_mean_frac"] == r["depth_mean_frac"] else math.nan
        cells = (
            r["surface"], r["method"], str(r["grid"]) if r["grid"] else "–", _fmt(r["time_s"] * 1e3),
            _fmt(r["depth_mean_h"]), _fmt(r["depth_p95_h"]), _fmt(r["depth_max_h"]), _fmt(frac),
            _fmt(r["normal_mean_deg"]), _fmt(r["normal_p95_deg"]), f"{r['iou']:.4f}", str(r["missed"]),
            str(r["extra"]),
        )
        lines.append("| " + " | ".join(cells) + " |")
    lines += ["", "time: median of repeats after warm-up (volume already voxelised); depth errors where "
              "both hit, in grid spacings h and as % of the object's size; normals in degrees."]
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
                                          ("normal_mean_deg", "mean normal error (degrees)"))) -> None:
    """Log–log error against time: one panel per surface and metric, one line per method.

    Points are labelled by grid size.  The analytic renderer is the reference (error 0 by
    construction): it is drawn on the bottom edge of each panel, labelled by its search levels,
    so that its *time* can be read against the others.  The Pareto front of each panel – the
    points nothing else beats in both time and error – is a grey step line with ringed points.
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
    fig, axes = plt.subplots(len(metrics), len(surfaces), figsize=(6.4 * len(surfaces), 4.8 * len(metrics)),
                             squeeze=False)
    for col, surface in enumerate(surfaces):
        srows = [r for r in rows if r["surface"] == surface]
        for row_i, (key, label) in enumerate(metrics):
            ax = axes[row_i][col]
            measured = [r[key] for r in srows if r["grid"] and np.isfinite(r[key]) and r[key] > 0]
            floor = 0.4 * min(measured) if measured else 1e-9

            def shown(r):
                # The reference's own error is 0 (or rounding): draw it on the floor.
                return floor if not r["grid"] else r[key]

            for fam in families:
                fr = [r for r in srows if r["family"] == fam and np.isfinite(r[key])]
                if not fr:
                    continue
                fr.sort(key=lambda r: (r["grid"], r["time_s"]))
                t = np.array([r["time_s"] for r in fr])
                e = np.array([shown(r) for r in fr])
                name = fam if fr[0]["grid"] else f"{fam} (reference, error 0)"
                ax.plot(t, e, marker=markers[fam], color=colours[fam], label=name, lw=1.4, ms=5,
                        clip_on=False)
                for r, ti, ei in zip(fr, t, e):
                    text = str(r["grid"]) if r["grid"] else "L" + r["method"].split("@")[1]
                    ax.annotate(text, (ti, ei), textcoords="offset points", xytext=(4, 3), fontsize=7,
                                color=colours[fam])
            ok = [r for r in srows if np.isfinite(r[key])]
            t_all = np.array([r["time_s"] for r in ok])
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
            ax.set_xlabel("time per render (s, median)")
            ax.set_ylabel(label)
            ax.set_title(f"{surface}: {label}", fontsize=10)
            ax.grid(True, which="both", alpha=0.25)
    # One legend for all panels, under them, so that it hides no point.
    handles: dict = {}
    for ax in axes.ravel():
        for handle, text in zip(*ax.get_legend_handles_labels()):
            handles.setdefault(text, handle)
    fig.suptitle("Error against the analytic ground truth vs time per render (point labels: grid size n³)",
                 fontsize=11)
    fig.tight_layout(rect=(0, 0.07, 1, 1))
    fig.legend(list(handles.values()), list(handles.keys()), loc="lower center", ncol=min(5, len(handles)),
               fontsize=8, frameon=False)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    plt.close(fig)
    try:
        from ga.atomic import atomic_write_bytes
    except ImportError:  # pragma: no cover
        with open(path, "wb") as fh:
            fh.write(buf.getvalue())
        return
    atomic_write_bytes(path, buf.getvalue())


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
