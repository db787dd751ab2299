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

from ._batch_kernels import interval_batch, point_batch, slope_batch
from ._interval_kernels import interval_box, point_value, slope_box
from ._numba_config import njit, prange

# Counter slots of the (n, 5) per-ray counter array (the tiled kernel's (n, 6) adds the sixth).
C_INTERVALS, C_POINTS, C_STEPS, C_UNRESOLVED, C_POLES, C_MONOTONE = range(6)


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


# -- the tiled search (image tiles × depth slabs, then per-ray search with a slope test) ----------

#: Occupied depth ranges a tile may hand to its rays; beyond it the rest of the tile's range is
#: handed over as one (sound: only slower).
MAX_REGIONS = 256
#: Depth of the tile pass's binary subdivision of a range a group kept (per level).  It bounds
#: the pass's work where the split rule cannot: a group whose rays that meet the box have no
#: lateral spread (one ray, or a few identical ones) has ``lateral ~ 0``, so every undecided slab
#: would be halved to this depth – at 24, up to 2**24 interval evaluations per range (a
#: 492-node tree of ``workbench stress``, seed 0, tree 620: minutes at 16²; 20 s at 12).  The
#: library's slabs stop at depth <= 10 (500², groups of 2×2 pixels), so 12 changes none of them;
#: deeper ranges go to the per-ray search whole (sound, as for MAX_REGIONS).
MAX_SLAB_DEPTH = 12
#: A kept slab not proved monotone is halved until it is this many times shorter than wide.
FINE_SLABS = 2.0
#: The tile pass's two bounds on its own work (``first_roots(slab_floor=..., slab_budget=...)``
#: defaults; ``docs/accuracy.md``, "the defect").  A group's ``lateral`` is floored at
#: ``SLAB_FLOOR`` times the length of the group's whole depth range, so no slab is split below
#: that length however many ranges it was handed (MAX_SLAB_DEPTH counts from each range);
#: and a group may evaluate ``SLAB_BUDGET`` boxes (intervals and slopes) a level – one more and
#: its ranges are its parent's, clipped, handed to the next level (or the rays) as they are.
#: Sound either way, only slower: a parent's ranges hold every crossing of its rays.
SLAB_FLOOR = 2.0**-12
SLAB_BUDGET = 4096
#: Parallel workers of the tiled search (each takes every WORKERS-th tile).
WORKERS = 32


@njit(inline=True)
def _pad(lo, hi):
    # A ray's computed point o + t·d (rounded) may lie an ulp outside the exact box.
    pad = 1e-9 * (abs(lo) + abs(hi) + (hi - lo)) + 1e-300
    return lo - pad, hi + pad


@njit(inline=True)
def _span(olo, ohi, dlo, dhi, ta, tb):
    """Exact-arithmetic hull of o + t·d over o in [olo, ohi], d in [dlo, dhi], t in [ta, tb]."""
    lo = olo + min(min(ta * dlo, ta * dhi), min(tb * dlo, tb * dhi))
    hi = ohi + max(max(ta * dlo, ta * dhi), max(tb * dlo, tb * dhi))
    return _pad(lo, hi)


@njit()
def _pass_through(tmin, tmax, in_a, in_b, in_m, in_sb, in_sa, nin, reg_a, reg_b, reg_m, reg_sb, reg_sa):
    """A group's ranges when its tile pass ran out of budget: its parent's, clipped to the group's
    ``[tmin, tmax]``, monotone senses and sides as they were (the parent's ranges hold every
    crossing of the parent's rays, so of the group's).  Returns their number."""
    nreg = 0
    for q in range(nin):
        ra = max(in_a[q], tmin)
        rb = min(in_b[q], tmax)
        if not rb >= ra:
            continue
        reg_a[nreg], reg_b[nreg], reg_m[nreg], reg_sb[nreg], reg_sa[nreg] = ra, rb, in_m[q], in_sb[q], in_sa[q]
        nreg += 1
    return nreg


@njit()
def _group_regions(codes, args, icodes, iargs, same, o, d, t0, t1, start, stop, iso, fine, merge, floor, budget,
                   slo, shi, snan, spz, snz, vlo, vhi, dlo_s, dhi_s, in_a, in_b, in_m, in_sb, in_sa, nin,
                   reg_a, reg_b, reg_m, reg_sb, reg_sa, count, hull, sa, sb, sdepth):
    """One level of the tile pass: the depth ranges of rays ``start:stop`` that may hold a crossing,
    front to back, from the ranges ``in_*[:nin]`` their enclosing group kept.

    Each kept range not proved monotone is halved front to back; a slab is dropped when f's
    interval on the box holding every ray's segment over it (:func:`_span`) is on one side of
    τ, and kept whole once it is no longer than the box is wide – or, when the slope test
    (:func:`slope_box`, over every direction of the group's rays) does not prove f strictly
    monotone on it, ``fine`` times shorter.  Two dropped slabs on opposite sides with nothing
    kept between them can only meet in a layer where f is NaN; the second is kept anyway, so
    that every sign change between leaf ends stays inside a kept range – across levels too:
    ``*_sb``/``*_sa`` carry the side (−1 below, +1 above, 0 none) of the dropped slabs just
    before and after a range.  Monotone ranges (``*_m`` ±1: the sense) pass down as they are
    (clipped); neighbours merge when both are monotone in the same sense, or (with ``merge``,
    the last level) when neither is.
    The pass bounds its own work: ``lateral`` (box width less the segment's length) is taken at
    least ``floor`` times the group's depth range (its rays' ``t`` hull times ``max|d|``), and
    once ``budget`` boxes (intervals and slopes) are evaluated the group's ranges are its
    parent's, clipped (:func:`_pass_through`) – whether that happens depends on the set of
    slabs, not the order they are evaluated in, so :func:`_batched_regions` decides alike.
    Returns the number of ranges written to ``reg_*``; ``count`` gets the intervals.  ``hull``
    (4, 3), ``sa``, ``sb``, ``sdepth`` (MAX_SLAB_DEPTH + 2,) are scratch (allocated once per
    worker: this runs some 80,000 times a 500² image).
    """
    olo = hull[0]
    ohi = hull[1]
    dlo = hull[2]
    dhi = hull[3]
    olo[:] = math.inf
    ohi[:] = -math.inf
    dlo[:] = math.inf
    dhi[:] = -math.inf
    tmin, tmax = math.inf, -math.inf
    for r in range(start, stop):
        if not t1[r] - t0[r] > 0.0:
            continue
        tmin = min(tmin, t0[r])
        tmax = max(tmax, t1[r])
        for ax in range(3):
            olo[ax] = min(olo[ax], o[r, ax])
            ohi[ax] = max(ohi[ax], o[r, ax])
            dlo[ax] = min(dlo[ax], d[r, ax])
            dhi[ax] = max(dhi[ax], d[r, ax])
    if not tmax > tmin:
        return 0
    # t of a leaf end is rounded too: widen the range by a relative margin.
    tpad = 1e-9 * (abs(tmin) + abs(tmax))
    tmin, tmax = max(0.0, tmin - tpad), tmax + tpad
    dmax = 0.0
    for ax in range(3):
        dmax = max(dmax, max(abs(dlo[ax]), abs(dhi[ax])))
    lat_floor = floor * ((tmax - tmin) * dmax)
    used = 0
    nreg = 0
    for q in range(nin):
        ra = max(in_a[q], tmin)
        rb = min(in_b[q], tmax)
        if not rb >= ra:
            continue
        if nreg >= MAX_REGIONS - 1:
            # Out of room: the rest of the range is handed over whole (sound, only slower).
            reg_a[nreg] = ra
            reg_b[nreg] = tmax
            reg_m[nreg] = 0
            reg_sb[nreg] = 0
            reg_sa[nreg] = 0
            nreg += 1
            break
        if in_m[q] != 0:
            if nreg > 0 and reg_b[nreg - 1] >= ra and reg_m[nreg - 1] == in_m[q]:
                reg_b[nreg - 1] = max(reg_b[nreg - 1], rb)
                reg_sa[nreg - 1] = in_sa[q]
            else:
                reg_a[nreg], reg_b[nreg], reg_m[nreg] = ra, rb, in_m[q]
                reg_sb[nreg], reg_sa[nreg] = in_sb[q], in_sa[q]
                nreg += 1
            continue
        last_side = in_sb[q]
        open_after = False  # the last range written is still waiting for its after-side
        culled_a, culled_b = ra, ra
        sa[0], sb[0], sdepth[0] = ra, rb, 0
        top = 0
        while top >= 0:
            ta, tb, depth = sa[top], sb[top], sdepth[top]
            top -= 1
            if used >= budget:
                return _pass_through(tmin, tmax, in_a, in_b, in_m, in_sb, in_sa, nin, reg_a, reg_b, reg_m, reg_sb, reg_sa)
            used += 1
            xlo, xhi = _span(olo[0], ohi[0], dlo[0], dhi[0], ta, tb)
            ylo, yhi = _span(olo[1], ohi[1], dlo[1], dhi[1], ta, tb)
            zlo, zhi = _span(olo[2], ohi[2], dlo[2], dhi[2], ta, tb)
            lo, hi, _, _, _ = interval_box(icodes, iargs, same, xlo, xhi, ylo, yhi, zlo, zhi, slo, shi, snan, spz, snz)
            count[C_INTERVALS] += 1
            empty = lo > hi
            side = 0 if empty else (-1 if hi <= iso else (1 if lo > iso else 0))
            if empty or (side != 0 and side != -last_side):
                if side != 0:
                    if open_after:
                        reg_sa[nreg - 1] = side
                        open_after = False
                    last_side = side
                    culled_a, culled_b = ta, tb
                continue
            width = max(xhi - xlo, max(yhi - ylo, zhi - zlo))
            seg = (tb - ta) * dmax
            lateral = max(width - seg, lat_floor)
            split = side == 0 and depth < MAX_SLAB_DEPTH and seg > lateral
            monotone = 0
            if side == 0 and not split:
                if used >= budget:
                    return _pass_through(tmin, tmax, in_a, in_b, in_m, in_sb, in_sa, nin, reg_a, reg_b, reg_m, reg_sb,
                                         reg_sa)
                used += 1
                ok, glo, ghi = slope_box(codes, args, xlo, xhi, ylo, yhi, zlo, zhi, dlo[0], dhi[0], dlo[1], dhi[1],
                                         dlo[2], dhi[2], vlo, vhi, dlo_s, dhi_s)
                count[C_INTERVALS] += 1
                monotone = (1 if glo > 0.0 else (-1 if ghi < 0.0 else 0)) if ok else 0
                # Not proved monotone: split further (these intervals serve every ray of the
                # group, the per-ray search's serve one).
                split = monotone == 0 and depth < MAX_SLAB_DEPTH and seg * fine > lateral
            if split:
                mid = 0.5 * (ta + tb)
                top += 1
                sa[top], sb[top], sdepth[top] = mid, tb, depth + 1
                top += 1
                sa[top], sb[top], sdepth[top] = ta, mid, depth + 1
                continue
            if nreg >= MAX_REGIONS - 1:
                reg_a[nreg], reg_b[nreg], reg_m[nreg], reg_sb[nreg], reg_sa[nreg] = ta, tmax, 0, 0, 0
                return nreg + 1
            if nreg > 0 and reg_b[nreg - 1] >= ta and monotone == reg_m[nreg - 1] and (merge or monotone != 0):
                reg_b[nreg - 1] = max(reg_b[nreg - 1], tb)
            else:
                reg_a[nreg], reg_b[nreg], reg_m[nreg] = ta, tb, monotone
                reg_sb[nreg], reg_sa[nreg] = last_side, 0
                nreg += 1
            open_after = True
            last_side = 0
        if open_after:
            reg_sa[nreg - 1] = in_sa[q]
        elif last_side != 0 and last_side == -in_sa[q]:
            # The range ends in a dropped slab whose side is opposite to the slab dropped after it.
            if nreg > 0 and reg_b[nreg - 1] >= culled_a and reg_m[nreg - 1] == 0:
                reg_b[nreg - 1] = max(reg_b[nreg - 1], culled_b)
                reg_sa[nreg - 1] = in_sa[q]
            else:
                reg_a[nreg], reg_b[nreg], reg_m[nreg] = culled_a, culled_b, 0
                reg_sb[nreg], reg_sa[nreg] = 0, in_sa[q]
                nreg += 1
    return nreg


# -- the tile pass over batches of slabs (instruction-major interval evaluation) ------------------

#: Slabs evaluated per call of the batched interval interpreter (its cost per box falls from ~150 ns
#: at 4 to ~45 at 16 and ~32 at 64 for these programs: ``docs/accuracy.md``).
BATCH = 128
#: Slabs waiting for evaluation / settled, over all groups of one level of one tile; beyond either
#: the level falls back to :func:`_group_regions` group by group (the same ranges, only slower).
WORK_CAP = 4096
DONE_CAP = 8192
#: Settled slab kinds: dropped below / above τ, NaN on the whole box, kept (sense in ``dmono``).
K_BELOW, K_ABOVE, K_EMPTY, K_KEPT = -1, 1, 2, 0


@njit()
def _batched_regions(codes, args, icodes, iargs, same, signs, o, d, t0, t1, gstart, gstop, gparent, ngroups, iso, fine, merge,
                     floor, budget, la, lb, lm, lsb, lsa, ln, src, dst, counts,
                     hulls, tr, work, wint, bw, bwi, done, dint, bx, bsl, bsh, bpz, bnz, bkind, bslot, bseg,
                     sbx, sdx, svlo, svhi, sdlo, sdhi, sok):
    """:func:`_group_regions` for ``ngroups`` groups at once – group ``k``: rays
    ``gstart[k]:gstop[k]``, refining its parent's ranges ``l*[src, gparent[k], :ln[src, gparent[k]]]`` –
    with the interval bounds of the slabs of all of them evaluated in batches of up to
    :data:`BATCH` (:func:`dsr._batch_kernels.interval_batch`).

    The slabs are subdivided breadth-first, not depth-first: whether a slab is dropped, kept or
    split depends on its own box only (a slab on one side of τ is never split; the depth-first
    pass's side rule – a dropped slab opposite to the dropped slab before it is kept – turns a
    dropped slab into a kept one and needs the order, so it is applied afterwards), so the settled
    slabs are the same, and :func:`_write_regions` writes the ranges front to back by
    :func:`_group_regions`'s rules: the same ranges (bounds of integer powers aside, which differ in
    the last ulps: ``dsr._batch_kernels``).  Writes ``l*[dst, k]`` and ``ln[dst, k]`` (the level's
    scratch indexed in place: a view per argument costs two atomic reference counts a call);
    ``counts[gstart[k]]`` gets the intervals.  Returns False (nothing written) when the scratch
    would overflow.  ``hulls`` (ngroups, 4, 3), ``tr`` (ngroups, 6) and the rest are scratch.

    ``floor`` as :func:`_group_regions`' (a property of each slab: the same slabs).  ``budget``:
    a group that needs more than ``budget`` boxes is not written: ``tr[k, 5]`` is set and the
    caller runs :func:`_group_regions` on it.  (Whether a group needs more depends only on its set
    of slabs; but the depth-first pass stops evaluating once its ranges overflow MAX_REGIONS,
    which a breadth-first pass cannot foresee – so the group-by-group pass decides: the same
    ranges, the intervals of both counted.)
    """
    nwork = 0
    for k in range(ngroups):
        ln[dst, k] = 0
        h = hulls[k]
        for ax in range(3):
            h[0, ax], h[1, ax], h[2, ax], h[3, ax] = math.inf, -math.inf, math.inf, -math.inf
        tmin, tmax = math.inf, -math.inf
        for r in range(gstart[k], gstop[k]):
            if not t1[r] - t0[r] > 0.0:
                continue
            tmin = min(tmin, t0[r])
            tmax = max(tmax, t1[r])
            for ax in range(3):
                h[0, ax] = min(h[0, ax], o[r, ax])
                h[1, ax] = max(h[1, ax], o[r, ax])
                h[2, ax] = min(h[2, ax], d[r, ax])
                h[3, ax] = max(h[3, ax], d[r, ax])
        tr[k, 3], tr[k, 4], tr[k, 5] = 0.0, 0.0, 0.0
        if not tmax > tmin:
            tr[k, 0], tr[k, 1], tr[k, 2] = 1.0, 0.0, 0.0  # no ray: no range
            continue
        tpad = 1e-9 * (abs(tmin) + abs(tmax))
        tmin, tmax = max(0.0, tmin - tpad), tmax + tpad
        dmax = 0.0
        for ax in range(3):
            dmax = max(dmax, max(abs(h[2, ax]), abs(h[3, ax])))
        tr[k, 0], tr[k, 1], tr[k, 2] = tmin, tmax, dmax
        tr[k, 3] = floor * ((tmax - tmin) * dmax)  # _group_regions' lat_floor, the same expression
        par = gparent[k]
        for q in range(ln[src, par]):
            ra = max(la[src, par, q], tmin)
            rb = min(lb[src, par, q], tmax)
            if not rb >= ra or lm[src, par, q] != 0:
                continue
            if nwork >= WORK_CAP:
                return False
            work[nwork, 0], work[nwork, 1] = ra, rb
            wint[nwork, 0], wint[nwork, 1], wint[nwork, 2], wint[nwork, 3] = k, q, 0, 0
            nwork += 1
    ndone = 0
    while nwork > 0:
        mw = min(BATCH, nwork)
        nwork -= mw
        m = 0
        for i in range(mw):
            w = nwork + i
            k = wint[w, 0]
            if tr[k, 5] != 0.0:
                continue  # over budget: the group-by-group pass decides
            if tr[k, 4] >= budget:
                tr[k, 5] = 1.0
                continue
            tr[k, 4] += 1.0
            bw[m, 0], bw[m, 1] = work[w, 0], work[w, 1]
            bwi[m, 0], bwi[m, 1], bwi[m, 2], bwi[m, 3] = k, wint[w, 1], wint[w, 2], wint[w, 3]
            ta, tb = bw[m, 0], bw[m, 1]
            # Indexed in place, not through a view hulls[k]: a view per slab costs a reference
            # count up and down (atomic; the profile's largest item, docs/accuracy.md).
            bx[0, m], bx[1, m] = _span(hulls[k, 0, 0], hulls[k, 1, 0], hulls[k, 2, 0], hulls[k, 3, 0], ta, tb)
            bx[2, m], bx[3, m] = _span(hulls[k, 0, 1], hulls[k, 1, 1], hulls[k, 2, 1], hulls[k, 3, 1], ta, tb)
            bx[4, m], bx[5, m] = _span(hulls[k, 0, 2], hulls[k, 1, 2], hulls[k, 2, 2], hulls[k, 3, 2], ta, tb)
            m += 1
        if m == 0:
            continue
        interval_batch(icodes, iargs, same, signs, m, bx, bsl, bsh, bpz, bnz)
        # First the sides and the geometric splits; the slabs kept whole so far get the slope
        # test, all in one batch (slope_batch), before the second loop settles or splits them.
        ns = 0
        for i in range(m):
            k, depth = bwi[i, 0], bwi[i, 2]
            ta, tb = bw[i, 0], bw[i, 1]
            lo, hi = bsl[0, i], bsh[0, i]
            counts[gstart[k], C_INTERVALS] += 1
            empty = lo > hi
            side = 0 if empty else (-1 if hi <= iso else (1 if lo > iso else 0))
            bkind[i] = K_EMPTY if empty else side
            bslot[i] = -1
            if bkind[i] == K_KEPT:
                width = max(bx[1, i] - bx[0, i], max(bx[3, i] - bx[2, i], bx[5, i] - bx[4, i]))
                seg = (tb - ta) * tr[k, 2]
                lateral = max(width - seg, tr[k, 3])
                bseg[i, 0], bseg[i, 1] = seg, lateral
                if not (depth < MAX_SLAB_DEPTH and seg > lateral) and tr[k, 5] == 0.0:
                    if tr[k, 4] >= budget:
                        tr[k, 5] = 1.0
                        continue
                    tr[k, 4] += 1.0
                    counts[gstart[k], C_INTERVALS] += 1
                    for c in range(6):
                        sbx[c, ns] = bx[c, i]
                        sdx[c, ns] = hulls[k, 2 + c % 2, c // 2]
                    bslot[i] = ns
                    ns += 1
        if ns > 0:
            slope_batch(codes, args, ns, sbx, sdx, svlo, svhi, sdlo, sdhi, sok)
        for i in range(m):
            k, q, depth = bwi[i, 0], bwi[i, 1], bwi[i, 2]
            if tr[k, 5] != 0.0:
                continue
            ta, tb = bw[i, 0], bw[i, 1]
            kind = bkind[i]
            monotone = 0
            split = False
            if kind == K_KEPT:
                seg, lateral = bseg[i, 0], bseg[i, 1]
                split = depth < MAX_SLAB_DEPTH and seg > lateral
                j = bslot[i]
                if j >= 0:
                    glo, ghi = sdlo[0, j], sdhi[0, j]
                    monotone = (1 if glo > 0.0 else (-1 if ghi < 0.0 else 0)) if sok[j] else 0
                    split = monotone == 0 and depth < MAX_SLAB_DEPTH and seg * fine > lateral
            if split:
                if nwork + 2 > WORK_CAP:
                    return False
                mid = 0.5 * (ta + tb)
                work[nwork, 0], work[nwork, 1] = ta, mid
                # The path in the range's binary subdivision: front child 2p, back child 2p + 1.
                wint[nwork, 0], wint[nwork, 1], wint[nwork, 2], wint[nwork, 3] = k, q, depth + 1, 2 * bwi[i, 3]
                work[nwork + 1, 0], work[nwork + 1, 1] = mid, tb
                wint[nwork + 1, 0], wint[nwork + 1, 1], wint[nwork + 1, 2], wint[nwork + 1, 3] = (k, q, depth + 1,
                                                                                  2 * bwi[i, 3] + 1)
                nwork += 2
                continue
            if ndone >= DONE_CAP:
                return False
            done[ndone, 0], done[ndone, 1] = ta, tb
            dint[ndone, 0], dint[ndone, 1], dint[ndone, 2], dint[ndone, 3] = k, q, kind, monotone
            dint[ndone, 5] = settled_key(k, q, bwi[i, 3], depth)
            ndone += 1
    _write_regions(ngroups, gparent, la, lb, lm, lsb, lsa, ln, src, dst, tr, done, dint, ndone, merge)
    return True


@njit(inline=True)
def settled_key(k, q, path, depth):
    """The sort key of a settled slab: group ``k``, parent range ``q``, then its place front to back
    in the range's binary subdivision – ``path`` (its halvings from the range, front 0 / back 1,
    as bits) at ``depth`` (their number, ``<= MAX_SLAB_DEPTH``) – as one integer.

    Two settled slabs of one range are never nested (a settled slab is not split), so their
    dyadic places differ, and the front one has the smaller ``ta`` or – a zero-width slab
    ``[ta, ta]`` left by halving between neighbouring floats – the same ``ta`` and a ``tb`` no
    later: the key orders them as ``(ta, tb)`` does, where ``(ta, tb)`` orders them at all (two
    slabs with equal ``ta`` and ``tb`` are the same box: the same kind and sense).
    """
    return ((k * (MAX_REGIONS + 1) + q) << (MAX_SLAB_DEPTH + 1)) | (path << (MAX_SLAB_DEPTH - depth))


@njit()
def sort_settled(dint, ndone):
    """The order of the settled slabs ``0:ndone`` by their keys ``dint[:, 5]`` (:func:`settled_key`:
    group, parent range, then front to back) → ``dint[:ndone, 4]`` (the slabs' numbers).

    In place, no allocation (this runs three times a tile): insertion sort for the usual few dozen
    slabs, a bottom-up merge sort beyond (``dint[:, 6]`` its buffer).  NumPy's three stable
    argsorts on ``(ta, tb)`` and the group and their copies were 3–6 % of a render, a heapsort
    on those comparisons 8 % (heart, docs/accuracy.md).
    """
    for j in range(ndone):
        dint[j, 4] = j
    if ndone <= 48:
        for j in range(1, ndone):
            v = dint[j, 4]
            kv = dint[v, 5]
            i = j - 1
            while i >= 0 and dint[dint[i, 4], 5] > kv:
                dint[i + 1, 4] = dint[i, 4]
                i -= 1
            dint[i + 1, 4] = v
        return
    src, dst = 4, 6
    width = 1
    while width < ndone:
        for lo in range(0, ndone, 2 * width):
            mid = min(lo + width, ndone)
            hi = min(lo + 2 * width, ndone)
            i, j, w = lo, mid, lo
            while i < mid and j < hi:
                if dint[dint[j, src], 5] < dint[dint[i, src], 5]:
                    dint[w, dst] = dint[j, src]
                    j += 1
                else:
                    dint[w, dst] = dint[i, src]
                    i += 1
                w += 1
            while i < mid:
                dint[w, dst] = dint[i, src]
                i += 1
                w += 1
            while j < hi:
                dint[w, dst] = dint[j, src]
                j += 1
                w += 1
        src, dst = dst, src
        width *= 2
    if src != 4:
        for j in range(ndone):
            dint[j, 4] = dint[j, 6]


@njit()
def _write_regions(ngroups, gparent, la, lb, lm, lsb, lsa, ln, src, dst, tr, done, dint, ndone, merge):
    """The ranges of :func:`_batched_regions`' groups from their settled slabs ``done[:ndone]``
    (``ta, tb``; ``dint``: group, parent range, kind, monotone sense, and the key of
    :func:`settled_key` in column 5), front to back by :func:`_group_regions`'s rules (which this repeats, statement for statement, on the slabs in
    the order its depth-first walk settles them): the parents' ranges ``l*[src]``, the groups'
    ``l*[dst]`` (``src != dst``)."""
    sort_settled(dint, ndone)
    order = dint[:, 4]
    j = 0
    for k in range(ngroups):
        tmin, tmax = tr[k, 0], tr[k, 1]
        if not tmax > tmin:
            ln[dst, k] = 0
            continue
        if tr[k, 5] != 0.0:
            continue  # over budget: left to the caller (its slabs here are skipped with the next group's)
        par = gparent[k]
        # out_*[k, i] in place, not through views out_*[k]: five views a group cost ten atomic
        # reference counts (docs/accuracy.md, the profiles).
        nreg = 0
        stop = False
        for q in range(ln[src, par]):
            ra = max(la[src, par, q], tmin)
            rb = min(lb[src, par, q], tmax)
            if not rb >= ra:
                continue
            if nreg >= MAX_REGIONS - 1:
                la[dst, k, nreg], lb[dst, k, nreg], lm[dst, k, nreg], lsb[dst, k, nreg], lsa[dst, k, nreg] = ra, tmax, 0, 0, 0
                nreg += 1
                break
            if lm[src, par, q] != 0:
                if nreg > 0 and lb[dst, k, nreg - 1] >= ra and lm[dst, k, nreg - 1] == lm[src, par, q]:
                    lb[dst, k, nreg - 1] = max(lb[dst, k, nreg - 1], rb)
                    lsa[dst, k, nreg - 1] = lsa[src, par, q]
                else:
                    la[dst, k, nreg], lb[dst, k, nreg], lm[dst, k, nreg] = ra, rb, lm[src, par, q]
                    lsb[dst, k, nreg], lsa[dst, k, nreg] = lsb[src, par, q], lsa[src, par, q]
                    nreg += 1
                continue
            want = k * (MAX_REGIONS + 1) + q
            while j < ndone and dint[order[j], 0] * (MAX_REGIONS + 1) + dint[order[j], 1] < want:
                j += 1
            last_side = lsb[src, par, q]
            open_after = False
            culled_a, culled_b = ra, ra
            while j < ndone and dint[order[j], 0] * (MAX_REGIONS + 1) + dint[order[j], 1] == want:
                s = order[j]
                j += 1
                ta, tb, kind, monotone = done[s, 0], done[s, 1], dint[s, 2], dint[s, 3]
                empty = kind == K_EMPTY
                side = kind if (kind == K_BELOW or kind == K_ABOVE) else 0
                if empty or (side != 0 and side != -last_side):
                    if side != 0:
                        if open_after:
                            lsa[dst, k, nreg - 1] = side
                            open_after = False
                        last_side = side
                        culled_a, culled_b = ta, tb
                    continue
                if nreg >= MAX_REGIONS - 1:
                    la[dst, k, nreg], lb[dst, k, nreg], lm[dst, k, nreg], lsb[dst, k, nreg], lsa[dst, k, nreg] = ta, tmax, 0, 0, 0
                    nreg += 1
                    stop = True
                    break
                if nreg > 0 and lb[dst, k, nreg - 1] >= ta and monotone == lm[dst, k, nreg - 1] and (merge or monotone != 0):
                    lb[dst, k, nreg - 1] = max(lb[dst, k, nreg - 1], tb)
                else:
                    la[dst, k, nreg], lb[dst, k, nreg], lm[dst, k, nreg] = ta, tb, monotone
                    lsb[dst, k, nreg], lsa[dst, k, nreg] = last_side, 0
                    nreg += 1
                open_after = True
                last_side = 0
            if stop:
                break
            if open_after:
                lsa[dst, k, nreg - 1] = lsa[src, par, q]
            elif last_side != 0 and last_side == -lsa[src, par, q]:
                if nreg > 0 and lb[dst, k, nreg - 1] >= culled_a and lm[dst, k, nreg - 1] == 0:
                    lb[dst, k, nreg - 1] = max(lb[dst, k, nreg - 1], culled_b)
                    lsa[dst, k, nreg - 1] = lsa[src, par, q]
                else:
                    la[dst, k, nreg], lb[dst, k, nreg], lm[dst, k, nreg] = culled_a, culled_b, 0
                    lsb[dst, k, nreg], lsa[dst, k, nreg] = 0, lsa[src, par, q]
                    nreg += 1
        ln[dst, k] = nreg


@njit()
def _refine(codes, args, o, d, r, iso, a, b, ga, gb, tol, stack, count):
    """The crossing in a bracket ``[a, b]`` (``ga``, ``gb`` on opposite sides of τ), to ``tol``.

    Dekker's safeguarded secant with Brent's guard: the secant step through the two latest
    iterates where it falls between the best end and the bracket's midpoint, else bisection; a
    step shorter than ``tol / 2`` is lengthened to ``tol / 2`` towards the other end, so that once
    the estimate is that close the next point lands across the crossing and closes the bracket
    (regula falsi only closes it from one side); bisection is forced
    when three steps have not halved the bracket, so a bracket of width ``w`` takes at most
    about ``4 log2(w / tol)`` points whatever f does inside.  The bracket always has its ends on
    opposite sides ("above" is ``g > 0``, NaN below – the search's rule); the result is its later
    end, within ``tol`` after a sign change of the computed f − τ, as regula falsi's is within
    ``tol`` of one.
    """
    # Closed to a sixteenth of the tolerance: the secant's last steps are far more accurate than
    # the bracket, so this costs few points, and the later end (returned) is then about as close
    # to the crossing as regula falsi's estimate (a thin shell's radius to 1e-9, say).
    tol = tol / 16.0
    if not (abs(gb) <= abs(ga)):  # b is the best estimate: the smaller |g| (NaN never best)
        a, b, ga, gb = b, a, gb, ga
    c, gc = a, ga
    width = abs(b - a)
    checkpoint = width
    since = 0
    bisect = False
    for _ in range(200):
        if not abs(b - a) > tol:
            break
        m = 0.5 * (a + b)
        s = m
        if not bisect:
            den = gb - gc
            if den != 0.0 and math.isfinite(den):
                s = b - gb * (b - c) / den
            if not (math.isfinite(s) and min(b, m) <= s <= max(b, m)):
                s = m
            if abs(s - b) < 0.5 * tol:
                s = b + math.copysign(0.5 * tol, a - b)
        bisect = False
        gs = _g(codes, args, o, d, r, s, iso, stack)
        count[C_POINTS] += 1
        if gs == 0.0:
            return s
        c, gc = b, gb
        if (gs > 0.0) == (gb > 0.0):
            b, gb = s, gs  # a stays the contrapoint
        else:
            a, ga = b, gb  # the old best becomes the contrapoint
            b, gb = s, gs
        if math.isnan(gb):
            gb = -math.inf  # NaN is "below" (the search's rule); never the best estimate
            bisect = True
        if not (abs(gb) <= abs(ga)):
            a, b, ga, gb = b, a, gb, ga
            c, gc = a, ga
        since += 1
        w = abs(b - a)
        if w <= 0.5 * checkpoint:
            checkpoint, since = w, 0
        elif since >= 3:
            bisect = True
            checkpoint, since = w, 0
    # The later end: the crossing lies at most tol before it, and nothing but that crossing
    # between it and a point tol earlier (the search is front to back) – not the end with the
    # smaller |g|, which beside a pole may sit just before a second sign change.
    return max(a, b)


@njit()
def _refine_batch(codes, args, o, d, iso, nb, rf, ri, t_out, counts, px, py, pz, pstack, slot):
    """:func:`_refine` for ``nb`` brackets at once, in lockstep: each round every unfinished
    bracket proposes its next point by :func:`_refine`'s rules and all the points are evaluated
    in one batch (:func:`dsr._batch_kernels.point_batch`, bit-identical to the point
    interpreter), so each ray gets the same points, the same counter and the same ``t``.

    ``rf`` (9, nmax): ``a, b, c, ga, gb, gc, tol, checkpoint, s`` per bracket (``a, b, ga, gb,
    tol`` filled by the caller: the bracket and :func:`_refine`'s ``tol``); ``ri`` (4, nmax):
    ray, ``since``, ``bisect``, points used (ray filled by the caller).  ``t_out[ray]`` gets the
    crossing.  ``px, py, pz``, ``pstack`` (depth, nmax), ``slot`` (nmax,) are scratch.
    """
    for j in range(nb):
        tol = rf[6, j] / 16.0
        a, b, ga, gb = rf[0, j], rf[1, j], rf[3, j], rf[4, j]
        if not (abs(gb) <= abs(ga)):
            a, b, ga, gb = b, a, gb, ga
        rf[0, j], rf[1, j], rf[2, j], rf[3, j], rf[4, j], rf[5, j] = a, b, a, ga, gb, ga
        rf[6, j] = tol
        rf[7, j] = abs(b - a)
        ri[1, j], ri[2, j], ri[3, j] = 0, 0, 0
    left = nb
    while left > 0:
        ns = 0
        for j in range(nb):
            if ri[3, j] < 0:
                continue
            a, b, c, gb, gc, tol = rf[0, j], rf[1, j], rf[2, j], rf[4, j], rf[5, j], rf[6, j]
            if not abs(b - a) > tol or ri[3, j] >= 200:
                t_out[ri[0, j]] = max(a, b)
                ri[3, j] = -1
                left -= 1
                continue
            m = 0.5 * (a + b)
            s = m
            if ri[2, j] == 0:
                den = gb - gc
                if den != 0.0 and math.isfinite(den):
                    s = b - gb * (b - c) / den
                if not (math.isfinite(s) and min(b, m) <= s <= max(b, m)):
                    s = m
                if abs(s - b) < 0.5 * tol:
                    s = b + math.copysign(0.5 * tol, a - b)
            ri[2, j] = 0
            rf[8, j] = s
            r = ri[0, j]
            px[ns] = o[r, 0] + s * d[r, 0]
            py[ns] = o[r, 1] + s * d[r, 1]
            pz[ns] = o[r, 2] + s * d[r, 2]
            slot[ns] = j
            ns += 1
        if ns == 0:
            break
        point_batch(codes, args, ns, px, py, pz, pstack)
        for i in range(ns):
            j = slot[i]
            r = ri[0, j]
            gs = pstack[0, i] - iso
            s = rf[8, j]
            ri[3, j] += 1
            counts[r, C_POINTS] += 1
            if gs == 0.0:
                t_out[r] = s
                ri[3, j] = -1
                left -= 1
                continue
            a, b, ga, gb = rf[0, j], rf[1, j], rf[3, j], rf[4, j]
            c, gc = b, gb
            if (gs > 0.0) == (gb > 0.0):
                b, gb = s, gs
            else:
                a, ga = b, gb
                b, gb = s, gs
            bisect = 0
            if math.isnan(gb):
                gb = -math.inf
                bisect = 1
            if not (abs(gb) <= abs(ga)):
                a, b, ga, gb = b, a, gb, ga
                c, gc = a, ga
            since = ri[1, j] + 1
            w = abs(b - a)
            checkpoint = rf[7, j]
            if w <= 0.5 * checkpoint:
                checkpoint, since = w, 0
            elif since >= 3:
                bisect = 1
                checkpoint, since = w, 0
            rf[0, j], rf[1, j], rf[2, j], rf[3, j], rf[4, j], rf[5, j], rf[7, j] = a, b, c, ga, gb, gc, checkpoint
            ri[1, j], ri[2, j] = since, bisect


@njit(inline=True)
def _clipped_t(t0r, width, leaf_scale, first, last, k_lo, k_hi):
    ta = t0r + width * (float(max(first, k_lo)) * leaf_scale)
    tb = t0r + width * (float(min(last, k_hi)) * leaf_scale)
    return ta, tb


@njit()
def _ray_search(codes, args, icodes, iargs, same, o, d, r, iso, t0r, width, k_lo, k_hi, branching, levels, leaf_scale,
                jump_steps, max_steps, steps, mask, mono, mono_g, g, tt, slo, shi, snan, spz, snz, stack,
                vlo, vhi, dlo, dhi, count, out):
    """The leaves ``k_lo:k_hi`` of one ray's segment tree, front to back (:func:`first_roots_kernel`'s
    walk restricted to them), with the slope test: a node on which f is proved strictly monotone
    and continuous along the ray (:func:`slope_box`) holds a crossing iff f − τ changes sign
    between its ends, and such a bracket goes straight to refinement once the walk reaches it.

    ``out`` (5,) receives ``found`` (0.0: no; 1.0: a leaf's bracket; 2.0: a monotone node's), the
    bracket and f − τ at its ends (``mono_g`` (levels, 2) keeps those of a level's monotone
    child until the walk reaches it); returns the steps used so far
    (``> max_steps``: out of budget).
    """
    B = branching
    for lv in range(levels):
        mask[lv] = 0
        mono[lv] = 0
    out[0] = 0.0
    # Start at the deepest level one of whose nodes holds all of k_lo:k_hi: every level above it
    # evaluates just that node's one child that meets the leaves, clipped to the same [ta, tb] –
    # the same box, so the same bounds, slope and points, and the same outcome (culled, a
    # monotone bracket, or the descent to here); only the repeats (and their steps) are saved.
    level = 0
    span = B ** (levels - 1)
    while level < levels - 2 and k_lo // (span // B) == (k_hi - 1) // (span // B):
        span //= B
        level += 1
    index = k_lo // (span * B)
    while True:
        if steps >= max_steps:
            return steps + 1
        steps += 1
        if level < levels - 1:
            span = B ** (levels - level - 1)
            bits = 0
            mbits = 0
            for j in range(B):
                first = (index * B) * span + j * span
                last = first + span
                if last <= k_lo or first >= k_hi:
                    continue
                ta, tb = _clipped_t(t0r, width, leaf_scale, first, last, k_lo, k_hi)
                xa, xb = o[r, 0] + ta * d[r, 0], o[r, 0] + tb * d[r, 0]
                ya, yb = o[r, 1] + ta * d[r, 1], o[r, 1] + tb * d[r, 1]
                za, zb = o[r, 2] + ta * d[r, 2], o[r, 2] + tb * d[r, 2]
                bx0, bx1 = min(xa, xb), max(xa, xb)
                by0, by1 = min(ya, yb), max(ya, yb)
                bz0, bz1 = min(za, zb), max(za, zb)
                lo, hi, _, _, _ = interval_box(icodes, iargs, same, bx0, bx1, by0, by1, bz0, bz1,
                                               slo, shi, snan, spz, snz)
                count[C_INTERVALS] += 1
                if hi <= iso or lo > iso or lo > hi:
                    continue
                ok, glo, ghi = slope_box(codes, args, bx0, bx1, by0, by1, bz0, bz1, d[r, 0], d[r, 0], d[r, 1], d[r, 1],
                                         d[r, 2], d[r, 2], vlo, vhi, dlo, dhi)
                count[C_INTERVALS] += 1
                if ok and (glo > 0.0 or ghi < 0.0):
                    # Strictly monotone and continuous on [ta, tb]: a crossing iff the ends differ.
                    ga = _g(codes, args, o, d, r, ta, iso, stack)
                    gb = _g(codes, args, o, d, r, tb, iso, stack)
                    count[C_POINTS] += 2
                    count[C_MONOTONE] += 1
                    if (ga > 0.0) != (gb > 0.0):
                        bits |= 1 << j
                        mbits |= 1 << j
                        mono_g[level, 0], mono_g[level, 1] = ga, gb
                        break  # the crossing in this child comes before any in the later ones
                    continue
                bits |= 1 << j
            mask[level] = bits
            mono[level] = mbits
        else:
            base = index * B
            jlo = max(0, k_lo - base)
            jhi = min(B, k_hi - base)
            for j in range(jlo, jhi + 1):
                tt[j] = t0r + width * (float(base + j) * leaf_scale)
                g[j] = _g(codes, args, o, d, r, tt[j], iso, stack)
            count[C_POINTS] += jhi + 1 - jlo
            for j in range(jlo, jhi):
                ga, gb = g[j], g[j + 1]
                if math.isnan(ga) or math.isnan(gb) or (ga > 0.0) == (gb > 0.0):
                    continue
                if jump_steps > 0:
                    jump = _is_jump(codes, args, o, d, r, iso, tt[j], tt[j + 1], ga, gb, jump_steps, stack)
                    count[C_POINTS] += jump_steps
                    if jump:
                        count[C_POLES] += 1
                        continue
                out[0], out[1], out[2], out[3], out[4] = 1.0, tt[j], tt[j + 1], ga, gb
                return steps
            mask[levels - 1] = 0
        while mask[level] == 0:
            if level == 0:
                return steps
            level -= 1
            index //= B
        m = mask[level]
        child = 0
        while not (m >> child) & 1:
            child += 1
        mask[level] = m & ~(1 << child)
        if (mono[level] >> child) & 1:
            span = B ** (levels - level - 1)
            first = (index * B + child) * span
            ta, tb = _clipped_t(t0r, width, leaf_scale, first, first + span, k_lo, k_hi)
            out[0], out[1], out[2], out[3], out[4] = 2.0, ta, tb, mono_g[level, 0], mono_g[level, 1]
            return steps
        index = index * B + child
        level += 1


@njit()
def _ray_first_root(codes, args, icodes, iargs, same, o, d, r, iso, t0, t1, B, levels, nleaves, leaf_scale, tolerance,
                    max_steps, jump_steps, reg_a, reg_b, reg_m, nreg, mask, mono, mono_g, g, tt, slo, shi, snan, spz,
                    snz, stack, vlo, vhi, dlo, dhi, count, out, defer, q_start):
    """Ray ``r``'s first crossing in the kept ranges ``reg_*[q_start:nreg]`` of its group, or NaN.

    ``defer``: the bracket is not refined but left in ``out`` (``out[0] = 3``, then ``a, b, ga,
    gb`` and :func:`_refine`'s ``tol``) for :func:`_refine_batch`; NaN is returned.
    ``q_start > 0`` only after monotone ranges the caller searched already (no leaf searched).
    """
    width = t1[r] - t0[r]
    if not width > 0.0 or nreg <= q_start:
        return math.nan
    steps = 0
    out[0] = 0.0
    k_done = 0.0  # leaves below this index were searched already
    for q in range(q_start, nreg):
        if reg_m[q] != 0:
            # f strictly monotone on the slab for every ray of the group: a crossing iff the
            # ray's ends in it differ in sign.
            a = max(reg_a[q], t0[r])
            b = min(reg_b[q], t1[r])
            if not b > a:
                continue
            ga = _g(codes, args, o, d, r, a, iso, stack)
            gb = _g(codes, args, o, d, r, b, iso, stack)
            count[C_POINTS] += 2
            count[C_MONOTONE] += 1
            if (ga > 0.0) != (gb > 0.0):
                count[C_STEPS] = steps
                if defer:
                    out[0], out[1], out[2], out[3], out[4], out[5] = 3.0, a, b, ga, gb, tolerance * width
                    return math.nan
                return _refine(codes, args, o, d, r, iso, a, b, ga, gb, tolerance * width, stack, count)
            continue
        # The leaves meeting the range, one leaf of margin for the rounding of t.
        a = math.floor((reg_a[q] - t0[r]) / width * nleaves) - 1.0
        b = math.ceil((reg_b[q] - t0[r]) / width * nleaves) + 1.0
        a = max(a, k_done)
        b = min(b, nleaves)
        if not b > a:
            continue
        k_done = b
        steps = _ray_search(codes, args, icodes, iargs, same, o, d, r, iso, t0[r], width, int(a), int(b),
                            B, levels, leaf_scale, jump_steps, max_steps, steps, mask, mono, mono_g, g, tt,
                            slo, shi, snan, spz, snz, stack, vlo, vhi, dlo, dhi, count, out)
        if steps > max_steps:
            count[C_UNRESOLVED] = 1
            count[C_STEPS] = max_steps
            return math.nan
        if out[0] > 0.0:
            break
    count[C_STEPS] = steps
    if out[0] > 0.0 and defer:
        out[0], out[5] = 3.0, tolerance * width
        return math.nan
    if out[0] > 0.0:
        return _refine(codes, args, o, d, r, iso, out[1], out[2], out[3], out[4], tolerance * width, stack, count)
    return math.nan


@njit()
def _batched_tile(codes, args, icodes, iargs, same, signs, o, d, t0, t1, start, stop, g1, g2, iso, floor, budget, B, levels,
                  nleaves, leaf_scale, tolerance, max_steps, jump_steps, t_out, counts, la, lb, lm, lsb, lsa, ln, gstart, gstop, gparent,
                  hulls, tr, work, wint, bw, bwi, done, dint, bx, bsl, bsh, bpz, bnz, bkind, bslot, bseg, sbx, sdx,
                  svlo, svhi, sdlo, sdhi, sok, slo, shi, snan, spz, snz,
                  vlo, vhi, dlo, dhi, stack, mask, mono, mono_g, g, tt, out, hull, sa, sb, sdepth, rf, ri, pxyz, pst, pslot,
                  tile, mi, mab):
    """One tile of :func:`tiled_first_roots_kernel` with the batched pass: level ``L`` of the tile
    pass for all its groups at once (``l*[L]``: their ranges; ``l*[3, 0]``: the whole line), then
    every ray's search in its 2×2 group's ranges.  ``pxyz`` (3, 2·tile), ``pst`` (depth, 2·tile),
    ``mi`` (3, tile) int64 and ``mab`` (4, tile) are the first monotone ranges' scratch."""
    la[3, 0, 0], lb[3, 0, 0], lm[3, 0, 0], lsb[3, 0, 0], lsa[3, 0, 0] = 0.0, math.inf, 0, 0, 0
    ln[3, 0] = 1
    ng = 0
    for level in range(3):
        src = 3 if level == 0 else level - 1
        ng = 0
        if level == 0:
            gstart[0], gstop[0], gparent[0] = start, stop, 0
            ng = 1
        elif level == 1:
            for s1 in range(start, stop, g1):
                gstart[ng], gstop[ng], gparent[ng] = s1, min(stop, s1 + g1), 0
                ng += 1
        else:
            p = 0
            for s1 in range(start, stop, g1):
                e1 = min(stop, s1 + g1)
                for s2 in range(s1, e1, g2):
                    gstart[ng], gstop[ng], gparent[ng] = s2, min(e1, s2 + g2), p
                    ng += 1
                p += 1
        fine = FINE_SLABS if level == 2 else 1.0
        ok = _batched_regions(codes, args, icodes, iargs, same, signs, o, d, t0, t1, gstart, gstop, gparent, ng, iso, fine,
                              level == 2, floor, budget, la, lb, lm, lsb, lsa, ln, src, level, counts,
                              hulls, tr, work, wint, bw, bwi, done, dint, bx, bsl, bsh, bpz, bnz, bkind, bslot,
                              bseg, sbx, sdx, svlo, svhi, sdlo, sdhi, sok)
        for k in range(ng):
            # Out of scratch: every group; over budget: that group – group by group (the same ranges).
            if ok and tr[k, 5] == 0.0:
                continue
            par = gparent[k]
            if ln[src, par] == 0:
                ln[level, k] = 0
                continue
            ln[level, k] = _group_regions(codes, args, icodes, iargs, same, o, d, t0, t1, gstart[k], gstop[k], iso, fine,
                                          level == 2, floor, budget, slo, shi, snan, spz, snz, vlo, vhi, dlo, dhi,
                                          la[src, par], lb[src, par], lm[src, par], lsb[src, par],
                                          lsa[src, par], ln[src, par], la[level, k], lb[level, k],
                                          lm[level, k], lsb[level, k], lsa[level, k], counts[gstart[k]],
                                          hull, sa, sb, sdepth)
        if level == 0 and ln[0, 0] == 0:
            return
    # Each ray's first range, when monotone (most rays that meet the surface): its two ends for
    # all the tile's rays in one point batch (point_batch: the bits of _ray_first_root's one point
    # at a time), then a crossing goes straight to the lockstep refinement and the rest of the
    # ray's ranges to _ray_first_root, from the next range on – the same points, counters and t.
    nm = 0
    for k in range(ng):
        nr = ln[2, k]
        if nr == 0:
            continue  # nothing to search: the rays stay NaN (a call per ray saved)
        for r in range(gstart[k], gstop[k]):
            if not t1[r] - t0[r] > 0.0:
                continue
            q = 0
            while q < nr and lm[2, k, q] != 0 and not min(lb[2, k, q], t1[r]) > max(la[2, k, q], t0[r]):
                q += 1  # a monotone range the ray misses: _ray_first_root's `continue`
            if q < nr and lm[2, k, q] != 0:
                a = max(la[2, k, q], t0[r])
                b = min(lb[2, k, q], t1[r])
                pxyz[0, nm], pxyz[1, nm], pxyz[2, nm] = o[r, 0] + a * d[r, 0], o[r, 1] + a * d[r, 1], o[r, 2] + a * d[r, 2]
                pxyz[0, nm + tile], pxyz[1, nm + tile], pxyz[2, nm + tile] = (o[r, 0] + b * d[r, 0], o[r, 1] + b * d[r, 1],
                                                                              o[r, 2] + b * d[r, 2])
                mi[0, nm], mi[1, nm], mi[2, nm] = r, k, q
                mab[0, nm], mab[1, nm] = a, b
                nm += 1
    if nm > 0:
        # The a ends in slots [0, nm), the b ends in [tile, tile + nm): one batch of both.
        for i in range(nm):
            pxyz[0, nm + i], pxyz[1, nm + i], pxyz[2, nm + i] = pxyz[0, tile + i], pxyz[1, tile + i], pxyz[2, tile + i]
        point_batch(codes, args, 2 * nm, pxyz[0], pxyz[1], pxyz[2], pst)
        for i in range(nm):
            mab[2, i], mab[3, i] = pst[0, i] - iso, pst[0, nm + i] - iso
    nb = 0
    im = 0
    for k in range(ng):
        nr = ln[2, k]
        if nr == 0:
            continue
        for r in range(gstart[k], gstop[k]):
            if not t1[r] - t0[r] > 0.0:
                continue
            q_start = 0
            if im < nm and mi[0, im] == r:
                q = mi[2, im]
                a, b, ga, gb = mab[0, im], mab[1, im], mab[2, im], mab[3, im]
                im += 1
                counts[r, C_POINTS] += 2
                counts[r, C_MONOTONE] += 1
                if (ga > 0.0) != (gb > 0.0):
                    # counts[r, C_STEPS] stays 0: no step was taken
                    rf[0, nb], rf[1, nb], rf[3, nb], rf[4, nb] = a, b, ga, gb
                    rf[6, nb] = tolerance * (t1[r] - t0[r])
                    ri[0, nb] = r
                    nb += 1
                    continue
                q_start = q + 1
                if q_start >= nr:
                    continue
            out[0] = 0.0  # _ray_first_root leaves it alone for a ray with nothing to search
            t_out[r] = _ray_first_root(codes, args, icodes, iargs, same, o, d, r, iso, t0, t1, B, levels, nleaves, leaf_scale,
                                       tolerance, max_steps, jump_steps, la[2, k], lb[2, k], lm[2, k], nr,
                                       mask, mono, mono_g, g, tt, slo, shi, snan, spz, snz, stack, vlo, vhi, dlo, dhi,
                                       counts[r], out, True, q_start)
            if out[0] == 3.0:
                rf[0, nb], rf[1, nb], rf[3, nb], rf[4, nb], rf[6, nb] = out[1], out[2], out[3], out[4], out[5]
                ri[0, nb] = r
                nb += 1
    if nb > 0:
        _refine_batch(codes, args, o, d, iso, nb, rf, ri, t_out, counts, pxyz[0], pxyz[1], pxyz[2], pst, pslot)


@njit(parallel=True)
def tiled_first_roots_kernel(codes, args, icodes, iargs, same, depth, o, d, iso, t0, t1, branching, levels,
                             tolerance, max_steps, jump_steps, tile, t_out, counts, batched, signs, floor, budget):
    """First crossing of ``f = iso`` on ``[t0[r], t1[r]]`` for every ray, tile by tile.

    ``codes, args``: f's program (points, slopes); ``icodes, iargs``: its interval program
    (``dsr.analytic.interval_program``: the same function with tighter-bounded patterns such as
    ``u⁴ − c·u²`` as one instruction), with ``same`` its identical-operand flags – every interval
    bound of the tiled search is taken on it.

    Rays ``tile·k : tile·(k + 1)`` form tile ``k`` (an image square when ordered by
    ``dsr.analytic.tile_order``, whose Z order inside a tile makes every aligned run of
    ``tile / 4`` and ``tile / 16`` rays a square as well).  The tile pass (:func:`_group_regions`)
    runs on the tile, then on its quarters, then on theirs, each level refining the depth ranges
    its parent kept; each ray then searches the leaves of its segment tree that meet its smallest
    group's ranges, front to back (:func:`_ray_search`; monotone ranges straight to refinement).
    ``counts`` (n, 6): intervals, points, steps, unresolved, poles rejected, monotone nodes.

    ``batched``: each level of the tile pass runs for all the tile's groups of that level at once
    (:func:`_batched_regions`, the slabs' bounds evaluated in batches; ``signs``: the program
    divides) – the same ranges as the group-by-group pass, which runs when False.

    ``floor``, ``budget``: the tile pass's bounds on its own work (:func:`_group_regions`; the
    defaults :data:`SLAB_FLOOR`, :data:`SLAB_BUDGET`): at most ``budget`` boxes a group and level
    (twice that when the batched pass hands an over-budget group to the group-by-group one), so
    at most ``21 · budget`` (``42 · budget`` batched) a tile of 64 rays, whatever the tree.
    """
    n = o.shape[0]
    B = branching
    nleaves = float(B) ** levels
    leaf_scale = float(B) ** (-levels)
    nblocks = (n + tile - 1) // tile
    g1 = max(1, tile // 4)
    g2 = max(1, tile // 16)
    # Workers, each with its scratch, take every nworkers-th tile: prange hands each thread a
    # contiguous run of iterations, and the surface fills one part of the image more than
    # another (heart: 38 / 62 % of the work in the two halves); interleaved tiles balance the
    # threads, and the scratch is allocated once per worker instead of once per tile.
    nworkers = min(nblocks, WORKERS)
    for w in prange(nworkers):
        dd = max(depth, 1)
        slo = np.empty(dd)
        shi = np.empty(dd)
        snan = np.empty(dd, dtype=np.bool_)
        spz = np.empty(dd, dtype=np.bool_)
        snz = np.empty(dd, dtype=np.bool_)
        vlo = np.empty(dd)
        vhi = np.empty(dd)
        dlo = np.empty(dd)
        dhi = np.empty(dd)
        stack = np.empty(dd)
        mask = np.zeros(levels, dtype=np.int64)
        mono = np.zeros(levels, dtype=np.int64)
        mono_g = np.empty((levels, 2))
        g = np.empty(B + 1)
        tt = np.empty(B + 1)
        ra = np.empty((4, MAX_REGIONS))
        rb = np.empty((4, MAX_REGIONS))
        rm = np.zeros((4, MAX_REGIONS), dtype=np.int64)
        rsb = np.zeros((4, MAX_REGIONS), dtype=np.int64)
        rsa = np.zeros((4, MAX_REGIONS), dtype=np.int64)
        out = np.empty(6)
        hull = np.empty((4, 3))
        sa = np.empty(MAX_SLAB_DEPTH + 2)
        sb = np.empty(MAX_SLAB_DEPTH + 2)
        sdepth = np.empty(MAX_SLAB_DEPTH + 2, dtype=np.int64)
        # Scratch of the batched pass: the ranges of the 1 / 4 / 16 groups of a tile's levels.
        ng1 = (tile + g1 - 1) // g1
        ng2 = ng1 * ((g1 + g2 - 1) // g2)
        la = np.empty((4, max(ng2, 1), MAX_REGIONS))
        lb = np.empty((4, max(ng2, 1), MAX_REGIONS))
        lm = np.empty((4, max(ng2, 1), MAX_REGIONS), dtype=np.int64)
        lsb = np.empty((4, max(ng2, 1), MAX_REGIONS), dtype=np.int64)
        lsa = np.empty((4, max(ng2, 1), MAX_REGIONS), dtype=np.int64)
        ln = np.zeros((4, max(ng2, 1)), dtype=np.int64)
        gstart = np.empty(max(ng2, 1), dtype=np.int64)
        gstop = np.empty(max(ng2, 1), dtype=np.int64)
        gparent = np.empty(max(ng2, 1), dtype=np.int64)
        hulls = np.empty((max(ng2, 1), 4, 3))
        tr = np.empty((max(ng2, 1), 6))
        nb = BATCH if batched else 1
        work = np.empty((WORK_CAP if batched else 1, 2))
        wint = np.empty((WORK_CAP if batched else 1, 4), dtype=np.int64)
        done = np.empty((DONE_CAP if batched else 1, 2))
        dint = np.empty((DONE_CAP if batched else 1, 7), dtype=np.int64)
        bw = np.empty((nb, 2))
        bwi = np.empty((nb, 4), dtype=np.int64)
        bx = np.empty((6, nb))
        bsl = np.empty((dd, nb))
        bsh = np.empty((dd, nb))
        bpz = np.empty((dd, nb), dtype=np.bool_)
        bnz = np.empty((dd, nb), dtype=np.bool_)
        bkind = np.empty(nb, dtype=np.int64)
        bslot = np.empty(nb, dtype=np.int64)
        bseg = np.empty((nb, 2))
        sbx = np.empty((6, nb))
        sdx = np.empty((6, nb))
        svlo = np.empty((dd, nb))
        svhi = np.empty((dd, nb))
        sdlo = np.empty((dd, nb))
        sdhi = np.empty((dd, nb))
        sok = np.empty(nb, dtype=np.bool_)
        rf = np.empty((9, tile if batched else 1))
        ri = np.empty((4, tile if batched else 1), dtype=np.int64)
        pxyz = np.empty((3, 2 * tile if batched else 1))
        pst = np.empty((dd, 2 * tile if batched else 1))
        mi = np.empty((3, tile if batched else 1), dtype=np.int64)
        mab = np.empty((4, tile if batched else 1))
        pslot = np.empty(tile if batched else 1, dtype=np.int64)
        for blk in range(w, nblocks, nworkers):
            start = blk * tile
            stop = min(n, start + tile)
            for r in range(start, stop):
                t_out[r] = math.nan
            if batched:
                _batched_tile(codes, args, icodes, iargs, same, signs, o, d, t0, t1, start, stop, g1, g2, iso, floor, budget,
                              B, levels, nleaves, leaf_scale, tolerance, max_steps, jump_steps, t_out, counts, la, lb, lm, lsb, lsa, ln,
                              gstart, gstop, gparent, hulls, tr, work, wint, bw, bwi, done, dint, bx, bsl, bsh, bpz,
                              bnz, bkind, bslot, bseg, sbx, sdx, svlo, svhi, sdlo, sdhi, sok, slo, shi, snan, spz, snz, vlo, vhi, dlo, dhi, stack, mask, mono, mono_g, g, tt,
                              out, hull, sa, sb, sdepth, rf, ri, pxyz, pst, pslot, tile, mi, mab)
                continue
            # Level 0 starts from the whole line; its ranges are clipped to the tile's rays.
            ra[3, 0], rb[3, 0], rm[3, 0], rsb[3, 0], rsa[3, 0] = 0.0, math.inf, 0, 0, 0
            n0 = _group_regions(codes, args, icodes, iargs, same, o, d, t0, t1, start, stop, iso, 1.0, False, floor, budget, slo, shi, snan, spz, snz,
                                vlo, vhi, dlo, dhi, ra[3], rb[3], rm[3], rsb[3], rsa[3], 1,
                                ra[0], rb[0], rm[0], rsb[0], rsa[0], counts[start],
                                hull, sa, sb, sdepth)
            if n0 == 0:
                continue
            for s1 in range(start, stop, g1):
                e1 = min(stop, s1 + g1)
                n1 = _group_regions(codes, args, icodes, iargs, same, o, d, t0, t1, s1, e1, iso, 1.0, False, floor, budget, slo, shi, snan, spz, snz,
                                    vlo, vhi, dlo, dhi, ra[0], rb[0], rm[0], rsb[0], rsa[0], n0,
                                    ra[1], rb[1], rm[1], rsb[1], rsa[1], counts[s1],
                                    hull, sa, sb, sdepth)
                if n1 == 0:
                    continue
                for s2 in range(s1, e1, g2):
                    e2 = min(e1, s2 + g2)
                    n2 = _group_regions(codes, args, icodes, iargs, same, o, d, t0, t1, s2, e2, iso, FINE_SLABS, True, floor, budget, slo, shi, snan, spz,
                                        snz, vlo, vhi, dlo, dhi, ra[1], rb[1], rm[1], rsb[1], rsa[1], n1,
                                        ra[2], rb[2], rm[2], rsb[2], rsa[2], counts[s2],
                                        hull, sa, sb, sdepth)
                    for r in range(s2, e2):
                        t_out[r] = _ray_first_root(codes, args, icodes, iargs, same, o, d, r, iso, t0, t1, B, levels, nleaves,
                                                   leaf_scale, tolerance, max_steps, jump_steps, ra[2], rb[2], rm[2],
                                                   n2, mask, mono, mono_g, g, tt, slo, shi, snan, spz, snz, stack, vlo, vhi,
                                                   dlo, dhi, counts[r], out, False, 0)


@njit(parallel=True)
def clip_kernel(o, d, box, t0, t1):
    """``[t0, t1]`` of each ray inside ``box`` (3, 2), ``t >= 0`` – ``dsr.analytic.clip_rays``'s
    NumPy formulas ray by ray (the test holds the two bit for bit); ``t1 = -1`` where a zero
    direction leaves it infinite."""
    n = o.shape[0]
    for r in prange(n):
        a = 0.0
        b = math.inf
        for axis in range(3):
            lo = box[axis, 0]
            hi = box[axis, 1]
            da = d[r, axis]
            oa = o[r, axis]
            if da == 0.0:
                inside = oa >= lo and oa <= hi
                near = -math.inf if inside else math.inf
                far = math.inf if inside else -math.inf
            else:
                ta = (lo - oa) / da
                tb = (hi - oa) / da
                near = min(ta, tb)
                far = max(ta, tb)
            # np.maximum(a, b) is (a > b ? a : b), NaN from either side: ties (0.0 and -0.0) and
            # NaN come out as NumPy's
            a = math.nan if (math.isnan(a) or math.isnan(near)) else (a if a > near else near)
            b = math.nan if (math.isnan(b) or math.isnan(far)) else (b if b < far else far)
        t0[r] = a
        t1[r] = b if math.isfinite(b) else -1.0
