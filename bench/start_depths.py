"""Measurement: per-pixel ray starts (issue 15, part 1; ``docs/performance.md``).

Run on demand (not in CI)::

    python -m bench.start_depths               # the cases of bench.render's stage profile
    python -m bench.start_depths --rays 500 --repeats 5

Printed per case (torus / heart of :mod:`bench.render`, its camera):

rasterise   one thread's CPU time (median of ``--repeats``) of the start-depth structure at
            8×8 tiles, 2×2 tiles and per pixel (``tile_shift`` 3, 1, 0): from the occupied
            blocks (``start_depths``) and from the transverse cells (``cell_depths``, what the
            renderer uses at 8×8 since issue 15 part 1's fourth attempt)
ideal start cells visited by ``--rays`` cast rays (seeded sample of the pixels the row spans
            let through) marched as today, and again from the entry of the first transverse
            cell along each ray – the most a cell-level start-depth buffer could remove; split
            into the rays that hit and those that miss

The render-time A/B of the tile sizes needs two checkouts (``TILE_SHIFT`` is a compile-time
constant of the image kernel): see the A/B script in ``docs/performance.md``.
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

CASES = (("torus", 60, 500, 500), ("heart", 60, 500, 500), ("torus", 20, 500, 500),
         ("torus", 60, 1000, 1000))


def _first_transverse_entry(cand, shape, o, d):
    """Ray parameter where the index-space ray ``o + t d`` enters its first transverse cell
    (per the occupancy bits of 4³ blocks), or None; cells from the sorted plane crossings."""
    from dsr import _reference

    for ta, _tb, (i, j, k), _a, _b in _reference._segments(shape, o, d, np.inf):
        m = int(cand[i >> 2, j >> 2, k >> 2])
        if (m >> ((i & 3) | ((j & 3) << 2) | ((k & 3) << 4))) & 1:
            return ta
    return None


def measure(surface, grid, width, height, rays, repeats, seed=0):
    from dsr import _kernels, rendering

    from bench.render import _camera, _surface, _voxelise

    expr, domain, iso = _surface(surface)
    vol = _voxelise(expr, grid, domain)
    cam = _camera(vol, iso, width, height)
    values = np.asfortranarray(vol.values)
    cand, box = rendering._volume_acceleration(vol, values, iso, rendering.BLOCK_SIZE)
    eye, fwd, hr, hu = cam.image_plane()
    camv = np.concatenate([eye, fwd, hr, hu, [1.0 if cam.parallel_projection else 0.0]])
    origin = np.asarray(vol.origin, np.float64)
    spacing = np.asarray(vol.spacing, np.float64)
    shift = rendering.BLOCK_SIZE.bit_length() - 1
    raster = {}
    cells_raster = {}
    for tile_shift in (3, 1, 0):
        t = 1 << tile_shift

        def once():
            tiles = np.empty(((height + t - 1) // t, (width + t - 1) // t, 2))
            _kernels.start_depths(cand, shift, box, origin, spacing, camv, height, width, tiles,
                                  tile_shift)

        once()
        times = []
        for _ in range(repeats):
            t0 = time.thread_time()
            once()
            times.append(time.thread_time() - t0)
        raster[tile_shift] = statistics.median(times) * 1e3

        def cells_once():
            tiles = np.empty(((height + t - 1) // t, (width + t - 1) // t, 2))
            _kernels.cell_depths(cand, shift, origin, spacing, camv, height, width, tiles, tile_shift)

        cells_once()
        times = []
        for _ in range(repeats):
            t0 = time.thread_time()
            cells_once()
            times.append(time.thread_time() - t0)
        cells_raster[tile_shift] = statistics.median(times) * 1e3

    spans = rendering._row_spans(vol, cand, box, camv, height, width)
    grid_t = _kernels.grid_tuple(values.shape, cand.shape, shift, box)
    flat = values.ravel(order="F")
    cflat = cand.ravel(order="F")
    rows = np.repeat(np.arange(height), np.maximum(spans[:, 1] - spans[:, 0], 0))
    cols = np.concatenate([np.arange(c0, c1) for c0, c1 in spans if c1 > c0])
    pick = np.random.default_rng(seed).choice(rows.size, min(rays, rows.size), replace=False)
    full_hit = full_miss = ideal = hits = 0
    for p in pick:
        r, c = rows[p], cols[p]
        uu = (c + 0.5) * 2.0 / width - 1.0
        vv = 1.0 - (r + 0.5) * 2.0 / height
        if cam.parallel_projection:
            o = (eye + uu * hr + vv * hu - origin) / spacing
            d = fwd / spacing
        else:
            o = (eye - origin) / spacing
            d = (fwd + uu * hr + vv * hu) / spacing
        t, _i, _j, _k, cells, _tr, _bl = _kernels.cast(flat, cflat, grid_t, *o, *d, 0.0, np.inf,
                                                       iso, False)
        if not t < np.inf:
            full_miss += cells
            continue
        hits += 1
        full_hit += cells
        ta = _first_transverse_entry(cand, values.shape, o, d)
        _t, _i, _j, _k, cells2, _tr, _bl = _kernels.cast(flat, cflat, grid_t, *o, *d, ta, np.inf,
                                                         iso, False)
        ideal += cells2
    return {"case": f"{surface} {grid}³ → {width}×{height}", "raster_ms": raster,
            "cells_raster_ms": cells_raster,
            "rays": len(pick), "hits": hits, "cells": full_hit + full_miss,
            "cells_hit": full_hit, "cells_miss": full_miss, "ideal": ideal}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m bench.start_depths", description=__doc__.splitlines()[0])
    ap.add_argument("--rays", type=int, default=1500, help="sampled cast rays per case")
    ap.add_argument("--repeats", type=int, default=15, help="timed calls of the rasteriser")
    args = ap.parse_args(argv)
    import os

    import numba

    numba.set_num_threads(1)
    print(f"# bench.start_depths  load {os.getloadavg()[0]:.2f}")
    for case in CASES:
        m = measure(*case, rays=args.rays, repeats=args.repeats)
        rs = m["raster_ms"]
        rc = m["cells_raster_ms"]
        print(f"{m['case']}: rasterise blocks 8×8 {rs[3]:.3f} ms, 2×2 {rs[1]:.3f} ms, "
              f"per pixel {rs[0]:.3f} ms; "
              f"transverse cells 8×8 {rc[3]:.3f} ms, 2×2 {rc[1]:.3f} ms, per pixel {rc[0]:.3f} ms; "
              f"{m['rays']} rays ({m['hits']} hit): cells {m['cells']} → {m['ideal']} from the first "
              f"transverse cell ({100 * (1 - m['ideal'] / max(m['cells'], 1)):.0f} % fewer; hits "
              f"{m['cells_hit']} → {m['ideal']}, misses {m['cells_miss']})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
