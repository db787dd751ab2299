"""Measurement: exact, voxel-free truth at interactive speed (issue 15, part 3).

Run on demand (not in CI)::

    python -m bench.analytic                     # torus, heart, goursat at 500² and 200²
    python -m bench.analytic --sizes 200 --repeats 3 --numpy-repeats 1

For each surface of ``ga.library`` and image size, one camera (``dsr.auto_camera`` on the 60³
voxelisation) and three renderers, timed in the same loop:

compiled   ``render_analytic`` (default engine: ``dsr.analytic``, numba) – rays, normals, shading
numpy      ``render_analytic(engine="numpy")``, the reference twin (fewer repeats: it is slow)
dsr 60³    ``render_expr(method="linear", grid=60)``: voxelise + pole mask + ``dsr.render``

Printed: medians (ms), rays out of budget of both analytic engines, whether their ``t`` agree bit
for bit, and the ratios compiled / dsr and numpy / compiled.  Targets at 500²: compiled ≤ 100 ms
and ≤ 5× dsr-at-60³, 0 rays out of budget.  Timings are wall-clock on whatever else the machine
runs: the ratios of times measured in the same loop are the result.
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

SURFACES = ("torus", "heart", "goursat")


def _median_seconds(fn, repeats: int):
    times, result = [], None
    for _ in range(repeats):
        t0 = time.perf_counter()
        result = fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), result


def measure(name: str, size: int, repeats: int = 5, numpy_repeats: int = 1) -> dict:
    """The figures of one surface at ``size``² (see the module notes)."""
    import dsr
    from ga.evaluate import compile_expr
    from ga.library import LIBRARY

    from workbench.studies.analytic import render_analytic, render_expr

    s = LIBRARY[name]
    volume = dsr.voxelise(compile_expr(s.expr), 60, s.domain)
    camera = dsr.auto_camera(volume, s.iso, width=size, height=size)
    render_analytic(s.expr, camera, s.iso, domain=s.domain)  # warm: numba cache load
    render_expr(s.expr, camera, s.iso, method="linear", domain=s.domain, grid=60)
    fast_s, fast = _median_seconds(lambda: render_analytic(s.expr, camera, s.iso, domain=s.domain), repeats)
    dsr_s, _ = _median_seconds(
        lambda: render_expr(s.expr, camera, s.iso, method="linear", domain=s.domain, grid=60), repeats)
    out = {"name": name, "size": size, "compiled_ms": 1e3 * fast_s, "dsr_ms": 1e3 * dsr_s,
           "compiled_unresolved": fast.counters["unresolved"], "hits": fast.counters["hits"]}
    if numpy_repeats > 0:
        slow_s, slow = _median_seconds(
            lambda: render_analytic(s.expr, camera, s.iso, domain=s.domain, engine="numpy"), numpy_repeats)
        out.update(numpy_ms=1e3 * slow_s, numpy_unresolved=slow.counters["unresolved"],
                   same_t=bool(np.array_equal(fast.t, slow.t, equal_nan=True)))
    return out


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m bench.analytic", description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[500, 200])
    parser.add_argument("--surfaces", nargs="+", default=list(SURFACES))
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--numpy-repeats", type=int, default=1, help="0 skips the NumPy twin")
    args = parser.parse_args(argv)
    header = (f"{'surface':<9} {'size':>5} {'compiled ms':>12} {'dsr60 ms':>9} {'numpy ms':>10} "
              f"{'out of budget c/n':>18} {'same t':>7} {'compiled/dsr':>13} {'numpy/compiled':>15}")
    print(header)
    for size in args.sizes:
        for name in args.surfaces:
            r = measure(name, size, args.repeats, args.numpy_repeats)
            numpy_ms = r.get("numpy_ms", float("nan"))
            print(f"{name:<9} {size:>5} {r['compiled_ms']:>12.1f} {r['dsr_ms']:>9.1f} {numpy_ms:>10.0f} "
                  f"{r['compiled_unresolved']:>9}/{r.get('numpy_unresolved', '-'):<8} {str(r.get('same_t', '-')):>7} "
                  f"{r['compiled_ms'] / r['dsr_ms']:>13.1f} {numpy_ms / r['compiled_ms']:>15.1f}", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
