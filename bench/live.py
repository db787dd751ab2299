"""Frame time of the live DSR view (``workbench.vtk.add_dsr``, the inspector's DSR view).

Run on demand (not in CI)::

    python -m bench.live              # 800×800, the torus at 60³ and at 256³
    python -m bench.live --quick      # fewer frames (a smoke run)
    python -m bench.live --size 400 --frames 40

What is timed is what a user waits for between two mouse events: the camera turns by 3° and
one frame is drawn (``vtkRenderWindow.Render`` then ``WaitForCompletion``) – the DSR render
for the new camera, the texture upload and VTK's drawing of the quad with its depth – in an
off-screen 800×800 window.

* **drag**: while the mouse is down (``DsrView.interacting``) DSR renders at a reduced
  resolution – at most half the window's (400×400 for 800²), lowered frame by frame so that a
  whole frame fits 1/20 s (``interactive_fps``) – and the picture is stretched over the window;
* **release**: the full-resolution frame (800×800);
* **VTK mesh**: the same camera path drawing VTK's flying-edges contour of the same volume
  (normals, smooth shading) in the same kind of window, measured in the same run – what
  ``workbench inspect`` showed before DSR was the live view.

Target: ≥ 20 frames/s while dragging on this machine (2 cores, software OpenGL via EGL/Mesa).
Medians over the frames; the first frames (numba compile or cache load, shader compile) are
dropped.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time

import numpy as np

__all__ = ["measure", "main"]

TARGET_DRAG_FPS = 20.0


def _plotter(size: int):
    import pyvista as pv

    pv.OFF_SCREEN = True
    pv.global_theme.multi_samples = 0
    pl = pv.Plotter(off_screen=True, window_size=(size, size))
    pl.disable_anti_aliasing()
    return pl


def _frames(pl, frames: int, warmup: int = 2, view=None) -> list[float]:
    """Frame times (s) of ``frames`` camera moves; with ``view``, its DSR times are appended to
    ``view.bench_dsr``."""
    ren_win = pl.ren_win
    cam = pl.renderer.GetActiveCamera()
    times = []
    for i in range(frames + warmup):
        cam.Azimuth(3.0)
        cam.Elevation(0.5)
        cam.OrthogonalizeViewUp()
        pl.renderer.ResetCameraClippingRange()  # as the interactor style does on each move
        started = time.perf_counter()
        ren_win.Render()
        ren_win.WaitForCompletion()
        if i >= warmup:
            times.append(time.perf_counter() - started)
            if view is not None:
                view.bench_dsr.append(view.last_render_seconds)
    return times


def measure(volume, iso: float, *, size: int = 800, frames: int = 30, scale: float = 0.5) -> dict:
    """Median frame times in seconds: ``drag``, ``release``, ``vtk_mesh`` (and DSR's share)."""
    import dsr

    from workbench.vtk import add_dsr
    from workbench.vtk.bridge import apply_camera
    from workbench.vtk.renderers import contour_mesh

    start = dsr.auto_camera(volume, iso, width=size, height=size)
    pl = _plotter(size)
    view = add_dsr(pl, volume, iso=iso, interactive_scale=scale)
    apply_camera(start, pl, bounds=volume.bounds)
    pl.show(auto_close=False)
    view.interacting = True
    view.bench_dsr = []
    drag = _frames(pl, frames, view=view)
    drag_dsr = statistics.median(view.bench_dsr)
    drag_shape = view.result.rgba.shape[:2]
    view.interacting = False
    view.bench_dsr = []
    release = _frames(pl, max(5, frames // 3), view=view)
    release_dsr = statistics.median(view.bench_dsr)
    pl.close()

    mesh = contour_mesh(volume, iso)
    ref = _plotter(size)
    ref.add_mesh(mesh, color="tan", smooth_shading=True)
    apply_camera(start, ref, bounds=volume.bounds)
    ref.show(auto_close=False)
    vtk_mesh = _frames(ref, max(5, frames // 3))
    ref.close()
    return {
        "drag": statistics.median(drag), "release": statistics.median(release),
        "vtk_mesh": statistics.median(vtk_mesh), "drag_dsr": drag_dsr, "release_dsr": release_dsr,
        "drag_shape": drag_shape, "triangles": int(mesh.n_cells),
    }


def _torus(grid: int):
    import dsr
    from ga import compile_expr, library

    torus = library.get("torus")
    return dsr.voxelise(compile_expr(torus.expr), grid, torus.domain or dsr.DEFAULT_DOMAIN), torus.iso


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m bench.live", description=__doc__.split("\n")[0])
    parser.add_argument("--size", type=int, default=800, help="window edge in pixels (default 800)")
    parser.add_argument("--frames", type=int, default=30, help="frames per drag measurement (default 30)")
    parser.add_argument("--quick", action="store_true", help="8 frames, grids 40³ and 96³")
    args = parser.parse_args(argv)
    frames = 8 if args.quick else args.frames
    grids = (40, 96) if args.quick else (60, 256)
    import os

    print(f"live DSR frame times, {args.size}×{args.size} off-screen, median of {frames} frames "
          f"(drag: DSR at adaptive reduced resolution); target ≥ {TARGET_DRAG_FPS:g} frames/s "
          f"while dragging; load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")
    print(f"{'case':<14}{'mode':<10}{'frame ms':>10}{'frames/s':>10}{'DSR ms':>9}"
          f"{'VTK mesh ms':>13}{'× VTK':>8}  verdict")
    ok = True
    for grid in grids:
        volume, iso = _torus(grid)
        m = measure(volume, iso, size=args.size, frames=frames)
        label = f"torus {grid}³"
        for mode, dsr_key in (("drag", "drag_dsr"), ("release", "release_dsr")):
            t = m[mode]
            verdict = ""
            if mode == "drag":
                passed = 1.0 / t >= TARGET_DRAG_FPS
                ok &= passed
                verdict = "ok" if passed else "BELOW TARGET"
            print(f"{label:<14}{mode:<10}{t * 1e3:>10.1f}{1.0 / t:>10.1f}{m[dsr_key] * 1e3:>9.1f}"
                  f"{m['vtk_mesh'] * 1e3:>13.1f}{t / m['vtk_mesh']:>8.2f}  {verdict}")
        print(f"{'':<14}(VTK mesh: {m['triangles']} triangles; drag ends at DSR "
              f"{m['drag_shape'][1]}×{m['drag_shape'][0]}; DSR ms = dsr.render + depth packing "
              "+ texture load, the rest of a frame is VTK drawing)")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
