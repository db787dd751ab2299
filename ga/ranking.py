"""From the user's ranking to a breeder description (the paper's *equation selector* output).

Paper, section 4: "the first surface the user chooses is deemed to be the most important, and so
will be used as the parent of many offspring.  The lower down the selection list / ranking an
equation is, the less chance it will have of being used as a parent.  The breeder description
[…] can be generated algorithmically, with a few parameters controlling mutation rate, etc."

Algorithm (:func:`describe_ranking`)
------------------------------------
1. The best ``elites`` ranks are kept unchanged (``k<i>``).
2. The remaining ``n - elites`` lines are split between mutations, crossovers, blends and
   newcomers in proportion to their shares (largest-remainder rounding, ties to the earlier
   kind in that order).
3. Every mutation needs one parent, every crossover and blend two: these *parent slots* are
   shared between the ranks in proportion to the weights ``(rank)^-steepness`` (rank 1 is the
   first choice), again by largest remainder with ties to the better rank – so the number of
   slots never increases down the ranking (``steepness = 0``: all ranks equal; larger: the first
   choice dominates).  Elites add one slot to each of the best ranks, which keeps the order.
4. The slots are shuffled by ``rng`` and dealt to the operations; a rank holding more than
   half of the pair slots gives its surplus to the mutations (swapping with other ranks'
   mutation slots), and pairs with twice the same parent are repaired by swaps where possible.  A crossover of one tree with itself is legal
   (different points give different children) but a blend of a tree with itself is the same
   surface: pairs that cannot be repaired are used for crossovers first, and a blend line that
   would still repeat its parent is written as a crossover instead.
5. Blend weights are drawn uniformly from ``blend_weights`` and written with two decimals.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from .description import BreedOp
from .operators import check_rng

__all__ = ["RankingParams", "describe_ranking", "parent_counts"]


@dataclass(frozen=True)
class RankingParams:
    """Parameters of :func:`describe_ranking`.

    Parameters
    ----------
    mutation, crossover, blend, newcomer : float
        Shares (any non-negative numbers; normalised) of the non-elite lines given to each kind
        of operation.  Defaults: 0.45, 0.35, 0.1, 0.1.
    steepness : float, default: 1.0
        Exponent ``s`` of the rank weights ``rank^-s``.
    elites : int, default: 1
        How many of the best ranks are kept unchanged (``k`` lines).
    blend_weights : (float, float), default: (0.25, 0.75)
        Range of the blend weights.
    """

    mutation: float = 0.45
    crossover: float = 0.35
    blend: float = 0.1
    newcomer: float = 0.1
    steepness: float = 1.0
    elites: int = 1
    blend_weights: tuple[float, float] = (0.25, 0.75)

    def __post_init__(self):
        shares = (self.mutation, self.crossover, self.blend, self.newcomer)
        if any(not math.isfinite(s) or s < 0 for s in shares) or sum(shares) <= 0:
            raise ValueError(f"shares must be finite, >= 0 and not all 0, got {shares}")
        if not math.isfinite(self.steepness) or self.steepness < 0:
            raise ValueError(f"steepness must be finite and >= 0, got {self.steepness}")
        if int(self.elites) < 0:
            raise ValueError(f"elites must be >= 0, got {self.elites}")
        lo, hi = self.blend_weights
        if not 0 <= lo <= hi <= 1:
            raise ValueError(f"blend_weights must satisfy 0 <= low <= high <= 1, got {self.blend_weights}")


def _largest_remainder(total: int, weights: Sequence[float]) -> list[int]:
    """Integers summing to ``total`` in proportion to ``weights``; ties go to the earlier entry."""
    weights = np.asarray(weights, dtype=float)
    if total <= 0 or weights.sum() <= 0:
        return [0] * len(weights)
    quotas = total * weights / weights.sum()
    counts = np.floor(quotas).astype(int)
    remainders = quotas - counts
    # stable sort on -remainder keeps earlier entries first among equal remainders
    order = np.argsort(-np.round(remainders, 12), kind="stable")
    for k in order[: total - int(counts.sum())]:
        counts[k] += 1
    return [int(c) for c in counts]


def describe_ranking(
    ranking: Sequence[int],
    n: int,
    params: RankingParams | None = None,
    rng: np.random.Generator | None = None,
) -> list:
    """A breeder description of ``n`` lines from a ranking of equations.

    Parameters
    ----------
    ranking : sequence of int
        1-based equation numbers, best first (e.g. ``[7, 3, 12]``); the lines refer to these
        numbers.  No repeats.
    n : int
        Number of children (lines) in the next generation.
    params : RankingParams, optional
        Shares, steepness, elites (defaults: :class:`RankingParams`).
    rng : numpy.random.Generator
        Shuffles the order of parents and draws blend weights.

    Returns
    -------
    list of ga.description.BreedOp
        The lines, elites first, then mutations, crossovers, blends and newcomers.

    Notes
    -----
    With a single ranked equation there is nobody to blend with: blend lines become mutations.

    Examples
    --------
    >>> import numpy as np
    >>> lines = describe_ranking([7, 3, 12], 10, RankingParams(), np.random.default_rng(0))
    >>> " ".join(map(str, lines))
    'k7 m7 m7 m3 m7 c7,12 c7,3 c7,12 b7,3,0.66 n'
    >>> parent_counts(lines, [7, 3, 12])
    [8, 3, 2]
    """
    params = RankingParams() if params is None else params
    if rng is None:
        raise TypeError("describe_ranking needs rng, a numpy.random.Generator")
    check_rng(rng)
    ranking = [int(r) for r in ranking]
    n = int(n)
    if not ranking:
        raise ValueError("the ranking is empty: choose at least one equation")
    if len(set(ranking)) != len(ranking):
        raise ValueError(f"the ranking repeats an equation: {ranking}")
    if any(r < 1 for r in ranking):
        raise ValueError(f"equation numbers are 1-based, got {ranking}")
    if n < 1:
        raise ValueError(f"n must be >= 1, got {n}")

    elites = min(int(params.elites), len(ranking), n)
    shares = [params.mutation, params.crossover, params.blend, params.newcomer]
    if len(ranking) == 1:
        shares = [params.mutation + params.blend, params.crossover, 0.0, params.newcomer]
    n_mut, n_cross, n_blend, n_new = _largest_remainder(n - elites, shares)

    slots_total = n_mut + 2 * (n_cross + n_blend)
    weights = [(r + 1) ** -float(params.steepness) for r in range(len(ranking))]
    per_rank = _largest_remainder(slots_total, weights)
    pool = [rank for rank, count in enumerate(per_rank) for _ in range(count)]
    pool = [pool[k] for k in rng.permutation(len(pool))]

    singles, paired = pool[:n_mut], pool[n_mut:]
    _balance(singles, paired)
    pairs = [[paired[2 * k], paired[2 * k + 1]] for k in range(len(paired) // 2)]
    _repair_pairs(pairs)
    # pairs that still repeat a parent go to the crossovers first (c<i>,<i> is legal, a blend
    # of a tree with itself is the same surface); any left over become crossovers too
    pairs.sort(key=lambda pair: pair[0] != pair[1])

    lines = [BreedOp("k", (ranking[r],), None) for r in range(elites)]
    lines += [BreedOp("m", (ranking[r],), None) for r in singles]
    lines += [BreedOp("c", (ranking[a], ranking[b]), None) for a, b in pairs[:n_cross]]
    lo, hi = params.blend_weights
    for a, b in pairs[n_cross:]:
        w = round(float(rng.uniform(lo, hi)), 2)
        if a == b:
            lines.append(BreedOp("c", (ranking[a], ranking[b]), None))
        else:
            lines.append(BreedOp("b", (ranking[a], ranking[b]), w))
    lines += [BreedOp("n", (), None) for _ in range(n_new)]
    return lines


def _balance(singles: list[int], paired: list[int]) -> None:
    """Move a dominant parent's surplus from the pair slots to the mutation slots.

    A rank holding more than half of the pair slots must repeat in some pair; swapping its
    surplus with mutation slots of other ranks keeps every rank's count and avoids that.  Each
    swap takes the first mutation slot of another rank and the last pair slot of the dominant
    one; both positions only move on, so the whole is linear.  (At most one rank can hold more
    than half, and no other rank can reach more than half by the swaps, ``len(paired)`` being
    even.)
    """
    half = len(paired) // 2
    if not paired:
        return
    counts: dict[int, int] = {}
    for r in paired:
        counts[r] = counts.get(r, 0) + 1
    heavy = [r for r, c in counts.items() if c > half]
    if not heavy:
        return
    r = heavy[0]
    surplus = counts[r] - half
    k = 0
    j = len(paired) - 1
    while surplus > 0:
        while k < len(singles) and singles[k] == r:
            k += 1
        if k == len(singles):
            return
        while paired[j] != r:
            j -= 1
        singles[k], paired[j] = paired[j], singles[k]
        surplus -= 1


def _repair_pairs(pairs: list[list[int]]) -> None:
    """Swap second members between pairs so that as few pairs as possible repeat a parent.

    A pair ``[a, a]`` takes the first member of the *first* pair (in list order) that holds no
    ``a`` and gives it an ``a``: both pairs are then distinct.  That pair is found with one
    lazy min-heap of candidate positions per rank, in O(n log n) for n pairs: a rank occupying
    ``C`` slots blocks at most ``C`` pairs, so the first free position is below ``C + 1`` and
    only those positions are candidates; a position popped because it held ``a`` is pushed
    again when it loses ``a``.
    """
    import heapq

    if not pairs:
        return
    slots: dict[int, int] = {}
    for x, y in pairs:
        slots[x] = slots.get(x, 0) + 1
        slots[y] = slots.get(y, 0) + 1
    n = len(pairs)
    heaps: dict[int, list[int]] = {}

    def candidates(a: int) -> list[int]:
        heap = heaps.get(a)
        if heap is None:
            heap = [m for m in range(min(n, slots[a] + 2)) if a not in pairs[m]]
            heaps[a] = heap  # already sorted: a valid heap
        return heap

    for k in range(n):
        pair = pairs[k]
        if pair[0] != pair[1]:
            continue
        a = pair[0]
        heap = candidates(a)
        while heap and a in pairs[heap[0]]:
            heapq.heappop(heap)  # holds a now; pushed again if it loses a
        if not heap:
            continue
        m = heap[0]
        other = pairs[m]
        b = other[0]
        pair[1], other[0] = b, a
        if b not in other and b in heaps and m < slots[b] + 2:
            heapq.heappush(heaps[b], m)  # pair m no longer holds b: free for b again


def parent_counts(description, ranking: Sequence[int]) -> list[int]:
    """How often each ranked equation appears as a parent in ``description``, in rank order."""
    counts = {int(r): 0 for r in ranking}
    for item in description:
        for p in item.parents:
            if int(p) in counts:
                counts[int(p)] += 1
    return [counts[int(r)] for r in ranking]
