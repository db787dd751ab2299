"""The genetic breeder: a generation of equations plus a breeder description → the next generation.

Description lines (paper, section 4, and our extensions; one line is **one** child, equation
numbers are 1-based):

=============  =================================================================================
``m<i>``       a mutation of equation i (:func:`ga.operators.mutate`)
``c<i>,<j>``   a crossover of i and j; the child is the *first* offspring: i's tree with a
               subtree of j's (:func:`ga.operators.crossover`)
``k<i>``       equation i kept unchanged (elitism)
``n``          a new random equation that crosses τ in the domain
               (:func:`ga.random_trees.random_population`)
``b<i>,<j>``   a blend of i and j, weight 0.5; ``b<i>,<j>,<w>`` with weight w in [0, 1]
               (:func:`ga.operators.blend`; fields normalised by :func:`ga.operators.field_scale`
               and oriented inside-negative by :func:`ga.operators.field_orientation`)
=============  =================================================================================

Every child carries a :class:`Lineage`: the operation, the parents, the node indices chosen and
a note on what happened.

Screening (viability)
---------------------
``breed(..., screen=S, retries=R)`` shows a child to ``S.check`` before it takes its place; a
child ``S`` refuses is drawn again **by the same line** (same operation, same parents, fresh
random choices), up to ``R`` times.  The lineage records how many re-draws there were and why
(:attr:`Lineage.retries`, :attr:`Lineage.rejected`).  A refusal is *hard* (no surface, a plane,
a repeat: the tile would be wasted) or *soft* (:class:`Verdict` ``soft=True``, e.g. "cut by the
box" when the user prefers closed surfaces).  When every draw of a line is refused, the last one
is kept if its refusals were all soft; after hard ones the line falls back to newcomers (``n``,
``R`` more tries, recorded in the note), and then the draw whose refusal costs least
(:attr:`Verdict.cost`: a repeat is still a surface, a pole sliver is not; the last of equal
ones) is kept, so a generation always has its full size.  ``S.take`` is told of every child kept (elites too), so
that later lines are compared with their siblings.  ``ga`` has no renderer; the screen comes from
the caller (the workbench's is :class:`workbench.render.viability.Screen`).  A generation is a pure function of the parents, the description, the
parameters and the random generator's state: the same seed gives the same children.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Iterable, NamedTuple, Protocol, Sequence

import numpy as np

from .description import parse_breed_op
from .operators import (
    DEFAULT_LIMITS,
    Limits,
    blend,
    check_rng,
    crossover_points,
    crossover_traced,
    mutate_traced,
    field_orientation,
    field_scale,
)
from .random_trees import DEFAULT_DOMAIN, random_population
from .tree import Expr

__all__ = ["Lineage", "Child", "breed", "BREED_OPS", "Verdict", "Screen"]

#: The operation letters of a breeder description.
BREED_OPS = ("m", "c", "k", "n", "b")
_ARITY = {"m": 1, "c": 2, "k": 1, "n": 0, "b": 2}


class Verdict(NamedTuple):
    """Why a screen refuses a child: a short reason, whether the refusal is soft, and its cost.

    ``cost`` says how bad the refused child would be on a tile (1: wasted, e.g. no surface;
    less: a surface, e.g. only a repeat): when every draw of a line and of its newcomers is
    refused, the draw of least cost is kept, the last of equal ones (see the module notes).
    """

    reason: str
    soft: bool = False
    cost: float = 1.0


class Screen(Protocol):
    """What :func:`breed` needs of a viability screen (see the module notes)."""

    def check(self, expr: Expr, line: str) -> Verdict | None:
        """None to accept ``expr`` (bred by description line ``line``), else why not."""

    def take(self, expr: Expr, line: str) -> None:
        """``expr`` (bred by ``line``) takes a tile (accepted, kept after retries, an elite)."""


@dataclass(frozen=True)
class Lineage:
    """Where a child comes from.

    Attributes
    ----------
    op : str
        ``"m"``, ``"c"``, ``"k"``, ``"n"`` or ``"b"`` (see the module notes).
    parents : tuple of int
        1-based equation numbers of the parents, in description order (``()`` for ``n``).
    nodes : tuple of int
        Postfix indices (0-based) of the nodes chosen in each parent: one for a mutation, one per
        parent for a crossover, ``()`` when no node was chosen (keep, new, blend, or a crossover
        with a parent that has no crossover point).
    weight : float or None
        The blend weight (``b`` only).
    note : str
        What happened, e.g. ``"+ -> *"``, ``"no crossover point in parent 1: copy of
        parent 1"``, ``"too large (size 530 > 512): copy of parent 1"``.
    retries : int
        How many draws of this line a screen refused (0 without a screen): the number of
        re-draws, plus one when the child was kept although refused.
    rejected : tuple of str
        The reasons of those refusals, in order (e.g. ``("plane", "repeats sibling 3")``).
    """

    op: str
    parents: tuple[int, ...] = ()
    nodes: tuple[int, ...] = ()
    weight: float | None = None
    note: str = ""
    retries: int = 0
    rejected: tuple[str, ...] = ()

    @property
    def line(self) -> str:
        """The description line this child was bred from, e.g. ``"c1,2"``."""
        text = self.op + ",".join(str(p) for p in self.parents)
        if self.weight is not None:
            text += "," + repr(float(self.weight))  # as ga.description.BreedOp writes it
        return text

    def __str__(self) -> str:
        text = self.line
        if self.nodes:
            text += " at node " + ",".join(str(n) for n in self.nodes)
        if self.note:
            text += f" ({self.note})"
        if self.retries:
            text += f" [re-drawn {self.retries}x: {', '.join(self.rejected)}]"
        return text

    def to_dict(self) -> dict:
        """A JSON-ready dictionary."""
        return {"op": self.op, "parents": list(self.parents), "nodes": list(self.nodes),
                "weight": self.weight, "note": self.note, "line": self.line,
                "retries": self.retries, "rejected": list(self.rejected)}


@dataclass(frozen=True)
class Child:
    """One member of the next generation: its tree and where it came from."""

    expr: Expr
    lineage: Lineage = field(default_factory=lambda: Lineage("n"))


def _as_op(item) -> tuple[str, tuple[int, ...], float | None, str]:
    if isinstance(item, str):
        item = parse_breed_op(item)
    op, parents, weight = item.op, tuple(int(p) for p in item.parents), item.weight
    if op not in _ARITY:
        raise ValueError(f"unknown breeder operation {op!r}; expected one of {BREED_OPS}")
    if len(parents) != _ARITY[op]:
        raise ValueError(f"{str(item)!r}: {op!r} takes {_ARITY[op]} parent(s), got {len(parents)}")
    if weight is not None and op != "b":
        raise ValueError(f"{str(item)!r}: only a blend takes a weight")
    return op, parents, (None if weight is None else float(weight)), str(item)


def breed(
    equations: Sequence[Expr],
    description: Iterable,
    rng: np.random.Generator,
    *,
    spread: float = 0.5,
    constants: str = "leaf",
    limits: Limits = DEFAULT_LIMITS,
    domain: Sequence[tuple[float, float]] = DEFAULT_DOMAIN,
    iso: float = 0.0,
    normalise_blends: bool = True,
    random_options: dict | None = None,
    screen: Screen | None = None,
    retries: int = 0,
    max_checks: int | None = None,
    to_power: bool = False,
    in_exponents: bool = False,
    into_exponents: bool = False,
) -> list[Child]:
    """Breed the next generation, one child per description line, in order.

    Parameters
    ----------
    equations : sequence of Expr
        The current generation; description lines refer to them as 1, 2, …
    description : iterable of ga.description.BreedOp or str
        The breeder description (objects with ``op``, ``parents``, ``weight``, or lines such as
        ``"c1,2"``).
    rng : numpy.random.Generator
        The only source of randomness; the children are a pure function of its state.
    spread : float, default: 0.5
        Mutation spread of numbers (±50 %).
    constants : {"leaf", "name"}, default: "leaf"
        Mutation of shared named constants (see :mod:`ga.operators`).
    limits : Limits
        Bloat control: a crossover or blend child beyond the limits is replaced by a copy of
        its first parent, and the lineage says so.  (A mutation never grows a tree.)
    domain : ((xmin, xmax), (ymin, ymax), (zmin, zmax)), default: ((-29.5, 29.5),) * 3
        World box: newcomers (``n``) cross ``iso`` in it, blends normalise their fields on it.
    iso : float, default: 0.0
        The surface threshold τ.
    normalise_blends : bool, default: True
        Before blending, divide each parent field by its :func:`~ga.operators.field_scale` and
        turn inside-out parents the right way round (:func:`~ga.operators.field_orientation`),
        so that the blend lies between the two surfaces.
    random_options : dict, optional
        Keyword arguments of :func:`ga.random_trees.random_population` and
        :func:`ga.random_trees.random_expr` for newcomers.  Default
        :data:`NEWCOMER_OPTIONS`: closed shapes (an ellipsoid deformed by a random tree,
        drawn until closed in the box); ``{"envelope": False, "closed": False}`` is the old
        behaviour (free random trees, mostly planes and sheets).
    screen : Screen, optional
        A viability screen (see the module notes); None: every child is kept as drawn.
    retries : int, default: 0
        Re-draws per line a screen may ask for.
    max_checks : int, optional
        Checks the screen may make beyond one per line, for the whole generation (default:
        twice the number of lines, at least ``3 * retries``): bounds the time from the breed key to the grid.  A line
        that finds them spent takes an unchecked newcomer after a hard refusal.
    to_power, in_exponents, into_exponents : bool, default: False
        The paper's future work (see :mod:`ga.operators`): mutation into ``^``, mutation inside
        exponents, crossover into exponents.

    Returns
    -------
    list of Child
        The children with their lineage; every tree has consistent constant names.

    Raises
    ------
    ValueError
        For an unknown operation or an equation number out of range.

    Examples
    --------
    >>> import numpy as np
    >>> from ga import X, Y, Z, const, to_infix
    >>> sphere = X * X + Y * Y + Z * Z - const("a1", 100.0)
    >>> children = breed([sphere, X * Y - Z], ["k1", "m1", "c1,2", "b1,2,0.25"],
    ...                  np.random.default_rng(0))
    >>> for child in children:
    ...     print(child.lineage, "|", to_infix(child.expr))
    k1 (kept) | x*x + y*y + z*z - a1
    m1 at node 11 (a1 100 -> 76.9787) | x*x + y*y + z*z - a1
    c1,2 at node 9,2 | x*x + y*y + x*y - a1
    b1,2,0.25 | a1*(x*x + y*y + z*z - a2) + a3*(x*y - z)
    """
    check_rng(rng)
    equations = list(equations)
    for k, e in enumerate(equations, 1):
        if not isinstance(e, Expr):
            raise TypeError(f"equation {k} is {type(e).__name__}, not ga.Expr")
    scales: dict[int, float] = {}

    def scale(k: int) -> float:
        if k not in scales:
            e = equations[k - 1]
            scales[k] = (field_orientation(e, domain, iso=iso) * field_scale(e, domain, iso=iso)
                         if normalise_blends else 1.0)
        return scales[k]

    retries = int(retries)
    if retries < 0:
        raise ValueError(f"retries must be >= 0, got {retries}")
    newcomer_options = NEWCOMER_OPTIONS if random_options is None else random_options
    lines = [_as_op(item) for item in description]
    for op, parents, weight, text in lines:
        for p in parents:
            if not 1 <= p <= len(equations):
                raise ValueError(f"{text!r}: equation {p} does not exist (there are "
                                 f"{len(equations)})")

    def draw(op, parents, weight) -> Child:
        trees = [equations[p - 1] for p in parents]
        if op == "k":
            return Child(trees[0].renamed_constants(), Lineage("k", parents, note="kept"))
        if op == "m":
            tree, node, change = mutate_traced(trees[0], rng, None, spread, constants, to_power,
                                         in_exponents)
            return Child(tree, Lineage("m", parents, (node,), note=change))
        if op == "c":
            first, _, points = crossover_traced(trees[0], trees[1], rng, into_exponents)
            if points is None:
                which = 1 if not _has_point(trees[0], into_exponents) else 2
                return Child(first.renamed_constants(), Lineage(
                    "c", parents, note=f"no crossover point in parent {which}: copy of parent 1"))
            return _limited(Child(first, Lineage("c", parents, points)), trees[0], limits)
        if op == "b":
            w = 0.5 if weight is None else weight
            tree = blend(trees[0], trees[1], w, scales=(scale(parents[0]), scale(parents[1])),
                         iso=iso)
            return _limited(Child(tree, Lineage("b", parents, weight=weight)), trees[0], limits)
        (tree,) = random_population(1, rng, domain=domain, iso=iso, limits=limits,
                                    **newcomer_options)
        return Child(tree, Lineage("n", note="random"))

    children: list[Child] = []
    budget = [max(2 * len(lines), 3 * retries) if max_checks is None else int(max_checks)]
    for op, parents, weight, text in lines:
        child = draw(op, parents, weight)
        if screen is not None and op != "k":
            child = _screened(child, lambda: draw(op, parents, weight),
                              lambda: draw("n", (), None), screen, text, retries, budget)
        if screen is not None:
            screen.take(child.expr, child.lineage.line)
        children.append(child)
    return children


#: Newcomers' options by default: closed shapes (see :func:`ga.random_trees.random_population`).
NEWCOMER_OPTIONS = {"envelope": True, "closed": True}


def _screened(child: Child, again, newcomer, screen: Screen, line: str, retries: int,
              budget: list[int]) -> Child:
    """The first draw of ``line`` the screen accepts (see the module notes).

    ``budget[0]`` is the number of checks left for the generation; every check but a line's
    first spends one, and a line that finds it spent takes an unchecked newcomer after a hard
    refusal.
    """
    rejected: list[str] = []
    # The hard-refused draw of least cost so far, and whether a newcomer drew it.
    best: list = [None, float("inf"), False]

    def verdict_of(candidate: Child, first: bool = False, newcomer_draw: bool = False) -> Verdict | None:
        if not first:
            budget[0] -= 1
        verdict = screen.check(candidate.expr, candidate.lineage.line)
        if isinstance(verdict, str):
            verdict = Verdict(verdict)
        if verdict is not None:
            rejected.append(verdict.reason)
            if not verdict.soft and float(verdict.cost) <= best[1]:
                best[:] = [candidate, float(verdict.cost), newcomer_draw]
        return verdict

    def out_of_budget() -> bool:
        return budget[0] <= 0

    soft_kept = None  # the last draw refused only softly (e.g. cut by the box)
    verdict = verdict_of(child, first=True)
    if verdict is None:
        return child
    if verdict.soft:
        soft_kept = child
    for _ in range(retries):
        if out_of_budget():
            break
        child = again()
        verdict = verdict_of(child)
        if verdict is None:
            return _with_retries(child, rejected, "")
        if verdict.soft:
            soft_kept = child
    if soft_kept is not None or line.startswith("n") and not out_of_budget() or retries == 0:
        kept = soft_kept if soft_kept is not None else best[0]
        return _with_retries(kept, rejected, "kept after every draw was refused")
    why = f"newcomer after {len(rejected)} refused draws of {line}"
    if out_of_budget():
        # No checks left: a newcomer is a closed shape by construction (no empty frame, no
        # plane), only perhaps a repeat.
        return _with_retries(newcomer(), rejected, why + "; screen budget spent: unchecked")
    for _ in range(retries):
        if out_of_budget():
            return _with_retries(newcomer(), rejected, why + "; screen budget spent: unchecked")
        child = newcomer()
        if verdict_of(child, newcomer_draw=True) is None:
            return _with_retries(child, rejected, why)
    if not best[2]:  # a draw of the line itself refused more mildly than every newcomer
        return _with_retries(best[0], rejected, f"kept the mildest of {len(rejected)} refused draws "
                                                f"(newcomers too)")
    return _with_retries(best[0], rejected, why + "; kept after every draw was refused")


def _with_retries(child: Child, rejected: list[str], why: str) -> Child:
    if not rejected:
        return child
    old = child.lineage
    note = "; ".join(part for part in (old.note, why) if part)
    return Child(child.expr, Lineage(old.op, old.parents, old.nodes, old.weight, note,
                                     len(rejected), tuple(rejected)))


def _has_point(expr: Expr, into_exponents: bool = False) -> bool:
    return bool(crossover_points(expr, into_exponents=into_exponents))


def _limited(child: Child, parent: Expr, limits: Limits) -> Child:
    # DEAP's staticLimit, recorded in the lineage.
    e = child.expr
    if limits.admits(e):
        return child
    why = (f"too large (size {e.size} > {limits.max_size})" if e.size > limits.max_size
           else f"too tall (height {e.height} > {limits.max_height})")
    old = child.lineage
    note = f"{old.note}; " if old.note else ""
    lineage = Lineage(old.op, old.parents, old.nodes, old.weight, f"{note}{why}: copy of parent 1",
                      old.retries, old.rejected)
    return Child(parent.renamed_constants(), lineage)
