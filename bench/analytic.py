"""Measurement: exact, voxel-free truth at interactive speed (issue 15, part 3).

Run on demand (not in CI)::

    python -m bench.analytic                       # torus, heart, goursat at 500² and 200²
    python -m bench.analytic --sizes 500 --threads 1 --cpu   # a shared machine: CPU time, one thread
    python -m bench.analytic --sizes 500 --surfaces all --repeats 1 --reference 0   # rays out of budget, library

For each surface of ``ga.library`` and image size, one camera (``dsr.auto_camera`` on the 60³
voxelisation) and the renderers, timed in the same loop (A and B alternated, medians):

analytic   ``dsr.render_analytic`` with the exact gradient (``--method analytic``: the tiled
           search – tile pass over 8×8 / 4×4 / 2×2 pixel groups × depth slabs, slope test,
           per-ray search of what is left – normals, shading)
dsr 60³    ``render_expr(method="linear", grid=60)``: voxelise + pole mask + ``dsr.render``
rays       the same with ``algorithm="rays"`` (the per-ray search the tiled one is tested
           against; fewer repeats: it is slow)

Printed: medians (ms), rays out of budget, whether the two searches hit the same pixels and
the largest difference of their ``t`` relative to the ray's length in the box (the documented ε
is 2·10⁻¹⁰), and the ratios analytic / dsr and rays / analytic.  Targets at 500²: analytic
≤ 100 ms and ≤ 5× dsr-at-60³, 0 rays out of budget.  ``--cpu`` times the CPU of the calling
thread (use with ``--threads 1``: then the kernels run on it), the honest figure on a loaded
machine; by default wall-clock.  The load average is printed with the table.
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


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m bench.analytic", description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[500, 200])
    parser.add_argument("--surfaces", nargs="+", default=list(SURFACES), help="names of ga.library, or 'all'")
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--reference", type=int, default=1, help="repeats of the per-ray search (0 skips it)")
    parser.add_argument("--threads", type=int, default=None, help="numba threads (default: all)")
    parser.add_argument("--cpu", action="store_true", help="CPU time of the calling thread, not wall-clock")
    args = parser.parse_args(argv)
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
