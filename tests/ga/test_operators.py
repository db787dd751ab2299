"""The paper's mutation and crossover rules, blend, bloat control (ga.operators)."""

from __future__ import annotations

import warnings
from collections import Counter

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ga import X, Y, Z, const
from ga.operators import (
    Limits,
    MUTABLE_OPERATORS,
    crossover_traced,
    mutate_traced,
    blend,
    crossover,
    crossover_at,
    crossover_points,
    field_orientation,
    field_scale,
    mutate,
    mutate_at,
    mutation_points,
    static_limit,
)
from ga.postfix import parse_postfix, to_postfix
from ga.random_trees import random_expr
from ga.tree import Expr, Node

TORUS = parse_postfix(  # the paper's renderer torus, R = 12, r = 5 (a3 = 4 is the "4" of 4a²)
    "xx*yy*+zz*+a1a1*a2a2*+-xx*yy*+zz*+a1a1*a2a2*+-*a3a1*a1*a2a2*zz*-*-",
    {"a1": 12.0, "a2": 5.0, "a3": 4.0},
)
SPHERE = X * X + Y * Y + Z * Z - const("a1", 20.0) * const("a1", 20.0)
# (x + 2) ^ (3 * 1.5) * y  -  a power whose exponent is a subtree
POWER = (X + const("a1", 2.0)) ** (const("a2", 3.0) * const("a3", 1.5)) * Y


def evaluate_quietly(expr, points):
    from ga.evaluate import evaluate

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with np.errstate(all="raise"):
            return evaluate(expr, *points)


def grid(n=6, half=29.5):
    axis = np.linspace(-half, half, n)
    return [a.ravel() for a in np.meshgrid(axis, axis, axis, indexing="ij")]


def signature(expr):
    """Structure and values, without constant names (renaming is not a change)."""
    return tuple((n.kind, n.name if n.kind == "var" else "", n.value) for n in expr.nodes)


def exponent_subtrees(expr):
    """Every exponent subtree of every ^, in order, without constant names."""
    out = []
    for i, node in enumerate(expr.nodes):
        if node.kind == "^":
            out.append(signature(expr.subtree(expr.children(i)[1])))
    return out


def power_bases_ok(expr):
    return all(not expr.subtree(expr.children(i)[1]).variables
               for i, n in enumerate(expr.nodes) if n.kind == "^")


# -- valid nodes -------------------------------------------------------------------------------
def test_mutation_points_exclude_power_and_exponent():
    points = mutation_points(POWER)
    flags = POWER.in_exponent()
    kinds = [n.kind for n in POWER.nodes]
    assert kinds.index("^") not in points
    assert all(not flags[i] for i in points)
    # the base x + 2, the * root and y are valid; 3, 1.5 and their * are not
    assert sorted(points) == [i for i in range(POWER.size) if not flags[i] and kinds[i] != "^"]
    assert len(points) == 5  # x, a1, +, y, *


def test_crossover_points_are_operators_not_root_not_in_exponent():
    points = crossover_points(POWER)
    assert POWER.size - 1 not in points
    assert all(POWER.nodes[i].arity > 0 for i in points)
    assert all(not POWER.in_exponent()[i] for i in points)
    kinds = sorted(POWER.nodes[i].kind for i in points)
    assert kinds == ["+", "^"]  # the ^ itself may move, with its exponent


# -- mutation ----------------------------------------------------------------------------------
def test_binary_operator_mutates_uniformly_into_the_other_three_never_power():
    tree = X + Y
    counts = Counter()
    rng = np.random.default_rng(0)
    for _ in range(3000):
        counts[mutate_at(tree, 2, rng).root.kind] += 1
    assert set(counts) == {"-", "*", "/"}
    for kind in "-*/":  # 1000 expected each; 5 standard deviations is ~130
        assert abs(counts[kind] - 1000) < 130, counts


@pytest.mark.parametrize("op", MUTABLE_OPERATORS)
def test_every_operator_mutates_into_another(op):
    tree = Expr((Node("var", "x"), Node("var", "y"), Node(op)))
    rng = np.random.default_rng(1)
    kinds = {mutate_at(tree, 2, rng).root.kind for _ in range(60)}
    assert kinds == set(MUTABLE_OPERATORS) - {op}


def test_variables_mutate_into_the_other_two():
    rng = np.random.default_rng(2)
    tree = X * const("a1", 3.0)
    names = Counter(mutate_at(tree, 0, rng).nodes[0].name for _ in range(2000))
    assert set(names) == {"y", "z"}
    assert abs(names["y"] - 1000) < 120


@pytest.mark.parametrize("spread", [0.0, 0.1, 0.5])
def test_number_changes_by_a_bounded_random_percentage(spread):
    rng = np.random.default_rng(3)
    tree = X * const("a1", 8.0)
    values = np.array([mutate_at(tree, 1, rng, spread=spread).nodes[1].value for _ in range(500)])
    ratios = values / 8.0 - 1.0
    assert np.all(np.abs(ratios) <= spread)
    if spread:
        assert ratios.min() < -0.8 * spread and ratios.max() > 0.8 * spread  # spans the range


def test_zero_mutates_to_a_small_number():
    rng = np.random.default_rng(4)
    tree = X + const("a1", 0.0)
    values = [mutate_at(tree, 1, rng, spread=0.5).nodes[1].value for _ in range(50)]
    assert all(v != 0 and abs(v) <= 0.5 for v in values)


def test_shared_constant_leaf_mode_changes_one_leaf_and_renames():
    tree = TORUS
    a1_leaves = [i for i, n in enumerate(tree.nodes) if n.name == "a1"]
    rng = np.random.default_rng(5)
    child = mutate_at(tree, a1_leaves[1], rng)
    changed = [i for i in range(tree.size) if child.nodes[i].value != tree.nodes[i].value]
    assert changed == [a1_leaves[1]]
    assert child.has_consistent_constants()
    assert len(child.constants) == len(tree.constants) + 1  # the changed leaf got its own name
    # prints and parses back to the same tree
    assert parse_postfix(to_postfix(child), child.constants) == child


def test_shared_constant_name_mode_changes_all_uses_outside_exponents():
    tree = (X * const("a1", 2.0) + const("a1", 2.0)) ** const("a1", 2.0)
    rng = np.random.default_rng(6)
    child = mutate_at(tree, 1, rng, constants="name")
    values = [n.value for n in child.nodes if n.kind == "const"]
    assert values[0] == values[1] != 2.0
    assert values[2] == 2.0  # the exponent never mutates
    assert child.has_consistent_constants()


def test_negation_mutates_by_being_removed():
    tree = -(X * Y)
    child = mutate_at(tree, 3, np.random.default_rng(0))
    assert child == X * Y


def test_mutate_at_rejects_invalid_nodes():
    rng = np.random.default_rng(0)
    power = [i for i, n in enumerate(POWER.nodes) if n.kind == "^"][0]
    with pytest.raises(ValueError, match="may not mutate"):
        mutate_at(POWER, power, rng)
    inside = POWER.in_exponent().index(True)
    with pytest.raises(ValueError, match="may not mutate"):
        mutate_at(POWER, inside, rng)
    with pytest.raises(IndexError):
        mutate_at(POWER, 99, rng)
    with pytest.raises(ValueError, match="spread"):
        mutate(POWER, rng, spread=-1)
    with pytest.raises(TypeError, match="Generator"):
        mutate(POWER, np.random.RandomState(0))


def test_mutation_changes_exactly_one_node():
    rng = np.random.default_rng(7)
    for _ in range(200):
        child, index, change = mutate_traced(TORUS, rng, None, 0.5, "leaf")
        assert index in mutation_points(TORUS)
        diff = [i for i in range(TORUS.size) if signature(child)[i] != signature(TORUS)[i]]
        assert diff == [index], change


# -- crossover ---------------------------------------------------------------------------------
def test_crossover_swaps_subtrees():
    a, b = TORUS, SPHERE
    i, j = crossover_points(a)[3], crossover_points(b)[2]
    first, second = crossover_at(a, b, i, j)
    sa, sb = a.subtree_slice(i), b.subtree_slice(j)
    assert signature(first) == signature(Expr(a.nodes[: sa.start] + b.nodes[sb] + a.nodes[sa.stop:]))
    assert signature(second) == signature(Expr(b.nodes[: sb.start] + a.nodes[sa] + b.nodes[sb.stop:]))
    assert first.size + second.size == a.size + b.size
    assert first.has_consistent_constants() and second.has_consistent_constants()


def test_identical_parents_can_give_different_children():
    rng = np.random.default_rng(8)
    children = {crossover(TORUS, TORUS, rng)[0] for _ in range(30)}
    assert len(children) > 5


def test_crossover_never_puts_anything_into_an_exponent():
    rng = np.random.default_rng(9)
    for _ in range(300):
        first, second = crossover(POWER, TORUS, rng)
        for child in (first, second):
            assert power_bases_ok(child)
            assert exponent_subtrees(child) in ([], exponent_subtrees(POWER))


@pytest.mark.parametrize("tree", [X, const("a1", 1.0), X + Y, X ** const("a1", 2.0), -X])
def test_parent_without_crossover_point_gives_copies(tree):
    assert crossover_points(tree) == ()
    rng = np.random.default_rng(0)
    first, second, points = crossover_traced(tree, TORUS, rng)
    assert points is None and first == tree and second == TORUS
    first, second, points = crossover_traced(TORUS, tree, rng)
    assert points is None and first == TORUS and second == tree
    with pytest.raises(ValueError, match="crossover point"):
        crossover_at(TORUS, tree, crossover_points(TORUS)[0], tree.size - 1)


def test_crossover_at_rejects_root_and_exponent():
    with pytest.raises(ValueError, match="crossover point"):
        crossover_at(TORUS, SPHERE, TORUS.size - 1, crossover_points(SPHERE)[0])
    inside = [i for i, f in enumerate(POWER.in_exponent()) if f and POWER.nodes[i].arity]
    with pytest.raises(ValueError, match="crossover point"):
        crossover_at(POWER, SPHERE, inside[0], crossover_points(SPHERE)[0])


# -- bloat control -----------------------------------------------------------------------------
def test_static_limit_replaces_oversized_offspring_by_parent_copies():
    limits = Limits(max_height=6, max_size=30)

    @static_limit(limits)
    def grow(a, b):
        return a * b * a, b

    a, b = X + Y * Z, SPHERE
    first, second = grow(a, b)
    assert first == a  # a*b*a has 35 nodes > 30: copy of the first parent
    assert second == b
    assert limits.admits(second)
    with pytest.raises(ValueError):
        Limits(max_height=0)


# -- blend -------------------------------------------------------------------------------------
def test_blend_is_the_weighted_interpolation():
    rng = np.random.default_rng(10)
    pts = [rng.uniform(-20, 20, 200) for _ in range(3)]
    f, g = evaluate_quietly(TORUS, pts), evaluate_quietly(SPHERE, pts)
    for w in (0.2, 0.5, 0.9):
        h = evaluate_quietly(blend(TORUS, SPHERE, w), pts)
        np.testing.assert_allclose(h, w * f + (1 - w) * g, rtol=1e-12, atol=1e-9)
        h = evaluate_quietly(blend(TORUS, SPHERE, w, scales=(7.0, 3.0), iso=2.0), pts)
        np.testing.assert_allclose(h, 2 + w * (f - 2) / 7 + (1 - w) * (g - 2) / 3, rtol=1e-12, atol=1e-9)
    assert blend(TORUS, SPHERE, 1.0) == TORUS.renamed_constants()
    assert blend(TORUS, SPHERE, 0.0) == SPHERE.renamed_constants()
    child = blend(TORUS, SPHERE, 0.3)
    assert child.has_consistent_constants()
    assert parse_postfix(to_postfix(child), child.constants) == child
    for bad in (-0.1, 1.5, float("nan")):
        with pytest.raises(ValueError):
            blend(TORUS, SPHERE, bad)
    with pytest.raises(ValueError):
        blend(TORUS, SPHERE, 0.5, scales=(0.0, 1.0))


def test_blend_of_sphere_and_torus_lies_between_them():
    domain = ((-29.5, 29.5),) * 3
    pts = grid(41)
    f, g = evaluate_quietly(SPHERE, pts), evaluate_quietly(TORUS, pts)
    scales = (field_scale(SPHERE, domain), field_scale(TORUS, domain))
    inside_f, inside_g = f <= 0, g <= 0
    volumes = []
    for w in (0.25, 0.5, 0.75):
        h = evaluate_quietly(blend(SPHERE, TORUS, w, scales=scales), pts)
        inside = h <= 0
        # intersection ⊆ blend's inside ⊆ union: the surface lies where the parents disagree
        assert np.all(inside[inside_f & inside_g])
        assert not np.any(inside[~inside_f & ~inside_g])
        volumes.append(inside.sum())
    # strictly between, and sliding from the torus (w = 0) towards the sphere (w = 1)
    lo, hi = sorted((inside_f.sum(), inside_g.sum()))
    assert all(lo < v < hi for v in volumes)
    assert inside_f.sum() > inside_g.sum()
    assert volumes[0] < volumes[1] < volumes[2]
    # measured along the x axis: the blend's outer crossing lies between the parents' (20 and 17)
    xs = np.linspace(0, 29.5, 2951)
    on_axis = [xs, np.zeros_like(xs), np.zeros_like(xs)]
    h = evaluate_quietly(blend(SPHERE, TORUS, 0.5, scales=scales), on_axis)
    outer = xs[np.nonzero(h <= 0)[0].max()]
    assert 17.0 < outer < 20.0


def test_field_orientation():
    domain = ((-29.5, 29.5),) * 3
    assert field_orientation(SPHERE, domain) == 1 and field_orientation(-SPHERE, domain) == -1
    assert field_orientation(TORUS, domain) == 1 and field_orientation(-TORUS, domain) == -1
    assert field_orientation(SPHERE, domain, iso=1e9) == -1  # every sample is below that level
    assert field_orientation(X, domain) == 1  # a plane: the faces split evenly
    assert field_scale(-TORUS, domain) == field_scale(TORUS, domain) > 0
    assert field_scale(const("a1", 0.0) * X, domain) == 1.0  # a zero field has no scale


# -- properties over random trees and 10,000 random operations -------------------------------
LIMITS = Limits(max_height=12, max_size=120)


@settings(max_examples=50, deadline=None)
@given(seed=st.integers(0, 2**32 - 1))
def test_ten_thousand_random_operations_keep_every_invariant(seed):
    """50 examples x 200 operations = 10,000 operations over populations of random trees."""
    rng = np.random.default_rng(seed)
    population = [random_expr(rng, max_height=int(rng.integers(2, 7))) for _ in range(6)]
    population.append(TORUS)
    population.append(POWER)
    cross = static_limit(LIMITS)(lambda a, b, r: crossover_traced(a, b, r)[:2])
    pts = grid(3)
    for step in range(200):
        kind = step % 4
        i, j = (int(k) for k in rng.integers(len(population), size=2))
        a, b = population[i], population[j]
        snapshot = (a.nodes, b.nodes, signature(a), signature(b))
        if kind in (0, 1):
            child, index, _ = mutate_traced(a, rng, None, 0.5, "leaf" if kind == 0 else "name")
            assert a.nodes[index].kind != "^" and not a.in_exponent()[index]
            assert exponent_subtrees(child) == exponent_subtrees(a)  # no ^, no exponent mutated
            assert child.size <= a.size and child.height <= a.height
            children = [child]
        elif kind == 2:
            children = list(cross(a, b, rng))
        else:
            children = [static_limit(LIMITS)(blend)(a, b, float(rng.uniform()))]
        # parents untouched (independence), every child valid, printable, bounded, evaluable
        assert (a.nodes, b.nodes, signature(a), signature(b)) == snapshot
        for child in children:
            assert power_bases_ok(child)
            assert child.has_consistent_constants()
            assert LIMITS.admits(child)
            values = evaluate_quietly(child, pts)
            assert values.shape == (27,) and values.dtype == np.float64
        # siblings are independent objects: editing one leaves the other as it was
        if len(children) == 2:
            before = signature(children[1])
            mutate(children[0], rng)
            assert signature(children[1]) == before
        population[int(rng.integers(len(population)))] = children[0]


# -- properties over arbitrary trees (Hypothesis builds them, exponents of any shape) ---------
leaves = st.one_of(
    st.sampled_from(["x", "y", "z"]).map(lambda v: Expr((Node("var", v),))),
    st.floats(-50, 50, allow_nan=False).map(lambda v: const("a", v)),
)


def _combine(children):
    unary = children.map(lambda a: -a)
    binary = st.tuples(st.sampled_from("+-*/^"), children, children).map(
        lambda t: Expr(t[1].nodes + t[2].nodes + (Node(t[0]),)))
    return st.one_of(unary, binary)


trees = st.recursive(leaves, _combine, max_leaves=25).map(lambda e: e.renamed_constants())


@settings(max_examples=150, deadline=None)
@given(a=trees, b=trees, seed=st.integers(0, 2**32 - 1))
def test_operators_never_create_or_touch_exponents(a, b, seed):
    """Even for trees that already hold variables in exponents (a user's file may), the operators
    never mutate a ^ or an exponent and never move anything into or out of an exponent."""
    rng = np.random.default_rng(seed)
    parents_exponents = set(exponent_subtrees(a)) | set(exponent_subtrees(b))
    snapshot = (signature(a), signature(b))
    children = [mutate(a, rng), mutate(b, rng, constants="name"), *crossover(a, b, rng),
                *crossover(a, a, rng), blend(a, b, 0.4)]
    assert exponent_subtrees(children[0]) == exponent_subtrees(a)
    assert exponent_subtrees(children[1]) == exponent_subtrees(b)
    for child in children:
        assert set(exponent_subtrees(child)) <= parents_exponents
        assert child.has_consistent_constants()
        assert np.all(~np.isnan(evaluate_quietly(child, grid(3))))
    first, second = children[2:4]
    assert first.size + second.size == a.size + b.size
    assert (signature(a), signature(b)) == snapshot
