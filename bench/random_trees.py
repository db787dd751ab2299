"""Measurement: how often random trees cross tau inside the box (issue 5, part 7).

Run on demand (not in CI)::

    python -m bench.random_trees               # 1000 trees, seeds 0 1 2
    python -m bench.random_trees --trees 5000 --seeds 0

For each seed, ``--trees`` trees of :func:`ga.random_trees.random_expr` (default parameters)
are evaluated on a coarse 12³ grid over the default box ((-29.5, 29.5),)*3 (``dsr.DEFAULT_DOMAIN``)
and counted as

crossing  some sample <= tau = 0 and some > tau (the paper's transverse test over the grid)
closed    crossing, and every sample on the box's faces on one side (the surface does not leave
          the box: an "object")

once for bare random trees and once with the ellipsoid envelope
(:func:`ga.random_trees.enveloped`, ``random_population(..., envelope=True)``).  Prints shares,
mean size and height, and the time per tree.
"""

from __future__ import annotations

import argparse
import time

import numpy as np


def measure(n: int, seed: int, envelope: bool, samples: int = 12, half: float = 29.5) -> dict:
    from ga.evaluate import evaluate
    from ga.random_trees import enveloped, random_expr

    domain = ((-half, half),) * 3
    axis = np.linspace(-half, half, samples)
    points = [a.ravel() for a in np.meshgrid(axis, axis, axis, indexing="ij")]
    face = np.max(np.abs(points), axis=0) == half
    rng = np.random.default_rng(seed)
    crossing = closed = 0
    sizes, heights = [], []
    start = time.perf_counter()
    for _ in range(n):
        tree = random_expr(rng)
        if envelope:
            tree = enveloped(tree, domain, strength=float(rng.uniform(0.3, 1.5)))
        sizes.append(tree.size)
        heights.append(tree.height)
        v = evaluate(tree, *points)
        crosses = bool(np.any(v <= 0) and np.any(v > 0))
        crossing += crosses
        closed += crosses and bool(np.all(v[face] > 0) or np.all(v[face] <= 0))
    seconds = time.perf_counter() - start
    return {"crossing": crossing / n, "closed": closed / n, "size": float(np.mean(sizes)),
            "height": float(np.mean(heights)), "ms_per_tree": 1e3 * seconds / n}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--trees", type=int, default=1000)
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    args = parser.parse_args(argv)
    print(f"{'envelope':>8} {'seed':>5} {'crossing':>9} {'closed':>7} {'size':>6} {'height':>6} {'ms/tree':>8}")
    for envelope in (False, True):
        for seed in args.seeds:
            r = measure(args.trees, seed, envelope)
            print(f"{str(envelope):>8} {seed:>5} {r['crossing']:>9.3f} {r['closed']:>7.3f} "
                  f"{r['size']:>6.1f} {r['height']:>6.2f} {r['ms_per_tree']:>8.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
