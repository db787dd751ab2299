"""Benchmark: protected, chunked evaluation of a 200-node tree on a 256³ grid (issue 2, part 3).

Run on demand (not in CI)::

    python -m bench.evaluate            # 256³, 3 repeats
    python -m bench.evaluate --n 128    # a smaller grid

Reports, per tree and chunk size (``*`` marks the default, chosen from ``ga.evaluate.BUFFER_BUDGET``), the median wall time, the points per second and the peak
memory beyond the inputs (``tracemalloc``, which sees NumPy's allocations) in units of one
full-size float64 array.  Target: peak ≤ 1.5 full arrays (the output itself is one), where a
one-array-per-node evaluator would need as many arrays as the tree's stack depth – up to 100 for
the right-deep tree below.
"""

from __future__ import annotations

import argparse
import statistics
import time
import tracemalloc

import numpy as np


def random_tree(n_nodes: int, seed: int):
    """A random tree of exactly ``n_nodes`` nodes (odd), all operators, seeded."""
    from ga.tree import Expr, Node

    rng = np.random.default_rng(seed)
    nodes, depth, leaves = [], 0, (n_nodes + 1) // 2
    while leaves or depth > 1:
        if leaves and (depth < 2 or rng.random() < 0.5):
            if rng.random() < 0.6:
                nodes.append(Node("var", "xyz"[rng.integers(3)]))
            else:
                nodes.append(Node("const", f"a{rng.integers(1, 9)}", 0.0))
            leaves -= 1
            depth += 1
        else:
            nodes.append(Node("+-*/"[rng.integers(4)]))
            depth -= 1
    e = Expr(nodes)
    values = {f"a{k}": float(v) for k, v in zip(range(1, 9), rng.uniform(-2, 2, 8))}
    return Expr([Node("const", n.name, values[n.name]) if n.kind == "const" else n for n in e.nodes])


def _right_deep(n_leaves: int):
    from ga.tree import Expr, Node

    return Expr([Node("var", "xyz"[i % 3]) for i in range(n_leaves)] + [Node("+")] * (n_leaves - 1))


def main(argv=None) -> int:
    from ga import compile_expr

    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--n", type=int, default=256, help="grid points per axis (default 256)")
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args(argv)
    n = args.n
    axis = np.linspace(-2.0, 2.0, n)
    x, y, z = axis[:, None, None], axis[None, :, None], axis[None, None, :]  # broadcast, not expanded
    full = n**3 * 8
    trees = {"random 199 nodes": random_tree(199, seed=1), "right-deep 199 nodes": _right_deep(100)}
    print(f"grid {n}^3 = {n**3:,} points; one full float64 array = {full / 2**20:.0f} MiB")
    for label, expr in trees.items():
        for chunk in (None, 16384, 65536, 262144):
            f = compile_expr(expr, chunk_size=chunk)
            times, peak = [], 0
            for r in range(args.repeats):
                tracemalloc.start()
                t0 = time.perf_counter()
                out = f(x, y, z)
                times.append(time.perf_counter() - t0)
                peak = max(peak, tracemalloc.get_traced_memory()[1])
                tracemalloc.stop()
                del out
            t = statistics.median(times)
            print(
                f"{label:22s} chunk {f.chunk_size:7d}{'*' if chunk is None else ' '}: {t:6.2f} s  {n**3 / t / 1e6:6.1f} Mpts/s  "
                f"peak {peak / full:5.2f} full arrays (stack depth {f.max_depth}, a per-node "
                f"evaluator would hold {f.max_depth} arrays)"
            )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
