"""Benchmark of the DSR renderer against VTK's own path, measured in the same run.

Run on demand (not in CI)::

    python -m bench.render            # everything, a few minutes
    python -m bench.render --quick    # fewer repeats, smaller generation (a smoke run)
    python -m bench.render --only a,effects

VTK's path is what a VTK program does to show a new iso-surface: ``vtkFlyingEdges3D`` (with
normals) on the volume, off-screen render through the same camera, read-back of the RGBA pixels;
multisampling off.  It uses one persistent render window, so window creation is *not* counted
against VTK.  A "new view" is the same surface seen from another camera: VTK re-renders its
triangles, DSR casts rays again.

DSR's time is everything after voxelisation: ``dsr.render(volume, camera, scene, outputs="rgba")``
including its per-volume preparation (block min/max etc.) and the shading – the image only, which
is what VTK's path reads back too.  Both paths use the same camera,
fitted to the transverse cells, and a headlight.

Cases (issue 3, part 8)
-----------------------
(a)  torus and heart, 60³ grid, 500×500 image;
(b)  a 256³ volume (the torus voxelised at 256³) at 500×500;
(c)  a generation: 100 different surfaces (mutations of the torus and the heart) at 200×200 from
     40³ grids, rendered one after another;
effects  shadows, specular, 4 samples/pixel relative to plain diffuse shading (torus, 60³, 500²);
stages   the cost model: one thread's CPU time per stage of a render (per-volume preparation,
     pixel culling, the march, normals, shading, the Python wrapper) and the work counters, for
     the cases above and the sweeps' extremes (20³ → 500², 60³ → 1000², 60³ → 1920×1080); see
     :func:`case_stages`;
splat    object-order DSR against the march, A/B: one thread's CPU time, alternating, medians,
     on the cases above and the sweeps' points (issue 15 part 1; see :func:`case_splat`);
cold     numba compile time with an empty cache (fresh process, temporary ``NUMBA_CACHE_DIR``), and
     wall time from launching ``workbench render`` on a one-equation file to the PNG on disk
     with a warm cache;
memory   peak resident memory while voxelising and rendering a 512³ float32 volume, relative to
     the volume's own bytes (fresh process, ``ru_maxrss``).

Targets: new surface ≤ 0.5× VTK in (a), (b), (c); new view ≤ 1× VTK re-render; warm
``workbench render`` of one equation ≤ 1.5 s; 512³ peak ≤ 2.5× the volume's bytes.
"""

from __future__ import annotations

import argparse
import itertools
import os
import statistics
import subprocess
import sys
import tempfile
import textwrap
import time
from dataclasses import dataclass

import numpy as np

__all__ = ["Row", "run", "main", "VtkPath"]

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


@dataclass
class Row:
    """One line of the table: a DSR figure, VTK's figure for the same work, and the target."""

    case: str
    what: str
    dsr: float | None  # seconds
    vtk: float | None = None  # seconds
    target: str = ""
    met: bool | None = None
    note: str = ""

    @property
    def ratio(self) -> float | None:
        if self.dsr is None or not self.vtk:
            return None
        return self.dsr / self.vtk


def _paired_times(fns, repeats: int, warmup: int = 1) -> list[float]:
    """Medians of several functions timed in alternation (a, b, a, b, ...).

    On a shared machine the load drifts; alternating makes the competitors see the same load,
    so that their *ratio* stays meaningful even when the absolute times are inflated.
    """
    for fn in fns:
        for _ in range(warmup):
            fn()
    times: list[list[float]] = [[] for _ in fns]
    for _ in range(repeats):
        for k, fn in enumerate(fns):
            t0 = time.perf_counter()
            fn()
            times[k].append(time.perf_counter() - t0)
    return [statistics.median(t) for t in times]


def _alternating(items):
    """A function returning the items in turn, forever."""
    it = itertools.cycle(items)
    return lambda: next(it)


def _median_time(fn, repeats: int, warmup: int = 1) -> float:
    for _ in range(warmup):
        fn()
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


# =============================================================================================
# Surfaces
# =============================================================================================
TORUS_POSTFIX = "xx*yy*+zz*+a1a1*a2a2*+-xx*yy*+zz*+a1a1*a2a2*+-*a3a1*a1*a2a2*zz*-*-"


def _surface(name: str):
    """(expr, domain, iso) of the paper's torus or heart (from ``ga.library`` when present)."""
    try:
        from ga import library

        s = library.get(name)
        return s.expr, s.domain, s.iso
    except ImportError:
        pass
    from ga import X, Y, Z, const
    from ga.postfix import parse_postfix

    import dsr

    if name == "torus":  # the paper's renderer example: a = 12, b = 5
        return parse_postfix(TORUS_POSTFIX, {"a1": 12.0, "a2": 5.0, "a3": 4.0}), dsr.DEFAULT_DOMAIN, 0.0
    if name == "heart":  # -(2x² + y² + z² - 1)³ - x²z³/10 - y²z³ = 0
        one, two, three, tenth = const("a1", 1.0), const("a2", 2.0), const("a3", 3.0), const("a4", 0.1)
        inner = two * X * X + Y * Y + Z * Z - one
        heart = -(inner ** three) - tenth * X * X * Z ** three - Y * Y * Z ** three
        return heart, ((-1.5, 1.5), (-1.5, 1.5), (-1.5, 1.5)), 0.0
    raise KeyError(name)


def _voxelise(expr, grid, domain):
    import dsr
    from ga.evaluate import compile_expr

    return dsr.voxelise(compile_expr(expr), grid, domain)


def _camera(volume, iso, w, h, direction=(1.0, -1.4, 0.9)):
    import dsr

    bounds = dsr.transverse_bounds(volume, iso)
    return dsr.Camera.fit(bounds if bounds is not None else volume.bounds, w, h, direction=direction)


def _other_view(volume, iso, w, h):
    return _camera(volume, iso, w, h, direction=(-1.0, 0.3, 1.6))


def _plain_scene(**material):
    import dsr

    return dsr.Scene(lights=(dsr.Light.headlight(),), material=dsr.Material(**material))


def _fresh(volume):
    """The same samples as a new Volume object: nothing dsr caches per volume is reused."""
    import dsr

    return dsr.Volume(volume.values, volume.origin, volume.spacing)


def _dsr(volume, camera, scene, iso, method="linear", outputs=("rgba",), *, new_surface=True):
    """One DSR render as the benchmark times it.

    ``new_surface=True`` renders a fresh Volume object, so that the per-volume preparation that
    ``dsr.render`` caches for new views of the same volume (block min/max) is paid, as it is for
    every new surface; ``False`` is a new view of a volume rendered before.  The image only, by
    default: VTK's path reads back only the image too (depth, normals and the hit mask cost little
    at one sample per pixel, but add a centre ray per pixel when several samples are taken).
    """
    import dsr

    if new_surface:
        volume = _fresh(volume)
    return dsr.render(volume, camera, scene, iso=iso, method=method, outputs=outputs)


# =============================================================================================
# VTK's path
# =============================================================================================
class VtkPath:
    """A persistent off-screen VTK window: contour → render → read-back, timed by the caller."""

    def __init__(self, width: int, height: int):
        os.environ.setdefault("PYVISTA_OFF_SCREEN", "true")
        import pyvista as pv
        import vtk

        pv.OFF_SCREEN = True
        pv.global_theme.multi_samples = 0
        self.vtk = vtk
        self.plotter = pv.Plotter(off_screen=True, window_size=(width, height), lighting="none")
        self.plotter.disable_anti_aliasing()
        self.plotter.ren_win.SetMultiSamples(0)
        self.plotter.set_background("black")
        self.renderer = self.plotter.renderer
        light = vtk.vtkLight()
        light.SetLightTypeToHeadlight()  # the same single headlight as the DSR scenes
        self.renderer.AddLight(light)
        self.ren_win = self.plotter.ren_win
        self.width, self.height = width, height
        self.contour = vtk.vtkFlyingEdges3D()
        self.contour.ComputeNormalsOn()
        self.contour.ComputeScalarsOff()
        self.mapper = vtk.vtkPolyDataMapper()
        self.mapper.ScalarVisibilityOff()
        self.mapper.SetInputConnection(self.contour.GetOutputPort())
        self.actor = vtk.vtkActor()
        self.actor.SetMapper(self.mapper)
        prop = self.actor.GetProperty()
        prop.SetColor(0.9, 0.75, 0.5)
        prop.SetInterpolationToPhong()
        prop.SetAmbient(0.1)
        prop.SetDiffuse(0.8)
        prop.SetSpecular(0.3)
        prop.SetSpecularPower(30.0)
        self.renderer.AddActor(self.actor)
        self._keep = None

    def set_camera(self, camera, volume):
        from workbench.vtk.bridge import apply_camera

        apply_camera(camera, self.renderer.GetActiveCamera(), bounds=volume.bounds)

    def new_surface(self, volume, camera, iso: float) -> np.ndarray:
        """Contour ``volume`` at ``iso``, render through ``camera``, read the pixels back."""
        from workbench.vtk.bridge import volume_to_imagedata

        grid = volume_to_imagedata(volume)
        self._keep = (grid, volume)
        self.contour.SetInputData(grid)
        self.contour.SetValue(0, float(iso))
        self.set_camera(camera, volume)
        return self.render()

    def new_view(self, camera, volume) -> np.ndarray:
        self.set_camera(camera, volume)
        return self.render()

    def render(self) -> np.ndarray:
        from vtkmodules.util.numpy_support import vtk_to_numpy

        self.ren_win.Render()
        arr = self.vtk.vtkUnsignedCharArray()
        self.ren_win.GetRGBACharPixelData(0, 0, self.width - 1, self.height - 1, 0, arr)
        return vtk_to_numpy(arr).reshape(self.height, self.width, 4)[::-1]

    def close(self):
        self.plotter.close()


# =============================================================================================
# Cases
# =============================================================================================
def case_a(repeats: int) -> list[Row]:
    rows = []
    vtkp = VtkPath(500, 500)
    try:
        for name in ("torus", "heart"):
            expr, domain, iso = _surface(name)
            vol = _voxelise(expr, 60, domain)
            cam, cam2 = _camera(vol, iso, 500, 500), _other_view(vol, iso, 500, 500)
            scene = _plain_scene()
            t_dsr, t_vtk, t_ex = _paired_times(
                [lambda: _dsr(vol, cam, scene, iso), lambda: vtkp.new_surface(vol, cam, iso),
                 lambda: _dsr(vol, cam, scene, iso, "exact")], repeats)
            rows.append(_row("a", f"{name} 60³ 500² new surface", t_dsr, t_vtk, 0.5))
            vtkp.new_surface(vol, cam, iso)
            # Alternate two views so that every render really is of a new camera.
            dsr_view, vtk_view = _alternating([cam2, cam]), _alternating([cam2, cam])
            t_dsr2, t_vtk2 = _paired_times(
                [lambda: _dsr(vol, dsr_view(), scene, iso, new_surface=False),
                 lambda: vtkp.new_view(vtk_view(), vol)], repeats)
            rows.append(_row("a", f"{name} 60³ 500² new view", t_dsr2, t_vtk2, 1.0))
            rows.append(Row("a", f"{name} 60³ 500² exact mode", t_ex, t_vtk, note="method='exact'"))
    finally:
        vtkp.close()
    return rows


def case_b(repeats: int) -> list[Row]:
    expr, domain, iso = _surface("torus")
    t0 = time.perf_counter()
    vol = _voxelise(expr, 256, domain)
    t_vox = time.perf_counter() - t0
    cam, cam2 = _camera(vol, iso, 500, 500), _other_view(vol, iso, 500, 500)
    scene = _plain_scene()
    vtkp = VtkPath(500, 500)
    try:
        t_dsr, t_vtk = _paired_times(
            [lambda: _dsr(vol, cam, scene, iso), lambda: vtkp.new_surface(vol, cam, iso)], repeats)
        vtkp.new_surface(vol, cam, iso)
        dsr_view, vtk_view = _alternating([cam2, cam]), _alternating([cam2, cam])
        t_dsr2, t_vtk2 = _paired_times(
            [lambda: _dsr(vol, dsr_view(), scene, iso, new_surface=False),
             lambda: vtkp.new_view(vtk_view(), vol)], repeats)
    finally:
        vtkp.close()
    return [
        _row("b", "torus 256³ 500² new surface", t_dsr, t_vtk, 0.5),
        _row("b", "torus 256³ 500² new view", t_dsr2, t_vtk2, 1.0),
        Row("b", "torus 256³ voxelisation (not in the ratio)", t_vox),
    ]


def generation(n: int, seed: int = 1):
    """``n`` different surfaces: seeded mutations and crossovers of the torus and the heart."""
    from ga.breed import crossover, mutate

    rng = np.random.default_rng(seed)
    torus, dom_t, _ = _surface("torus")
    heart, dom_h, _ = _surface("heart")
    out = []
    while len(out) < n:
        k = len(out) % 3
        if k == 0:
            out.append((mutate(torus, rng), dom_t))
        elif k == 1:
            out.append((mutate(heart, rng), dom_h))
        else:
            out.append((crossover(torus, heart, rng)[0], dom_t))
    return out


def case_c(repeats: int, n: int = 100) -> list[Row]:
    surfaces = generation(n)
    vols = [_voxelise(e, 40, d) for e, d in surfaces]
    cams = [_camera(v, 0.0, 200, 200) for v in vols]
    scene = _plain_scene()

    def dsr_all():
        for v, c in zip(vols, cams):
            _dsr(v, c, scene, 0.0)

    vtkp = VtkPath(200, 200)
    try:
        def vtk_all():
            for v, c in zip(vols, cams):
                vtkp.new_surface(v, c, 0.0)

        t_dsr, t_vtk = _paired_times([dsr_all, vtk_all], repeats)
    finally:
        vtkp.close()

    # End to end through the executor (voxelisation + render + PNG), 1 and 2 local threads.
    from workbench.render import EquationTask, LocalExecutor, RenderSettings

    tasks = [EquationTask.from_expr(e, domain=d) for e, d in surfaces]
    settings = RenderSettings(size=200, grid=40)
    rows = [_row("c", f"generation of {n}, 40³ → 200², new surfaces", t_dsr, t_vtk, 0.5)]
    ends = {}
    for workers in (1, 2):
        with LocalExecutor(workers) as ex:
            ends[workers] = _median_time(lambda: ex.render_equations(tasks, settings), max(1, repeats // 2))
        rows.append(Row("c", f"generation of {n} end to end, LocalExecutor({workers})", ends[workers],
                        note="voxelise (dsr.tape) + render + PNG"))
    t_vtk_end = _vtk_end_to_end(surfaces, max(1, repeats // 2))
    rows.append(_row("c", f"generation of {n} end to end, 2 threads, vs VTK end to end", ends[2], t_vtk_end, 0.5))
    rows[-1].note = "VTK: NumPy voxelise + flying edges + render + read-back + PNG"
    return rows


def _vtk_end_to_end(surfaces, repeats: int) -> float:
    """VTK's whole path for a generation: voxelise each tree with NumPy (``ga.evaluate`` on the
    broadcast grid axes, the fastest NumPy path), flying edges, render, read back, encode PNG."""
    import dsr
    from ga.evaluate import compile_expr
    from workbench.imaging.png import encode_png

    vtkp = VtkPath(200, 200)

    def numpy_voxelise(expr, domain):
        box = dsr.Domain(domain)
        ax, ay, az = box.axes(40)
        with np.errstate(all="ignore"):
            values = compile_expr(expr)(ax[:, None, None], ay[None, :, None], az[None, None, :])
            values = np.asarray(np.broadcast_to(values, (40, 40, 40)), dtype=np.float32, order="F")
        return dsr.Volume(values, box.lower, box.spacing(40))

    def run():
        for expr, domain in surfaces:
            vol = numpy_voxelise(expr, domain)
            rgba = vtkp.new_surface(vol, _camera(vol, 0.0, 200, 200), 0.0)
            encode_png(np.ascontiguousarray(rgba))

    try:
        return _median_time(run, repeats)
    finally:
        vtkp.close()


def case_effects(repeats: int) -> list[Row]:
    import dsr

    expr, domain, iso = _surface("torus")
    vol = _voxelise(expr, 60, domain)
    cam = _camera(vol, iso, 500, 500)
    from workbench.render import RenderSettings, key_light_direction

    key = key_light_direction(RenderSettings())
    plain = dict(specular=0.0)
    scenes = {
        "plain (diffuse, headlight)": _plain_scene(**plain),
        "+ specular": _plain_scene(specular=0.3),
        "key light, no shadows": dsr.Scene(lights=(dsr.Light.directional(key),), material=dsr.Material(**plain)),
        "key light + shadows": dsr.Scene(
            lights=(dsr.Light.directional(key, casts_shadows=True),), material=dsr.Material(**plain)
        ),
        "+ 4 samples/pixel": dsr.Scene(lights=(dsr.Light.headlight(),), material=dsr.Material(**plain), samples=4),
    }
    times = {k: _median_time(lambda s=s: _dsr(vol, cam, s, iso), repeats) for k, s in scenes.items()}
    base = times["plain (diffuse, headlight)"]
    rows = [Row("effects", f"torus 60³ 500² {k}", t, note=f"{t / base:.2f}× plain") for k, t in times.items()]
    rows[3].note += f", {times['key light + shadows'] / times['key light, no shadows']:.2f}× the same light unshadowed"
    return rows


#: (surface, grid, width, height) of the stage profile: the cases where DSR is furthest from its
#: targets (bench.render a and c, and the ends of bench.scaling's sweeps).
STAGE_CASES = (("torus", 60, 500, 500), ("heart", 60, 500, 500), ("torus", 40, 200, 200),
               ("torus", 20, 500, 500), ("torus", 60, 1000, 1000), ("torus", 60, 1920, 1080))


def _cpu_ms(fn, repeats: int) -> float:
    """Least CPU time of the calling thread over ``repeats`` calls (after one warm-up), in ms.

    The least, not the median: on a shared machine a thread's CPU time is inflated by whatever
    shares its core (cache, the SMT sibling), never deflated, so the least is the stablest figure.
    """
    fn()
    best = float("inf")
    for _ in range(repeats):
        t0 = time.thread_time()
        fn()
        best = min(best, time.thread_time() - t0)
    return best * 1e3


def stage_profile(surface: str, grid: int, width: int, height: int, repeats: int = 15) -> dict:
    """Where one render's time goes, stage by stage: one thread's CPU time (``threads=1``), ms.

    Stages are measured as differences of renders that do successively more (``hit_mask`` only:
    rays and march; ``+ normals``; ``rgba``: + shading and the colour conversion), plus the
    per-volume preparation (block min/max and occupancy masks: what a new surface adds to a new
    view), the per-view culling structure (per tile, the depth range and the pixel box of the
    transverse cells' rectangles; ``spans_ms`` is the blocks' per-row spans that ``dsr.render``
    no longer computes, for comparison) and the Python wrapper (a render's CPU time minus its
    kernel's).  ``two_threads_ms`` is the wall time of the default (two-thread) render,
    ``cast_rays`` the rays the covered tiles' pixel boxes let through.
    """
    import dsr
    from dsr import _kernels, rendering

    expr, domain, iso = _surface(surface)
    vol = _voxelise(expr, grid, domain)
    cam = _camera(vol, iso, width, height)
    scene = _plain_scene()

    def view(outputs):
        return lambda: dsr.render(vol, cam, scene, iso=iso, outputs=outputs, threads=1)

    march = _cpu_ms(view(("hit_mask",)), repeats)
    normals = _cpu_ms(view(("normals",)), repeats)
    rgba = _cpu_ms(view(("rgba",)), repeats)
    new_surface = _cpu_ms(lambda: dsr.render(_fresh(vol), cam, scene, iso=iso, outputs=("rgba",), threads=1),
                          repeats)
    values = np.asfortranarray(vol.values)
    minmax = _cpu_ms(lambda: _kernels.block_minmax(values, rendering.BLOCK_SIZE), repeats)
    bmm = _kernels.block_minmax(values, rendering.BLOCK_SIZE)
    masks = _cpu_ms(lambda: _kernels.block_masks(values, rendering.BLOCK_SIZE, *bmm, iso), repeats)
    cand, box = rendering._volume_acceleration(vol, values, iso, rendering.BLOCK_SIZE)
    eye, forward, half_right, half_up = cam.image_plane()
    camv = np.concatenate([eye, forward, half_right, half_up, [1.0 if cam.parallel_projection else 0.0]])
    spans_ms = _cpu_ms(lambda: rendering._row_spans(vol, cand, box, camv, height, width), repeats)
    tiles_ms = _cpu_ms(lambda: rendering._start_depths(vol, cand, box, camv, height, width), repeats)
    # Rays cast: pixels of a tile some transverse cell covers, inside that tile's pixel box.
    tiles = rendering._start_depths(vol, cand, box, camv, height, width)
    rows, cols = np.indices((height, width))
    tt = tiles[rows >> _kernels.TILE_SHIFT, cols >> _kernels.TILE_SHIFT]
    cast_rays = int(((tt[..., 0] <= tt[..., 1]) & (tt[..., 2] <= cols) & (cols < tt[..., 3])
                     & (tt[..., 4] <= rows) & (rows < tt[..., 5])).sum())

    # The wrapper: a render's CPU time minus its kernel's, the kernel timed from inside – the
    # image kernel that runs (the march's render_image or object order's splat_image), and
    # object order's binning (splat_cells, serial) on its own.
    from dsr import _splat_kernels

    kernel = {"image": 0.0, "binning": 0.0}
    args = {}
    reals = {"render_image": (_kernels, _kernels.render_image),
             "splat_image": (_splat_kernels, _splat_kernels.splat_image),
             "splat_cells": (_splat_kernels, _splat_kernels.splat_cells)}

    def timer(name, fn):
        def timed(*a):
            t0 = time.thread_time()
            out = fn(*a)
            kernel["binning" if name == "splat_cells" else "image"] += time.thread_time() - t0
            if name != "splat_cells":
                args["kernel"] = (fn, a)
            return out
        return timed

    wrapper = binning = float("inf")
    for name, (mod, fn) in reals.items():
        setattr(mod, name, timer(name, fn))
    try:
        for threads in (1, 2):
            for _ in range(repeats):
                kernel["image"] = kernel["binning"] = 0.0
                t0 = time.thread_time()
                dsr.render(vol, cam, scene, iso=iso, outputs=("rgba",), threads=threads)
                if threads == 1:
                    wrapper = min(wrapper, time.thread_time() - t0 - kernel["image"] - kernel["binning"])
                    binning = min(binning, kernel["binning"])
            if threads == 1:
                args["one"] = args["kernel"]
    finally:
        for name, (mod, fn) in reals.items():
            setattr(mod, name, fn)
    # The two threads' shares: the two-thread render's kernel, its rows split as the parallel
    # loop splits them (thread p the p-th contiguous half, the first the longer), each run on
    # one thread – so that their CPU times show the load imbalance whatever the machine's load.
    fn, a = args["kernel"]  # (…, work, out): work[0] the rows in the parallel loop's order
    order = a[-2][0]
    half = (order.shape[0] + 1) // 2

    def share(sel):
        work = (order[sel].copy(), *a[-2][1:])
        return lambda: fn(*a[:-2], work, (*a[-1][:4], np.zeros_like(a[-1][4])))

    import numba

    previous = numba.get_num_threads()
    numba.set_num_threads(1)
    try:
        shares = _ab_cpu([share(slice(0, half)), share(slice(half, None))], repeats)
    finally:
        numba.set_num_threads(previous)
    serial = wrapper + binning
    ideal_two = serial + max(shares)
    counters = dsr.render(vol, cam, scene, iso=iso, outputs=("rgba",), threads=1).counters
    two = _median_time(lambda: dsr.render(vol, cam, scene, iso=iso, outputs=("rgba",)), repeats)
    one = _median_time(lambda: dsr.render(vol, cam, scene, iso=iso, outputs=("rgba",), threads=1), repeats)
    return {"case": f"{surface} {grid}³ → {width}×{height}", "prep_ms": minmax + masks, "minmax_ms": minmax,
            "masks_ms": masks, "spans_ms": spans_ms, "tiles_ms": tiles_ms, "march_ms": march,
            "normals_ms": normals - march, "shading_ms": rgba - normals, "wrapper_ms": wrapper * 1e3,
            "binning_ms": binning * 1e3, "object_order": counters["object_order"],
            "shares_ms": [t * 1e3 for t in shares], "imbalance": max(shares) / (sum(shares) / 2),
            "efficiency_cpu": rgba / (2 * ideal_two * 1e3), "one_thread_wall_ms": one * 1e3,
            "efficiency_wall": one / (2 * two),
            "view_ms": rgba, "surface_ms": new_surface, "two_threads_ms": two * 1e3,
            "pixels": width * height, "cast_rays": cast_rays, "cells": counters["cells_visited"],
            "transverse": counters["transverse_cells"], "hits": counters["hits"],
            "blocks": counters["blocks_skipped"]}


def case_stages(repeats: int) -> list[Row]:
    rows = []
    for surface, grid, width, height in STAGE_CASES:
        p = stage_profile(surface, grid, width, height, repeats)
        path = "object order" if p["object_order"] else "march"
        note = (f"{path}; CPU 1 thread: march {p['march_ms']:.2f} (incl. wrapper {p['wrapper_ms']:.2f}, "
                f"binning {p['binning_ms']:.2f}, tiles {p['tiles_ms']:.2f}; blocks' spans, not used: "
                f"{p['spans_ms']:.2f}) + normals {p['normals_ms']:.2f} + shading "
                f"{p['shading_ms']:.2f} = view {p['view_ms']:.2f}; + prep {p['prep_ms']:.2f} "
                f"(min/max {p['minmax_ms']:.2f}, masks {p['masks_ms']:.2f}) → surface {p['surface_ms']:.2f} ms; "
                f"{p['cast_rays']} of {p['pixels']} rays cast, {p['cells']} cells, {p['transverse']} transverse, "
                f"{p['blocks']} empty blocks, {p['hits']} hits; two threads: shares "
                f"{p['shares_ms'][0]:.2f} / {p['shares_ms'][1]:.2f} ms CPU (imbalance {p['imbalance']:.3f}), "
                f"serial {p['wrapper_ms'] + p['binning_ms']:.2f} ms, parallel efficiency "
                f"{p['efficiency_cpu']:.2f} from CPU times, {p['efficiency_wall']:.2f} measured (wall 1 thread "
                f"{p['one_thread_wall_ms']:.2f} ms)")
        rows.append(Row("stages", f"{p['case']} new view, 2 threads (wall)", p["two_threads_ms"] / 1e3, note=note))
    return rows


#: The A/B cases of object order against the march: ``bench.render``'s (a), (b) and the
#: generation's render size, and the points of ``bench.scaling``'s sweeps.
SPLAT_CASES = (("torus", 60, 500, 500), ("heart", 60, 500, 500), ("torus", 256, 500, 500),
               ("torus", 20, 500, 500), ("torus", 40, 500, 500), ("torus", 120, 500, 500),
               ("torus", 60, 1000, 1000), ("torus", 60, 1920, 1080), ("torus", 40, 200, 200))


def _ab_cpu(fns, repeats: int) -> list[float]:
    """Median CPU time of the calling thread (s) of each function, called in alternation."""
    for fn in fns:
        fn()
    times: list[list[float]] = [[] for _ in fns]
    for _ in range(repeats):
        for k, fn in enumerate(fns):
            t0 = time.thread_time()
            fn()
            times[k].append(time.thread_time() - t0)
    return [statistics.median(t) for t in times]


def case_splat(repeats: int, n: int = 100) -> list[Row]:
    """Object-order DSR (``dsr/_splat_kernels.py``) against the march, A/B in one process.

    One thread (``threads=1``), one thread's CPU time, the two paths alternated call by call,
    medians; ``dsr.rendering.OBJECT_ORDER`` switches the path ("never": the march, "always":
    object order).  In the table the "DSR" column is object order, the "VTK" column the march
    and the ratio object order / march.  The note says whether the two drew the same bytes.
    """
    import hashlib

    import numba

    import dsr
    from dsr import rendering

    numba.set_num_threads(1)
    rows = []
    scene = _plain_scene()
    saved = rendering.OBJECT_ORDER

    def render(mode, vol, cam, iso):
        rendering.OBJECT_ORDER = mode
        return dsr.render(vol, cam, scene, iso=iso, outputs=("rgba",), threads=1)

    try:
        for surface, grid, w, h in SPLAT_CASES:
            expr, domain, iso = _surface(surface)
            vol = _voxelise(expr, grid, domain)
            cam, cam2 = _camera(vol, iso, w, h), _other_view(vol, iso, w, h)
            digests = {m: hashlib.md5(render(m, vol, cam, iso).rgba.tobytes()).hexdigest()
                       for m in ("never", "always")}
            same = "same bytes" if digests["never"] == digests["always"] else "BYTES DIFFER"
            res = render("always", vol, cam, iso)
            tag = f"{surface} {grid}³ → {w}×{h}"
            view_m, view_s = _alternating([cam2, cam]), _alternating([cam2, cam])
            t_march, t_splat = _ab_cpu([lambda: render("never", vol, view_m(), iso),
                                        lambda: render("always", vol, view_s(), iso)], repeats)
            rows.append(Row("splat", f"{tag} new view, object order vs march", t_splat, t_march,
                            note=f"{same}; object_order={res.counters['object_order']}, "
                                 f"{res.counters['cells_visited']} (cell, pixel) pairs, "
                                 f"{res.counters['transverse_cells']} span tests, {res.counters['hits']} hits"))
            t_march, t_splat = _ab_cpu([lambda: render("never", _fresh(vol), cam, iso),
                                        lambda: render("always", _fresh(vol), cam, iso)], repeats)
            rows.append(Row("splat", f"{tag} new surface, object order vs march", t_splat, t_march, note=same))
        surfaces = generation(n)
        vols = [_voxelise(e, 40, d) for e, d in surfaces]
        cams = [_camera(v, 0.0, 200, 200) for v in vols]
        sums = {"never": [], "always": []}
        differ = 0
        for _ in range(max(1, repeats // 5)):
            tot = {"never": 0.0, "always": 0.0}
            for v, c in zip(vols, cams):
                out = {}
                for mode in ("never", "always"):
                    fresh = _fresh(v)
                    t0 = time.thread_time()
                    out[mode] = render(mode, fresh, c, 0.0)
                    tot[mode] += time.thread_time() - t0
                differ += out["never"].rgba.tobytes() != out["always"].rgba.tobytes()
            for mode in tot:
                sums[mode].append(tot[mode])
        rows.append(Row("splat", f"generation of {n}, 40³ → 200², new surfaces, object order vs march",
                        statistics.median(sums["always"]), statistics.median(sums["never"]),
                        note=f"{differ} images differ"))
    finally:
        rendering.OBJECT_ORDER = saved
    return rows


_COLD_SCRIPT = """
import time, sys
t0 = time.perf_counter()
import numpy as np, dsr
t1 = time.perf_counter()
v = dsr.voxelise(lambda x, y, z: x*x + y*y + z*z - 100.0, 20)
cam = dsr.Camera.fit(v.bounds, 32, 32)
r = dsr.render(v, cam, dsr.Scene(lights=(dsr.Light.headlight(),)), iso=0.0)
t2 = time.perf_counter()
print(t1 - t0, t2 - t1)
"""


def _python(code: str, env=None) -> str:
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, cwd=ROOT,
                         check=True)
    return out.stdout.strip().splitlines()[-1]


def case_cold() -> list[Row]:
    rows = []
    for _attempt in range(3):
        with tempfile.TemporaryDirectory() as cache:
            env = dict(os.environ, NUMBA_CACHE_DIR=cache)
            imp_cold, first_cold = map(float, _python(_COLD_SCRIPT, env).split())
            imp_warm, first_warm = map(float, _python(_COLD_SCRIPT, env).split())
        # A warm start as slow as the cold one means the kernels' source changed in between
        # (numba keys its cache on the file's timestamp): measure again.
        if first_warm < 0.5 * first_cold:
            break
    rows.append(Row("cold", "first render, empty numba cache (compile)", first_cold,
                    note=f"import dsr {imp_cold:.2f} s"))
    rows.append(Row("cold", "first render, warm numba cache (load)", first_warm,
                    note=f"compile ≈ {first_cold - first_warm:.2f} s"))

    with tempfile.TemporaryDirectory() as tmp:
        eq = os.path.join(tmp, "one.txt")
        with open(eq, "w") as f:
            f.write(textwrap.dedent("""\
                60 60 60
                1 1
                3
                12
                5
                4
                xx*yy*+zz*+a1a1*a2a2*+-xx*yy*+zz*+a1a1*a2a2*+-*a3a1*a1*a2a2*zz*-*-
                """))
        out = os.path.join(tmp, "one.png")
        exe = os.path.join(os.path.dirname(sys.executable), "workbench")
        cmd = [exe] if os.path.exists(exe) else [sys.executable, "-m", "workbench.cli"]
        cmd = cmd + ["render", eq, "-o", out, "--size", "500", "-q"]
        env = {k: v for k, v in os.environ.items() if k != "WORKBENCH_SCHEDULER"}
        subprocess.run(cmd, check=True, env=env)  # warms numba's cache
        times = []
        for _ in range(3):
            os.unlink(out)
            t0 = time.perf_counter()
            subprocess.run(cmd, check=True, env=env)
            assert os.path.exists(out)
            times.append(time.perf_counter() - t0)
        t = statistics.median(times)
    rows.append(Row("cold", "`workbench render` 1 equation 60³ → 500², warm cache, launch to PNG", t,
                    target="≤ 1.5 s", met=t <= 1.5))
    return rows


_MEMORY_SCRIPT = """
import resource, tracemalloc, numpy as np, dsr
def rss(): return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024   # peak so far, bytes
def now():  # resident now, bytes (Linux); the baseline must not include earlier transient peaks
    try:
        return int(open("/proc/self/statm").read().split()[1]) * resource.getpagesize()
    except OSError:
        return rss()
small = dsr.voxelise(lambda x, y, z: x*x + y*y + z*z - 100.0, 16)
cam = dsr.Camera.fit(small.bounds, 500, 500)
dsr.render(small, cam, dsr.Scene(lights=(dsr.Light.headlight(),)), iso=0.0)  # load kernels first
import gc; gc.collect()
base = now()
vol = dsr.voxelise(lambda x, y, z: (np.sqrt(x*x + y*y) - 12.0)**2 + z*z - 25.0, 512)
after_vox = rss()
tracemalloc.start()
cam = dsr.Camera.fit(dsr.transverse_bounds(vol, 0.0), 500, 500)
fit_peak = tracemalloc.get_traced_memory()[1]
tracemalloc.reset_peak()
r = dsr.render(vol, cam, dsr.Scene(lights=(dsr.Light.headlight(),)), iso=0.0)
render_peak = tracemalloc.get_traced_memory()[1]
tracemalloc.stop()
after_all = rss()
print(vol.values.nbytes, base, after_vox, after_all, fit_peak, render_peak, int(r.hit_mask.sum()))
"""


def case_memory() -> list[Row]:
    nbytes, base, vox, end, fit_peak, render_peak, hits = map(int, _python(_MEMORY_SCRIPT).split())
    peak = (end - base) / nbytes
    mib = 2**20
    return [
        Row("memory", "512³ float32: voxelise, peak RSS over baseline / volume bytes", None,
            note=f"{(vox - base) / nbytes:.2f}×"),
        Row("memory", "512³ float32: extra allocations of the camera fit (transverse_bounds)", None,
            note=f"{fit_peak / nbytes:.2f}× ({fit_peak / mib:.0f} MiB, tracemalloc)"),
        Row("memory", "512³ float32: extra allocations of dsr.render", None,
            note=f"{render_peak / nbytes:.2f}× ({render_peak / mib:.0f} MiB, tracemalloc)"),
        Row("memory", "512³ float32: voxelise + fit + render, peak RSS over baseline / volume bytes", None,
            target="≤ 2.5×", met=peak <= 2.5,
            note=f"{peak:.2f}× ({(end - base) / mib:.0f} MiB for {nbytes / mib:.0f} MiB; {hits} hits)"),
    ]


def _row(case, what, t_dsr, t_vtk, limit) -> Row:
    ratio = t_dsr / t_vtk
    return Row(case, what, t_dsr, t_vtk, target=f"≤ {limit:g}× VTK", met=ratio <= limit)


CASES = {
    "a": lambda q: case_a(3 if q else 7),
    "b": lambda q: case_b(2 if q else 5),
    "c": lambda q: case_c(1 if q else 3, 30 if q else 100),
    "effects": lambda q: case_effects(3 if q else 7),
    "stages": lambda q: case_stages(5 if q else 15),
    "cold": lambda q: case_cold(),
    "memory": lambda q: case_memory(),
    "splat": lambda q: case_splat(5 if q else 15, 30 if q else 100),
}


def format_table(rows: list[Row]) -> str:
    head = f"{'case':<8} {'what':<72} {'DSR':>9} {'VTK':>9} {'ratio':>7}  {'target':<12} {'met':<4} note"
    lines = [head, "-" * len(head)]
    for r in rows:
        dsr_s = f"{r.dsr * 1e3:7.1f}ms" if r.dsr is not None else ""
        vtk_s = f"{r.vtk * 1e3:7.1f}ms" if r.vtk is not None else ""
        ratio = f"{r.ratio:6.2f}×" if r.ratio is not None else ""
        met = "" if r.met is None else ("yes" if r.met else "NO")
        lines.append(f"{r.case:<8} {r.what:<72} {dsr_s:>9} {vtk_s:>9} {ratio:>7}  {r.target:<12} {met:<4} {r.note}")
    return "\n".join(lines)


def run(only=None, quick: bool = False, echo=print) -> list[Row]:
    """Run the cases (all, or the names in ``only``) and return the rows."""
    rows: list[Row] = []
    for name, fn in CASES.items():
        if only and name not in only:
            continue
        t0 = time.perf_counter()
        new = fn(quick)
        rows.extend(new)
        if echo:
            echo(format_table(new).split("\n", 2)[-1] + f"   [{time.perf_counter() - t0:.0f} s]", flush=True)
    return rows


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m bench.render", description=__doc__.split("\n\n")[0])
    p.add_argument("--quick", action="store_true", help="fewer repeats and a 30-surface generation")
    p.add_argument("--only", default="", help=f"comma-separated cases: {','.join(CASES)}")
    args = p.parse_args(argv)
    only = [s.strip() for s in args.only.split(",") if s.strip()] or None
    import platform

    import numba

    print(f"# bench.render  {time.strftime('%Y-%m-%d %H:%M:%S')}  python {platform.python_version()}  "
          f"numba {numba.__version__} ({numba.config.NUMBA_NUM_THREADS} threads)  cpus {os.cpu_count()}  "
          f"load {os.getloadavg()[0]:.2f}")
    rows = run(only, args.quick)
    print()
    print(format_table(rows))
    load = os.getloadavg()[0]
    print(f"# load average at the end: {load:.2f}" + (
        "  (other work was running: timings are inflated, ratios less so)" if load > 1.0 else ""))
    return 0


if __name__ == "__main__":
    sys.exit(main())
