"""Measurement: accuracy nearly free – ``method="refine"`` against ``linear`` (issue 15, part 4).

Run on demand (not in CI)::

    python -m bench.refine                      # the library's smooth surfaces, 60³ → 500²
    python -m bench.refine --surfaces torus heart --size 200 --repeats 5

For each smooth surface of ``ga.library``: the 60³ voxelisation, one camera (``dsr.auto_camera``)
at ``size``², the analytic ground truth (``workbench.studies.analytic.render_analytic``, compiled
engine), and ``dsr.render`` with ``method="linear"`` and ``method="refine"`` (program and gradient
from :func:`workbench.render.refine_inputs`), headlight, one sample, all outputs.

Printed per surface: depth error against the truth where both hit, in grid spacings h (median,
mean, 95th percentile, max) for linear and refine, and the share of those pixels within 1e-4 h
(the max – and through it the mean – is set by the few silhouette pixels where the grid's first
crossing is another crossing of the true surface than the truth's first: refine finishes the hit
DSR found, it does not move it to another sheet); the hits refine kept (no sign change of the
true f around DSR's hit) or rejected (poles); and the time of a render (a new view of the volume)
as the median of ``repeats`` alternating linear/refine calls, both as wall time with the default
threads and as CPU time of the calling thread with one kernel thread (``threads=1``,
``time.thread_time``: robust to the load of a shared machine), with the ratio refine / linear.
Targets: depth error ≤ 1e-4 h and time ≤ 1.3× linear.  The last line gives the medians over the
surfaces and the load average.
"""

from __future__ import annotations

import argparse
import os
import statistics
import time

import numpy as np

#: The library's smooth surfaces (Steiner's and Klein's surfaces self-intersect; the
#: hyperboloid is unbounded).
SURFACES = ("sphere", "ellipsoid", "torus", "heart", "goursat", "genus2", "cube_sphere", "chmutov4")


def _errors(result, truth, h: float) -> np.ndarray:
    both = result.hit_mask & truth.hit_mask
    d = np.asarray(result.depth, np.float64)[both]
    dt = np.asarray(truth.depth, np.float64)[both]
    ok = np.isfinite(d) & np.isfinite(dt)
    return np.abs(d - dt)[ok] / h


def measure(name: str, size: int = 500, grid: int = 60, repeats: int = 7) -> dict:
    """The figures of one surface (see the module notes)."""
    import dsr
    from ga.evaluate import compile_expr
    from ga.library import LIBRARY

    from workbench.render import refine_inputs
    from workbench.studies.analytic import render_analytic

    s = LIBRARY[name]
    volume = dsr.voxelise(compile_expr(s.expr), grid, s.domain)
    camera = dsr.auto_camera(volume, s.iso, width=size, height=size)
    truth = render_analytic(s.expr, camera, s.iso, domain=s.domain, outputs=("depth",))
    program, gradient = refine_inputs(s.expr)
    calls = {
        "linear": lambda threads: dsr.render(volume, camera, iso=s.iso, method="linear", threads=threads),
        "refine": lambda threads: dsr.render(volume, camera, iso=s.iso, method="refine", program=program,
                                             gradient=gradient, threads=threads),
    }
    results = {k: fn(None) for k, fn in calls.items()}  # warm-up: numba cache load
    wall = {k: [] for k in calls}
    cpu = {k: [] for k in calls}
    for _ in range(repeats):
        for k, fn in calls.items():  # alternate A and B
            t0 = time.perf_counter()
            fn(None)
            wall[k].append(time.perf_counter() - t0)
            c0 = time.thread_time()
            fn(1)
            cpu[k].append(time.thread_time() - c0)
    h = volume.min_spacing
    out = {"name": name, "hits": int(results["refine"].counters["hits"]),
           "kept": results["refine"].counters["refine_kept"],
           "rejected": results["refine"].counters["refine_rejected"]}
    for k, res in results.items():
        e = _errors(res, truth, h)
        out.update({f"{k}_within": float(np.mean(e <= 1e-4)),
                    f"{k}_median_h": float(np.median(e)), f"{k}_mean_h": float(np.mean(e)),
                    f"{k}_p95_h": float(np.percentile(e, 95)), f"{k}_max_h": float(np.max(e)),
                    f"{k}_wall_ms": 1e3 * statistics.median(wall[k]), f"{k}_cpu_ms": 1e3 * statistics.median(cpu[k])})
    return out


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m bench.refine", description=__doc__.splitlines()[0])
    parser.add_argument("--surfaces", nargs="+", default=list(SURFACES))
    parser.add_argument("--size", type=int, default=500)
    parser.add_argument("--grid", type=int, default=60)
    parser.add_argument("--repeats", type=int, default=7)
    args = parser.parse_args(argv)
    print(f"{args.grid}³ → {args.size}²; depth error vs analytic truth in h (median / mean / p95 / max); "
          "time: median ms, wall (default threads) and CPU (1 thread)")
    print(f"{'surface':<12} {'hits':>7} {'kept':>5} {'rej':>4} | {'linear error':^31} | {'refine error':^31} | "
          f"{'≤1e-4h lin/ref':>14} | "
          f"{'wall lin/ref':>13} {'ratio':>6} | {'cpu lin/ref':>13} {'ratio':>6}")
    rows = []
    for name in args.surfaces:
        r = measure(name, args.size, args.grid, args.repeats)
        rows.append(r)

        def err(k):
            return " ".join(f"{r[f'{k}_{s}_h']:.1e}" for s in ("median", "mean", "p95", "max"))

        print(f"{name:<12} {r['hits']:>7} {r['kept']:>5} {r['rejected']:>4} | {err('linear')} | {err('refine')} | "
              f"{100 * r['linear_within']:>5.1f}%/{100 * r['refine_within']:>5.1f}% | "
              f"{r['linear_wall_ms']:>6.1f}/{r['refine_wall_ms']:<6.1f} {r['refine_wall_ms'] / r['linear_wall_ms']:>6.2f} | "
              f"{r['linear_cpu_ms']:>6.1f}/{r['refine_cpu_ms']:<6.1f} {r['refine_cpu_ms'] / r['linear_cpu_ms']:>6.2f}",
              flush=True)
    med = statistics.median
    print(f"median over {len(rows)} surfaces: pixels within 1e-4 h {100 * med(r['refine_within'] for r in rows):.1f}% "
          f"(linear {100 * med(r['linear_within'] for r in rows):.1f}%), "
          f"refine mean error {med(r['refine_mean_h'] for r in rows):.1e} h "
          f"(linear {med(r['linear_mean_h'] for r in rows):.1e} h), time ratio wall "
          f"{med(r['refine_wall_ms'] / r['linear_wall_ms'] for r in rows):.2f}, cpu "
          f"{med(r['refine_cpu_ms'] / r['linear_cpu_ms'] for r in rows):.2f}; load average "
          + " ".join(f"{v:.1f}" for v in os.getloadavg()))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
