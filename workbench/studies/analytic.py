"""Ground-truth rendering of f(x, y, z) = τ without voxels: the first root along every ray.

:func:`render_analytic` is the reference the accuracy study (:mod:`workbench.studies.accuracy`) holds
every voxel method against, and the ``analytic`` method of the workbench.  It never samples a
grid: it works on the expression tree itself.

Algorithm
---------
Every pixel's ray is clipped to the ``domain`` box, giving the parameter range ``[t0, t1]``
(``t >= 0``: a camera inside the box starts at its eye).  The range is searched depth first,
front to back, as a tree of segments with ``branching`` children per node and ``levels`` levels:

1. For a node, the ``branching`` child segments are bounded by **interval arithmetic** over the
   expression tree (:func:`workbench.studies.interval.interval_evaluate` on each child's bounding box).
   A child whose bounds lie wholly on one side of τ – ``hi <= τ`` or ``lo > τ``, the "above"
   rule of the paper's equation 1 – or on which f is NaN everywhere, cannot hold a crossing and
   is dropped; the others are visited in order of increasing t.
2. At the last level the children are *leaves* of length ``δ = (t1 − t0) / branching**levels``;
   f − τ is evaluated at their end points (one point evaluation shared between neighbours) and
   the first leaf whose ends are on different sides of τ brackets the hit – unless it is a
   **pole or a jump**: the leaf is bisected ``jump_steps`` times (default 30) on the side of
   f − τ, and if ``|f − τ|`` at the final bracket's ends has not shrunk to less than half its
   value at the leaf's ends on *either* side, f jumps there (through infinity at a zero of a
   denominator, or a protected ``0/0``, or a guarded ``±1/eps`` step) instead of crossing τ;
   the leaf is dropped and the search goes on (``counters["poles_rejected"]``).  This is the
   rule of :mod:`ga.poles` on the tree's own terms: a continuous f shrinks towards its
   crossing (by ``2**-30`` for a Lipschitz one), a pole grows, a jump stays.
3. The bracket is refined by the Illinois variant of regula falsi, with bisection safeguards,
   to ``tolerance · (t1 − t0)`` (default 1e-10 of the ray's length in the box).

Guarantee
---------
Because the interval bounds contain every value the evaluator computes on the segment's box
(:mod:`workbench.studies.interval`: monotone rounding of ``+ − * /``, widened powers, the protected
operators bounded as defined, the whole clamped line where nothing better is known), a segment is
dropped only if f − τ has no sign change on it.  Hence, for every ray:

* if the reported hit is at ``t*``, there is a crossing of τ within ``tolerance·(t1−t0)`` of
  ``t*``, and every crossing **before** it lies in a leaf of length δ whose two ends are on the
  same side of τ – i.e. the only features that can be skipped are those thinner than δ along the
  ray (two crossings closer than δ);
* if no hit is reported, every crossing on the ray is such a sub-δ pair, or the ray ran out of
  its search budget (``max_steps``), which is counted in ``counters["unresolved"]`` – never
  silently;
* a sign change of f − τ whose ``|f − τ|`` does not shrink under refinement on either side
  (a pole or a jump, step 2) is **not** a crossing and never a hit: the hits are points where a
  continuous f passes through τ.  (A continuous root as flat as ``|t|**p`` with
  ``p < 1/30`` would be taken for a jump; no tree of ``+ − * /`` and the workbench's exponents
  makes one.)

With the defaults (``branching=8``, ``levels=8``) δ is 6·10⁻⁸ of the ray's path through the box
(3.5·10⁻⁶ world units for the default 59-unit domain): a shell many orders of magnitude thinner
than a voxel is still found, where a fixed-step march with a step of a voxel misses it.  A
tangential touch (a double root without sign change) is not a crossing and is reported as a miss
– the correct answer for a "first sign change" renderer, and never a NaN pixel.

Normals are the exact gradient: the three trees of :func:`ga.derivative.gradient` evaluated at
the hit (central differences of f only when a tree's derivative cannot be written, e.g. a
variable in an exponent – then ``counters["normals_symbolic"]`` is 0).  They point towards
increasing f.  Where the gradient vanishes or is not finite the normal is the reversed ray
direction (documented fallback, never NaN).

Three engines run this search.  ``render_analytic(..., engine="numpy")`` runs :func:`first_roots`
here, vectorised over the rays with NumPy, the slow reference; ``engine="rays"`` is its numba twin
(:func:`dsr.analytic.first_roots` with ``algorithm="rays"``: one ray per loop iteration, rays in
parallel, 8×8-pixel tiles culled at once) – the two compute every t and every point with the same
formulas and report the same hits, ``t`` bit for bit.  ``engine="compiled"`` (the default, and
``--method analytic``) is the **tiled search** of :mod:`dsr.analytic` (after Keeter, *Massively
Parallel Rendering of Complex Closed-Form Implicit Surfaces*, 2020): 8×8-pixel tiles, then their
4×4 and 2×2 quarters, × depth slabs halved front to back, each slab bounded by interval
arithmetic on the box that holds all its rays' segments and dropped when the bounds exclude τ; a
kept slab on which the interval of the *directional derivative* of f (forward-mode interval
differentiation, defined only where every operation is smooth – no division guard, no clamp, no
power at a base's zero – on the whole box) excludes 0 is a **monotone** slab: f is continuous and
strictly monotone along every ray through it, so it holds a crossing iff f − τ differs in sign at
the ray's two ends in it, and that bracket goes straight to refinement (the tiled search refines
every bracket by Dekker's safeguarded secant with Brent's bisection guard, ~4 points to the
tolerance instead of regula falsi's ~9, and reports the later end of the final bracket).  What is left is searched ray by ray on the same leaf grid as above,
restricted to the kept ranges (and with the same slope shortcut on each node).  The tile pass
bounds its own work whatever the tree: no slab is split below ``SLAB_FLOOR`` (``2**-12``) of its
group's depth range, and a group that needs more than ``SLAB_BUDGET`` (4,096) boxes on a level
(both in ``dsr._analytic_kernels``; :func:`dsr.analytic.first_roots` takes others) hands its parent's ranges on
unchanged (clipped) – more per-ray work, never a slab dropped, so nothing below changes.  Its interval
bounds are taken on :func:`dsr.analytic.interval_program`, where each ``(l + u⁴) − c·u²`` of the
tree (Goursat's ``x⁴ − 5x²``) is bounded by the exact range of the parabola ``s² − c·s`` over
``u²``'s range, padded for the evaluator's rounding – an enclosure as the rules above are, only
tighter.  Its guarantee is
the one stated above, with one addition in its favour: a crossing inside a monotone node or slab
is found even where it is half of a sub-δ pair (say within δ of a pole), because there the slope,
not the leaf's end points, proves it.  Against the per-ray engines (tested on the library and
on random trees with poles): every hit they report is reported, at a ``t`` within
``2 · tolerance · (t1 − t0)`` (both lie within ``tolerance · (t1 − t0)`` of the same crossing) or
earlier, at such a proved crossing; the pole rejection is theirs.  Nothing recurses in any engine.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

import dsr
from dsr.analytic import camera_roots, clip_rays, hit_normals, shade_headlight
from ga.evaluate import CompiledExpr, compile_expr
from workbench.render import analytic_gradient, volume_pole_mask, voxelise_expr
from workbench.studies.interval import interval_evaluate

__all__ = ["AnalyticResult", "render_analytic", "render_expr", "first_roots", "clip_rays", "METHODS", "ENGINES"]

#: Methods :func:`render_expr` accepts: the two DSR modes and this module's renderer.
METHODS = ("linear", "exact", "analytic")

#: Engines of :func:`render_analytic`: the tiled compiled search (default), the per-ray compiled
#: search and the NumPy twin (the last two report the same ``t`` bit for bit).
ENGINES = ("compiled", "rays", "numpy")


@dataclass
class AnalyticResult:
    """What :func:`render_analytic` returns; the fields of ``dsr.RenderResult``.

    Attributes
    ----------
    rgba : ndarray, shape (H, W, 4), uint8
        Shaded image (headlight Phong, two-sided), background where no hit.
    depth : ndarray, shape (H, W), float32
        Eye-space distance along the view direction (``camera.depth_of``), NaN where no hit.
    normals : ndarray, shape (H, W, 3), float32
        Unit gradient direction at the hit (world space), NaN where no hit.
    hit_mask : ndarray, shape (H, W), bool
        True where the ray crosses τ inside the domain.
    counters : dict
        ``rays``, ``hits``, ``iterations`` (search sweeps), ``intervals_evaluated``,
        ``points_evaluated``, ``unresolved`` (rays that ran out of budget), ``normals_evaluated``,
        ``normals_symbolic``, ``poles_rejected`` (brackets dropped as poles or jumps),
        ``samples_per_pixel``, ``cells_visited`` and ``transverse_cells``
        (0: there are no cells), ``shadow_rays`` (0).
    t : ndarray, shape (H, W), float64
        Ray parameter of the hit, NaN where none; ``points = origin + t * direction``.
    points : ndarray, shape (H, W, 3), float64
        World coordinates of the hits, NaN where none.
    """

    rgba: np.ndarray
    depth: np.ndarray
    normals: np.ndarray
    hit_mask: np.ndarray
    counters: dict = field(default_factory=dict)
    t: np.ndarray | None = None
    points: np.ndarray | None = None


def _evaluate(fn, x, y, z):
    """Point values; ``fn`` is a compiled expression (compiled once per render)."""
    return np.asarray(fn(x, y, z), dtype=np.float64)


def _compiled(expr):
    return expr if isinstance(expr, CompiledExpr) else compile_expr(expr)


def _domain_box(domain) -> np.ndarray:
    return np.array(dsr.Domain(domain), dtype=float)  # (3, 2), validated by dsr


def _lowest_bit_table(branching: int) -> np.ndarray:
    table = np.full(1 << branching, -1, dtype=np.int64)
    for m in range(1, 1 << branching):
        table[m] = (m & -m).bit_length() - 1
    return table


def first_roots(
    expr,
    origins: np.ndarray,
    directions: np.ndarray,
    iso: float = 0.0,
    *,
    t0: np.ndarray,
    t1: np.ndarray,
    branching: int = 8,
    levels: int = 8,
    tolerance: float = 1e-10,
    max_steps: int = 4000,
    jump_steps: int = 30,
) -> tuple[np.ndarray, dict]:
    """The first crossing of ``f = iso`` on each ray segment ``[t0, t1]`` (see the module notes).

    Parameters
    ----------
    expr : ga.Expr
        The function.
    origins, directions : ndarray, shape (n, 3)
        Rays; ``directions`` need not be unit (t is in units of ``|direction|``).
    iso : float
        τ.  A point counts as above the surface where ``f > τ``.
    t0, t1 : ndarray, shape (n,)
        Search range per ray; rays with ``t1 <= t0`` are misses.
    branching : int, default: 8
        Children per segment, 2 to 16.
    levels : int, default: 8
        Depth of the segment tree: leaves are ``(t1 - t0) / branching**levels`` long.
    tolerance : float, default: 1e-10
        Final bracket width relative to ``t1 - t0``.
    max_steps : int, default: 4000
        Search sweeps before the remaining rays are given up (counted as ``unresolved``).
    jump_steps : int, default: 30
        Bisections of a bracketing leaf that tell a crossing from a pole or jump (module notes,
        step 2); 0 accepts every sign change (the search before poles were told apart).

    Returns
    -------
    t : ndarray, shape (n,)
        Hit parameter, NaN where none.
    counters : dict
        ``iterations``, ``intervals_evaluated``, ``points_evaluated``, ``unresolved``,
        ``poles_rejected`` (leaves dropped as poles or jumps).
    """
    branching = int(branching)
    levels = int(levels)
    if not 2 <= branching <= 16:
        raise ValueError(f"branching must be 2..16, got {branching}")
    if levels < 1 or branching**levels > 2**52:
        raise ValueError(f"levels must be >= 1 with branching**levels <= 2**52, got {levels}")
    fn = _compiled(expr)
    expr = fn.expr
    o = np.ascontiguousarray(origins, dtype=np.float64).reshape(-1, 3)
    d = np.ascontiguousarray(directions, dtype=np.float64).reshape(-1, 3)
    n = o.shape[0]
    t0 = np.broadcast_to(np.asarray(t0, dtype=np.float64), (n,))
    t1 = np.broadcast_to(np.asarray(t1, dtype=np.float64), (n,))
    iso = float(iso)
    width = t1 - t0
    counters = {"iterations": 0, "intervals_evaluated": 0, "points_evaluated": 0, "unresolved": 0,
                "poles_rejected": 0}
    t_hit = np.full(n, np.nan)
    bracket_lo = np.full(n, np.nan)
    bracket_hi = np.full(n, np.nan)

    B = branching
    leaf_scale = float(B) ** -levels
    table = _lowest_bit_table(B)
    j = np.arange(B)

    level = np.zeros(n, dtype=np.int64)
    index = np.zeros(n, dtype=np.int64)  # index of the current node at its level
    mask = np.zeros((n, levels), dtype=np.int64)
    active = np.nonzero(width > 0)[0]

    def t_at(rays, leaf_index):
        # One formula for every t: start + width * (leaf index / B**levels), so that two
        # segments sharing an end point share it bit for bit.
        return t0[rays, None] + width[rays, None] * (leaf_index * leaf_scale)

    steps = 0
    while active.size:
        if steps >= max_steps:
            counters["unresolved"] = int(active.size)
            break
        steps += 1
        lv = level[active]
        k = index[active]
        leaf_parent = lv == levels - 1
        # -- internal nodes: bound the children by interval arithmetic ---------------------
        inner = active[~leaf_parent]
        if inner.size:
            lvi = lv[~leaf_parent]
            ki = k[~leaf_parent]
            span = (B ** (levels - lvi - 1)).astype(np.int64)  # leaves per child
            first_leaf = (ki * B)[:, None] * span[:, None] + j[None, :] * span[:, None]
            ta = t_at(inner, first_leaf)
            tb = t_at(inner, first_leaf + span[:, None])
            pa = o[inner, None, :] + ta[..., None] * d[inner, None, :]
            pb = o[inner, None, :] + tb[..., None] * d[inner, None, :]
            lo3 = np.minimum(pa, pb).reshape(-1, 3)
            hi3 = np.maximum(pa, pb).reshape(-1, 3)
            flo, fhi, _ = interval_evaluate(expr, lo3[:, 0], hi3[:, 0], lo3[:, 1], hi3[:, 1], lo3[:, 2], hi3[:, 2])
            counters["intervals_evaluated"] += int(flo.size)
            keep = ~((fhi <= iso) | (flo > iso) | (flo > fhi))
            keep = keep.reshape(-1, B)
            bits = (keep.astype(np.int64) << j[None, :]).sum(axis=1)
            mask[inner, lvi] = bits
        # -- leaf parents: point values at the leaf ends ------------------------------------
        leafp = active[leaf_parent]
        if leafp.size:
            kl = k[leaf_parent]
            leaf_index = (kl * B)[:, None] + np.arange(B + 1)[None, :]
            tt = t_at(leafp, leaf_index)
            pts = o[leafp, None, :] + tt[..., None] * d[leafp, None, :]
            g = _evaluate(fn, pts[..., 0], pts[..., 1], pts[..., 2]) - iso
            counters["points_evaluated"] += int(g.size)
            valid = ~np.isnan(g)
            above = g > 0
            change = valid[:, :-1] & valid[:, 1:] & (above[:, :-1] != above[:, 1:])
            if jump_steps > 0 and change.any():
                r, c = np.nonzero(change)
                jump = _jumps(fn, o[leafp[r]], d[leafp[r]], iso, tt[r, c], tt[r, c + 1], g[r, c],
                              g[r, c + 1], int(jump_steps), counters)
                change[r[jump], c[jump]] = False
                counters["poles_rejected"] += int(jump.sum())
            found = change.any(axis=1)
            if found.any():
                first = np.argmax(change, axis=1)
                rows = np.nonzero(found)[0]
                hit_rays = leafp[rows]
                bracket_lo[hit_rays] = tt[rows, first[rows]]
                bracket_hi[hit_rays] = tt[rows, first[rows] + 1]
            mask[leafp, levels - 1] = 0
            done = np.zeros(n, dtype=bool)
            done[leafp[found]] = True
            active = active[~done[active]]
        # -- select the next node: climb while the level has no child left, then descend ------
        if not active.size:
            break
        for _ in range(levels + 1):
            lv = level[active]
            empty = mask[active, lv] == 0
            if not empty.any():
                break
            climb = active[empty]
            at_root = level[climb] == 0
            level[climb[~at_root]] -= 1
            index[climb[~at_root]] //= B
            finished = np.zeros(n, dtype=bool)
            finished[climb[at_root]] = True  # the root has no child left: a miss
            active = active[~finished[active]]
            if not active.size:
                break
        if not active.size:
            break
        lv = level[active]
        m = mask[active, lv]
        child = table[m]
        mask[active, lv] = m & ~(np.int64(1) << child)
        index[active] = index[active] * B + child
        level[active] = lv + 1
    counters["iterations"] = steps

    hits = np.nonzero(~np.isnan(bracket_lo))[0]
    if hits.size:
        t_hit[hits] = _illinois(fn, o[hits], d[hits], iso, bracket_lo[hits], bracket_hi[hits], tolerance * width[hits], counters)
    return t_hit, counters


def _jumps(fn, o, d, iso, a, b, ga, gb, steps: int, counters) -> np.ndarray:
    """Which brackets ``[a, b]`` (f − τ on different sides at the ends) hold a pole or a jump.

    ``steps`` bisections on the side of f − τ; True where ``|f − τ|`` at the final bracket's
    ends is at least half its value at ``a`` and at ``b`` on both sides (it did not shrink
    towards a crossing).
    """
    lo, hi = a.copy(), b.copy()
    g_lo, g_hi = ga.copy(), gb.copy()
    side_a = ga > 0
    for _ in range(steps):
        m = 0.5 * (lo + hi)
        p = o + m[:, None] * d
        gm = _evaluate(fn, p[:, 0], p[:, 1], p[:, 2]) - iso
        counters["points_evaluated"] += int(m.size)
        same = (gm > 0) == side_a  # NaN counts as "<= τ", the search's own rule
        lo, g_lo = np.where(same, m, lo), np.where(same, gm, g_lo)
        hi, g_hi = np.where(same, hi, m), np.where(same, g_hi, gm)
    with np.errstate(invalid="ignore"):
        return (np.abs(g_lo) >= 0.5 * np.abs(ga)) & (np.abs(g_hi) >= 0.5 * np.abs(gb))


def _illinois(fn, o, d, iso, a, b, tol, counters, max_iter: int = 200) -> np.ndarray:
    """Refine brackets ``[a, b]`` (f − τ on different sides at the ends) to width ``tol``.

    Illinois regula falsi with a bisection step whenever the secant point is not strictly inside
    or the bracket did not halve in two steps.  The side test is ``f > τ``, as in the search, so
    the bracket always holds the same crossing.
    """

    def g_of(t, rows=slice(None)):
        p = o[rows] + t[:, None] * d[rows]
        counters["points_evaluated"] += int(t.size)
        return _evaluate(fn, p[:, 0], p[:, 1], p[:, 2]) - iso

    a = a.copy()
    b = b.copy()
    ga, gb = g_of(a), g_of(b)
    side_a = ga > 0
    last_width = np.abs(b - a)
    open_ = np.abs(b - a) > tol
    it = 0
    while open_.any() and it < max_iter:
        it += 1
        idx = np.nonzero(open_)[0]
        aa, bb, fa, fb = a[idx], b[idx], ga[idx], gb[idx]
        with np.errstate(all="ignore"):
            m = bb - fb * (bb - aa) / (fb - fa)
        lo, hi = np.minimum(aa, bb), np.maximum(aa, bb)
        bisect = ~np.isfinite(m) | (m <= lo) | (m >= hi) | (it % 3 == 0)
        m = np.where(bisect, 0.5 * (aa + bb), m)
        fm = g_of(m, idx)
        # NaN in the middle of a bracket: bisect towards either side keeps a valid bracket only
        # by luck; treat NaN as "below" (f <= τ is false for NaN > 0), the search's own rule.
        sm = fm > 0
        same_a = sm == side_a[idx]
        # Replace the end on the same side; halve the retained end's value (Illinois).
        new_a = np.where(same_a, m, aa)
        new_fa = np.where(same_a, fm, np.where(~same_a, fa * 0.5, fa))
        new_b = np.where(same_a, bb, m)
        new_fb = np.where(same_a, fb * 0.5, fm)
        a[idx], ga[idx], b[idx], gb[idx] = new_a, np.where(np.isnan(new_fa), 0.0, new_fa), new_b, np.where(
            np.isnan(new_fb), 0.0, new_fb
        )
        width = np.abs(b[idx] - a[idx])
        last_width[idx] = width
        open_[idx] = width > tol[idx]
    # The crossing is inside the final bracket; report its secant point (exact for linear f).
    with np.errstate(all="ignore"):
        t = b - gb * (b - a) / (gb - ga)
    bad = ~np.isfinite(t) | (t < np.minimum(a, b)) | (t > np.maximum(a, b))
    return np.where(bad, 0.5 * (a + b), t)


def render_analytic(
    expr,
    camera,
    iso: float = 0.0,
    *,
    domain,
    scene=None,
    outputs=("rgba", "depth", "normals"),
    branching: int = 8,
    levels: int = 8,
    tolerance: float = 1e-10,
    max_steps: int = 4000,
    chunk_rays: int = 32768,
    jump_steps: int = 30,
    engine: str = "compiled",
) -> AnalyticResult:
    """Render ``f = iso`` by finding the first root of f − τ along every pixel's ray.

    Parameters
    ----------
    expr : ga.Expr
        The implicit function f(x, y, z), evaluated with the protected semantics of
        :mod:`ga.evaluate`.
    camera : dsr.Camera
        View and image size.
    iso : float, default: 0.0
        τ; a point is above the surface where ``f > τ``.
    domain : ((xmin, xmax), (ymin, ymax), (zmin, zmax))
        The box searched, world units – the box a voxel method would sample.
    scene : dsr.Scene, optional
        Only its background colour is used (``scene.background``, RGB in [0, 1]); shading is a
        fixed two-sided headlight Phong – the image is for looking at, the accuracy study
        compares depth, normals and masks.
    outputs : iterable of {"rgba", "depth", "normals", "hit_mask"}, default: rgba, depth, normals
        ``"normals"`` and ``"rgba"`` cost one gradient evaluation per hit; without them no
        gradient is computed.  Depth and the hit mask are always returned (``dsr.render``'s
        names are accepted, so one ``outputs`` serves both renderers).
    branching, levels, tolerance, max_steps, jump_steps
        Search parameters, see :func:`first_roots` and the module notes (the guarantee).
    chunk_rays : int, default: 32768
        Rays searched together by the NumPy engine; bounds the memory of one sweep.
    engine : {"compiled", "rays", "numpy"}, default: "compiled"
        ``compiled``: the tiled search of :func:`dsr.analytic.first_roots` (module notes);
        ``rays``: its per-ray search; ``numpy``: :func:`first_roots` here, the slow reference
        twin of ``rays`` (``t`` bit for bit).  The gradient trees are evaluated by
        :func:`dsr.evaluate_tape` (bit-identical to ``ga.evaluate``), the image shaded by
        :func:`dsr.analytic.shade_headlight`; the guarantee of the module notes holds for all.

    Returns
    -------
    AnalyticResult
        rgba (H, W, 4) uint8, depth (H, W) float32, normals (H, W, 3) float32, hit_mask (H, W),
        counters, t (H, W), points (H, W, 3).
    """
    box = _domain_box(domain)
    outputs = {outputs} if isinstance(outputs, str) else set(outputs)
    unknown = outputs - {"rgba", "depth", "normals", "hit_mask"}
    if unknown:
        raise ValueError(f"unknown outputs {sorted(unknown)}; expected rgba, depth, normals, hit_mask")
    iso = float(iso)
    if not math.isfinite(iso):
        raise ValueError(f"iso must be finite, got {iso}")
    if engine not in ENGINES:
        raise ValueError(f"engine must be one of {ENGINES}, got {engine!r}")
    fn = _compiled(expr)
    origins, directions = camera.rays()
    h, w = origins.shape[:2]
    o = origins.reshape(-1, 3)
    d = directions.reshape(-1, 3)
    n = o.shape[0]
    tape = dsr.Tape(fn.instructions)
    search = dict(branching=branching, levels=levels, tolerance=tolerance, max_steps=max_steps,
                  jump_steps=jump_steps)
    totals = {"iterations": 0, "intervals_evaluated": 0, "points_evaluated": 0, "unresolved": 0,
              "poles_rejected": 0, "monotone_brackets": 0}
    if engine == "numpy":
        t0, t1 = clip_rays(o, d, box)
        t = np.full(n, np.nan)
        for start in range(0, n, chunk_rays):
            sl = slice(start, min(n, start + chunk_rays))
            t[sl], c = first_roots(fn, o[sl], d[sl], iso, t0=t0[sl], t1=t1[sl], **search)
            totals["iterations"] = max(totals["iterations"], c["iterations"])
            for key in ("intervals_evaluated", "points_evaluated", "unresolved", "poles_rejected"):
                totals[key] += c[key]
    else:
        t, totals = camera_roots(tape, camera, iso, domain=box, algorithm="tiles" if engine == "compiled" else "rays",
                                 **search)
        t = t.reshape(-1)
    hit = ~np.isnan(t)
    points = np.full((n, 3), np.nan)
    points[hit] = o[hit] + t[hit, None] * d[hit]
    depth = np.full(n, np.nan, dtype=np.float32)
    if hit.any():
        depth[hit] = camera.depth_of(points[hit]).astype(np.float32)
    normals = np.full((n, 3), np.nan, dtype=np.float32)
    symbolic = True
    n_normals = 0
    rgba = np.zeros((n, 4), dtype=np.uint8)
    background = np.asarray(getattr(scene, "background", (0.0, 0.0, 0.0)), dtype=float)[:3]
    rgba[:, :3] = np.clip(np.round(background * 255), 0, 255).astype(np.uint8)
    rgba[:, 3] = 255
    if hit.any() and ({"normals", "rgba"} & outputs):
        grad = analytic_gradient(fn.expr)
        symbolic = grad is not None
        unit = hit_normals(tape, points[hit], d[hit], gradient=grad, scale=float(np.max(box[:, 1] - box[:, 0])))
        n_normals = int(hit.sum())
        if "normals" in outputs:
            normals[hit] = unit.astype(np.float32)
        if "rgba" in outputs:
            rgba[hit, :3] = shade_headlight(unit, d[hit])
    counters = {
        "rays": int(n),
        "hits": int(hit.sum()),
        "cells_visited": 0,
        "transverse_cells": 0,
        "shadow_rays": 0,
        "normals_evaluated": n_normals,
        "normals_symbolic": int(symbolic),
        "samples_per_pixel": 1,
        **totals,
    }
    return AnalyticResult(
        rgba=rgba.reshape(h, w, 4),
        depth=depth.reshape(h, w),
        normals=normals.reshape(h, w, 3),
        hit_mask=hit.reshape(h, w),
        counters=counters,
        t=t.reshape(h, w),
        points=points.reshape(h, w, 3),
    )


def render_expr(
    expr,
    camera,
    iso: float = 0.0,
    *,
    method: str = "linear",
    domain=None,
    grid=60,
    scene=None,
    outputs=None,
    dtype=np.float32,
):
    """Render an expression by any method: voxelise + ``dsr.render`` (pole cells masked, see
    :mod:`ga.poles`; float32 overflow stored as ±float32 max), or :func:`render_analytic`.

    One entry point for everything that lets a user choose ``--method linear|exact|analytic``.

    Parameters
    ----------
    expr : ga.Expr
    camera : dsr.Camera
    iso : float, default: 0.0
    method : {"linear", "exact", "analytic"}, default: "linear"
        ``linear`` / ``exact``: the DSR modes on a ``grid`` voxelisation of ``domain``;
        ``analytic``: the first root on the tree itself (no grid).
    domain : ((xmin, xmax), (ymin, ymax), (zmin, zmax)), optional
        Default ``dsr.DEFAULT_DOMAIN``.
    grid : int or (nx, ny, nz), default: 60
        Voxel grid of the DSR methods (ignored by ``analytic``).
    scene : dsr.Scene, optional
    outputs : sequence of str, optional
        As :func:`dsr.render`.
    dtype : float32 or float64, default: float32
        Voxel type of the DSR methods.

    Returns
    -------
    dsr.RenderResult or AnalyticResult
    """
    if method not in METHODS:
        raise ValueError(f"method must be one of {METHODS}, got {method!r}")
    domain = dsr.DEFAULT_DOMAIN if domain is None else domain
    if method == "analytic":
        kwargs = {} if outputs is None else {"outputs": outputs}
        return render_analytic(expr, camera, iso, domain=domain, scene=scene, **kwargs)

    volume = voxelise_expr(expr, grid, domain, dtype)
    mask = volume_pole_mask(expr, volume, iso)  # None for a tree without denominators
    return dsr.render(volume, camera, scene, iso=iso, method=method, outputs=outputs, cell_mask=mask)
