"""Poles and discontinuities: where a sign change of f − τ is *not* a surface.

With protected division (:mod:`ga.evaluate`, rule 2) ``1/x`` changes sign across ``x = 0``
without ever equalling 0, and a voxel method that looks for sign changes draws a sheet there.
This module decides, on the tree, which cells of a voxel grid hold such a jump rather than a
crossing, so that every renderer can leave them out.

The rule
--------
A **denominator** of a tree is

* the right operand of a ``/`` node, and
* the base of a ``^`` node whose exponent may be negative (a constant exponent ``< 0`` after
  evaluation, or any exponent with a variable in it),

provided the subtree holds a variable (a constant denominator cannot change sign in space).
A denominator ``D`` *changes sign or vanishes* on a grid edge when its two end points are in
different classes of ``P`` (``D >= eps``), ``N`` (``D <= -eps``) and ``Z`` (``|D| < eps``, the
band where the evaluator substitutes ``±eps``), or an end point is in ``Z``;
``eps = DIVISION_EPSILON``.

A grid **edge** (two neighbouring grid points, NaN-free) is a *crossing edge* when f − τ is
``> 0`` at one end and ``<= 0`` at the other (the side test of the renderers).  A crossing edge
on which some denominator changes sign or vanishes is **tested** (with the first such
denominator ``D``): ``D``'s zero on the edge is bracketed, ``[s_lo, s_hi]``, by ``steps``
(default 4) iterations of Illinois regula falsi on ``D`` (an end in the guard band is the zero
itself, bracketed by ``2**-20`` of the edge next to it), and f is evaluated at the bracket's
ends.  The edge is a **pole edge** when the sign change of f − τ sits at ``D``'s zero and
``|f − τ|`` does not shrink towards it on either side::

    side(g(s_lo)) = side(g(a)),  side(g(s_hi)) = side(g(b)),
    |g(s_lo)| >= |g(a)| / 2,     |g(s_hi)| >= |g(b)| / 2

(``g = f − τ``; ``a``, ``b`` the edge's ends, ``s_lo`` on ``a``'s side).  Near a continuous
crossing ``|g|`` shrinks towards 0; at a pole it grows without bound on both sides; at a jump
(``0/0`` protected to 0 where the limit is 1, a guarded ``±1/eps`` step) it stays.  Every other
crossing edge is a **root edge** – including every edge where the evidence is missing or
doubtful (NaN, a bracket that does not straddle the jump).  An edge with both ends in the guard
band (a denominator zero along a grid line) has no zero of ``D`` to bracket: there the sign
change of f itself is bisected ``2 * steps`` times, with the same shrink test.

A **cell** (the unit cube of 8 grid points, axis order of the volume) is a **pole cell** when at
least one of its 12 edges is a pole edge and none is a root edge: every sign change of f − τ
among its corners is explained by a pole or jump.  A cell with both keeps its surface (a true
root is never dropped to remove a pole); it is a **mixed cell** (``pole_mask(..., kinds=True)``
tells the three kinds apart: no pole edge, pole cell, mixed cell), where a finer decision than
the cell's – along the ray – can keep the root and drop the pole.

What follows from the rule
--------------------------
* ``1/x − y``: the cells across ``x = 0`` are pole cells, the hyperbola's branches are not.
* ``1/((x − 3)(y + z))``, ``1/(x² + y² + z² − r²)``: every transverse cell is a pole cell; no
  surface at all.
* A removable singularity ``(x − 1)/(x − 1)`` with ``x = 1`` on a grid plane: the protected
  value 0 there is a jump from the limit 1; the cells on both sides are pole cells.
  ``(x − 1)²/(x − 1)`` has a true root at ``x = 1``: ``|g|`` shrinks, the cells stay.
* Even poles (``1/x²``) do not change sign and give no crossing edge: nothing to drop.
* Known limits: a root and a pole both strictly inside one cell along one edge give no sign
  change between the voxels and are invisible to every voxel method anyway; a cell that holds a
  true root *and* a pole keeps both (a few cells along the line where a root surface meets a
  pole surface).

Cost
----
This module is the rule's reference; the workbench runs its compiled twin ``dsr.pole_cells``,
tested equal to :func:`pole_mask` cell for cell.  The denominators are found on f's compiled
program too (:func:`pole_sites`, the same list as :func:`denominators`, tested so), which lets the
voxeliser record every denominator's class at every sample while it evaluates f, from the value f
divides by: the class test of the crossing edges is then free, and only the tested edges are
evaluated (D at their ends and in ``steps`` Illinois steps, f at the brackets' ends).  A tree
without a denominator returns ``None`` at once (a walk over its nodes, nothing on the grid; the
``counters`` prove it).  Otherwise the work is the denominators at the ends of the crossing
edges (the surface's edges, not the grid), ``steps`` evaluations of the denominator and two of
f at the tested edges (the pole sheets only), and one pass over the grid (the compiled twin's:
the crossing edges eight per word operation, the class test read while a slab is cache-hot).
"""

from __future__ import annotations

import math

import numpy as np

from .evaluate import DIVISION_EPSILON, compile_expr, evaluate
from .tree import ARITY, Expr

__all__ = ["DEFAULT_STEPS", "COUNTER_KEYS", "MIXED", "NO_POLE", "POLE", "POLE_FACTOR", "denominators",
           "field_scale", "has_denominators", "pole_mask", "pole_points", "pole_programs", "pole_sites",
           "HIT_ROOT", "HIT_NO_SIGN_CHANGE", "HIT_GROWS", "MEASURE_STEP", "MEASURE_BISECTIONS", "hit_kinds",
           "pole_hits", "ray_hit_kinds"]

#: A hit point is counted as *on a pole* (the measure of issue 13, not the rule) when ``|f|`` there
#: exceeds this many times the field's median magnitude on the grid.
POLE_FACTOR = 1000.0

#: Illinois iterations locating a denominator's zero on a tested edge.
DEFAULT_STEPS = 4
#: Cell kinds of ``pole_mask(..., kinds=True)`` (uint8): no pole edge; a pole edge and no root
#: edge (a pole cell); a pole edge and a root edge (mixed: the cell holds a root and a pole).
NO_POLE, POLE, MIXED = 0, 1, 2
#: Keys of the ``counters`` dict :func:`pole_mask` fills.
COUNTER_KEYS = ("calls", "skipped", "denominators", "crossing_edges", "tested_edges", "pole_edges",
                "pole_cells", "points_evaluated")


def denominators(expr: Expr) -> tuple[Expr, ...]:
    """The distinct denominators of ``expr`` that hold a variable (see the module's rule).

    Parameters
    ----------
    expr : Expr

    Returns
    -------
    tuple of Expr
        In postfix order of first occurrence; empty for a tree without ``/`` and without ``^``
        of a possibly negative exponent.
    """
    if not isinstance(expr, Expr):
        raise TypeError(f"expected a ga.Expr, not {type(expr).__name__}")
    nodes = expr.nodes
    # The cheap test first: a tree without / and ^ pays one pass over its node kinds.
    if not any(node.kind in ("/", "^") for node in nodes):
        return ()
    starts = expr.starts
    # has_var[i]: the subtree rooted at i holds a variable (postfix: children come first).
    has_var = [False] * len(nodes)
    stack: list[bool] = []
    for i, node in enumerate(nodes):
        arity = ARITY[node.kind]
        if arity == 0:
            flag = node.kind == "var"
        elif arity == 1:
            flag = stack.pop()
        else:
            b = stack.pop()
            a = stack.pop()
            flag = a or b
        has_var[i] = flag
        stack.append(flag)
    found: list[Expr] = []
    seen = set()
    for i, node in enumerate(nodes):
        if node.kind not in ("/", "^"):
            continue
        right = i - 1
        left = starts[right] - 1
        if node.kind == "/":
            den = right
        else:
            if not has_var[right]:
                c = float(evaluate(Expr(nodes[starts[right] : right + 1]), 0.0, 0.0, 0.0))
                if not c < 0:  # NaN or >= 0: no pole at a zero base
                    continue
            den = left
        if not has_var[den]:
            continue
        sub = nodes[starts[den] : den + 1]
        if sub not in seen:
            seen.add(sub)
            found.append(Expr(sub))
    return tuple(found)


def has_denominators(expr: Expr) -> bool:
    """Whether :func:`pole_mask` has anything to do for ``expr``."""
    return bool(denominators(expr))


def pole_programs(expr: Expr):
    """The programs a compiled pole test needs: f's and its denominators', or None.

    The postfix instructions of :attr:`ga.evaluate.CompiledExpr.instructions` (the format of
    ``dsr.Tape``), so that ``dsr.poles.pole_cells`` applies the rule of this module in compiled
    code to exactly the values :func:`ga.evaluate.evaluate` computes.  f is compiled once; the
    denominators' programs are spans of f's (:func:`pole_sites`).

    Parameters
    ----------
    expr : Expr

    Returns
    -------
    (field, denominators) or None
        ``field``: tuple of ``(name, value)`` pairs; ``denominators``: a tuple of such programs,
        the distinct programs of :func:`denominators` in its order.  ``None`` – after a walk
        over the nodes, nothing compiled – for a tree without denominators.
    """
    if not isinstance(expr, Expr):
        raise TypeError(f"expected a ga.Expr, not {type(expr).__name__}")
    if not any(node.kind in ("/", "^") for node in expr.nodes):
        return None
    field = compile_expr(expr).instructions
    found = pole_sites(field)
    if found is None:
        return None
    return field, tuple(field[a:b] for a, b in found[1])


def pole_sites(instructions):
    """Where f's denominators are in its program: for ``dsr.voxelise(sites=...)`` and the spans of
    ``dsr.pole_cells``.

    The rule's denominators (:func:`denominators`) found on the postfix program instead of the
    tree, so that the program f is voxelised with is also the one that yields them: the right
    operand of each ``/`` and the base of each ``^`` whose exponent holds a variable or is a
    constant ``< 0``, when it holds a variable.  Equal programs are one denominator (they have
    the same values everywhere).

    Parameters
    ----------
    instructions : sequence of (str, float or None)
        A postfix program in ``dsr.Tape``'s format, constant subtrees folded
        (:attr:`ga.evaluate.CompiledExpr.instructions`; an unfolded constant exponent counts as
        possibly negative).

    Returns
    -------
    (sites, spans) or None
        ``sites``: tuple of int, one per instruction, ``q`` at the ``/`` or ``^`` whose operand
        is denominator ``q``'s first occurrence, -1 elsewhere; ``spans``: tuple of ``(start,
        stop)`` – denominator ``q`` is ``instructions[start:stop]`` – in the order of
        :func:`denominators`.  None for a program without denominators (one pass over its names).
    """
    if not any(name == "/" or name == "^" for name, _ in instructions):
        return None
    sites = [-1] * len(instructions)
    spans: list[tuple[int, int]] = []
    # Equal subprograms get one id (hash-consing, bottom-up), so that telling denominators apart
    # costs O(1) each: comparing their instructions would be quadratic in nested denominators.
    ids: dict = {}
    first: dict = {}
    # Per stack entry: where its subprogram starts, its id, and whether it holds a variable.
    starts: list[int] = []
    sub_ids: list[int] = []
    has_var: list[bool] = []
    for p, (name, value) in enumerate(instructions):
        if name in ("x", "y", "z", "const"):
            starts.append(p)
            sub_ids.append(ids.setdefault((name, value), len(ids)))
            has_var.append(name != "const")
            continue
        if name == "neg":
            sub_ids[-1] = ids.setdefault((name, sub_ids[-1]), len(ids))
            continue
        b_start, b_id, b_var = starts.pop(), sub_ids.pop(), has_var.pop()
        a_start, a_id, a_var = starts[-1], sub_ids[-1], has_var[-1]
        sub_ids[-1] = ids.setdefault((name, a_id, b_id), len(ids))
        has_var[-1] = a_var or b_var
        if name == "/":
            span, den, var = (b_start, p), b_id, b_var
        elif name == "^":
            if not b_var and p - b_start == 1 and not instructions[b_start][1] < 0:
                continue  # a constant exponent >= 0 (or NaN): no pole at a zero base
            span, den, var = (a_start, b_start), a_id, a_var
        else:
            continue
        if not var or den in first:
            continue
        first[den] = len(spans)
        sites[p] = len(spans)
        spans.append(span)
    if not spans:
        return None
    return tuple(sites), tuple(spans)


def field_scale(expr: Expr, x, y, z) -> float:
    """The typical magnitude of f for :func:`pole_points`: the median of ``|f|`` on a grid, in float64.

    Evaluated on the tree, not read from a voxel grid's samples: a grid stored in float32 clamps
    every sample beyond ±3.4e38, and where most samples are that large (a factor ``1/ε`` from a
    protected division makes f ~1e59–1e300 over the whole box) the clamped median is 3.4e38, so
    every true root of a steeper f would read as "on a pole" (the 10,000-tree stress: 1,063 of its
    1,462 verified pole pixels were such roots).

    Parameters
    ----------
    expr : Expr
    x, y, z : array_like, shape (nx,), (ny,), (nz,)
        The grid's sample coordinates along each axis (world units), e.g. ``Volume.axes()``.

    Returns
    -------
    float
        The median of the finite and NaN-free ``|f|`` over the ``nx × ny × nz`` grid points; 1.0
        where there is none or it is 0.
    """
    gx, gy, gz = np.meshgrid(np.asarray(x, np.float64), np.asarray(y, np.float64), np.asarray(z, np.float64),
                             indexing="ij")
    with np.errstate(all="ignore"):
        f = np.abs(np.broadcast_to(np.asarray(compile_expr(expr)(gx.ravel(), gy.ravel(), gz.ravel()),
                                              dtype=np.float64), (gx.size,)))
    f = f[np.isfinite(f)]
    scale = float(np.median(f)) if f.size else 0.0  # |f| <= 1e300 (ga.evaluate's bound): no overflow
    return scale if scale > 0.0 else 1.0


def pole_points(expr: Expr, points, field_scale: float, factor: float = POLE_FACTOR) -> np.ndarray:
    """Which points are "on a pole" by the measure of issue 13: ``|f| > factor · field_scale``.

    A *measure* of how much of a picture is pole sheet (independent of the rule above, which
    is what renderers use): a true surface point has ``f = τ``, a point on a drawn pole sheet
    has ``|f|`` growing without bound.

    Parameters
    ----------
    expr : Expr
    points : array_like, shape (n, 3)
        World points, e.g. a render's hit points.
    field_scale : float
        A typical magnitude of f, e.g. the median of ``|f|`` over the voxel grid.
    factor : float, default: POLE_FACTOR

    Returns
    -------
    ndarray of bool, shape (n,)
    """
    p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    with np.errstate(all="ignore"):
        f = np.broadcast_to(np.asarray(compile_expr(expr)(p[:, 0], p[:, 1], p[:, 2]), dtype=np.float64), (p.shape[0],))
        return np.abs(f) > factor * float(field_scale)


#: What :func:`hit_kinds` finds at a hit: a root (a sign change of f − τ within ``±step`` along
#: the ray towards which ``|f − τ|`` shrinks), no sign change within ``±step`` at all, or a sign
#: change towards which ``|f − τ|`` grows somewhere (a pole, a jump, a guard band's continuous
#: "root" of ``N/D`` with ``D`` of an even power).
HIT_ROOT, HIT_NO_SIGN_CHANGE, HIT_GROWS = 0, 1, 2
#: The measure's window: ``±MEASURE_STEP · h`` along the ray (``h`` the grid's spacing).  Far wider
#: than a float32 depth's rounding (~1e-7 of the depth: the hit stored half an ulp from a steep
#: root, where ``|f|`` is the gradient times that rounding), far narrower than the renderers'
#: searches (the verification's root is within 1e-5 of a cell).
MEASURE_STEP = 1e-4
#: Bisections of the measure's bracket (:func:`hit_kinds`): the bracket shrinks to ``2**-12`` of
#: ``step``, deep into a guard band ``|D| < eps`` (``|y| < 1e-6`` for ``D = y²``) from any window
#: wider than ~4e-3 world units.
MEASURE_BISECTIONS = 12


def hit_kinds(expr: Expr, points, directions, step: float, iso: float = 0.0,
              bisections: int = MEASURE_BISECTIONS) -> np.ndarray:
    """The measure's decision at render hits: is the hit a root of f − τ (issue 13's criterion)?

    ``g = f − τ`` is evaluated at the hit ``p`` and at ``p ± step · u`` (``u`` the ray's unit
    direction).  Each neighbouring pair with a sign change (sides ``g > 0`` and not, as the
    renderers') is bisected ``bisections`` times, to a bracket of ``w = 2**-bisections · step``
    around ``t``; it is a **root** when ``|g|`` shrinks towards it there – its larger value at
    ``t ± w`` below its larger value at ``t ± 4w`` (the verification's ``pole_at`` test): f is
    linear across a root at that scale (a steep root next to a double pole too, where ``|g|``
    is not monotone across the whole window), a pole's ``|g|`` grows (``c / distance``), a
    jump's stays.  The continuous "root" the protected division has inside a guard band
    (``y/(y·y)`` at ``|y| < 1e-6``: ``y/eps``) is linear at that scale too: a sign change with
    some denominator ``|D| < eps`` at both ends of the final bracket is the substitution's, no
    root (a removable ``(x − a)²/(x − a)`` keeps its root: its band, ``|x − a| < 1e-12``, is far
    narrower than the final bracket).

    Parameters
    ----------
    expr : Expr
    points : array_like, shape (n, 3)
        Hit points (world units), e.g. a render's ``world_points()[hit_mask]``.
    directions : array_like, shape (n, 3)
        The rays' directions there (any length, not 0).
    step : float
        Half the window along the ray (world units), e.g. ``MEASURE_STEP × h``.
    iso : float, default 0.0
    bisections : int, default MEASURE_BISECTIONS

    Returns
    -------
    ndarray of int8, shape (n,)
        :data:`HIT_ROOT`, :data:`HIT_NO_SIGN_CHANGE` or :data:`HIT_GROWS` per hit (a NaN of ``g``
        anywhere on the way is no root).
    """
    p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    d = np.asarray(directions, dtype=np.float64).reshape(-1, 3)
    n = p.shape[0]
    out = np.full(n, HIT_NO_SIGN_CHANGE, dtype=np.int8)
    if n == 0:
        return out
    u = d / np.linalg.norm(d, axis=1)[:, None]
    f = compile_expr(expr)
    dens = [compile_expr(den) for den in denominators(expr)]

    def g(s):  # g at offsets s (n,) along the rays
        q = p + s[:, None] * u
        with np.errstate(all="ignore"):
            return np.broadcast_to(np.asarray(f(q[:, 0], q[:, 1], q[:, 2]), dtype=np.float64), (n,)) - iso

    offsets = (-float(step), 0.0, float(step))
    values = [g(np.full(n, s)) for s in offsets]
    root = np.zeros(n, dtype=bool)
    changed = np.zeros(n, dtype=bool)
    for a in range(2):  # the pairs (p − step, p) and (p, p + step)
        ga, gb = values[a], values[a + 1]
        with np.errstate(invalid="ignore"):
            pair = (ga > 0.0) != (gb > 0.0)
        pair &= ~(np.isnan(ga) | np.isnan(gb))
        changed |= pair
        if not pair.any():
            continue
        lo = np.full(n, offsets[a])
        hi = np.full(n, offsets[a + 1])
        g_lo = ga.copy()
        side = g_lo > 0.0
        ok = pair.copy()
        with np.errstate(invalid="ignore"):
            for _ in range(int(bisections)):
                m = 0.5 * (lo + hi)
                gm = g(m)
                ok &= ~np.isnan(gm)
                to_lo = (gm > 0.0) == side
                lo = np.where(to_lo, m, lo)
                hi = np.where(to_lo, hi, m)
            # The sign change located to w = 2**-bisections of step: |g| shrinks towards a root
            # (linear there: ~2.5× smaller at t ± w than at t ± 4w, t within w/2 of it) and grows
            # towards a pole (c / distance), a jump's stays.
            mid, w = 0.5 * (lo + hi), hi - lo
            near = np.maximum(np.abs(g(mid - w)), np.abs(g(mid + w)))
            far = np.maximum(np.abs(g(mid - 4.0 * w)), np.abs(g(mid + 4.0 * w)))
            ok &= near < far
        if ok.any():
            # A sign change inside a denominator's guard band (|D| < eps at both ends of the
            # final bracket) is the protected division's N/eps, continuous there: of an even
            # power's (y/(y·y), the band |y| < 1e-6) it can be wider than the bisections'
            # first steps, which then never see |g| grow towards it from outside.
            for den in dens:
                with np.errstate(all="ignore"):
                    band = np.ones(n, dtype=bool)
                    for s in (lo, hi):
                        q = p + s[:, None] * u
                        v = np.broadcast_to(np.asarray(den(q[:, 0], q[:, 1], q[:, 2]), dtype=np.float64), (n,))
                        band &= ~(np.abs(v) >= DIVISION_EPSILON)
                ok &= ~band
        root |= ok
    out[changed] = HIT_GROWS
    out[root] = HIT_ROOT
    return out


def pole_hits(expr: Expr, points, directions, field_scale: float, step: float, iso: float = 0.0,
              factor: float = POLE_FACTOR) -> np.ndarray:
    """The measure's *pole pixels*: hits with ``|f| > factor · field_scale`` that are no root.

    :func:`pole_points` alone counts every steep root as a pole where the hit is stored half a
    float32 depth ulp from it (``|f|`` there is the gradient times the rounding: the 10,000-tree
    stress's ~246 of 399); a hit is on a pole when ``|f|`` is large **and** ``|f − τ|`` does not
    shrink towards a sign change within ``±step`` along the ray (:func:`hit_kinds`).

    Parameters
    ----------
    expr : Expr
    points, directions : array_like, shape (n, 3)
        Hit points and their rays' directions (world units).
    field_scale : float
        :func:`field_scale` of the grid.
    step : float
        The window's half-width along the ray (world units), e.g. ``MEASURE_STEP × h``.
    iso : float, default 0.0
    factor : float, default: POLE_FACTOR

    Returns
    -------
    ndarray of bool, shape (n,)
    """
    big = pole_points(expr, points, field_scale, factor)
    if not big.any():
        return big
    p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    d = np.asarray(directions, dtype=np.float64).reshape(-1, 3)
    big[big] = hit_kinds(expr, p[big], d[big], step, iso) != HIT_ROOT
    return big


def ray_hit_kinds(expr: Expr, origins, directions, forward, depth, mask, step: float,
                  iso: float = 0.0) -> np.ndarray:
    """:func:`hit_kinds` of an image's hits given as depths, e.g. a reference renderer's.

    The one criterion by which ``workbench stress`` and ``bench.poles`` tell an analytic hit
    that is a true root (:data:`HIT_ROOT`: its loss counts) from one that is none – f's sign
    change there grows (:data:`HIT_GROWS`: a pole, e.g. ``15.1 x / x²``'s continuous guard band
    at ``x = 0``) or there is none within ``±step`` (:data:`HIT_NO_SIGN_CHANGE`: a tangent root,
    an isolated protected ``0/0``, e.g. ``y (x + a)/(x y)`` at ``y = 0``).

    Parameters
    ----------
    expr : Expr
    origins, directions : ndarray, shape (H, W, 3)
        The pixels' rays (``Camera.rays()``), world units.
    forward : ndarray, shape (3,)
        The camera's view direction (depth is ``t · (direction · forward)``).
    depth : ndarray, shape (H, W)
        Eye-space depth of the hits.
    mask : ndarray of bool, shape (H, W)
        The pixels to judge.
    step : float
        The window's half-width along the ray (world units).
    iso : float, default 0.0

    Returns
    -------
    ndarray of int8, shape (H, W)
        The kind per judged pixel, -1 elsewhere.
    """
    mask = np.asarray(mask, dtype=bool)
    out = np.full(mask.shape, -1, dtype=np.int8)
    if not mask.any():
        return out
    o = np.asarray(origins, dtype=np.float64)[mask]
    d = np.asarray(directions, dtype=np.float64)[mask]
    t = np.asarray(depth, dtype=np.float64)[mask] / (d @ np.asarray(forward, dtype=np.float64))
    out[mask] = hit_kinds(expr, o + t[:, None] * d, d, step, iso)
    return out


def _classes(d: np.ndarray) -> np.ndarray:
    """P = 1, N = -1, Z = 0 (``|D| < eps``); NaN gives 2 (no information)."""
    with np.errstate(invalid="ignore"):
        cls = np.where(np.abs(d) < DIVISION_EPSILON, 0, np.where(d > 0, 1, -1)).astype(np.int8)
    cls[np.isnan(d)] = 2
    return cls


def _is_pole(g_a, g_b, g_lo, g_hi) -> np.ndarray:
    # NaN anywhere makes the comparison False: such an edge stays a root edge (never drop a
    # surface on doubtful evidence).
    with np.errstate(invalid="ignore"):
        return (np.abs(g_lo) >= 0.5 * np.abs(g_a)) & (np.abs(g_hi) >= 0.5 * np.abs(g_b))


def _bisect_f(fn, start, end, g_a, g_b, iso, steps, counters):
    """f − τ at the ends of the bracket of its sign change after ``steps`` bisections of the
    segments ``start + s (end - start)``; ``(g_lo, g_hi)``, ``lo`` on ``start``'s side."""
    s_lo = np.zeros(start.shape[0])
    s_hi = np.ones(start.shape[0])
    g_lo, g_hi = g_a.copy(), g_b.copy()
    side_a = g_a > 0
    for _ in range(steps):
        m = 0.5 * (s_lo + s_hi)
        p = start + m[:, None] * (end - start)
        with np.errstate(all="ignore"):
            gm = np.broadcast_to(np.asarray(fn(p[:, 0], p[:, 1], p[:, 2]), dtype=np.float64), m.shape) - iso
        counters["points_evaluated"] += m.size
        same = (gm > 0) == side_a  # NaN counts as "<= τ", the renderers' side
        s_lo, g_lo = np.where(same, m, s_lo), np.where(same, gm, g_lo)
        s_hi, g_hi = np.where(same, s_hi, m), np.where(same, g_hi, gm)
    return g_lo, g_hi


def _locate(den_fns, which, start, end, d_ends, steps, counters):
    """Bracket each edge's denominator zero: ``(s_lo, s_hi)`` in [0, 1], ``s_lo`` on ``start``'s side.

    Illinois regula falsi on the denominator ``den_fns[which]`` along the edge, ``steps``
    iterations (every third a bisection, so a bracket always shrinks); an end in the guard band
    ``|D| < eps`` (or a zero met exactly) is the zero itself, bracketed by ``±2**-20`` of the edge.
    """
    n = start.shape[0]
    s_lo = np.zeros(n)
    s_hi = np.ones(n)
    d_lo = d_ends[:, 0].copy()
    d_hi = d_ends[:, 1].copy()
    tiny = 2.0**-20
    z_lo = np.abs(d_lo) < DIVISION_EPSILON
    z_hi = np.abs(d_hi) < DIVISION_EPSILON
    # A zero at an end: the bracket is the sliver next to it (both ends in the band: the whole
    # edge, whose test then fails the side check unless f jumps right there).
    done = z_lo | z_hi
    s_hi = np.where(z_lo & ~z_hi, tiny, s_hi)
    s_lo = np.where(z_hi & ~z_lo, 1.0 - tiny, s_lo)
    open_ = ~done
    delta = end - start
    for it in range(steps):
        rows = np.nonzero(open_)[0]
        if not rows.size:
            break
        a, b, fa, fb = s_lo[rows], s_hi[rows], d_lo[rows], d_hi[rows]
        with np.errstate(all="ignore"):
            m = a - fa * (b - a) / (fb - fa)
        bisect = ~np.isfinite(m) | (m <= a) | (m >= b) | (it % 3 == 2)
        m = np.where(bisect, 0.5 * (a + b), m)
        p = start[rows] + m[:, None] * delta[rows]
        dm = np.empty(rows.size)
        for k in np.unique(which[rows]):
            sel = which[rows] == k
            with np.errstate(all="ignore"):
                dm[sel] = np.asarray(den_fns[k](p[sel, 0], p[sel, 1], p[sel, 2]), dtype=np.float64)
        counters["points_evaluated"] += rows.size
        zero = np.abs(dm) < DIVISION_EPSILON
        same = (np.signbit(dm) == np.signbit(fa)) & ~zero
        # Illinois: halve the retained end's value when the same end moves twice.
        new_lo = np.where(same, m, np.where(zero, np.maximum(a, m - tiny), a))
        new_hi = np.where(same, b, np.where(zero, np.minimum(b, m + tiny), m))
        d_lo[rows] = np.where(same, dm, np.where(zero, fa, fa * 0.5))
        d_hi[rows] = np.where(same, fb * 0.5, np.where(zero, fb, dm))
        s_lo[rows], s_hi[rows] = new_lo, new_hi
        finished = zero | ~np.isfinite(dm) | (new_hi - new_lo <= tiny)
        open_[rows[finished]] = False
    return s_lo, s_hi


def _check_grid(domain, shape):
    if np.isscalar(shape):
        shape = (int(shape),) * 3
    shape = tuple(int(n) for n in shape)
    if len(shape) != 3 or min(shape) < 2:
        raise ValueError(f"grid shape must be three integers >= 2, got {shape}")
    box = np.asarray(domain, dtype=np.float64)
    if box.shape != (3, 2) or not np.all(np.isfinite(box)) or not np.all(box[:, 1] > box[:, 0]):
        raise ValueError(f"domain must be three finite (min, max) ranges with min < max, got {domain!r}")
    return shape, box


def pole_mask(
    expr: Expr,
    domain,
    shape,
    *,
    values=None,
    iso: float = 0.0,
    steps: int = DEFAULT_STEPS,
    counters: dict | None = None,
    kinds: bool = False,
) -> np.ndarray | None:
    """Per-cell pole mask of ``expr`` sampled on a grid (see the module's rule).

    Parameters
    ----------
    expr : Expr
        The tree the grid samples.
    domain : ((xmin, xmax), (ymin, ymax), (zmin, zmax))
        World box whose corners are the first and last samples (as ``dsr.voxelise``).
    shape : int or (nx, ny, nz)
        Samples per axis.
    values : ndarray, shape (nx, ny, nz), optional
        The samples the renderer will use (float32 or float64, e.g. ``volume.values``), so that
        the side test is exactly the renderer's.  Evaluated from ``expr`` when not given.
    iso : float, default: 0.0
        τ.
    steps : int, default: DEFAULT_STEPS
        Iterations locating a denominator's zero on a tested edge.
    counters : dict, optional
        Incremented in place (keys :data:`COUNTER_KEYS`): ``calls``, ``skipped`` (trees without
        a denominator), ``denominators``, ``crossing_edges``, ``tested_edges``, ``pole_edges``,
        ``pole_cells``, ``points_evaluated`` (point evaluations of f or a denominator).
    kinds : bool, default: False
        Return the cell kinds (:data:`NO_POLE`, :data:`POLE`, :data:`MIXED`) instead of the mask.

    Returns
    -------
    ndarray of bool or uint8, shape (nx - 1, ny - 1, nz - 1), or None
        ``kinds=False``: True for pole cells (renderers must not hit there).  ``kinds=True``:
        per cell :data:`NO_POLE` (0: no pole edge), :data:`POLE` (1: a pole edge and no root
        edge – the True of the mask) or :data:`MIXED` (2: a pole edge *and* a root edge).
        ``None`` – before anything is allocated – when the tree has no denominator.
    """
    tally = {key: 0 for key in COUNTER_KEYS}
    try:
        out = _pole_mask(expr, domain, shape, values, float(iso), int(steps), tally)
        if out is None or kinds:
            return out
        return out == POLE
    finally:
        if counters is not None:
            for key, v in tally.items():
                counters[key] = counters.get(key, 0) + v


def _pole_mask(expr, domain, shape, values, iso, steps, counters):
    counters["calls"] += 1
    if not math.isfinite(iso):
        raise ValueError(f"iso must be finite, got {iso}")
    if steps < 1:
        raise ValueError(f"steps must be >= 1, got {steps}")
    dens = denominators(expr)
    if not dens:
        counters["skipped"] += 1
        return None
    counters["denominators"] += len(dens)
    shape, box = _check_grid(domain, shape)
    axes = [np.linspace(lo, hi, n) for (lo, hi), n in zip(box, shape)]
    fn = compile_expr(expr)
    if values is None:
        values = np.broadcast_to(fn(axes[0][:, None, None], axes[1][None, :, None], axes[2][None, None, :]), shape)
        counters["points_evaluated"] += math.prod(shape)
    values = np.asarray(values)
    if values.shape != shape:
        raise ValueError(f"values have shape {values.shape}, the grid is {shape}")
    # The side test on the samples as stored (float32 or float64) against τ in float64, as the
    # renderers make it (NumPy would compare float32 samples with τ rounded to float32).
    above = values.astype(np.float64) > iso
    any_nan = bool(np.isnan(values.min())) if values.size else False
    nan = np.isnan(values) if any_nan else None
    mask = np.zeros(tuple(n - 1 for n in shape), dtype=np.uint8)
    den_fns = [compile_expr(d) for d in dens]
    # The crossing edges of the three axes, as one list: (axis, i, j, k) of the edge's first end.
    crossing = []
    starts, ends, edge_axis, edge_idx = [], [], [], []
    for axis in range(3):
        lo = [slice(None)] * 3
        hi = [slice(None)] * 3
        lo[axis] = slice(None, -1)
        hi[axis] = slice(1, None)
        c = above[tuple(lo)] != above[tuple(hi)]
        if any_nan:
            c &= ~(nan[tuple(lo)] | nan[tuple(hi)])
        crossing.append(c)
        idx = np.nonzero(c)
        if idx[0].size:
            start = np.stack([axes[a][idx[a]] for a in range(3)], axis=1)
            end = start.copy()
            end[:, axis] = axes[axis][idx[axis] + 1]
            starts.append(start)
            ends.append(end)
            edge_axis.append(np.full(idx[0].size, axis, dtype=np.int64))
            edge_idx.append(np.stack(idx, axis=1))
    if not starts:
        return mask
    start = np.concatenate(starts)
    end = np.concatenate(ends)
    e_axis = np.concatenate(edge_axis)
    e_idx = np.concatenate(edge_idx)
    n = start.shape[0]
    counters["crossing_edges"] += n
    # Which crossing edges does a denominator change sign on, or vanish at an end of?  The
    # first such denominator of each edge is the one the test follows.
    # The edges' ends as grid points, each evaluated once (neighbouring edges share ends).
    ends_idx = np.concatenate([e_idx, e_idx + (np.arange(3)[None, :] == e_axis[:, None])])
    flat = np.ravel_multi_index(ends_idx.T, shape)
    # Unique points through a flag array over the grid (np.unique sorts: slower at these sizes).
    flag = np.zeros(math.prod(shape), dtype=bool)
    flag[flat] = True
    points = np.flatnonzero(flag)
    slot = np.empty(flag.size, dtype=np.int64)
    slot[points] = np.arange(points.size)
    inverse = slot[flat]
    pi = np.unravel_index(points, shape)
    px, py, pz = axes[0][pi[0]], axes[1][pi[1]], axes[2][pi[2]]
    which = np.full(n, -1, dtype=np.int64)
    d_ends = np.zeros((n, 2))
    for k, den in enumerate(dens):
        with np.errstate(all="ignore"):
            d = np.broadcast_to(np.asarray(den_fns[k](px, py, pz), dtype=np.float64), points.shape)[inverse]
        counters["points_evaluated"] += points.size
        cls = _classes(d)
        c0, c1 = cls[:n], cls[n:]
        hit = (which < 0) & (c0 != 2) & (c1 != 2) & ((c0 != c1) | (c0 == 0) | (c1 == 0))
        which[hit] = k
        d_ends[hit, 0] = d[:n][hit]
        d_ends[hit, 1] = d[n:][hit]
    t = np.nonzero(which >= 0)[0]
    counters["tested_edges"] += t.size
    if not t.size:
        return mask
    ia = e_idx[t]
    ib = ia.copy()
    ib[np.arange(t.size), e_axis[t]] += 1
    g_a = values[ia[:, 0], ia[:, 1], ia[:, 2]].astype(np.float64) - iso
    g_b = values[ib[:, 0], ib[:, 1], ib[:, 2]].astype(np.float64) - iso
    s_lo, s_hi = _locate(den_fns, which[t], start[t], end[t], d_ends[t], steps, counters)
    seg_a, seg_b = start[t], end[t]
    s = np.concatenate([s_lo, s_hi])
    p = np.concatenate([seg_a, seg_a]) + s[:, None] * np.concatenate([seg_b - seg_a, seg_b - seg_a])
    with np.errstate(all="ignore"):
        gs = np.broadcast_to(np.asarray(fn(p[:, 0], p[:, 1], p[:, 2]), dtype=np.float64), s.shape) - iso
    counters["points_evaluated"] += s.size
    g_lo, g_hi = gs[: t.size].copy(), gs[t.size :].copy()
    # The sign change must sit at the denominator's zero: each bracket end on its corner's side.
    sides = ((g_lo > 0) == (g_a > 0)) & ((g_hi > 0) == (g_b > 0))
    # Both ends in the guard band (a denominator zero along a grid line): no zero of D to
    # bracket, so bracket the sign change of f itself, by bisection.
    zz = np.nonzero((np.abs(d_ends[t, 0]) < DIVISION_EPSILON) & (np.abs(d_ends[t, 1]) < DIVISION_EPSILON))[0]
    if zz.size:
        g_lo[zz], g_hi[zz] = _bisect_f(fn, seg_a[zz], seg_b[zz], g_a[zz], g_b[zz], iso, 2 * steps, counters)
        sides[zz] = True  # bisection keeps one end on each side
    is_pole = sides & _is_pole(g_a, g_b, g_lo, g_hi)
    counters["pole_edges"] += int(is_pole.sum())
    if not is_pole.any():
        return mask
    pole = [np.zeros(c.shape, dtype=bool) for c in crossing]
    p_axis, p_idx = e_axis[t][is_pole], ia[is_pole]
    for axis in range(3):
        sel = p_idx[p_axis == axis]
        pole[axis][sel[:, 0], sel[:, 1], sel[:, 2]] = True
    # Candidate cells: the (up to) four cells around each pole edge, flagged in the mask; a
    # candidate stays a pole cell when none of its 12 edges is a root edge (crossing, not pole).
    cells = np.asarray(mask.shape)
    for axis in range(3):
        sel = p_idx[p_axis == axis]
        others = [a for a in range(3) if a != axis]
        for d0 in (0, 1):
            for d1 in (0, 1):
                c = sel.copy()
                c[:, others[0]] -= d0
                c[:, others[1]] -= d1
                c = c[np.all((c >= 0) & (c < cells), axis=1)]
                mask[c[:, 0], c[:, 1], c[:, 2]] = POLE
    cand = np.argwhere(mask)
    root = np.zeros(cand.shape[0], dtype=bool)
    for axis in range(3):
        others = [a for a in range(3) if a != axis]
        for d0 in (0, 1):
            for d1 in (0, 1):
                e = cand.copy()
                e[:, others[0]] += d0
                e[:, others[1]] += d1
                key = (e[:, 0], e[:, 1], e[:, 2])
                root |= crossing[axis][key] & ~pole[axis][key]
    mixed = cand[root]
    mask[mixed[:, 0], mixed[:, 1], mixed[:, 2]] = MIXED
    counters["pole_cells"] += int(np.count_nonzero(mask == POLE))
    return mask
