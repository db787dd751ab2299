"""Frame time of the ``evolve`` grid while the mouse drags, and on release.

Run on demand (not in CI)::

    python -m bench.evolve_drag                 # 20 surfaces at 40³, 1000×800 window (200² tiles)
    python -m bench.evolve_drag --population 100 --frames 20

What is timed is what a user waits for between two mouse events of a drag: one mouse move
through the window's interactor – the camera turns, every subplot's camera follows, every DSR
image is re-rendered at reduced resolution (:meth:`EvolveApp.preview_dsr`, the scale adapting
to a 50 ms budget) and the window is drawn – then, on release, every image at full resolution.
The same drag in the mesh view (``t``: VTK flying-edges meshes, what the grid showed while
dragging before) is measured in the same run.  Medians over the frames; the first frames
(compilation, cache loads) are dropped.  Target: ≥ 20 frames/s while dragging.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time

__all__ = ["measure", "main"]

TARGET_DRAG_FPS = 20.0


def _drag(app, frames: int, warmup: int = 3) -> tuple[list[float], float]:
    """Frame times (s) of ``frames`` mouse moves of one drag, and the release's time."""
    inter = app.plotter.iren.interactor
    inter.Enable()
    x, y = app.centre_of(0)
    inter.SetEventInformation(x, y, 0, 0, "\0", 0, None)
    inter.MouseMoveEvent()
    inter.LeftButtonPressEvent()
    times = []
    for k in range(1, frames + warmup + 1):
        inter.SetEventInformation(x + 6 * k, y + 2 * k, 0, 0, "\0", 0, None)
        start = time.perf_counter()
        inter.MouseMoveEvent()
        app.plotter.render_window.WaitForCompletion()
        times.append(time.perf_counter() - start)
    start = time.perf_counter()
    inter.LeftButtonReleaseEvent()
    app.plotter.render_window.WaitForCompletion()
    return times[warmup:], time.perf_counter() - start


def measure(population: int = 20, grid: int = 40, tile: int = 200, frames: int = 30) -> dict:
    """Median drag frame (DSR previews, and meshes), release time, preview scale; seconds."""
    import pyvista as pv

    from workbench.evolve.gui import EvolveApp
    from workbench.evolve.selection import grid_shape
    from workbench.evolve.session import Session, SessionParams

    pv.OFF_SCREEN = True
    rows, cols = grid_shape(population)
    session = Session.from_library(params=SessionParams(population=population, grid=grid, tile=tile), seed=1)
    app = EvolveApp(session, window_size=(cols * tile, rows * tile), off_screen=True, progress=False)
    try:
        _drag(app, 3)  # compile and warm every path once
        dsr_frames, release = _drag(app, frames)
        previews = app.preview_seconds[-frames:]
        scale = app._preview_scale  # noqa: SLF001 - what the adaptation settled on
        app.toggle_view()
        mesh_frames, _ = _drag(app, frames)
    finally:
        app.close()
    return {"drag_dsr": statistics.median(dsr_frames), "preview_dsr_only": statistics.median(previews),
            "release": release, "drag_mesh": statistics.median(mesh_frames), "scale": scale,
            "tiles": population, "tile": tile, "grid": grid}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m bench.evolve_drag", description=__doc__.split("\n\n")[0])
    parser.add_argument("--population", type=int, default=20)
    parser.add_argument("--grid", type=int, default=40)
    parser.add_argument("--tile", type=int, default=200)
    parser.add_argument("--frames", type=int, default=30)
    args = parser.parse_args(argv)
    r = measure(args.population, args.grid, args.tile, args.frames)
    fps = 1.0 / r["drag_dsr"]
    print(f"evolve grid, {r['tiles']} surfaces at {r['grid']}³, {r['tile']}² tiles (median of {args.frames} frames)")
    print(f"  drag, DSR previews at 1/{r['scale']}: {1000 * r['drag_dsr']:7.1f} ms/frame = {fps:5.1f} frames/s "
          f"(DSR {1000 * r['preview_dsr_only']:.1f} ms of it)  target >= {TARGET_DRAG_FPS:g}: "
          f"{'met' if fps >= TARGET_DRAG_FPS else 'NOT met'}")
    print(f"  drag, VTK meshes (same run):  {1000 * r['drag_mesh']:7.1f} ms/frame  "
          f"ratio DSR/VTK {r['drag_dsr'] / r['drag_mesh']:.2f}")
    print(f"  release, full resolution:     {1000 * r['release']:7.1f} ms")
    return 0


if __name__ == "__main__":
    sys.exit(main())
