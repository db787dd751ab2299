"""numba first-root search along rays (private; :func:`dsr.analytic.first_roots` is the public
wrapper and ``workbench.studies.analytic.first_roots`` the NumPy twin the tests hold it to).

The algorithm is the NumPy twin's, one ray at a time instead of one sweep over all rays: a
depth-first walk, front to back, of a segment tree with ``branching`` children per node and
``levels`` levels; children bounded by the interval interpreter (:mod:`dsr._interval_kernels`),
leaves bracketed by point values at their ends, a bracket tested for a pole or jump by
``jump_steps`` bisections, and refined by Illinois regula falsi.  Every ``t`` is computed with
the twin's formula (``t0 + width * (leaf_index * leaf_scale)``) and every point as
``o + t * d``, so both search exactly the same points and report the same hits.

Rays are independent: ``prange`` over blocks of rays, each block with its own stacks.  Before a
ray's search, a *tile* of rays (``tile`` consecutive rays of a block, neighbours in the image
row) is culled as a whole: the interval of f on the bounding box of all their clipped segments
excludes τ → none of them can cross (the coarse level of Keeter's tile subdivision).
"""

from __future__ import annotations

import math

import numpy as np

from ._interval_kernels import interval_box, point_value
from ._numba_config import njit, prange

# Counter slots of the (n, 5) per-ray counter array.
C_INTERVALS, C_POINTS, C_STEPS, C_UNRESOLVED, C_POLES = range(5)


@njit(inline=True)
def _g(codes, args, o, d, r, t, iso, stack):
    return point_value(codes, args, o[r, 0] + t * d[r, 0], o[r, 1] + t * d[r, 1], o[r, 2] + t * d[r, 2], stack) - iso


@njit()
def _is_jump(codes, args, o, d, r, iso, a, b, ga, gb, steps, stack):
    lo, hi, g_lo, g_hi = a, b, ga, gb
    side_a = ga > 0.0
    for _ in range(steps):
        m = 0.5 * (lo + hi)
        gm = _g(codes, args, o, d, r, m, iso, stack)
        if (gm > 0.0) == side_a:  # NaN counts as "<= τ", the search's own rule
            lo, g_lo = m, gm
        else:
            hi, g_hi = m, gm
    return abs(g_lo) >= 0.5 * abs(ga) and abs(g_hi) >= 0.5 * abs(gb)


@njit()
def _illinois(codes, args, o, d, r, iso, a, b, tol, stack, max_iter, count):
    ga = _g(codes, args, o, d, r, a, iso, stack)
    gb = _g(codes, args, o, d, r, b, iso, stack)
    count[C_POINTS] += 2
    side_a = ga > 0.0
    it = 0
    while abs(b - a) > tol and it < max_iter:
        it += 1
        den = gb - ga
        m = b - gb * (b - a) / den if den != 0.0 else math.nan
        lo, hi = min(a, b), max(a, b)
        if not math.isfinite(m) or m <= lo or m >= hi or it % 3 == 0:
            m = 0.5 * (a + b)
        fm = _g(codes, args, o, d, r, m, iso, stack)
        count[C_POINTS] += 1
        if (fm > 0.0) == side_a:
            a, ga = m, fm
            gb = gb * 0.5
        else:
            ga = ga * 0.5
            b, gb = m, fm
        if math.isnan(ga):
            ga = 0.0
        if math.isnan(gb):
            gb = 0.0
    den = gb - ga
    t = b - gb * (b - a) / den if den != 0.0 else math.nan
    if not math.isfinite(t) or t < min(a, b) or t > max(a, b):
        t = 0.5 * (a + b)
    return t


@njit()
def _tile_empty(codes, args, same, o, d, t0, t1, start, stop, iso, slo, shi, snan, spz, snz):
    """Whether f − τ has no sign change on the hull of the segments of rays ``start:stop``."""
    box = np.empty((3, 2))
    box[:, 0] = math.inf
    box[:, 1] = -math.inf
    anyray = False
    for r in range(start, stop):
        if not t1[r] - t0[r] > 0.0:
            continue
        anyray = True
        for ax in range(3):
            pa = o[r, ax] + t0[r] * d[r, ax]
            pb = o[r, ax] + t1[r] * d[r, ax]
            box[ax, 0] = min(box[ax, 0], min(pa, pb))
            box[ax, 1] = max(box[ax, 1], max(pa, pb))
    if not anyray:
        return True
    # Widen by a relative ulp margin: a ray's own points (o + t·d at t inside [t0, t1], rounded)
    # may lie an ulp outside the hull of its end points.
    for ax in range(3):
        span = box[ax, 1] - box[ax, 0]
        pad = 1e-9 * (abs(box[ax, 0]) + abs(box[ax, 1]) + span) + 1e-300
        box[ax, 0] -= pad
        box[ax, 1] += pad
    lo, hi, _, _, _ = interval_box(codes, args, same, box[0, 0], box[0, 1], box[1, 0], box[1, 1],
                                   box[2, 0], box[2, 1], slo, shi, snan, spz, snz)
    return hi <= iso or lo > iso or lo > hi


@njit(parallel=True)
def first_roots_kernel(codes, args, same, depth, o, d, iso, t0, t1, branching, levels, tolerance,
                       max_steps, jump_steps, tile, t_out, counts):
    """First crossing of ``f = iso`` on ``[t0[r], t1[r]]`` for every ray; NaN where none.

    ``counts`` (n, 5) receives per-ray intervals, points, search steps, unresolved (0/1) and
    poles rejected.
    """
    n = o.shape[0]
    B = branching
    leaf_scale = float(B) ** (-levels)
    nblocks = (n + tile - 1) // tile
    for blk in prange(nblocks):
        dd = max(depth, 1)
        slo = np.empty(dd)
        shi = np.empty(dd)
        snan = np.empty(dd, dtype=np.bool_)
        spz = np.empty(dd, dtype=np.bool_)
        snz = np.empty(dd, dtype=np.bool_)
        stack = np.empty(dd)
        mask = np.zeros(levels, dtype=np.int64)
        g = np.empty(B + 1)
        tt = np.empty(B + 1)
        start = blk * tile
        stop = min(n, start + tile)
        for r in range(start, stop):
            t_out[r] = math.nan
        if _tile_empty(codes, args, same, o, d, t0, t1, start, stop, iso, slo, shi, snan, spz, snz):
            counts[start, C_INTERVALS] += 1
            continue
        counts[start, C_INTERVALS] += 1
        for r in range(start, stop):
            width = t1[r] - t0[r]
            if not width > 0.0:
                continue
            count = counts[r]
            level = 0
            index = 0
            for lv in range(levels):
                mask[lv] = 0
            steps = 0
            found = False
            a_hit = 0.0
            b_hit = 0.0
            while True:
                if steps >= max_steps:
                    count[C_UNRESOLVED] = 1
                    break
                steps += 1
                if level < levels - 1:
                    span = B ** (levels - level - 1)
                    bits = 0
                    for j in range(B):
                        first = (index * B) * span + j * span
                        ta = t0[r] + width * (float(first) * leaf_scale)
                        tb = t0[r] + width * (float(first + span) * leaf_scale)
                        xa, xb = o[r, 0] + ta * d[r, 0], o[r, 0] + tb * d[r, 0]
                        ya, yb = o[r, 1] + ta * d[r, 1], o[r, 1] + tb * d[r, 1]
                        za, zb = o[r, 2] + ta * d[r, 2], o[r, 2] + tb * d[r, 2]
                        lo, hi, _, _, _ = interval_box(codes, args, same, min(xa, xb), max(xa, xb),
                                                       min(ya, yb), max(ya, yb), min(za, zb), max(za, zb),
                                                       slo, shi, snan, spz, snz)
                        if not (hi <= iso or lo > iso or lo > hi):
                            bits |= 1 << j
                    count[C_INTERVALS] += B
                    mask[level] = bits
                else:
                    for j in range(B + 1):
                        tt[j] = t0[r] + width * (float(index * B + j) * leaf_scale)
                        g[j] = _g(codes, args, o, d, r, tt[j], iso, stack)
                    count[C_POINTS] += B + 1
                    for j in range(B):
                        ga, gb = g[j], g[j + 1]
                        if math.isnan(ga) or math.isnan(gb) or (ga > 0.0) == (gb > 0.0):
                            continue
                        # The twin tests every sign change of the leaf parent for a jump; so do we
                        # (same counters), keeping the first that is a crossing.
                        if jump_steps > 0:
                            jump = _is_jump(codes, args, o, d, r, iso, tt[j], tt[j + 1], ga, gb, jump_steps, stack)
                            count[C_POINTS] += jump_steps
                            if jump:
                                count[C_POLES] += 1
                                continue
                        if not found:
                            found = True
                            a_hit, b_hit = tt[j], tt[j + 1]
                    mask[levels - 1] = 0
                    if found:
                        break
                # Next node: climb while the level has no child left, then descend.
                finished = False
                while mask[level] == 0:
                    if level == 0:
                        finished = True
                        break
                    level -= 1
                    index //= B
                if finished:
                    break
                m = mask[level]
                child = 0
                while not (m >> child) & 1:
                    child += 1
                mask[level] = m & ~(1 << child)
                index = index * B + child
                level += 1
            count[C_STEPS] = steps
            if found:
                t_out[r] = _illinois(codes, args, o, d, r, iso, a_hit, b_hit, tolerance * width, stack, 200, count)
