"""The genetic breeder: descriptions → next generation, lineage, initial populations (ga.breeding)."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from ga import X, Y, Z, const
from ga.breeding import Child, Lineage, breed
from ga.description import BreedOp
from ga.evaluate import evaluate
from ga.operators import Limits, blend, crossover_at, crossover_points, field_scale, mutation_points
from ga.postfix import parse_postfix, to_postfix
from ga.random_trees import (
    crosses_level,
    library_members,
    library_population,
    population_from_file,
    random_expr,
    random_population,
    rescaled,
    enveloped,
)

DOMAIN = ((-29.5, 29.5),) * 3
# The paper's genetic-breeder example (section 4): constants counted from a0 through the file.
PAPER_1 = parse_postfix("xx*a0*yy*a1*+zz*a2*-a3+", [3.0, 2.0, 0.9, 1.0])
PAPER_2 = parse_postfix(
    "xx*yy*+zz*+a4a4*a5a5*+-xx*yy*+zz*+a4a4*a5a5*+-*a6a4*a4*a5a5*zz*-*--",
    [3.0, 2.0, 0.9, 1.0, 12.0, 5.0, 4.0],
)
SPHERE = X * X + Y * Y + Z * Z - const("a1", 400.0)


def op(text):
    kind, rest = text[0], text[1:]
    parts = rest.split(",") if rest else []
    weight = float(parts[2]) if len(parts) == 3 else None
    return BreedOp(kind, tuple(int(p) for p in parts[:2]), weight)


def signature(expr):
    return tuple((n.kind, n.name if n.kind == "var" else "", n.value) for n in expr.nodes)


def grid(n=7):
    axis = np.linspace(-29.5, 29.5, n)
    return [a.ravel() for a in np.meshgrid(axis, axis, axis, indexing="ij")]


def quiet(expr):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        return evaluate(expr, *grid())


def test_paper_example_one_mutation_of_2_and_one_crossover_of_1_and_2():
    rng = np.random.default_rng(2024)
    children = breed([PAPER_1, PAPER_2], [op("m2"), op("c1,2")], rng)
    assert len(children) == 2
    mutant, cross = children
    assert (mutant.lineage.op, mutant.lineage.parents) == ("m", (2,))
    assert (cross.lineage.op, cross.lineage.parents) == ("c", (1, 2))
    (node,) = mutant.lineage.nodes
    assert node in mutation_points(PAPER_2)
    if PAPER_2.nodes[node].kind == "neg":
        assert mutant.expr.size == PAPER_2.size - 1
    else:  # exactly the chosen node differs
        diff = [k for k in range(PAPER_2.size) if signature(mutant.expr)[k] != signature(PAPER_2)[k]]
        assert diff == [node]
    i, j = cross.lineage.nodes
    assert i in crossover_points(PAPER_1) and j in crossover_points(PAPER_2)
    assert cross.expr == crossover_at(PAPER_1, PAPER_2, i, j)[0]
    for child in children:
        assert child.expr.has_consistent_constants()
        assert np.all(np.isfinite(quiet(child.expr)))
        assert parse_postfix(to_postfix(child.expr), child.expr.constants) == child.expr


def test_keep_new_and_blend():
    rng = np.random.default_rng(5)
    children = breed([SPHERE, PAPER_2], [op("k2"), op("n"), op("b1,2"), op("b1,2,0.8")], rng,
                     domain=DOMAIN)
    kept, new, half, mostly_sphere = children
    assert kept.expr == PAPER_2.renamed_constants() and kept.lineage.op == "k"
    assert new.lineage == Lineage("n", note="random") and crosses_level(new.expr, DOMAIN)
    # the breeder torus is inside-out (its leading minus): its scale is negative
    scales = (field_scale(SPHERE, DOMAIN), -field_scale(PAPER_2, DOMAIN))
    assert half.expr == blend(SPHERE, PAPER_2, 0.5, scales=scales)
    assert mostly_sphere.expr == blend(SPHERE, PAPER_2, 0.8, scales=scales)
    assert half.lineage.weight is None and mostly_sphere.lineage.weight == 0.8
    assert mostly_sphere.lineage.line == "b1,2,0.8"


def test_description_lines_as_text():
    a = breed([PAPER_1, PAPER_2], ["m2", "c1,2", "b2,1,0.125"], np.random.default_rng(1))
    b = breed([PAPER_1, PAPER_2], [op("m2"), op("c1,2"), op("b2,1,0.125")], np.random.default_rng(1))
    assert a == b
    assert [c.lineage.line for c in a] == ["m2", "c1,2", "b2,1,0.125"]
    assert [c.lineage.line for c in a] == [str(op(t)) for t in ("m2", "c1,2", "b2,1,0.125")]


def test_a_100000_node_tree_breeds_without_recursion():
    from ga.tree import Expr, Node

    nodes = [Node("var", "x")]
    for k in range(100_000):
        nodes += [Node("var", "y") if k % 2 else Node("const", "a1", 2.0), Node("+-*/"[k % 4])]
    big = Expr(nodes)
    roomy = Limits(max_height=10**6, max_size=10**6)
    children = breed([big, PAPER_2], ["m1", "c1,2", "c2,1", "b1,2", "k1"], np.random.default_rng(0),
                     limits=roomy)
    assert children[0].expr.size == big.size and children[4].expr == big
    i, j = children[1].lineage.nodes
    assert children[1].expr == crossover_at(big, PAPER_2, i, j)[0]
    j, i = children[2].lineage.nodes
    assert children[2].expr == crossover_at(PAPER_2, big, j, i)[0]
    assert children[3].expr.size > big.size + PAPER_2.size
    small = breed([big, PAPER_2], ["c1,2", "b1,2"], np.random.default_rng(0))  # default limits
    assert all(c.expr == big for c in small) and all("copy of parent 1" in c.lineage.note for c in small)


def test_bred_blend_of_an_inside_out_torus_and_a_sphere_lies_between_them():
    axis = np.linspace(-29.5, 29.5, 41)
    p = [a.ravel() for a in np.meshgrid(axis, axis, axis, indexing="ij")]
    inside_torus = evaluate(PAPER_2, *p) >= 0  # -T: inside positive
    inside_sphere = evaluate(SPHERE, *p) <= 0
    for w in (0.3, 0.7):
        (child,) = breed([SPHERE, PAPER_2], [op(f"b1,2,{w}")], np.random.default_rng(0))
        h = evaluate(child.expr, *p)
        inside = h <= 0
        assert np.all(inside[inside_torus & inside_sphere])
        assert not np.any(inside[~inside_torus & ~inside_sphere])
        assert inside_torus.sum() < inside.sum() < inside_sphere.sum()
    # without orientation the "between" region would be the wrong one
    raw = blend(SPHERE, PAPER_2, 0.5, scales=(field_scale(SPHERE, DOMAIN), field_scale(PAPER_2, DOMAIN)))
    assert np.any((evaluate(raw, *p) <= 0)[~inside_torus & ~inside_sphere])


def test_same_seed_same_generation_other_seed_other_generation():
    description = [op(t) for t in ("m1", "m2", "c1,2", "c2,1", "b1,2,0.3", "n", "k1")]

    def run(seed):
        children = breed([PAPER_1, PAPER_2], description, np.random.default_rng(seed))
        return [(to_postfix(c.expr), c.expr.constants, str(c.lineage)) for c in children]

    assert run(7) == run(7)
    assert run(7) != run(8)


def test_parents_are_untouched_and_children_independent():
    parents = [PAPER_1, PAPER_2]
    before = [signature(p) for p in parents]
    children = breed(parents, [op("c1,2"), op("c1,2"), op("m1"), op("k1")], np.random.default_rng(3))
    assert [signature(p) for p in parents] == before
    kept = children[3].expr
    snapshot = signature(kept)
    breed([c.expr for c in children], [op("m4")] * 20, np.random.default_rng(4))
    assert signature(kept) == snapshot


def test_crossover_with_a_parent_without_crossover_point_is_a_recorded_copy():
    leafy = X + Y  # the root is its only operator
    children = breed([leafy, PAPER_2], [op("c1,2"), op("c2,1")], np.random.default_rng(0))
    assert children[0].expr == leafy
    assert children[0].lineage.nodes == ()
    assert "no crossover point in parent 1: copy of parent 1" in children[0].lineage.note
    assert children[1].expr == PAPER_2.renamed_constants()
    assert "no crossover point in parent 2" in children[1].lineage.note


def test_oversized_children_are_copies_of_the_first_parent():
    limits = Limits(max_height=30, max_size=60)
    children = breed([PAPER_2, PAPER_2], [op("b1,2")] + [op("c1,2")] * 20, np.random.default_rng(1),
                     limits=limits)
    assert children[0].expr == PAPER_2.renamed_constants()  # a blend of two 54-node trees
    assert "too large" in children[0].lineage.note
    for child in children:
        assert limits.admits(child.expr) or child.expr == PAPER_2.renamed_constants()
    assert any("copy of parent 1" in c.lineage.note for c in children[1:])


@pytest.mark.parametrize(
    "bad, match",
    [(BreedOp("m", (3,), None), "does not exist"), (BreedOp("c", (1, 0), None), "does not exist")],
)
def test_bad_descriptions(bad, match):
    with pytest.raises(ValueError, match=match):
        breed([PAPER_1, PAPER_2], [bad], np.random.default_rng(0))


def test_lineage_text():
    lineage = Lineage("c", (1, 2), (5, 9), None, "")
    assert str(lineage) == "c1,2 at node 5,9"
    assert lineage.to_dict() == {"op": "c", "parents": [1, 2], "nodes": [5, 9], "weight": None,
                                 "note": "", "line": "c1,2", "retries": 0, "rejected": []}
    assert isinstance(Child(X), Child)


# -- initial populations -----------------------------------------------------------------------
def test_random_trees_cross_the_threshold_more_often_than_not():
    rng = np.random.default_rng(12345)
    trees = [random_expr(rng) for _ in range(300)]
    share = np.mean([crosses_level(t, DOMAIN) for t in trees])
    assert share > 0.6
    for t in trees:
        assert t.variables and t.height <= 5
        for i, node in enumerate(t.nodes):
            if node.kind == "^":
                exponent = t.subtree(t.children(i)[1])
                assert exponent.size == 1 and exponent.nodes[0].value in (2.0, 3.0)


def test_random_population_crosses_and_is_reproducible():
    a = random_population(20, np.random.default_rng(9), domain=DOMAIN)
    b = random_population(20, np.random.default_rng(9), domain=DOMAIN)
    assert a == b
    assert all(crosses_level(t, DOMAIN) for t in a)


def test_rescaled_keeps_the_field_values():
    source, target = ((-1.5, 1.5), (0.0, 3.0), (-1.0, 2.0)), DOMAIN
    tree = X * X + Y * const("a1", 2.0) - Z
    moved = rescaled(tree, source, target)
    rng = np.random.default_rng(0)
    p = [rng.uniform(lo, hi, 50) for lo, hi in target]
    q = [lo_s + (v - lo_t) * (hi_s - lo_s) / (hi_t - lo_t)
         for v, (lo_s, hi_s), (lo_t, hi_t) in zip(p, source, target)]
    np.testing.assert_allclose(evaluate(moved, *p), evaluate(tree, *q), rtol=1e-12, atol=1e-12)
    assert rescaled(tree, DOMAIN, DOMAIN) == tree.renamed_constants()


def test_library_population_mixes_and_varies_the_classics():
    from ga import library

    k = len(library.names())
    n = k + 9
    population = library_population(n, np.random.default_rng(3))
    assert len(population) == n
    assert all(t.has_consistent_constants() for t in population)
    assert len(set(population[k:])) == 9  # varied
    assert library_population(n, np.random.default_rng(3)) == population
    # the classics are the library's trees verbatim (f - iso), each in its own library box, where
    # its surface crosses 0; nothing was added to them (issue 12: no x -> x*k rescaling)
    members = library_members(n, np.random.default_rng(3))
    assert [e for e, _ in members] == population
    for name, (tree, dom) in zip(library.names(), members[:k]):
        s = library.get(name)
        assert dom == s.domain
        assert tree == (s.expr if s.iso == 0.0 else s.expr - const("t", s.iso)).renamed_constants()
        assert crosses_level(tree, dom, samples=16)
    torus = population[library.names().index("torus")]
    assert torus == library.get("torus").expr and torus.size == 53
    for t in population:
        assert np.all(np.isfinite(quiet(t)))


def test_population_from_file(tmp_path):
    from ga import files

    path = tmp_path / "gen.txt"
    files.write_equation_file(path, [PAPER_1, SPHERE])
    assert [signature(e) for e in population_from_file(path)] == [signature(PAPER_1), signature(SPHERE)]


def closed(expr):
    """Crosses 0 on a 12³ grid of the box while every boundary sample is on one side."""
    axis = np.linspace(-29.5, 29.5, 12)
    p = [a.ravel() for a in np.meshgrid(axis, axis, axis, indexing="ij")]
    v = evaluate(expr, *p)
    boundary = v[np.max(np.abs(p), axis=0) == 29.5]
    return bool(np.any(v <= 0) and np.any(v > 0) and (np.all(boundary > 0) or np.all(boundary <= 0)))


def test_enveloped_random_trees_are_closed_far_more_often():
    plain = random_population(60, np.random.default_rng(1), domain=DOMAIN)
    blobs = random_population(60, np.random.default_rng(1), domain=DOMAIN, envelope=True)
    assert sum(map(closed, blobs)) > 10 * max(1, sum(map(closed, plain)))
    for t in blobs:
        assert crosses_level(t, DOMAIN)
        assert all(not t.subtree(t.children(i)[1]).variables for i, n in enumerate(t.nodes) if n.kind == "^")
    # strength 0 is the ellipsoid filling 60 % of the box
    ellipsoid = enveloped(X * Y, ((-10.0, 10.0), (0.0, 40.0), (-5.0, 5.0)), strength=0.0)
    got = evaluate(ellipsoid, np.array([6.0, 0.0, 0.0]), np.array([20.0, 32.0, 20.0]),
                   np.array([0.0, 0.0, 3.0]))
    np.testing.assert_allclose(got, [0.0, 0.0, 0.0], atol=1e-12)


@pytest.mark.parametrize("name", ["ga.operators", "ga.breeding", "ga.ranking", "ga.simplification"])
def test_docstring_examples_run(name):
    import doctest
    import importlib

    result = doctest.testmod(importlib.import_module(name))
    assert result.attempted > 0 and result.failed == 0
