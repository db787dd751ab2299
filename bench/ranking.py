"""How ``select``'s ranking → description grows with the population (issue 16).

Run on demand::

    python -m bench.ranking                     # populations 10,000 .. 160,000, 3 repeats
    python -m bench.ranking --sizes 1000,4000 --repeats 1 --quadratic

``ga.ranking.describe_ranking`` with a ranking of three surfaces (steepness 1, the
defaults otherwise) – what ``workbench select --population N`` spends its time on.  Prints the
median seconds per size and the ratio of each size's time to the previous one: an n log n
algorithm gives about 4.3 for a fourfold population, a quadratic one 16.  ``--quadratic`` also
times the pair repair and balance this replaced (kept in ``tests/ga/test_ranking_fast.py`` as
the reference), at the sizes where that finishes, for the ratio of the two in the same run.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time

import numpy as np

__all__ = ["time_describe", "main"]


def time_describe(n: int, repeats: int = 3, *, seed: int = 0) -> float:
    """Median seconds of ``describe_ranking`` for a population of ``n`` (three ranked)."""
    from ga.ranking import RankingParams, describe_ranking

    ranking = [1, 2, 3]  # select --rank 7,3,12: few parents, many repeated pairs to repair
    times = []
    for r in range(repeats):
        rng = np.random.default_rng(seed + r)
        t0 = time.perf_counter()
        describe_ranking(ranking, n, RankingParams(), rng)
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m bench.ranking", description=__doc__.split("\n\n")[0])
    parser.add_argument("--sizes", default="10000,40000,160000", help="populations, comma-separated")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--quadratic", action="store_true", help="time the replaced quadratic repair too")
    args = parser.parse_args(argv)
    sizes = [int(s) for s in args.sizes.split(",")]
    print(f"{'population':>10}  {'median s':>9}  {'ratio':>6}" + ("  quadratic s  speed-up" if args.quadratic else ""))
    previous = None
    for n in sizes:
        t = time_describe(n, args.repeats)
        line = f"{n:>10}  {t:>9.3f}  " + (f"{t / previous:>6.2f}" if previous else f"{'':>6}")
        if args.quadratic:
            q = _time_quadratic(n, args.repeats)
            line += f"  {q:>11.3f}  {q / t:>8.1f}x"
        print(line)
        previous = t
    return 0


def _time_quadratic(n: int, repeats: int) -> float:
    import os

    from ga import ranking

    sys.path.insert(0, os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "tests", "ga"))
    from test_ranking_fast import balance_reference, repair_reference

    fast = (ranking._balance, ranking._repair_pairs)
    ranking._balance, ranking._repair_pairs = balance_reference, repair_reference
    try:
        return time_describe(n, repeats)
    finally:
        ranking._balance, ranking._repair_pairs = fast


if __name__ == "__main__":
    sys.exit(main())
