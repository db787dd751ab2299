"""Benchmark: from the breed key to a full grid of DSR tiles (issue 6, part 3).

Run on demand (not in CI)::

    python -m bench.generation            # all cases, 7 repeats each
    python -m bench.generation --quick    # 3 repeats

Cases
-----
gui 4x5     ``workbench evolve`` off-screen, 1000 × 800 window (200 × 200 tiles), 40³ grids: the
            time of the breed key (``n``) – breeding, voxelising and rendering 20 surfaces on both
            cores, textures, the window's redraws (progress and final; the window is shown first so
            that they are real OpenGL renders) and the autosave (the two contact sheets are
            encoded by a background thread, waited for between repeats).  Target ≤ 1 s.
gui 10x10   the same for 100 surfaces in a 1000 × 1000 window (100 × 100 tiles).
headless    breeding + :func:`workbench.render.generation.render_generation` only, 20 and 100 surfaces at
            200 × 200, with 1 and 2 threads (what the threads buy).

Each repeat breeds a new branch from the same ranked parent (so the surfaces differ from repeat
to repeat, as they do for a person) after one warm-up (numba kernels loaded from their cache).
Medians are printed, with min and max.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import time

os.environ.setdefault("PYVISTA_OFF_SCREEN", "true")


def _library_session(population: int, directory=None, seed: int = 1):
    from workbench.evolve.session import Session, SessionParams

    return Session.from_library(seed=seed, params=SessionParams(population=population, grid=40, tile=200),
                                directory=directory)


def _stats(times):
    return statistics.median(times), min(times), max(times)


def bench_gui(population: int, window, repeats: int) -> list[float]:
    import pyvista as pv

    from workbench.evolve.gui import EvolveApp

    pv.OFF_SCREEN = True
    pv.global_theme.multi_samples = 0
    with tempfile.TemporaryDirectory() as tmp:
        session = _library_session(population, tmp)
        app = EvolveApp(session, window_size=window, off_screen=True, progress=False)
        # Until show() has run once PyVista's render() is a no-op off-screen: show, so that
        # every redraw of the window is really drawn (and timed), as on screen.
        app.plotter.show(auto_close=False)
        try:
            times = []
            for k in range(repeats + 1):
                app.session.go_to(0)
                app.show_generation()
                app.clear()
                for i in (0, 3, 7):
                    app.mouse_click(*app.centre_of(i))
                start = time.perf_counter()
                app.key("n")
                elapsed = time.perf_counter() - start
                assert app.session.current_id == k + 1 and len(app.tiles[k + 1]) == population
                if k:  # the first is the warm-up
                    times.append(elapsed)
                app.flush()  # the background contact sheets must not overlap the next repeat
        finally:
            app.close()
    return times


def bench_headless(population: int, size: int, workers: int, repeats: int) -> list[float]:
    from workbench.render.generation import render_generation

    session = _library_session(population)
    session.set_ranking([0, 3, 7])
    times = []
    for k in range(repeats + 1):
        session.go_to(0)
        start = time.perf_counter()
        gen = session.breed()
        tiles = render_generation(gen.individuals, grid=40, size=size, workers=workers, progress=False)
        elapsed = time.perf_counter() - start
        assert len(tiles) == population
        if k:
            times.append(elapsed)
    return times


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m bench.generation", description=__doc__.split("\n")[0])
    parser.add_argument("--quick", action="store_true", help="3 repeats instead of 7")
    args = parser.parse_args(argv)
    repeats = 3 if args.quick else 7
    load = ", ".join(f"{v:.1f}" for v in os.getloadavg())
    print(f"cores: {os.cpu_count()}; load average: {load}; repeats: {repeats} (median [min, max])", flush=True)
    rows = [
        ("gui 4x5: breed key -> full grid, 20 x 200x200 tiles, 40^3", lambda: bench_gui(20, (1000, 800), repeats)),
        ("gui 10x10: breed key -> full grid, 100 x 100x100 tiles, 40^3", lambda: bench_gui(100, (1000, 1000), repeats)),
        ("headless: breed + render 20 x 200x200, 40^3, 2 threads", lambda: bench_headless(20, 200, 2, repeats)),
        ("headless: breed + render 20 x 200x200, 40^3, 1 thread", lambda: bench_headless(20, 200, 1, repeats)),
        ("headless: breed + render 100 x 200x200, 40^3, 2 threads", lambda: bench_headless(100, 200, 2, repeats)),
    ]
    for label, fn in rows:
        median, lo, hi = _stats(fn())
        target = "  (target <= 1 s: " + ("met" if median <= 1.0 else "MISSED") + ")" if label.startswith("gui 4x5") else ""
        print(f"{label:<64} {median:7.3f} s  [{lo:.3f}, {hi:.3f}]{target}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
