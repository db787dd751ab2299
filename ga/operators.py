"""Genetic operators on expression trees: the paper's mutation and crossover, blend, bloat control.

All operators are plain functions of immutable :class:`~ga.tree.Expr` trees and a passed-in
:class:`numpy.random.Generator`; they never modify their inputs (they cannot: trees are
immutable), so offspring are independent of their parents and of each other.

Rules (M. W. Jones, *Direct Surface Rendering of General and Genetically Bred Implicit
Surfaces*, section 3)
--------------------------------------------------------------------------------------------
Mutation (:func:`mutate`)
    A *valid* node is chosen uniformly at random (:func:`mutation_points`).  A ``^`` node and
    every node of the right-hand (exponent) subtree of a ``^`` are invalid; every other node is
    valid.  Then

    * ``+ - * /`` become one of the *other three* of ``+ - * /``, each with probability 1/3;
      never ``^``;
    * ``x y z`` become one of the other two variables, each with probability 1/2;
    * a number ``c`` becomes ``c * (1 + u)`` with ``u ~ Uniform(-spread, spread)`` (a random
      percentage, ``spread=0.5`` is ±50 %); a zero, which no percentage can change, becomes
      ``u`` itself;
    * unary negation ``neg`` (our extension; the paper's trees have none) mutates by being
      **removed**: ``-a`` becomes ``a``.  The zero set is unchanged but inside and outside swap,
      which matters as soon as the tree is crossed or blended with another.

    Constants: by default (``constants="leaf"``) only the chosen leaf changes, even when other
    leaves share its name (the paper's torus uses ``a4`` several times): the paper mutates a
    *node*.  With ``constants="name"`` every leaf outside an exponent that carries the chosen
    leaf's name changes to the same new value, so a torus stays a torus of another radius.
    Leaves inside an exponent never change in either mode.

Crossover (:func:`crossover`)
    An *operator* node (``neg`` or binary, ``^`` included) is chosen uniformly at random in each
    parent (:func:`crossover_points`): the root is excluded (it would pass on no genetic
    information from that parent) and so is every node inside an exponent.  The two subtrees
    are swapped, giving two offspring.  Because no crossover point ever lies inside an exponent,
    no subtree – and in particular none containing a variable – ever lands in an exponent: the
    overflow the paper warns about cannot happen.  A ``^`` moves together with its exponent.

    **A negation at the root is part of the root** (our rule for the paper's breeder torus, whose
    trailing ``-`` reads as a unary minus at the root).  Without it the torus body – the operand
    of that root negation – would be a legal crossover point, and swapping it would hand the
    child nothing but the sign: exactly the "no genetic information" the paper excludes the root
    for.  So the root, and every node of the chain of ``neg`` nodes that starts at the root
    together with the first operand below the chain, are excluded (:func:`root_chain`).

    A parent without a crossover point (a single leaf, or a tree whose only operators are the
    root and nodes inside exponents, e.g. ``xy+`` or ``-(x+y)``) cannot take part: the two offspring are then
    unchanged copies of their parents.  :func:`crossover_at` raises instead, and the breeder
    records the copy in the child's lineage.

The paper's future work: "enabling some of the disallowed operations"
    Off by default, each one a keyword of :func:`mutate` / :func:`crossover` (and of
    :func:`ga.breeding.breed`): ``to_power=True`` lets ``+ - * /`` mutate into ``^`` too (and a
    ``^`` into the others); ``in_exponents=True`` (mutation) lets the nodes inside an exponent
    mutate (a number in an exponent changes by the spread, so ``x^2`` may become ``x^2.6``);
    ``into_exponents=True`` (crossover) makes the exponent operand of every ``^`` (and the
    operators inside it) a crossover point, so a subtree – possibly holding a variable – lands in
    an exponent.  :mod:`ga.evaluate`'s protected semantics keep such children finite; the
    benchmark (``python -m bench.breeding --allow-power``) measures how many of them are viable.

Naming
    Every offspring is returned with its constants renamed ``a1, a2, …`` in order of first use
    (:meth:`~ga.tree.Expr.renamed_constants`), so that a name always means one value and
    :func:`ga.postfix.to_postfix` prints a valid file.

Bloat control (:class:`Limits`, :func:`static_limit`)
    As DEAP's ``staticLimit``: an offspring taller or larger than the limits is replaced by a
    copy of its parent (the i-th offspring by the i-th parent).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import Callable, Sequence

import numpy as np

from .evaluate import evaluate
from .tree import ARITY, VARIABLES, Expr, Node, const

__all__ = [
    "MUTABLE_OPERATORS",
    "Limits",
    "DEFAULT_LIMITS",
    "mutation_points",
    "crossover_points",
    "root_chain",
    "mutate",
    "mutate_at",
    "mutate_traced",
    "crossover",
    "crossover_at",
    "crossover_traced",
    "check_rng",
    "sample_grid",
    "blend",
    "field_scale",
    "field_orientation",
    "static_limit",
]

#: The binary operators that mutate into one another (never into ``^``).
MUTABLE_OPERATORS = ("+", "-", "*", "/")

_CONSTANT_MODES = ("leaf", "name")


# -- bloat control -----------------------------------------------------------------------------
@dataclass(frozen=True)
class Limits:
    """Static limits on the trees an operator may create (bloat control).

    Parameters
    ----------
    max_height : int, default: 17
        Largest number of nodes on a root-to-leaf path (:attr:`ga.tree.Expr.height`; a single
        leaf has height 1).  17 is Koza's and DEAP's customary depth limit.
    max_size : int, default: 512
        Largest number of nodes.  The paper's torus has 53.
    """

    max_height: int = 17
    max_size: int = 512

    def __post_init__(self):
        if int(self.max_height) < 1 or int(self.max_size) < 1:
            raise ValueError(f"limits must be at least 1, got {self}")

    def admits(self, expr: Expr) -> bool:
        """True when ``expr`` is within both limits."""
        return expr.size <= self.max_size and expr.height <= self.max_height


#: The limits used when none are given.
DEFAULT_LIMITS = Limits()


def static_limit(limits: Limits = DEFAULT_LIMITS) -> Callable:
    """Decorator: replace every oversized offspring of an operator by a copy of a parent.

    The decorated operator takes its parent trees as leading positional arguments and returns
    one tree or a tuple of trees.  The i-th offspring that breaks ``limits`` is replaced by a
    copy of the i-th parent (of the last parent when there are fewer parents than offspring) –
    deterministic, unlike DEAP's random choice, so that lineage stays exact.

    Parameters
    ----------
    limits : Limits
        The height and size limits.

    Examples
    --------
    >>> from ga import X, Y
    >>> @static_limit(Limits(max_height=3))
    ... def grow(a):
    ...     return a * a * a
    >>> grow(X + Y) == X + Y
    True
    """

    def decorator(operator):
        @functools.wraps(operator)
        def wrapper(*args, **kwargs):
            parents = [a for a in args if isinstance(a, Expr)]
            result = operator(*args, **kwargs)
            single = isinstance(result, Expr)
            children = (result,) if single else tuple(result)
            fixed = tuple(
                child if limits.admits(child) else parents[min(k, len(parents) - 1)].copy()
                for k, child in enumerate(children)
            )
            return fixed[0] if single else fixed

        return wrapper

    return decorator


# -- where operators may act -------------------------------------------------------------------
def mutation_points(expr: Expr, *, in_exponents: bool = False, to_power: bool = False) -> tuple[int, ...]:
    """Indices of the nodes that may mutate: all but ``^`` nodes and nodes inside exponents.

    Never empty: the leftmost leaf of a tree is never inside an exponent.

    Parameters
    ----------
    expr : Expr
    in_exponents : bool, default: False
        Also the nodes inside exponents (the paper's future work; see the module notes).
    to_power : bool, default: False
        Also the ``^`` nodes (which then mutate into ``+ - * /``).

    Returns
    -------
    tuple of int
        Postfix indices, increasing.
    """
    flags = expr.in_exponent()
    return tuple(i for i, node in enumerate(expr.nodes)
                 if (to_power or node.kind != "^") and (in_exponents or not flags[i]))


def root_chain(expr: Expr) -> tuple[int, ...]:
    """The root, and below a root negation the chain of negations and the first other node.

    These nodes are never crossover points: swapping any of them passes on at most a sign.

    Parameters
    ----------
    expr : Expr

    Returns
    -------
    tuple of int
        Postfix indices, decreasing (the root first); ``(size - 1,)`` unless the root is ``neg``.

    Examples
    --------
    >>> from ga import X, Y
    >>> root_chain(-(-(X + Y)))   # postfix x y + neg neg
    (4, 3, 2)
    """
    i = expr.size - 1
    chain = [i]
    while expr.nodes[i].kind == "neg":
        i -= 1  # in postfix a unary operator's operand ends just before it
        chain.append(i)
    return tuple(chain)


def crossover_points(expr: Expr, *, into_exponents: bool = False) -> tuple[int, ...]:
    """Indices of the operator nodes that may be crossover points: not the root, not in an exponent.

    The root includes a negation chain at the root (:func:`root_chain`).

    Parameters
    ----------
    expr : Expr
    into_exponents : bool, default: False
        Also the exponent operand of every ``^`` (leaf or not) and the operators inside
        exponents (the paper's future work).

    Returns
    -------
    tuple of int
        Postfix indices, increasing; empty when the tree has no valid point.
    """
    flags = expr.in_exponent()
    excluded = set(root_chain(expr))
    exponent_roots = set()
    if into_exponents:
        for i, node in enumerate(expr.nodes):
            if node.kind == "^":
                exponent_roots.add(expr.children(i)[1])
    return tuple(
        i for i, node in enumerate(expr.nodes)
        if i not in excluded and (
            i in exponent_roots or (ARITY[node.kind] > 0 and (into_exponents or not flags[i])))
    )


def _pick(points: Sequence[int], rng: np.random.Generator) -> int:
    return int(points[int(rng.integers(len(points)))])


def check_rng(rng) -> np.random.Generator:
    """``rng`` itself if it is a ``numpy.random.Generator``, else ``TypeError``.

    Every random operation of ``ga`` takes a passed-in, seeded generator (never the global
    state), so the same seed gives the same trees.
    """
    if not isinstance(rng, np.random.Generator):
        raise TypeError(f"rng must be a numpy.random.Generator, not {type(rng).__name__}")
    return rng


# -- mutation ----------------------------------------------------------------------------------
def mutate(
    expr: Expr,
    rng: np.random.Generator,
    *,
    spread: float = 0.5,
    constants: str = "leaf",
    to_power: bool = False,
    in_exponents: bool = False,
) -> Expr:
    """The paper's mutation: one valid node, chosen at random, changes.

    Parameters
    ----------
    expr : Expr
        The parent; not modified.
    rng : numpy.random.Generator
        Source of randomness.
    spread : float, default: 0.5
        A number changes by a percentage drawn uniformly from ``[-100·spread, +100·spread]``
        (``spread >= 1`` lets a number change sign).
    constants : {"leaf", "name"}, default: "leaf"
        Whether a mutated constant changes only at the chosen leaf or at every leaf outside an
        exponent that shares its name (see the module notes).
    to_power, in_exponents : bool, default: False
        The paper's future work, off by default: ``+ - * /`` may become ``^`` (and ``^`` one of
        them); nodes inside exponents may mutate (see the module notes).

    Returns
    -------
    Expr
        The mutant, constants renamed ``a1, a2, …``.  Never larger or taller than ``expr``
        (only the removal of a negation changes the shape), so mutation needs no bloat control.

    See Also
    --------
    mutation_points, mutate_at
    """
    child, _, _ = mutate_traced(expr, rng, None, spread, constants, to_power, in_exponents)
    return child


def mutate_at(
    expr: Expr,
    index: int,
    rng: np.random.Generator,
    *,
    spread: float = 0.5,
    constants: str = "leaf",
    to_power: bool = False,
    in_exponents: bool = False,
) -> Expr:
    """Mutate the node at ``index``, which must be one of :func:`mutation_points`.

    Raises
    ------
    ValueError
        If the node at ``index`` may not mutate (a ``^`` or a node inside an exponent).
    """
    child, _, _ = mutate_traced(expr, rng, index, spread, constants, to_power, in_exponents)
    return child


def mutate_traced(expr, rng, index, spread, constants, to_power=False, in_exponents=False
                  ) -> tuple[Expr, int, str]:
    """:func:`mutate` (``index=None``) or :func:`mutate_at`, with what happened, for lineages.

    Returns
    -------
    child : Expr
    index : int
        The postfix index of the mutated node.
    change : str
        A short description of the change, e.g. ``"+ -> *"``.
    """
    check_rng(rng)
    spread = float(spread)
    if not math.isfinite(spread) or spread < 0:
        raise ValueError(f"spread must be a finite number >= 0, got {spread}")
    if constants not in _CONSTANT_MODES:
        raise ValueError(f"constants must be one of {_CONSTANT_MODES}, got {constants!r}")
    points = mutation_points(expr, in_exponents=in_exponents, to_power=to_power)
    if index is None:
        index = _pick(points, rng)
    else:
        index = int(index)
        if not -expr.size <= index < expr.size:
            raise IndexError(f"node index {index} out of range for a tree of {expr.size} nodes")
        index %= expr.size
        if index not in set(points):
            raise ValueError(f"node {index} ({expr.nodes[index].kind}) may not mutate: "
                             "it is a ^ or lies inside an exponent")
    node = expr.nodes[index]
    kind = node.kind
    if kind in MUTABLE_OPERATORS or kind == "^":
        others = [op for op in MUTABLE_OPERATORS + (("^",) if to_power else ()) if op != kind]
        new = others[int(rng.integers(len(others)))]
        child = expr.replace_node(index, Node(new))
        change = f"{kind} -> {new}"
    elif kind == "var":
        others = [v for v in VARIABLES if v != node.name]
        new = others[int(rng.integers(len(others)))]
        child = expr.replace_node(index, Node("var", new))
        change = f"{node.name} -> {new}"
    elif kind == "const":
        u = float(rng.uniform(-spread, spread)) if spread > 0 else 0.0
        value = node.value * (1.0 + u) if node.value != 0 else u
        if constants == "leaf":
            child = expr.replace_node(index, Node("const", node.name, value))
        else:
            flags = expr.in_exponent()
            nodes = list(expr.nodes)
            for i, other in enumerate(nodes):
                if other.kind == "const" and other.name == node.name and flags[i] == flags[index]:
                    nodes[i] = Node("const", node.name, value)
            child = Expr(nodes)
        # Six significant digits: the record is read by people (lineage pictures, logs); the
        # exact value is in the child's tree.
        change = f"{node.name} {node.value:.6g} -> {value:.6g}"
    elif kind == "neg":
        (operand,) = expr.children(index)
        child = expr.replace_subtree(index, expr.subtree(operand))
        change = "neg removed"
    else:  # pragma: no cover - mutation_points excludes ^ unless to_power
        raise AssertionError(kind)
    return child.renamed_constants(), index, change


# -- crossover ---------------------------------------------------------------------------------
def crossover(a: Expr, b: Expr, rng: np.random.Generator, *, into_exponents: bool = False
              ) -> tuple[Expr, Expr]:
    """The paper's crossover: swap two random operator subtrees, giving two offspring.

    Parameters
    ----------
    a, b : Expr
        The parents (may be the same tree: different points give different offspring).
    rng : numpy.random.Generator
        Source of randomness.
    into_exponents : bool, default: False
        The paper's future work: exponents may be crossover points (see the module notes).

    Returns
    -------
    first, second : Expr
        ``a`` with a subtree of ``b``, and ``b`` with the subtree of ``a``; constants renamed.
        When either parent has no crossover point, copies of ``a`` and ``b``.

    See Also
    --------
    crossover_points, crossover_at
    """
    first, second, _ = crossover_traced(a, b, rng, into_exponents)
    return first, second


def crossover_traced(a, b, rng, into_exponents=False) -> tuple[Expr, Expr, tuple[int, int] | None]:
    """:func:`crossover`, with the crossover points ``(i, j)`` for lineages.

    Returns
    -------
    first, second : Expr
    points : (int, int) or None
        Postfix indices in ``a`` and ``b``; ``None`` (and copies of the parents) when either
        tree has no crossover point.
    """
    check_rng(rng)
    pa = crossover_points(a, into_exponents=into_exponents)
    pb = crossover_points(b, into_exponents=into_exponents)
    if not pa or not pb:
        return a.copy(), b.copy(), None
    i, j = _pick(pa, rng), _pick(pb, rng)
    first, second = crossover_at(a, b, i, j, into_exponents=into_exponents)
    return first, second, (i, j)


def crossover_at(a: Expr, b: Expr, i: int, j: int, *, into_exponents: bool = False
                 ) -> tuple[Expr, Expr]:
    """Swap the subtree of ``a`` at ``i`` with the subtree of ``b`` at ``j``.

    Raises
    ------
    ValueError
        If ``i`` or ``j`` is not a crossover point of its tree.
    """
    for name, tree, k in (("a", a, i), ("b", b, j)):
        if int(k) not in set(crossover_points(tree, into_exponents=into_exponents)):
            raise ValueError(f"node {k} of {name} is not a crossover point (an operator, "
                             "not the root or a negation at the root, not inside an exponent)")
    first = a.replace_subtree(i, b.subtree(j))
    second = b.replace_subtree(j, a.subtree(i))
    return first.renamed_constants(), second.renamed_constants()


# -- blend (the paper's future work) ----------------------------------------------------------
def blend(
    a: Expr,
    b: Expr,
    weight: float = 0.5,
    *,
    scales: tuple[float, float] = (1.0, 1.0),
    iso: float = 0.0,
) -> Expr:
    """Blend two implicit functions: a weighted interpolation of their fields.

    With ``w = weight``, ``s = scales`` and ``τ = iso`` the child is

    .. math:: h = τ + w\\,(f - τ)/s_a + (1 - w)\\,(g - τ)/s_b ,

    built from ``+ - *`` and constants only, so it prints as postfix.  For ``0 ≤ w ≤ 1``,
    ``h - τ`` is a positive combination of ``(f - τ)/s_a`` and ``(g - τ)/s_b``: where both are on
    one side of 0 so is the child.  Its surface therefore lies *between* the parents' surfaces –
    inside the region where they disagree – and its inside contains the intersection of the
    parents' insides and lies within their union (inside meaning ``(f - τ)/s_a ≤ 0``, i.e.
    ``f ≤ τ`` for a positive scale).  The weight slides the surface from ``b`` (``w = 0``) to
    ``a`` (``w = 1``).

    Two things make a blend behave: fields of very different magnitude (a quartic torus and a
    quadratic sphere) blend unevenly, so divide them by a typical magnitude
    (:func:`field_scale`); and a parent written inside-out (``f > τ`` inside, like the paper's
    breeder torus with its leading minus) must be flipped, by a negative scale
    (:func:`field_orientation`), or the "between" region is the wrong one.
    :func:`ga.breeding.breed` does both.

    Parameters
    ----------
    a, b : Expr
        The parents, fields ``f`` and ``g``.
    weight : float, default: 0.5
        ``w`` in ``[0, 1]``; 1 gives (a copy of) ``a``, 0 gives ``b``.
    scales : (float, float), default: (1.0, 1.0)
        Non-zero divisors ``s_a, s_b`` of the two fields; a negative one flips that field.
    iso : float, default: 0.0
        The threshold ``τ`` of the surfaces ``f = τ``.

    Returns
    -------
    Expr
        The blend, constants renamed ``a1, a2, …``.
    """
    w = float(weight)
    if not 0.0 <= w <= 1.0:
        raise ValueError(f"blend weight must lie in [0, 1], got {weight}")
    sa, sb = (float(s) for s in scales)
    if not (math.isfinite(sa) and math.isfinite(sb) and sa != 0 and sb != 0):
        raise ValueError(f"blend scales must be finite and non-zero, got {scales}")
    iso = float(iso)
    if not math.isfinite(iso):
        raise ValueError(f"iso must be finite, got {iso}")
    if w == 1.0:
        return a.renamed_constants()
    if w == 0.0:
        return b.renamed_constants()

    def k(value: float) -> Expr:
        return const("w", value)

    if iso == 0.0:
        child = k(w / sa) * a + k((1.0 - w) / sb) * b
    else:
        child = k(w / sa) * (a - k(iso)) + k((1.0 - w) / sb) * (b - k(iso)) + k(iso)
    return child.renamed_constants()


def field_scale(
    expr: Expr,
    domain: Sequence[tuple[float, float]],
    *,
    iso: float = 0.0,
    samples: int = 9,
) -> float:
    """A typical magnitude of ``f - iso`` over a box: the median of ``|f - iso|`` on a grid.

    The median rather than the mean or RMS, because polynomial fields are dominated by their
    values in the corners of the box, far from the surface.

    Parameters
    ----------
    expr : Expr
    domain : ((xmin, xmax), (ymin, ymax), (zmin, zmax))
        World units.
    iso : float, default: 0.0
    samples : int, default: 9
        Grid points per axis.

    Returns
    -------
    float
        A finite positive number; 1.0 when the median is 0 or not finite.
    """
    x, y, z = sample_grid(domain, samples)
    values = np.abs(evaluate(expr, x, y, z) - float(iso))
    scale = float(np.median(values))
    return scale if math.isfinite(scale) and scale > 0 else 1.0


def field_orientation(
    expr: Expr,
    domain: Sequence[tuple[float, float]],
    *,
    iso: float = 0.0,
    samples: int = 9,
) -> int:
    """``+1`` if ``f > iso`` on most of the box's faces (inside is ``f <= iso``), else ``-1``.

    The paper's transverse test calls ``f <= τ`` inside; a field that is larger than ``τ`` far
    away, on the faces of the box, follows that convention.  One that is smaller there (the
    paper's heart and its breeder torus, both with a leading minus) is inside-out.

    Parameters
    ----------
    expr : Expr
    domain : ((xmin, xmax), (ymin, ymax), (zmin, zmax))
        World units.
    iso : float, default: 0.0
    samples : int, default: 9
        Grid points per axis; only those on the faces are used.

    Returns
    -------
    int
        ``+1`` or ``-1`` (``+1`` when the faces are evenly split, e.g. for a plane).
    """
    x, y, z = sample_grid(domain, samples)
    on_face = np.zeros(x.shape, dtype=bool)
    for v, (lo, hi) in zip((x, y, z), domain):
        on_face |= (v == float(lo)) | (v == float(hi))
    values = evaluate(expr, x[on_face], y[on_face], z[on_face]) - float(iso)
    return 1 if float(np.median(values)) >= 0 else -1


def sample_grid(domain, samples: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Flat coordinates of a ``samples``³ grid spanning ``domain`` (faces included).

    Parameters
    ----------
    domain : ((xmin, xmax), (ymin, ymax), (zmin, zmax))
        World units.
    samples : int
        Samples per axis.

    Returns
    -------
    x, y, z : ndarray, shape (samples**3,), float64
    """
    axes = [np.linspace(float(lo), float(hi), int(samples)) for lo, hi in domain]
    if len(axes) != 3:
        raise ValueError(f"domain must give three (min, max) ranges, got {domain!r}")
    x, y, z = np.meshgrid(*axes, indexing="ij")
    return x.ravel(), y.ravel(), z.ravel()
