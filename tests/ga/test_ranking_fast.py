"""``ga.ranking``'s pair balance and repair in O(n log n) (issue 16), checked against the
obviously-correct quadratic versions they replaced, kept here as the reference."""

from __future__ import annotations

import numpy as np
import pytest

from ga import ranking
from ga.ranking import RankingParams, describe_ranking


def balance_reference(singles, paired):
    half = len(paired) // 2
    for _ in range(len(paired)):
        counts = {r: paired.count(r) for r in set(paired)}
        heavy = [r for r, c in counts.items() if c > half]
        if not heavy:
            return
        r = heavy[0]
        k = next((k for k, s in enumerate(singles) if s != r), None)
        if k is None:
            return
        j = len(paired) - 1 - paired[::-1].index(r)
        singles[k], paired[j] = paired[j], singles[k]


def repair_reference(pairs):
    for pair in pairs:
        if pair[0] != pair[1]:
            continue
        for other in pairs:
            if other is pair:
                continue
            for j in (0, 1):
                if other[j] != pair[0] and other[1 - j] != pair[1]:
                    pair[1], other[j] = other[j], pair[1]
                    break
            if pair[0] != pair[1]:
                break


def _cases():
    rng = np.random.default_rng(16)
    for trial in range(120):
        ranks = int(rng.integers(1, 6 if trial % 2 else 40))
        n_single = int(rng.integers(0, 30))
        n_pair = int(rng.integers(0, 30))
        # skewed draws make dominant ranks and many repeated pairs (the nasty inputs)
        p = rng.dirichlet(np.full(ranks, 0.3 if trial % 3 else 3.0))
        singles = [int(x) for x in rng.choice(ranks, n_single, p=p)]
        paired = [int(x) for x in rng.choice(ranks, 2 * n_pair, p=p)]
        yield singles, paired


@pytest.mark.parametrize("case", range(120), ids=lambda k: f"case{k}")
def test_balance_and_repair_equal_the_reference(case, _all_cases=list(_cases())):
    singles, paired = _all_cases[case]
    s1, p1 = list(singles), list(paired)
    s2, p2 = list(singles), list(paired)
    balance_reference(s1, p1)
    ranking._balance(s2, p2)
    assert (s2, p2) == (s1, p1)
    pairs1 = [[p1[2 * k], p1[2 * k + 1]] for k in range(len(p1) // 2)]
    pairs2 = [list(x) for x in pairs1]
    repair_reference(pairs1)
    ranking._repair_pairs(pairs2)
    assert pairs2 == pairs1


def test_edge_inputs():
    for singles, paired in (([], []), ([0], []), ([], [0, 0]), ([0, 0], [0, 0, 0, 0]), ([1], [0, 0, 0, 0])):
        s1, p1, s2, p2 = list(singles), list(paired), list(singles), list(paired)
        balance_reference(s1, p1)
        ranking._balance(s2, p2)
        assert (s2, p2) == (s1, p1)
    pairs = [[0, 0], [0, 0]]
    ranking._repair_pairs(pairs)
    assert pairs == [[0, 0], [0, 0]]  # nothing to swap with: left as they are
    pairs = [[0, 0], [1, 2]]
    ranking._repair_pairs(pairs)
    assert pairs == [[0, 1], [0, 2]]


def test_describe_ranking_at_scale_has_no_self_pairs():
    # The module's doctest pins small outputs; here a large population (the quadratic repair
    # took 22 s at 40,000) is still described in full with every blend between two parents.
    # Its time is the benchmark's business (python -m bench.ranking measures 160,000), not a test's.
    rng = np.random.default_rng(3)
    ranking_ = [int(x) for x in rng.permutation(40_000)[:2000] + 1]
    lines = describe_ranking(ranking_, 40_000, RankingParams(steepness=2.0), np.random.default_rng(1))
    assert len(lines) == 40_000
    assert sum(1 for line in lines if line.op == "b" and line.parents[0] == line.parents[1]) == 0


@pytest.mark.parametrize("steepness", [0.0, 1.0, 3.0])
def test_describe_ranking_equals_the_quadratic_original(monkeypatch, steepness):
    ranking_ = list(range(1, 301))
    params = RankingParams(steepness=steepness)
    fast = describe_ranking(ranking_, 3000, params, np.random.default_rng(7))
    monkeypatch.setattr(ranking, "_balance", balance_reference)
    monkeypatch.setattr(ranking, "_repair_pairs", repair_reference)
    assert describe_ranking(ranking_, 3000, params, np.random.default_rng(7)) == fast
