"""Measurement: exact, voxel-free truth at interactive speed (issue 15, part 3).

Run on demand (not in CI)::

    python -m bench.analytic                       # torus, heart, goursat at 500² and 200²
    python -m bench.analytic --sizes 500 --threads 1 --cpu   # a shared machine: CPU time, one thread
    python -m bench.analytic --sizes 500 --surfaces all --repeats 1 --reference 0   # rays out of budget, library
    python -m bench.analytic --micro                 # per-box / per-point cost: one at a time vs batches

For each surface of ``ga.library`` and image size, one camera (``dsr.auto_camera`` on the 60³
voxelisation) and the renderers, timed in the same loop (A and B alternated, medians):

analytic   ``dsr.render_analytic`` with the exact gradient (``--method analytic``: rays in tile
           order, the tiled search – tile pass over 8×8 / 4×4 / 2×2 pixel groups × depth slabs
           bounded on the interval program (``u⁴ − c·u²`` by its exact range), slope test,
           per-ray search of what is left, bounds and refinement points evaluated in batches –
           then depth, exact normals and shading in one compiled pass)
dsr 60³    ``render_expr(method="linear", grid=60)``: voxelise + pole mask + ``dsr.render``
rays       the same with ``algorithm="rays"`` (the per-ray search the tiled one is tested
           against; fewer repeats: it is slow)

Printed: medians (ms), rays out of budget, whether the two searches hit the same pixels and
the largest difference of their ``t`` relative to the ray's length in the box (the documented ε
is 2·10⁻¹⁰), and the ratios analytic / dsr and rays / analytic.  Targets at 500²: analytic
≤ 100 ms and ≤ 5× dsr-at-60³, 0 rays out of budget.  ``--cpu`` times the CPU of the calling
thread (use with ``--threads 1``: then the kernels run on it), the honest figure on a loaded
machine; by default wall-clock.  The load average is printed with the table.

``--micro`` prints the micro-benchmark behind the batched search (one thread, CPU time, medians
of 15): nanoseconds per box of the interval and slope interpreters and per point of the point
interpreter, one at a time (``dsr._interval_kernels``) against instruction-major batches of
4 / 16 / 64 (``dsr._batch_kernels``), on 4,096 small boxes (2 % of the domain) and points of
torus, heart and Goursat.
"""

from __future__ import annotations

import argparse
import os
import statistics
import time

import numpy as np

SURFACES = ("torus", "heart", "goursat")


def _clock(cpu: bool):
    return time.thread_time if cpu else time.perf_counter


def measure(name: str, size: int, repeats: int = 5, reference_repeats: int = 1, cpu: bool = False) -> dict:
    """The figures of one surface at ``size``² (see the module notes)."""
    import dsr
    from ga.evaluate import compile_expr
    from ga.library import LIBRARY
    from workbench.render import analytic_gradient
    from workbench.studies.analytic import render_expr

    clock = _clock(cpu)
    s = LIBRARY[name]
    tape = dsr.Tape(compile_expr(s.expr).instructions)
    grad = analytic_gradient(s.expr)
    volume = dsr.voxelise(compile_expr(s.expr), 60, s.domain)
    camera = dsr.auto_camera(volume, s.iso, width=size, height=size)

    def analytic(algorithm="tiles"):
        return dsr.render_analytic(tape, camera, iso=s.iso, domain=s.domain, gradient=grad, algorithm=algorithm)

    def voxels():
        return render_expr(s.expr, camera, s.iso, method="linear", domain=s.domain, grid=60)

    fast = analytic()  # warm: numba cache load
    voxels()
    times = {"analytic": [], "dsr": [], "rays": []}
    for i in range(repeats):
        for key, fn in (("analytic", analytic), ("dsr", voxels)):
            c = clock()
            fn()
            times[key].append(clock() - c)
    out = {"name": name, "size": size, "analytic_ms": 1e3 * statistics.median(times["analytic"]),
           "dsr_ms": 1e3 * statistics.median(times["dsr"]), "unresolved": fast.counters["unresolved"],
           "hits": fast.counters["hits"]}
    if reference_repeats > 0:
        for _ in range(reference_repeats):
            c = clock()
            slow = analytic("rays")
            times["rays"].append(clock() - c)
        origins, directions = camera.rays()
        t0, t1 = dsr.analytic.clip_rays(origins.reshape(-1, 3), directions.reshape(-1, 3), dsr.Domain(s.domain))
        # t from depth is float32-rounded: compare the hit masks, and t through the float64 path.
        ta, _ = dsr.analytic.camera_roots(tape, camera, s.iso, domain=s.domain)
        tb, _ = dsr.analytic.camera_roots(tape, camera, s.iso, domain=s.domain, algorithm="rays")
        both = ~np.isnan(ta.reshape(-1)) & ~np.isnan(tb.reshape(-1))
        rel = np.abs(ta.reshape(-1) - tb.reshape(-1))[both] / (t1 - t0)[both]
        out.update(rays_ms=1e3 * statistics.median(times["rays"]), rays_unresolved=slow.counters["unresolved"],
                   same_hits=bool(np.array_equal(fast.hit_mask, slow.hit_mask)),
                   max_rel=float(rel.max(initial=0.0)))
    return out


def micro(repeats: int = 15) -> list[dict]:
    """The ``--micro`` table: ns per box / point, one at a time and in batches (see the module notes)."""
    import numba

    import dsr
    from ga.evaluate import compile_expr
    from ga.library import LIBRARY

    numba.set_num_threads(1)
    rng = np.random.default_rng(0)
    rows = []
    for name in SURFACES:
        s = LIBRARY[name]
        tape = dsr.Tape(compile_expr(s.expr).instructions)
        lo = np.array([a for a, _ in s.domain])
        hi = np.array([b for _, b in s.domain])
        n = 4096
        c = rng.uniform(lo, hi, (n, 3))
        w = rng.uniform(0, 0.02 * (hi - lo), (n, 3))
        boxes = np.empty((n, 6))
        boxes[:, 0::2], boxes[:, 1::2] = c - w, c + w
        dirs = rng.normal(size=(n, 3))
        calls = {"interval": lambda b: dsr.analytic.interval_tape(tape, boxes, batch=b),
                 "slope": lambda b: dsr.analytic.slope_tape(tape, boxes, dirs, batch=b),
                 "point": lambda b: _points(tape, c, b)}
        for kind, fn in calls.items():
            row = {"surface": name, "kind": kind}
            for b in (0, 4, 16, 64):
                fn(b)  # warm (numba cache load)
                times = []
                for _ in range(repeats):
                    t = time.thread_time()
                    fn(b)
                    times.append(time.thread_time() - t)
                row[b] = 1e9 * statistics.median(times) / n
            rows.append(row)
    return rows


def _points(tape, p, batch):
    # One at a time: the point interpreter the search calls per point; batched: point_batch.
    if batch == 0:
        return _bench_points_scalar(tape.codes, tape.args, tape.depth, p)
    return _bench_points_batched(tape.codes, tape.args, tape.depth, p, batch)


def _bench_kernels():
    import numba

    from dsr import _batch_kernels, _interval_kernels

    @numba.njit(cache=False)
    def scalar(codes, args, depth, p):
        stack = np.empty(max(depth, 1))
        out = np.empty(p.shape[0])
        for i in range(p.shape[0]):
            out[i] = _interval_kernels.point_value(codes, args, p[i, 0], p[i, 1], p[i, 2], stack)
        return out

    @numba.njit(cache=False)
    def batched(codes, args, depth, p, b):
        stack = np.empty((max(depth, 1), b))
        xyz = np.empty((3, b))
        out = np.empty(p.shape[0])
        for s in range(0, p.shape[0], b):
            m = min(b, p.shape[0] - s)
            for i in range(m):
                xyz[0, i], xyz[1, i], xyz[2, i] = p[s + i, 0], p[s + i, 1], p[s + i, 2]
            _batch_kernels.point_batch(codes, args, m, xyz[0], xyz[1], xyz[2], stack)
            out[s:s + m] = stack[0, :m]
        return out

    return scalar, batched


def _bench_points_scalar(codes, args, depth, p):
    return _BENCH[0](codes, args, depth, p)


def _bench_points_batched(codes, args, depth, p, b):
    return _BENCH[1](codes, args, depth, p, b)


_BENCH = []


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m bench.analytic", description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[500, 200])
    parser.add_argument("--surfaces", nargs="+", default=list(SURFACES), help="names of ga.library, or 'all'")
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--reference", type=int, default=1, help="repeats of the per-ray search (0 skips it)")
    parser.add_argument("--threads", type=int, default=None, help="numba threads (default: all)")
    parser.add_argument("--cpu", action="store_true", help="CPU time of the calling thread, not wall-clock")
    parser.add_argument("--micro", action="store_true", help="only the micro-benchmark of the batched interpreters")
    args = parser.parse_args(argv)
    if args.micro:
        _BENCH.extend(_bench_kernels())
        load = os.getloadavg()
        print(f"load average {load[0]:.2f} {load[1]:.2f} {load[2]:.2f}; one thread, CPU time, ns per box / point")
        print(f"{'surface':<10} {'kind':<9} {'one at a time':>14} {'batch 4':>8} {'batch 16':>9} {'batch 64':>9} "
              f"{'ratio at 64':>12}")
        for r in micro():
            print(f"{r['surface']:<10} {r['kind']:<9} {r[0]:>14.1f} {r[4]:>8.1f} {r[16]:>9.1f} {r[64]:>9.1f} "
                  f"{r[0] / r[64]:>12.1f}", flush=True)
        return 0
    if args.threads:
        import numba

        numba.set_num_threads(args.threads)
    surfaces = args.surfaces
    if surfaces == ["all"]:
        from ga.library import LIBRARY

        surfaces = sorted(LIBRARY)
    load = os.getloadavg()
    print(f"load average {load[0]:.2f} {load[1]:.2f} {load[2]:.2f}; "
          f"{'CPU time of the calling thread' if args.cpu else 'wall-clock'}; threads {args.threads or 'all'}")
    header = (f"{'surface':<12} {'size':>5} {'analytic ms':>12} {'dsr60 ms':>9} {'rays ms':>9} "
              f"{'out of budget a/r':>18} {'same hits':>9} {'max |dt|/L':>10} {'analytic/dsr':>13} {'rays/analytic':>14}")
    print(header)
    for size in args.sizes:
        for name in surfaces:
            r = measure(name, size, args.repeats, args.reference, args.cpu)
            rays_ms = r.get("rays_ms", float("nan"))
            print(f"{name:<12} {size:>5} {r['analytic_ms']:>12.1f} {r['dsr_ms']:>9.1f} {rays_ms:>9.0f} "
                  f"{r['unresolved']:>9}/{r.get('rays_unresolved', '-'):<8} {str(r.get('same_hits', '-')):>9} "
                  f"{r.get('max_rel', float('nan')):>10.1e} {r['analytic_ms'] / r['dsr_ms']:>13.1f} "
                  f"{rays_ms / r['analytic_ms']:>14.1f}", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
