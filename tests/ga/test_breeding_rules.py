"""Issue 12 in ga: the paper's rules exactly (root negation, verbatim library), the paper's future
work as options, the screen hook of the breeder (re-draws, lineage), closed newcomers."""

from __future__ import annotations

import numpy as np
import pytest

from ga import X, Y, Z, const, library
from ga.breeding import NEWCOMER_OPTIONS, Verdict, breed
from ga.evaluate import evaluate
from ga.operators import crossover, crossover_at, crossover_points, mutate, mutation_points, root_chain
from ga.postfix import parse_postfix
from ga.random_trees import closed_in, library_members, random_population

DOMAIN = ((-29.5, 29.5),) * 3
# The paper's genetic-breeder example: the torus whose trailing '-' negates it at the root.
BREEDER_TORUS = parse_postfix(
    "xx*yy*+zz*+a4a4*a5a5*+-xx*yy*+zz*+a4a4*a5a5*+-*a6a4*a4*a5a5*zz*-*--", [12.0, 5.0, 4.0], base=4)
BREEDER_FIRST = parse_postfix("xx*a0*yy*a1*+zz*a2*-a3+", [3.0, 2.0, 0.9, 1.0])


# -- the root exclusion holds through a negation at the root ------------------------------------
def test_breeder_torus_has_a_root_negation_and_its_body_is_no_crossover_point():
    root = BREEDER_TORUS.size - 1
    assert BREEDER_TORUS.nodes[root].kind == "neg"
    assert root_chain(BREEDER_TORUS) == (root, root - 1)
    points = crossover_points(BREEDER_TORUS)
    assert root not in points and root - 1 not in points
    body = BREEDER_TORUS.subtree(root - 1)
    assert all(BREEDER_TORUS.subtree(j) != body for j in points)
    with pytest.raises(ValueError, match="not a crossover point"):
        crossover_at(BREEDER_FIRST, BREEDER_TORUS, crossover_points(BREEDER_FIRST)[0], root - 1)


def test_crossover_with_the_breeder_torus_never_hands_on_only_a_sign():
    rng = np.random.default_rng(12)
    body = BREEDER_TORUS.subtree(BREEDER_TORUS.size - 2)
    for _ in range(300):
        first, second = crossover(BREEDER_FIRST, BREEDER_TORUS, rng)
        # the second child keeps more of the torus than its sign: never -(subtree of the first)
        assert not (second.nodes[-1].kind == "neg" and second.subtree(second.size - 2).size
                    < body.size // 2 and second.size < 12)
        # the first child never receives the whole torus body
        assert body.size > first.size - 2 or body.nodes not in [
            first.nodes[i:i + body.size] for i in range(first.size - body.size + 1)]


def test_a_chain_of_negations_is_part_of_the_root():
    tree = -(-(X + Y))
    assert root_chain(tree) == (4, 3, 2)
    assert crossover_points(tree) == ()
    deeper = -((X + Y) * Z)
    assert crossover_points(deeper) == (2,)  # x+y; the product below the root negation is not


# -- the library bred verbatim ------------------------------------------------------------------
def test_library_members_are_the_printed_trees_in_their_own_boxes():
    members = library_members(len(library.names()), np.random.default_rng(0))
    for name, (tree, dom) in zip(library.names(), members):
        s = library.get(name)
        assert dom == s.domain
        if s.iso == 0.0:
            assert tree == s.expr  # not one node added
    torus = dict(zip(library.names(), members))["torus"][0]
    assert torus.size == 53
    # its mutations keep the printed shape: same size, never a rescaled variable x*k to mutate
    rng = np.random.default_rng(1)
    for _ in range(50):
        child = mutate(torus, rng)
        assert child.size == 53
        assert sum(n.kind == "var" for n in child.nodes) == sum(n.kind == "var" for n in torus.nodes)


# -- the paper's future work, off by default ----------------------------------------------------
def test_disallowed_operations_are_options_off_by_default():
    power = parse_postfix("xa1^y+", [2.0], base=1)  # x^2 + y
    assert 1 not in mutation_points(power) and 2 not in mutation_points(power)
    assert 1 in mutation_points(power, in_exponents=True)
    assert 2 in mutation_points(power, to_power=True)
    rng = np.random.default_rng(0)
    ops = {mutate_node(X + Y, rng, to_power=False) for _ in range(60)}
    assert "^" not in ops
    ops = {mutate_node(X + Y, rng, to_power=True) for _ in range(60)}
    assert "^" in ops
    tree = parse_postfix("xa1^y*z+", [3.0], base=1)  # (x^3 * y) + z
    assert crossover_points(tree) == (2, 4)
    with_exponent = crossover_points(tree, into_exponents=True)
    assert 1 in with_exponent  # the exponent leaf itself
    child, _ = crossover_at(tree, X * Y + Z, 1, 2, into_exponents=True)
    power_at = next(i for i, n in enumerate(child.nodes) if n.kind == "^")
    assert any(n.kind == "var" for n in child.subtree(child.children(power_at)[1]).nodes)


def mutate_node(tree, rng, **options):
    child = mutate(tree, rng, **options)
    return child.nodes[-1].kind if child.nodes[:-1] == tree.nodes[:-1] else "leaf"


# -- the screen hook ------------------------------------------------------------------------------
class RefuseFirst:
    """Refuses the first ``n`` checks with ``reason``; records every check."""

    def __init__(self, n, reason="plane", soft=False):
        self.n, self.reason, self.soft = n, reason, soft
        self.checked, self.taken = [], []

    def check(self, expr, line):
        self.checked.append((expr, line))
        if len(self.checked) <= self.n:
            return Verdict(self.reason, self.soft)
        return None

    def take(self, expr, line):
        self.taken.append((expr, line))


SPHERE = X * X + Y * Y + Z * Z - const("a1", 400.0)


def test_a_refused_child_is_redrawn_by_the_same_line_and_the_lineage_says_why():
    screen = RefuseFirst(2)
    (child,) = breed([SPHERE], ["m1"], np.random.default_rng(0), screen=screen, retries=5)
    assert child.lineage.op == "m" and child.lineage.parents == (1,)
    assert child.lineage.retries == 2 and child.lineage.rejected == ("plane", "plane")
    assert [line for _, line in screen.checked] == ["m1", "m1", "m1"]
    assert screen.taken == [(child.expr, "m1")]
    assert "re-drawn 2x: plane, plane" in str(child.lineage)
    # a pure function of the seed, re-draws included
    (again,) = breed([SPHERE], ["m1"], np.random.default_rng(0), screen=RefuseFirst(2), retries=5)
    assert again == child


def test_after_every_hard_refusal_the_line_falls_back_to_a_newcomer():
    screen = RefuseFirst(3, "empty")
    (child,) = breed([SPHERE], ["m1"], np.random.default_rng(0), screen=screen, retries=2)
    assert child.lineage.op == "n"
    assert child.lineage.rejected == ("empty",) * 3
    assert "newcomer after 3 refused draws of m1" in child.lineage.note


class Costs:
    """Refuses every draw: the draws numbered in ``mild`` (1-based) as cheap repeats."""

    def __init__(self, mild):
        self.mild, self.checked = set(mild), []

    def check(self, expr, line):
        self.checked.append((expr, line))
        if len(self.checked) in self.mild:
            return Verdict("repeat of parent 1", cost=0.5)
        return Verdict("poles")

    def take(self, expr, line):
        pass


@pytest.mark.parametrize("mild, op", [((2,), "m"), ((4,), "n"), ((), "n")])
def test_when_every_draw_is_refused_the_mildest_refusal_is_kept(mild, op):
    # issue 12: a newcomer refused as a pole sliver took a tile, where an earlier draw of the
    # line was only a repeat
    screen = Costs(mild)
    (child,) = breed([SPHERE], ["m1"], np.random.default_rng(0), screen=screen, retries=2)
    assert len(screen.checked) == 5  # 3 draws of the line, 2 newcomers
    expected = screen.checked[mild[0] - 1][0] if mild else screen.checked[-1][0]
    assert child.expr == expected and child.lineage.op == op
    assert child.lineage.retries == 5
    if mild == (2,):
        assert "kept the mildest of 5 refused draws" in child.lineage.note
        assert "newcomer" not in child.lineage.note.split("(")[0]


def test_a_soft_refusal_keeps_the_last_draw_and_elites_are_never_checked():
    screen = RefuseFirst(10, "cut", soft=True)
    children = breed([SPHERE], ["k1", "m1"], np.random.default_rng(0), screen=screen, retries=2)
    assert children[0].lineage.op == "k" and children[0].lineage.retries == 0
    assert children[1].lineage.op == "m" and children[1].lineage.retries == 3
    assert "kept" in children[1].lineage.note
    assert [line for _, line in screen.checked] == ["m1"] * 3
    assert [line for _, line in screen.taken] == ["k1", "m1"]


def test_the_screen_budget_bounds_the_checks_of_a_generation():
    screen = RefuseFirst(10 ** 6, "repeat of parent 1")
    children = breed([SPHERE], ["m1"] * 4, np.random.default_rng(0), screen=screen, retries=6,
                     max_checks=5)
    assert len(screen.checked) == 4 + 5  # one per line, then the budget
    assert all(c.lineage.op == "n" for c in children)
    assert any("screen budget spent" in c.lineage.note for c in children)


def test_without_a_screen_nothing_is_redrawn():
    children = breed([SPHERE], ["m1", "c1,1", "n"], np.random.default_rng(3))
    assert [c.lineage.retries for c in children] == [0, 0, 0]


# -- closed newcomers ---------------------------------------------------------------------------
def test_newcomers_are_closed_shapes_by_default_and_distinct():
    trees = random_population(40, np.random.default_rng(5), domain=DOMAIN, **NEWCOMER_OPTIONS)
    closed = [closed_in(t, DOMAIN) for t in trees]
    assert sum(closed) >= 0.9 * len(trees)
    assert len(set(trees)) == len(trees)
    # the old behaviour: free trees, hardly ever closed
    plain = random_population(40, np.random.default_rng(5), domain=DOMAIN)
    assert sum(closed_in(t, DOMAIN) for t in plain) < 0.3 * len(plain)
    # the newcomer of a breeder line is one of them
    (child,) = breed([SPHERE], ["n"], np.random.default_rng(2), domain=DOMAIN)
    assert closed_in(child.expr, DOMAIN)


def test_closed_in_tells_closed_from_cut_and_empty():
    assert closed_in(SPHERE, DOMAIN)
    assert not closed_in(X - const("a", 3.0), DOMAIN)  # a plane: cut by the box
    assert not closed_in(X * X + const("a", 1.0), DOMAIN)  # nothing inside
    assert not closed_in(X * X + Y * Y + Z * Z - const("a", 900.0), DOMAIN)  # touches the faces
    values = evaluate(SPHERE, np.array([0.0]), np.array([0.0]), np.array([0.0]))
    assert values[0] < 0
