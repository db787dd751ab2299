"""From a ranking to a breeder description (ga.ranking)."""

from __future__ import annotations

from collections import Counter

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ga.ranking import RankingParams, _largest_remainder, describe_ranking, parent_counts


def lines(description):
    return [str(op) for op in description]


def children_per_rank(description, ranking):
    """Number of lines (children) in which each ranked equation is a parent."""
    counts = Counter()
    for op in description:
        for p in set(op.parents):
            counts[p] += 1
    return [counts[r] for r in ranking]


def test_the_example_ranking():
    rng = np.random.default_rng(0)
    description = describe_ranking([7, 3, 12], 20, RankingParams(), rng)
    assert len(description) == 20
    counts = parent_counts(description, [7, 3, 12])
    assert counts[0] > counts[1] > counts[2] > 0  # steepness 1: weights 1, 1/2, 1/3
    assert str(description[0]) == "k7"  # the first choice is kept (one elite)
    kinds = Counter(op.op for op in description)
    # 19 non-elite lines: 45 / 35 / 10 / 10 % by largest remainder
    assert kinds == {"k": 1, "m": 8, "c": 7, "b": 2, "n": 2}
    children = children_per_rank(description, [7, 3, 12])
    assert children[0] == max(children)
    assert all(p in (7, 3, 12) for op in description for p in op.parents)


@settings(max_examples=200, deadline=None)
@given(
    k=st.integers(1, 12),
    n=st.integers(1, 120),
    shares=st.lists(st.floats(0, 1), min_size=4, max_size=4).filter(lambda s: sum(s) > 0.01),
    steepness=st.floats(0, 4),
    elites=st.integers(0, 5),
    seed=st.integers(0, 2**32 - 1),
)
def test_parent_counts_fall_with_rank(k, n, shares, steepness, elites, seed):
    rng = np.random.default_rng(seed)
    ranking = [int(r) for r in rng.permutation(50)[:k] + 1]
    params = RankingParams(*shares, steepness=steepness, elites=elites)
    description = describe_ranking(ranking, n, params, rng)
    assert len(description) == n
    counts = parent_counts(description, ranking)
    assert all(a >= b for a, b in zip(counts, counts[1:])), counts
    assert counts[0] == max(counts)
    kept = [op.parents[0] for op in description if op.op == "k"]
    assert kept == ranking[: min(elites, k, n)]
    for op in description:
        if op.op == "b":
            assert op.weight is not None and 0.25 <= op.weight <= 0.75
            assert op.parents[0] != op.parents[1]
        else:
            assert op.weight is None


def test_steepness_controls_how_much_the_first_choice_dominates():
    ranking = list(range(1, 6))
    shares = []
    for steepness in (0.0, 1.0, 3.0):
        params = RankingParams(steepness=steepness, elites=0, newcomer=0.0, blend=0.0)
        counts = parent_counts(describe_ranking(ranking, 100, params, np.random.default_rng(1)), ranking)
        shares.append(counts[0] / sum(counts))
    assert abs(shares[0] - 0.2) < 0.02  # all ranks equal
    assert shares[0] < shares[1] < shares[2]
    assert shares[2] > 0.8


def test_crossover_pairs_avoid_repeating_a_parent():
    rng = np.random.default_rng(2)
    params = RankingParams(mutation=0, crossover=1, blend=0, newcomer=0, elites=0)
    description = describe_ranking([1, 2, 3, 4], 30, params, rng)
    assert all(op.op == "c" and op.parents[0] != op.parents[1] for op in description)


@pytest.mark.parametrize("n", [10, 30, 100])
def test_a_dominant_first_choice_mutates_rather_than_crossing_with_itself(n):
    for seed in range(10):
        description = describe_ranking([7, 3, 12], n, RankingParams(), np.random.default_rng(seed))
        pairs = [op.parents for op in description if op.op in "cb"]
        assert pairs and all(a != b for a, b in pairs)
        assert parent_counts(description, [7, 3, 12])[0] > n / 2


def test_single_choice_has_no_blends_and_crosses_with_itself():
    description = describe_ranking([5], 10, RankingParams(elites=1), np.random.default_rng(0))
    assert {op.op for op in description} <= {"k", "m", "c", "n"}
    assert all(set(op.parents) <= {5} for op in description)


def test_same_seed_same_description():
    a = describe_ranking([4, 2, 9], 40, RankingParams(), np.random.default_rng(11))
    b = describe_ranking([4, 2, 9], 40, RankingParams(), np.random.default_rng(11))
    c = describe_ranking([4, 2, 9], 40, RankingParams(), np.random.default_rng(12))
    assert lines(a) == lines(b)
    assert lines(a) != lines(c)


def test_bad_rankings_and_parameters():
    rng = np.random.default_rng(0)
    with pytest.raises(ValueError, match="empty"):
        describe_ranking([], 5, None, rng)
    with pytest.raises(ValueError, match="repeats"):
        describe_ranking([1, 2, 1], 5, None, rng)
    with pytest.raises(ValueError, match="1-based"):
        describe_ranking([0, 1], 5, None, rng)
    with pytest.raises(ValueError, match="n must"):
        describe_ranking([1], 0, None, rng)
    with pytest.raises(TypeError):
        describe_ranking([1], 3, None, None)
    with pytest.raises(ValueError):
        RankingParams(mutation=-1)
    with pytest.raises(ValueError):
        RankingParams(0, 0, 0, 0)
    with pytest.raises(ValueError):
        RankingParams(steepness=-1)
    with pytest.raises(ValueError):
        RankingParams(blend_weights=(0.8, 0.2))


@pytest.mark.parametrize("total, weights", [(10, [1, 1, 1]), (7, [3, 2, 1]), (0, [1]), (5, [0, 1, 0])])
def test_largest_remainder(total, weights):
    counts = _largest_remainder(total, weights)
    assert sum(counts) == total
    quotas = np.asarray(weights) * total / sum(weights)
    assert np.all(np.abs(np.asarray(counts) - quotas) < 1)
    if len(set(weights)) == 1:  # ties go to the earlier entry
        assert counts == sorted(counts, reverse=True)
