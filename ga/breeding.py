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
a note on what happened.  A generation is a pure function of the parents, the description, the
parameters and the random generator's state: the same seed gives the same children.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Iterable, Sequence

import numpy as np

from .description import parse_breed_op
from .operators import (
    crossover_points,
    DEFAULT_LIMITS,
    Limits,
    check_rng,
    crossover_traced,
    mutate_traced,
    blend,
    field_orientation,
    field_scale,
)
from .random_trees import DEFAULT_DOMAIN, random_population
from .tree import Expr

__all__ = ["Lineage", "Child", "breed", "BREED_OPS"]

#: The operation letters of a breeder description.
BREED_OPS = ("m", "c", "k", "n", "b")
_ARITY = {"m": 1, "c": 2, "k": 1, "n": 0, "b": 2}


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
    """

    op: str
    parents: tuple[int, ...] = ()
    nodes: tuple[int, ...] = ()
    weight: float | None = None
    note: str = ""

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
        return text

    def to_dict(self) -> dict:
        """A JSON-ready dictionary."""
        return {"op": self.op, "parents": list(self.parents), "nodes": list(self.nodes),
                "weight": self.weight, "note": self.note, "line": self.line}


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
        Keyword arguments of :func:`ga.random_trees.random_population` (e.g. ``envelope=True``)
        and :func:`ga.random_trees.random_expr` for newcomers.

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

    children: list[Child] = []
    for item in description:
        op, parents, weight, text = _as_op(item)
        for p in parents:
            if not 1 <= p <= len(equations):
                raise ValueError(f"{text!r}: equation {p} does not exist (there are "
                                 f"{len(equations)})")
        trees = [equations[p - 1] for p in parents]
        if op == "k":
            child = Child(trees[0].renamed_constants(), Lineage("k", parents, note="kept"))
        elif op == "m":
            tree, node, change = mutate_traced(trees[0], rng, None, spread, constants)
            child = Child(tree, Lineage("m", parents, (node,), note=change))
        elif op == "c":
            first, _, points = crossover_traced(trees[0], trees[1], rng)
            if points is None:
                which = 1 if not _has_point(trees[0]) else 2
                child = Child(first.renamed_constants(), Lineage(
                    "c", parents, note=f"no crossover point in parent {which}: copy of parent 1"))
            else:
                child = _limited(Child(first, Lineage("c", parents, points)), trees[0], limits)
        elif op == "b":
            w = 0.5 if weight is None else weight
            tree = blend(trees[0], trees[1], w, scales=(scale(parents[0]), scale(parents[1])),
                         iso=iso)
            child = _limited(Child(tree, Lineage("b", parents, weight=weight)), trees[0], limits)
        else:  # "n"
            (tree,) = random_population(1, rng, domain=domain, iso=iso, limits=limits,
                                        **(random_options or {}))
            child = Child(tree, Lineage("n", note="random"))
        children.append(child)
    return children


def _has_point(expr: Expr) -> bool:
    return bool(crossover_points(expr))


def _limited(child: Child, parent: Expr, limits: Limits) -> Child:
    # DEAP's staticLimit, recorded in the lineage.
    e = child.expr
    if limits.admits(e):
        return child
    why = (f"too large (size {e.size} > {limits.max_size})" if e.size > limits.max_size
           else f"too tall (height {e.height} > {limits.max_height})")
    old = child.lineage
    note = f"{old.note}; " if old.note else ""
    lineage = Lineage(old.op, old.parents, old.nodes, old.weight, f"{note}{why}: copy of parent 1")
    return Child(parent.renamed_constants(), lineage)
