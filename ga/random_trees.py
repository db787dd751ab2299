"""Random expression trees and initial populations (paper, section 3: "random functions, or a
selection from a set of traditional surfaces").

The generator obeys the same rules as the genetic operators: the only operators are
``+ - * /`` (which mutate into one another), ``neg`` and ``^``; an exponent is always a single
small positive integer constant (never a variable, never a subtree), so the overflow the paper
warns about cannot arise and :func:`ga.operators.mutation_points` never sees a variable below a
``^``.

Crossing the threshold
----------------------
A random tree is of no use if its surface ``f = τ`` misses the sampled box.  Constants are drawn
on the scale of the box (log-uniform magnitudes between ``constant_range``, random sign), so that
sums and differences of variables and constants change sign inside it.  :func:`crosses_level`
tests a tree on a coarse grid, and :func:`random_population` can reject trees that do not cross.
"""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np

from . import files, library
from .evaluate import evaluate
from .operators import (
    DEFAULT_LIMITS,
    MUTABLE_OPERATORS,
    Limits,
    blend,
    check_rng,
    crossover,
    field_orientation,
    field_scale,
    mutate,
    sample_grid,
    static_limit,
)
from .tree import VARIABLES, Expr, Node

__all__ = [
    "DEFAULT_DOMAIN",
    "random_expr",
    "crosses_level",
    "closed_in",
    "random_population",
    "library_population",
    "rescaled",
    "enveloped",
    "population_from_file",
]

#: The default sampling box, world units: the numbers of ``dsr.DEFAULT_DOMAIN``, kept here
#: because ``ga`` never imports ``dsr`` (a test holds the two equal).  ``ga``'s own default
#: only: ``workbench`` uses ``dsr.DEFAULT_DOMAIN``.
DEFAULT_DOMAIN = ((-29.5, 29.5),) * 3


def _round_sig(value: float, digits: int = 3) -> float:
    if value == 0 or not math.isfinite(value):
        return value
    return round(value, digits - 1 - int(math.floor(math.log10(abs(value)))))


def random_expr(
    rng: np.random.Generator,
    *,
    max_height: int = 5,
    leaf_probability: float = 0.25,
    variable_probability: float = 0.6,
    power_probability: float = 0.1,
    negation_probability: float = 0.05,
    exponents: Sequence[float] = (2.0, 3.0),
    constant_range: tuple[float, float] = (0.5, 30.0),
) -> Expr:
    """A random tree grown top-down (Koza's *grow* method), walked iteratively.

    Parameters
    ----------
    rng : numpy.random.Generator
        Source of randomness.
    max_height : int, default: 5
        Height limit (a leaf has height 1); the root is always an operator when > 1.
    leaf_probability : float, default: 0.25
        Probability that a node below the root, above the height limit, is a leaf.
    variable_probability : float, default: 0.6
        Probability that a leaf is a variable (uniform over x, y, z) rather than a number.
    power_probability : float, default: 0.1
        Probability that an operator is ``^``; its exponent is one of ``exponents``.
    negation_probability : float, default: 0.05
        Probability that an operator is ``neg``.
    exponents : sequence of float, default: (2.0, 3.0)
        The exponents of ``^``, drawn uniformly.
    constant_range : (float, float), default: (0.5, 30.0)
        Numbers have a log-uniform magnitude in this range, a random sign and 3 significant
        digits.

    Returns
    -------
    Expr
        A tree with at least one variable, constants named ``a1, a2, …``.
    """
    check_rng(rng)
    max_height = int(max_height)
    if max_height < 1:
        raise ValueError(f"max_height must be >= 1, got {max_height}")
    lo, hi = (float(v) for v in constant_range)
    if not 0 < lo <= hi:
        raise ValueError(f"constant_range must satisfy 0 < low <= high, got {constant_range}")
    exponents = [float(e) for e in exponents]
    if not exponents:
        raise ValueError("exponents must not be empty")
    for _ in range(1000):
        tree = _grow(rng, max_height, leaf_probability, variable_probability, power_probability,
                     negation_probability, exponents, (math.log(lo), math.log(hi)))
        if tree.variables:
            return tree.renamed_constants()
    raise ValueError("could not grow a tree with a variable; raise variable_probability")


def _grow(rng, max_height, p_leaf, p_var, p_pow, p_neg, exponents, log_range) -> Expr:
    def number() -> Node:
        magnitude = math.exp(float(rng.uniform(*log_range)))
        sign = -1.0 if rng.random() < 0.5 else 1.0
        return Node("const", "a", _round_sig(sign * magnitude))

    # Prefix order first (parents before children), with an explicit stack of open slots.
    prefix: list[Node] = []
    pending = [(1, False)]  # (depth of the slot, slot is an exponent)
    while pending:
        depth, exponent = pending.pop()
        if exponent:
            prefix.append(Node("const", "a", exponents[int(rng.integers(len(exponents)))]))
            continue
        leaf = depth >= max_height or (depth > 1 and rng.random() < p_leaf)
        if leaf:
            if rng.random() < p_var:
                prefix.append(Node("var", VARIABLES[int(rng.integers(3))]))
            else:
                prefix.append(number())
            continue
        u = rng.random()
        if u < p_pow:
            prefix.append(Node("^"))
            pending += [(depth + 1, True), (depth + 1, False)]  # base popped first
        elif u < p_pow + p_neg:
            prefix.append(Node("neg"))
            pending.append((depth + 1, False))
        else:
            prefix.append(Node(MUTABLE_OPERATORS[int(rng.integers(4))]))
            pending += [(depth + 1, False), (depth + 1, False)]
    return _prefix_to_expr(prefix)


def _prefix_to_expr(prefix: Sequence[Node]) -> Expr:
    # Reading prefix backwards, every operator finds its operands on the stack, left on top.
    stack: list[list[Node]] = []
    for node in reversed(prefix):
        if node.arity == 0:
            stack.append([node])
        elif node.arity == 1:
            stack[-1].append(node)
        else:
            left = stack.pop()
            right = stack.pop()
            left.extend(right)
            left.append(node)
            stack.append(left)
    (nodes,) = stack
    return Expr(nodes)


def crosses_level(
    expr: Expr,
    domain: Sequence[tuple[float, float]] = DEFAULT_DOMAIN,
    *,
    iso: float = 0.0,
    samples: int = 12,
) -> bool:
    """True when ``f - iso`` changes sign on a coarse grid over ``domain``.

    The paper's transverse test (eq. 1) on the whole grid: some sample ``<= τ`` and some ``> τ``.

    Parameters
    ----------
    expr : Expr
    domain : ((xmin, xmax), (ymin, ymax), (zmin, zmax)), default: ((-29.5, 29.5),) * 3
        World units (the default is ``dsr.DEFAULT_DOMAIN``).
    iso : float, default: 0.0
    samples : int, default: 12
        Grid points per axis (12 avoids sampling exactly the planes x = 0, y = 0, z = 0 of a
        symmetric box, where degenerate surfaces such as ``x·x = 0`` would only touch τ).
    """
    values = evaluate(expr, *sample_grid(domain, samples))
    return bool(np.any(values <= iso) and np.any(values > iso))


def closed_in(
    expr: Expr,
    domain: Sequence[tuple[float, float]] = DEFAULT_DOMAIN,
    *,
    iso: float = 0.0,
    samples: int = 16,
) -> bool:
    """True when the surface ``f = iso`` lies inside ``domain`` without touching its faces.

    On a ``samples³`` grid: some sample is inside (``f <= iso``), and no cell of the outer layer
    of cells is transverse – the samples on the faces and those one step in are all outside.  A
    surface "cut by the box" fails.  (The workbench's tile classifier,
    :func:`workbench.render.viability.is_closed`, applies the same rule to the rendered volume.)

    Parameters
    ----------
    expr : Expr
    domain : ((xmin, xmax), (ymin, ymax), (zmin, zmax)), default: ((-29.5, 29.5),) * 3
        World units.
    iso : float, default: 0.0
    samples : int, default: 16
        Grid points per axis (>= 4).
    """

    samples = int(samples)
    if samples < 4:
        raise ValueError(f"samples must be >= 4, got {samples}")
    x, y, z = sample_grid(domain, samples)
    values = evaluate(expr, x, y, z).reshape((samples,) * 3)
    inside = ~(values > float(iso))  # NaN counts as inside here: it is no outside sample
    shell = np.ones_like(inside)
    shell[2:-2, 2:-2, 2:-2] = False
    return bool(inside[2:-2, 2:-2, 2:-2].any() and not inside[shell].any())


def random_population(
    n: int,
    rng: np.random.Generator,
    *,
    domain: Sequence[tuple[float, float]] = DEFAULT_DOMAIN,
    iso: float = 0.0,
    ensure_crossing: bool = True,
    max_tries: int = 50,
    envelope: bool = False,
    closed: bool = False,
    limits: Limits = DEFAULT_LIMITS,
    **tree_options,
) -> list[Expr]:
    """``n`` random trees (:func:`random_expr`), optionally only ones that cross ``iso``.

    Parameters
    ----------
    n : int
        Population size.
    rng : numpy.random.Generator
    domain, iso
        Box and threshold of :func:`crosses_level`.
    ensure_crossing : bool, default: True
        Draw again (up to ``max_tries`` times per member, then keep the last draw) while a tree
        does not cross ``iso`` inside ``domain``.
    envelope : bool, default: False
        Add every random tree to an ellipsoid field (:func:`enveloped`, strength uniform in
        [0.3, 1.5]): the random part deforms a closed surface instead of cutting planes through
        the box – far more often an "object" (the paper: random surfaces "do not often produce
        usable objects").
    closed : bool, default: False
        Draw again (up to ``max_tries`` times) while the surface is not closed in ``domain``
        (:func:`closed_in`); with ``envelope`` at least 90 % of the members are closed shapes
        (measured by ``python -m bench.breeding``, tested).
    limits : Limits
        ``max_height`` of the trees is at most ``limits.max_height``.
    **tree_options
        Passed to :func:`random_expr`.
    """
    check_rng(rng)
    tree_options.setdefault("max_height", min(5, limits.max_height))
    out = []
    for _ in range(int(n)):
        for _ in range(max(1, int(max_tries)) if (ensure_crossing or closed) else 1):
            tree = random_expr(rng, **tree_options)
            if envelope:
                tree = enveloped(tree, domain, strength=float(rng.uniform(*ENVELOPE_STRENGTH)), iso=iso)
            if closed:
                if closed_in(tree, domain, iso=iso):
                    break
            elif not ensure_crossing or crosses_level(tree, domain, iso=iso):
                break
        out.append(tree)
    return out


#: Range of the random part's weight in :func:`enveloped` newcomers.  Below 1 most look like the
#: bare ellipsoid (not distinct); the bounded form keeps the faces outside for any weight below
#: 2·(1/0.36 − 1) ≈ 3.56 (tuned with ``python -m bench.breeding``).
ENVELOPE_STRENGTH = (1.0, 3.4)


def enveloped(
    expr: Expr,
    domain: Sequence[tuple[float, float]] = DEFAULT_DOMAIN,
    *,
    strength: float = 1.0,
    iso: float = 0.0,
) -> Expr:
    """``q + strength · h + iso`` with ``h = u / (1 + u²)``, ``u = (g - iso) / s``: a random field
    ``g`` deforming an ellipsoid ``q``.

    ``q = Σ ((v - c_v) / (0.6 h_v))² - 1`` is the ellipsoid filling 60 % of the box (centre
    ``c``, half-widths ``h``), ``s`` the :func:`~ga.operators.field_scale` of ``g``.  ``h`` lies
    in [-½, ½] whatever ``g`` does, so the random part makes bumps, dents, holes and splits
    where ``g`` changes sign or has its typical size, but cannot reach the faces of the box,
    where ``q >= 1/0.36 - 1``: for ``strength < 3.56`` the surface is closed.  (A plain sum
    ``q + k g`` lets a polynomial ``g``, largest in the corners, cut the box, and smooth
    quadratics only turn the ellipsoid.)  Built from ``+ - * /`` and constants only (the
    division never divides by less than 1); exponents are untouched.

    Parameters
    ----------
    expr : Expr
        The random field ``g``.
    domain : ((xmin, xmax), (ymin, ymax), (zmin, zmax)), default: ((-29.5, 29.5),) * 3
    strength : float, default: 1.0
        Weight of the random part relative to the ellipsoid (0: the ellipsoid itself).
    iso : float, default: 0.0
    """
    q = None
    for name, (lo, hi) in zip(VARIABLES, domain):
        centre, radius = (float(lo) + float(hi)) / 2, 0.6 * (float(hi) - float(lo)) / 2
        v = Expr((Node("var", name),))
        if centre != 0.0:
            v = v - Expr((Node("const", "c", centre),))
        term = v * v * Expr((Node("const", "k", 1.0 / radius**2),))
        q = term if q is None else q + term

    def c(value: float) -> Expr:
        return Expr((Node("const", "k", float(value)),))

    g = expr if float(iso) == 0.0 else expr - Expr((Node("const", "t", float(iso)),))
    u = c(1.0 / field_scale(expr, domain, iso=iso)) * g
    h = u / (c(1.0) + u * u)
    out = q - c(1.0) + c(float(strength)) * h
    if float(iso) != 0.0:
        out = out + Expr((Node("const", "t", float(iso)),))
    return out.renamed_constants()


def rescaled(expr: Expr, source, target) -> Expr:
    """``expr`` moved from box ``source`` to box ``target``: ``g(p) = f(A p + c)``.

    Each variable ``v`` is replaced by ``v * k + c`` (``k``, ``c`` per axis, dropped when 1 and
    0), the affine map that takes ``target`` onto ``source``; so ``g`` on ``target`` takes the
    values of ``f`` on ``source``: the same surface, the same field values, a new size.

    Parameters
    ----------
    expr : Expr
    source, target : ((xmin, xmax), (ymin, ymax), (zmin, zmax))
        World units.
    """
    maps = {}
    for name, (slo, shi), (tlo, thi) in zip(VARIABLES, source, target):
        k = (float(shi) - float(slo)) / (float(thi) - float(tlo))
        c = float(slo) - k * float(tlo)
        sub = Expr((Node("var", name),))
        if k != 1.0:
            sub = sub * Expr((Node("const", "k", k),))
        if c != 0.0:
            sub = sub + Expr((Node("const", "c", c),))
        maps[name] = sub.nodes
    nodes: list[Node] = []
    for node in expr.nodes:
        nodes.extend(maps[node.name] if node.kind == "var" else (node,))
    return Expr(nodes).renamed_constants()


def library_members(
    n: int,
    rng: np.random.Generator,
    *,
    names: Sequence[str] | None = None,
    spread: float = 0.3,
    limits: Limits = DEFAULT_LIMITS,
    accept: Callable[[Expr, tuple, str], bool] | None = None,
    tries: int = 20,
) -> list[tuple[Expr, tuple]]:
    """``n`` (tree, domain) pairs from the classic library: the classics, then variations.

    The classics are used **verbatim**, as printed (paper, section 4: the torus and the heart of
    figures 6–7 are bred as they stand): every classic is only written as ``f - iso`` when its
    iso is not 0 (so that every surface is ``f = 0``), and keeps its own library ``domain``.
    Surfaces share one *tile* because the renderer fits each one's domain into it – not because
    their trees were rewritten (rescaling the variables would add nodes, ``x * 0.678``, that then
    mutate into shapes the paper's torus cannot have).  The first members are these classics (in
    ``names`` order); the rest are, in turn, a mutation of one classic, a crossover of two and a
    blend of two (weight uniform in [0.25, 0.75], fields normalised by
    :func:`ga.operators.field_scale` and oriented by :func:`ga.operators.field_orientation` over
    the first parent's domain), the classics drawn uniformly; a variation lives in its first
    parent's domain.

    Parameters
    ----------
    n : int
        Population size.
    rng : numpy.random.Generator
    names : sequence of str, optional
        Library names to use (default: all, in library order).
    spread : float, default: 0.3
        Mutation spread (see :func:`ga.operators.mutate`).
    limits : Limits
        Bloat control for the variations.
    accept : callable (tree, domain, line) -> bool, optional
        A viability screen for the variations (``line`` such as ``"m3"``, ``"c2,7"``,
        ``"b1,4"``, 1-based classics): a refused variation is drawn again, up to ``tries``
        times (the last draw is kept).  ``ga`` has none; the workbench passes its own.
    tries : int, default: 20
        Draws per variation when ``accept`` is given.

    Returns
    -------
    list of (Expr, ((xmin, xmax), (ymin, ymax), (zmin, zmax)))
    """
    check_rng(rng)
    names = list(library.names()) if names is None else list(names)
    if not names:
        raise ValueError("names must not be empty")
    classics = []
    for name in names:
        s = library.get(name)
        expr = s.expr
        if float(s.iso) != 0.0:
            expr = expr - Expr((Node("const", "t", float(s.iso)),))
        classics.append((expr, s.domain))
    limited_cross = static_limit(limits)(crossover)
    limited_blend = static_limit(limits)(blend)
    out = list(classics[: int(n)])
    k = len(classics)
    turn = 0
    while len(out) < int(n):
        for _ in range(max(1, int(tries)) if accept is not None else 1):
            i, j = int(rng.integers(k)), int(rng.integers(k))
            (a, dom), (b, _) = classics[i], classics[j]
            if turn % 3 == 0:
                child, line = mutate(a, rng, spread=spread), f"m{i + 1}"
            elif turn % 3 == 1:
                child, line = limited_cross(a, b, rng)[0], f"c{i + 1},{j + 1}"
            else:
                w = float(rng.uniform(0.25, 0.75))
                scales = tuple(field_orientation(e, dom) * field_scale(e, dom) for e in (a, b))
                child, line = limited_blend(a, b, w, scales=scales), f"b{i + 1},{j + 1}"
            if accept is None or accept(child, dom, line):
                break
        out.append((child, dom))
        turn += 1
    return out


def library_population(
    n: int,
    rng: np.random.Generator,
    *,
    names: Sequence[str] | None = None,
    spread: float = 0.3,
    limits: Limits = DEFAULT_LIMITS,
) -> list[Expr]:
    """The trees of :func:`library_members` (verbatim classics, then variations of them).

    Each tree belongs in its own box: use :func:`library_members` to get the domains too.
    """
    return [expr for expr, _ in library_members(n, rng, names=names, spread=spread, limits=limits)]


def population_from_file(path) -> list[Expr]:
    """The equations of an equation-renderer or genetic-breeder file, in file order."""
    return list(files.read_file(path).equations)
