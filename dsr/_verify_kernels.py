"""numba kernels of per-hit pole verification (private; :mod:`dsr.verify` is the public wrapper
and ``dsr/_verify_reference.py`` the slow NumPy twin the tests hold :func:`verified_cast` to).

A per-cell pole mask can only keep or drop a cell's whole trilinear surface.  In the cells the
caller flags (``kinds != 0``: pole cells and mixed cells of :func:`dsr.pole_cells`) the decision
is made per hit instead: the ray caster's hit there (:func:`dsr._kernels.cast`, unchanged) is
checked on the true field along the ray's segment through that cell –

* ``g(t) = f(o + t d) − τ`` is sampled at ``nsub + 1`` evenly spaced points of the segment; each
  sign change between neighbours is a bracket;
* a bracket is bisected ``steps`` times; it is a **root** unless ``|g|`` at *both* ends stays at
  least half its starting value (the analytic renderer's pole/jump rule, ``dsr/_analytic_kernels``:
  a root shrinks, a pole grows, a jump stays); the first root is the hit, at the final bracket's
  midpoint (its width is ``2**-steps`` of the sub-segment's);
* no root in the segment: the hit was a pole's, and the march goes on from the cell's exit
  (``cast``'s ``tstart``), verifying again if the next hit is in a flagged cell – except in a
  weakly flagged cell (``kinds >= 3``) where the window shows no sign change at all: there the
  grid's hit is kept, as in an unflagged cell (not when the window goes on from one that showed
  a pole, nor when the hit lies in an earlier window's stretch).

:func:`render_pixels` is the image kernel's per-pixel body (``dsr._kernels.render_image``) for
a list of pixels, with :func:`verified_cast` in place of ``cast`` and the same normal and
shading functions in the same order, so that a re-cast pixel none of whose hits is in a flagged
cell gets exactly the image kernel's bytes.

Numba's cache does not notice edits to ``dsr/_kernels.py`` or ``dsr/_interval_kernels.py`` (the
callees compiled into these kernels): after editing them delete this module's ``__pycache__``
entries.
"""

from __future__ import annotations

import math

import numpy as np

from ._interval_kernels import interval_box, point_value, point_value_range
from ._kernels import TILE_SHIFT, cast, normal_at, shade
from ._layout import (
    F_BOX,
    F_EXACT,
    F_NBX,
    F_NBXY,
    F_NORMALS,
    F_RGBA,
    F_ROW0,
    F_SHIFT,
    M_EXPONENT,
    P_BACKGROUND,
    P_CAM,
    P_ISO,
    P_ORIGIN,
    P_SPACING,
)
from ._numba_config import njit, prange
from ._tape_kernels import DIVISION_EPSILON, run_points, run_points_sites

_INF = np.inf

#: Columns of the per-pixel counters of :func:`render_pixels` (and of ``tally`` in
#: :func:`verified_cast`, whose first eight are the ray caster's: see ``dsr._counters``).
V_RAYS, V_CELLS, V_TRANSVERSE, V_HITS, V_SHADOW, V_NORMALS, V_SPECULAR, V_BLOCKS = range(8)
V_TESTED = 8  # hits in flagged cells checked on the true field
V_ROOTS = 9  # of them, roots (the hit moves to the true root in the segment)
V_REJECTED = 10  # of them, poles (the march went on past the cell)
V_EVALUATIONS = 11  # point evaluations of the program (and of its denominators)
V_SPLITS = 12  # pole brackets split out between two samples (segment_root)
NV = 13
#: Pole brackets split out between two samples at most (more denominators changing sign between
#: the same two samples are bisected but not split at).
SPLITS = 8
#: The kind a kind-0 cell gets in :func:`verified_cast` when its denominators' bounds hold 0
#: (``dsr.verify.WEAK``: verified weakly).
WEAK_KIND = 4
#: Pixels per chunk of :func:`render_pixels` (one scratch allocation each).
CHUNK = 16
#: Samples of a window evaluated together (:func:`segment_root`): about two cell crossings of
#: 4 samples; a window is ~3 crossings, and a root usually lies in its middle one.
CHUNK_SAMPLES = 9


@njit()
def cell_segment(ox, oy, oz, dx, dy, dz, i, j, k):
    """``(t_enter, t_exit)`` of the index-space ray ``o + t d`` in the unit cube of cell
    ``(i, j, k)`` (``t_enter > t_exit``: the ray misses it).  A zero component is tested by
    position, never divided by."""
    ta = -_INF
    tb = _INF
    for axis in range(3):
        if axis == 0:
            o, d, lo = ox, dx, float(i)
        elif axis == 1:
            o, d, lo = oy, dy, float(j)
        else:
            o, d, lo = oz, dz, float(k)
        if d == 0.0:
            if o < lo or o > lo + 1.0:
                return _INF, -_INF
            continue
        a = (lo - o) / d
        b = (lo + 1.0 - o) / d
        if a > b:
            a, b = b, a
        ta = max(ta, a)
        tb = min(tb, b)
    return ta, tb


@njit()
def _g(codes, args, stack, wox, woy, woz, wdx, wdy, wdz, t, iso):
    return point_value(codes, args, wox + t * wdx, woy + t * wdy, woz + t * wdz, stack) - iso


@njit()
def bracket_root(codes, args, stack, wox, woy, woz, wdx, wdy, wdz, lo, hi, g_lo, g_hi, iso, steps, tol, trusted):
    """Decide the bracket ``[lo, hi]`` of a sign change of ``g`` (``g_lo``, ``g_hi`` its ends,
    ``g_lo`` on the side ``g > 0`` or not, ``g_hi`` on the other).

    Bisected until ``|g|`` at one end falls below half its starting value (a root: then
    Illinois regula falsi to a bracket of ``tol``) or for ``steps`` bisections without (a pole
    or a jump: the analytic renderer's rule) – also where ``g`` is exactly 0 at an end (a
    removable ``0/0`` protected to 0 is such an end, and is no root).  ``trusted``: the bracket is known to hold no
    pole (no denominator changes sign in it), so its sign change is a root at once – the
    halving test would fail where one end is a pole bracket's (``|g|`` there is huge, and the
    root may lie many bisections away from the other end).

    Returns ``(t, evaluations)``: the root (``inf``: a pole or a jump) and the program's point
    evaluations.
    """
    side = g_lo > 0.0
    g0 = g_lo
    g1 = g_hi
    evals = 0
    # An end where g is exactly 0 is not a root by itself: at a removable singularity the
    # protected division gives 0/eps = 0 at the one point where a denominator vanishes (bench.poles
    # tree 75 had samples land there exactly).  The halving test decides it like any bracket: a
    # root's |g| shrinks towards the 0 from the other end within two bisections, a pole's grows.
    root = trusted
    for _ in range(steps):
        if root:
            break
        m = 0.5 * (lo + hi)
        gm = _g(codes, args, stack, wox, woy, woz, wdx, wdy, wdz, m, iso)
        evals += 1
        if (gm > 0.0) == side:
            lo = m
            g_lo = gm
        else:
            hi = m
            g_hi = gm
        root = abs(g_lo) < 0.5 * abs(g0) or abs(g_hi) < 0.5 * abs(g1)
    if not root:
        return _INF, evals
    # Illinois regula falsi inside [lo, hi] (g_lo on ``side``, g_hi not).
    a = lo
    b = hi
    ga = g_lo
    gb = g_hi
    for it in range(60):
        if not abs(b - a) > tol or ga == 0.0 or gb == 0.0:
            break
        den = gb - ga
        m = b - gb * (b - a) / den if den != 0.0 else 0.5 * (a + b)
        if not (m > min(a, b) and m < max(a, b)) or it % 4 == 3:
            m = 0.5 * (a + b)
        gm = _g(codes, args, stack, wox, woy, woz, wdx, wdy, wdz, m, iso)
        evals += 1
        if (gm > 0.0) == side:
            a = m
            ga = gm
            gb *= 0.5
        else:
            b = m
            gb = gm
            ga *= 0.5
    if ga == 0.0:
        return a, evals
    if gb == 0.0:
        return b, evals
    return 0.5 * (a + b), evals


@njit()
def denominator_zero(codes, args, start, stop, stack, wox, woy, woz, wdx, wdy, wdz, lo, hi, d_lo, d_hi, width):
    """Bracket the sign change of the denominator ``codes[start:stop]`` on ``[lo, hi]`` (``d_lo``,
    ``d_hi`` its values at the ends, of opposite sides ``d > 0`` and not) to no wider than
    ``width``.

    Each round: a regula falsi step ``m`` (a bisection where it leaves the bracket, or where
    the last three evaluations did not halve it), then a *probe* past ``m`` towards the other end
    by 1.5 × the distance to the zero that the secant through ``m`` and that end predicts (at
    least half a width; 4 × more after each probe that falls short, for a multiple zero).  A
    probe across the zero closes the bracket to that distance: a linear denominator takes two
    evaluations, a smooth one 4–6, a triple zero ~29 – where plain Illinois steps closed in from
    one side and took 12–14, 45 (``tests/dsr/test_dsr_verify.py`` holds the counts).

    Returns ``(lo, hi, evaluations)``.
    """
    # Sides by the sign bit, as the protected division sees them (+0 divides by +eps).
    side = math.copysign(1.0, d_lo) > 0.0
    evals = 0
    checkpoint = hi - lo
    since = 0
    factor = 1.5
    for _ in range(128):
        if not hi - lo > width:
            break
        den = d_hi - d_lo
        m = hi - d_hi * (hi - lo) / den if den != 0.0 and den == den else 0.5 * (lo + hi)
        if not (m > lo and m < hi) or (since >= 3 and hi - lo > 0.5 * checkpoint):
            m = 0.5 * (lo + hi)
            if not (m > lo and m < hi):
                break
        if since >= 3:
            since = 0
            checkpoint = hi - lo
        dm = point_value_range(codes, args, start, stop, wox + m * wdx, woy + m * wdy, woz + m * wdz, stack)
        evals += 1
        since += 1
        if (math.copysign(1.0, dm) > 0.0) == side:
            x_o = hi
            d_o = d_hi
            lo = m
            d_lo = dm
            up = True
        else:
            x_o = lo
            d_o = d_lo
            hi = m
            d_hi = dm
            up = False
        if not hi - lo > width:
            break
        slope = (d_o - dm) / (x_o - m)
        e = abs(dm / slope) if slope != 0.0 and slope == slope else _INF
        delta = max(0.5 * width, factor * e)
        if not delta < 0.5 * (hi - lo):
            continue
        p = m + delta if up else m - delta
        dp = point_value_range(codes, args, start, stop, wox + p * wdx, woy + p * wdy, woz + p * wdz, stack)
        evals += 1
        since += 1
        same = (math.copysign(1.0, dp) > 0.0) == side
        if same:
            lo = p
            d_lo = dp
        else:
            hi = p
            d_hi = dp
        factor = 4.0 * factor if same == up else 1.5
    return lo, hi, evals


@njit()
def pole_at(codes, args, starts, stops, nden, stack, wox, woy, woz, wdx, wdy, wdz, t, tol, iso):
    """Whether a root found at ``t`` (to a bracket of ``tol``) is a pole's: some denominator
    ``codes[starts[q]:stops[q]]`` (``q < nden``) lies in its guard band ``|D| < eps`` at both
    ``t ± tol`` (the protected division's ``N/eps``, continuous there but no root: the measure's
    rule, ``ga.poles.hit_kinds``), or some denominator changes sign across ``[t − tol, t + tol]``
    (by the sign bit, as the protected division sees it; NaN: no information) or lies in its
    guard band at ``t`` (``y/(y·y)``), **and** ``|g|`` does not shrink towards ``t``: its larger
    value at ``t ± tol`` is not below its larger value at ``t ± 4 tol`` (a pole's ``c /
    distance`` is ~2.3× larger nearer, a root's – a removable singularity's, ``a y/(b/y)`` at
    ``y = 0`` – ~2.3× smaller: ``t`` is within ``tol / 2`` of either; no reference to the
    bracket's ends, which may be other poles').

    The class test of a pair's ends sees a denominator that changes sign *once* between them;
    one that changes sign twice (two poles side by side, ``1/((x − a)(x − b))``, or around a
    nested denominator's zero), or only enters its guard band (an even power's), passes it,
    and the pair's bisection can land on a pole.  An even power's band can be wider than
    ``4 tol`` (stress tree 6614: ``|D| ~ 1e-16`` over 1e-4 of a cell), and there ``|g| = |N|/eps``
    shrinks towards ``N``'s sign change on one side: hence the band test first, for every
    denominator.  Returns ``(pole, evaluations)``.
    """
    evals = 0
    test = False
    for q in range(nden):
        a = point_value_range(codes, args, starts[q], stops[q], wox + (t - tol) * wdx, woy + (t - tol) * wdy,
                              woz + (t - tol) * wdz, stack)
        b = point_value_range(codes, args, starts[q], stops[q], wox + (t + tol) * wdx, woy + (t + tol) * wdy,
                              woz + (t + tol) * wdz, stack)
        evals += 2
        if abs(a) < DIVISION_EPSILON and abs(b) < DIVISION_EPSILON:
            return True, evals
        if test:
            continue  # the |g| test is due already; only a band can still decide
        if a == a and b == b and (math.copysign(1.0, a) > 0.0) != (math.copysign(1.0, b) > 0.0):
            test = True
            continue
        m = point_value_range(codes, args, starts[q], stops[q], wox + t * wdx, woy + t * wdy, woz + t * wdz, stack)
        evals += 1
        test = abs(m) < DIVISION_EPSILON
    if not test:
        return False, evals
    near = max(abs(_g(codes, args, stack, wox, woy, woz, wdx, wdy, wdz, t - tol, iso)),
               abs(_g(codes, args, stack, wox, woy, woz, wdx, wdy, wdz, t + tol, iso)))
    far = max(abs(_g(codes, args, stack, wox, woy, woz, wdx, wdy, wdz, t - 4.0 * tol, iso)),
              abs(_g(codes, args, stack, wox, woy, woz, wdx, wdy, wdz, t + 4.0 * tol, iso)))
    evals += 4
    return not near < far, evals


#: Probes towards a pole bracket's end at most, per side (:func:`hugging_root`): distances of
#: the neighbouring pair's width halved down to two split widths (0.25 / 2e-5 of a cell: 14).
PROBES = 16


@njit()
def _probe_side(codes, args, stack, wox, woy, woz, wdx, wdy, wdz, end, w, direction, g_far, iso, tol, qt, qg, n):
    """Probes of g at ``end + direction · w · 2**-m``, m = 1, 2, … (towards a pole bracket's
    end ``end``; ``g_far``: g at distance ``w``, NaN if not known), appended to ``qt``/``qg``
    from ``n``, until the distance falls below two ``tol``, or ``|g|`` has not shrunk since the
    point before, its sign kept (the pole's ``c / distance`` grows towards the pole and outgrows a
    smooth part of the same sign; a root pair closer needs a smooth part of the other sign that
    outgrows it, and shrinks ``|g|`` on the way), or – walking along the ray – at the first sign
    change.  Returns ``(n, evaluations)``."""
    evals = 0
    dist = 0.5 * w
    prev = g_far
    for _ in range(PROBES):
        if not dist > 2.0 * tol or n >= qt.shape[0]:
            break
        t = end + direction * dist
        g = _g(codes, args, stack, wox, woy, woz, wdx, wdy, wdz, t, iso)
        evals += 1
        qt[n] = t
        qg[n] = g
        n += 1
        if prev == prev:
            if (g > 0.0) == (prev > 0.0):
                if abs(g) >= abs(prev):
                    break
            elif direction < 0.0:
                break  # along the ray: the first sign change is the first root's
        prev = g
        dist *= 0.5
    return n, evals


@njit()
def hugging_root(codes, args, stack, wox, woy, woz, wdx, wdy, wdz, a, b, ga, gb, pole_a, pole_b, iso, steps, tol,
                 qt, qg):
    """The first root in ``[a, b]`` – a pair of points with no sign change of g, beside a pole
    bracket at ``a`` (``pole_a``) and/or at ``b`` (``pole_b``) – of a root *pair* hugging the
    pole: g probed at distances halving towards each pole end (:func:`_probe_side`; with both,
    each side from the middle), the first sign change between neighbouring probes bisected
    (:func:`bracket_root`, trusted: no denominator changes sign in the pair).

    Where a root sheet meets a pole sheet, a root of the smooth part and a root hugging the pole
    can lie between a sample and the pole bracket (``bench.poles`` tree 16: ``(x/(z) + z³)(x/y −
    x² − C)``, roots 0.017 and 0.005 cells before the pole ``y = 0``): the pair's ends have the
    same sign and the samples see neither.  A pure pole costs one probe a side.

    Returns ``(t, evaluations)`` (``inf``: none).
    """
    n = 0
    evals = 0
    half = pole_a and pole_b
    w = 0.5 * (b - a) if half else b - a
    if pole_a:
        n, ev = _probe_side(codes, args, stack, wox, woy, woz, wdx, wdy, wdz, a, w, 1.0, np.nan if half else gb, iso,
                            tol, qt, qg, n)
        evals += ev
    if pole_b:
        n, ev = _probe_side(codes, args, stack, wox, woy, woz, wdx, wdy, wdz, b, w, -1.0, np.nan if half else ga, iso,
                            tol, qt, qg, n)
        evals += ev
    # In ray order (insertion sort: at most 2 * PROBES).
    for i in range(1, n):
        t = qt[i]
        g = qg[i]
        j = i - 1
        while j >= 0 and qt[j] > t:
            qt[j + 1] = qt[j]
            qg[j + 1] = qg[j]
            j -= 1
        qt[j + 1] = t
        qg[j + 1] = g
    lo = a
    g_lo = ga
    for i in range(n + 1):
        hi = qt[i] if i < n else b
        g_hi = qg[i] if i < n else gb
        if (g_hi > 0.0) != (g_lo > 0.0):
            root, ev = bracket_root(codes, args, stack, wox, woy, woz, wdx, wdy, wdz, lo, hi, g_lo, g_hi, iso, steps,
                                    tol, True)
            evals += ev
            if root < _INF:
                return root, evals
        lo = hi
        g_lo = g_hi
    return _INF, evals


@njit()
def segment_root(codes, args, dens, scratch, wox, woy, woz, wdx, wdy, wdz, ta, tb, iso, nsub, steps, tol):
    """The first root of ``g(t) = f(o + t d) − τ`` on ``[ta, tb]`` (world ray ``o + t d``).

    ``g`` is sampled at ``nsub + 1`` evenly spaced points; a sign change between neighbours is a
    bracket, decided by :func:`bracket_root` (a root, or a pole or a jump).  Sides are ``g > 0``
    and ``g <= 0`` (NaN on the ``<=`` side), as in the analytic renderer's search.

    Poles split the samples (``dens`` given): the class of every denominator is recorded at the
    samples by the one evaluation of f (``_tape_kernels.run_points_sites``); between two
    neighbouring points where a denominator's class differs and its sign changes, its zero is
    bisected on the denominator's own program (:func:`denominator_zero`) to a bracket of
    ``tol``, whose two ends become points too (g and the classes evaluated there), and the new
    neighbours are tested again – so a nested denominator that changes sign twice between two
    samples, around an inner one's zero, is split at too.  A sign change between two points of
    which one is a pole bracket's end is a root (:func:`bracket_root`'s ``trusted``: no
    denominator changes sign between them); the pole bracket's own sign change is a root only
    where ``|g|`` at both its ends is below half its smaller value at the neighbouring points
    (a removable singularity; a pole's ``|g|`` grows towards it – no bisection needed, the
    bracket is already no wider than ``tol``) – beside another pole bracket (no reference
    there) where :func:`pole_at` finds none at its bisected sign change.  A zero within a
    ``tol`` of a point makes that point the bracket's end (one new point, a ``tol`` off the zero
    on the other side); a pair too short for that is left untested (the halving test decides).  So a root that hugs a pole closer
    than the samples (both sign changes between the same two samples, neither seen) is found,
    and a root at a removable singularity (the pole bracket's own sign change, ``|g|``
    shrinking) is kept.  At most ``SPLITS`` pole brackets between two samples.

    ``dens = (sites, starts, stops)``: ``sites`` (len(codes),) int64 as ``run_points_sites``'
    (empty: no split), denominator ``q`` is ``codes[starts[q]:stops[q]]``.

    ``scratch = (stack, block_stack, ts, xs, ys, zs, gs, crow, split)``: the point interpreter's
    stack (depth,), and for the samples – evaluated :data:`CHUNK_SAMPLES` at a time by the block interpreter
    (``_tape_kernels.run_points`` / ``run_points_sites``, bit-identical) – its stack (depth, m),
    (m,) arrays, ``m >= nsub + 1``, the class rows (m, ceil(q / 4)) uint8 (a sample per row, as
    the voxeliser's); ``split`` – see :func:`split_scratch`.

    Returns ``(t, evaluations, poles, splits)``: the root (``inf``: none), the program's point
    evaluations (the denominators' included), the brackets rejected, and the pole brackets split
    out.
    """
    stack, block_stack, ts, xs, ys, zs, gs, crow, split = scratch
    pt, pg, pc, ppole, e2, o2, c2, stack2, qt, qg = split
    sites, starts, stops = dens
    nden = starts.shape[0] if sites.shape[0] != 0 else 0
    pmax = pt.shape[0]
    nw = (nden + 3) // 4
    npts = nsub + 1
    for q in range(npts):
        tq = tb if q == nsub else ta + (tb - ta) * (q / nsub)
        ts[q] = tq
        xs[q] = wox + tq * wdx
        ys[q] = woy + tq * wdy
        zs[q] = woz + tq * wdz
    # The samples are evaluated a block of CHUNK_SAMPLES at a time, as the search reaches them:
    # the first root found ends the search, and the samples past it are never needed (the same
    # per-point arithmetic whatever the block, so the same bits).
    done = 0
    evals = 0
    poles = 0
    splits = 0
    for q in range(1, nsub + 1):
        if q >= done:
            stop = min(done + CHUNK_SAMPLES, npts)
            if nden == 0:
                run_points(codes, args, xs[done:stop], ys[done:stop], zs[done:stop], block_stack, gs[done:stop])
            else:
                for w in range(nw):
                    for r in range(done, stop):
                        crow[r, w] = 0
                run_points_sites(codes, args, sites, xs[done:stop], ys[done:stop], zs[done:stop], block_stack,
                                 gs[done:stop], crow[done:stop, :nw])
            evals += stop - done
            done = stop
        # The points between samples q − 1 and q: the two samples, and the pole brackets' ends.
        pt[0] = ts[q - 1]
        pg[0] = gs[q - 1] - iso
        pt[1] = ts[q]
        pg[1] = gs[q] - iso
        for w in range(nw):
            pc[w, 0] = crow[q - 1, w]
            pc[w, 1] = crow[q, w]
        ppole[0] = 0
        npt = 2
        k = 0
        while nden > 0 and k < npt - 1:
            if ppole[k] != 0:
                k += 1
                continue
            if npt + 2 > pmax:
                # The scratch is full: a pair whose classes differ is left untested (2), and
                # decided by the halving test, not trusted as free of poles.
                for d in range(nden):
                    w = d // 4
                    shift = 2 * (d % 4)
                    if ((pc[w, k] >> shift) & 3) != ((pc[w, k + 1] >> shift) & 3):
                        ppole[k] = 2
                        break
                k += 1
                continue
            found = False
            near = False  # a denominator's zero within a bracket's width of a point: untested
            for d in range(nden):
                w = d // 4
                shift = 2 * (d % 4)
                if ((pc[w, k] >> shift) & 3) == ((pc[w, k + 1] >> shift) & 3):
                    continue
                ta_ = pt[k]
                tb_ = pt[k + 1]
                d_a = point_value_range(codes, args, starts[d], stops[d], wox + ta_ * wdx, woy + ta_ * wdy,
                                        woz + ta_ * wdz, stack)
                d_b = point_value_range(codes, args, starts[d], stops[d], wox + tb_ * wdx, woy + tb_ * wdy,
                                        woz + tb_ * wdz, stack)
                evals += 2
                if d_a != d_a or d_b != d_b or (math.copysign(1.0, d_a) > 0.0) == (math.copysign(1.0, d_b) > 0.0):
                    continue  # into or out of the guard band, or NaN: no sign change to split at
                lo, hi, ev = denominator_zero(codes, args, starts[d], stops[d], stack, wox, woy, woz, wdx, wdy,
                                              wdz, ta_, tb_, d_a, d_b, tol)
                evals += ev
                # The pole bracket's ends a width off the zero (Illinois lands on a linear
                # denominator's zero itself, where the protected division divides 0 by eps – at a
                # removable singularity a value its neighbours do not have).
                inside_lo = lo - tol > ta_
                inside_hi = hi + tol < tb_
                if inside_lo and inside_hi:
                    lo -= tol
                    hi += tol
                    add = 2
                elif inside_lo and lo - 2.0 * tol > ta_:
                    # The zero is within a width of the pair's right end (a sample on y = 0 of
                    # y/(b/y), stress trees 1320 and 5380): that point is the pole bracket's right
                    # end, and one point a width off the zero on this side its left – the other
                    # sample, not the point on the zero, stays its neighbour (the reference of
                    # the removable-singularity test).
                    lo -= tol
                    hi = lo
                    add = -1
                elif inside_hi and hi + 2.0 * tol < tb_:
                    hi += tol  # the mirror image: the zero within a width of the left end
                    lo = hi
                    add = 1
                else:
                    # Both ends within a width of the zero: nothing to split.  The pair holds a
                    # denominator's sign change, so it is not free of poles by its ends' classes:
                    # untested (2), the halving test decides it, not trusted.
                    near = True
                    continue
                # g and the classes at the new points, by the same interpreter (one point: twice).
                e2[0, 0] = wox + lo * wdx
                e2[1, 0] = woy + lo * wdy
                e2[2, 0] = woz + lo * wdz
                e2[0, 1] = wox + hi * wdx
                e2[1, 1] = woy + hi * wdy
                e2[2, 1] = woz + hi * wdz
                for w2 in range(nw):
                    c2[0, w2] = 0
                    c2[1, w2] = 0
                run_points_sites(codes, args, sites, e2[0], e2[1], e2[2], stack2, o2, c2)
                evals += 2
                room = 2 if add == 2 else 1  # the new points after k (add = ±1: one)
                for r in range(npt - 1, k, -1):
                    pt[r + room] = pt[r]
                    pg[r + room] = pg[r]
                    ppole[r + room] = ppole[r]
                    for w2 in range(nw):
                        pc[w2, r + room] = pc[w2, r]
                if add == 2:
                    pt[k + 1] = lo
                    pg[k + 1] = o2[0] - iso
                    pt[k + 2] = hi
                    pg[k + 2] = o2[1] - iso
                    for w2 in range(nw):
                        pc[w2, k + 1] = c2[0, w2]
                        pc[w2, k + 2] = c2[1, w2]
                    ppole[k + 2] = ppole[k]
                    ppole[k] = 0
                    ppole[k + 1] = 1
                    npt += 2
                else:
                    pt[k + 1] = lo
                    pg[k + 1] = o2[0] - iso
                    for w2 in range(nw):
                        pc[w2, k + 1] = c2[0, w2]
                    # The pole bracket is the pair beside the point the zero is at.
                    ppole[k] = 1 if add == 1 else 0
                    ppole[k + 1] = 0 if add == 1 else 1
                    npt += 1
                splits += 1
                found = True
                break
            if not found:
                if near:
                    ppole[k] = 2
                k += 1
        for k in range(npt - 1):
            if (pg[k + 1] > 0.0) != (pg[k] > 0.0):
                if ppole[k] == 1:
                    # A pole bracket (no wider than tol): a root only where |g| at its ends is
                    # below half its smaller value at the neighbouring points (a removable
                    # singularity shrinks towards the denominator's zero, a pole grows) – and
                    # neither neighbour is another pole bracket's end (|g| there is that pole's,
                    # no reference: poles side by side, 1/((x − a)(x − b)…)).  Beside another
                    # pole bracket the sign change is bisected and decided where it lies, by
                    # pole_at (|g| at ± tol against ± 4 tol): stress tree 1179, C/(z/(a + z) +
                    # y^b), has the outer denominator's pole 0.016 of a cell before z = −a, where
                    # z/(a + z) is a pole but f = C (a + z)/(z + y^b (a + z)) a simple root.
                    beside = (k >= 2 and ppole[k - 2] == 1) or (k + 2 < npt - 1 and ppole[k + 2] == 1)
                    # A pole bracket ending on a sample (its zero within a width of it) has a
                    # neighbour on one side only.
                    ref = _INF
                    if k >= 1:
                        ref = abs(pg[k - 1])
                    if k + 2 <= npt - 1:
                        ref = min(ref, abs(pg[k + 2]))
                    if not beside and not max(abs(pg[k]), abs(pg[k + 1])) < 0.5 * ref:
                        poles += 1
                        continue
                    root, ev = bracket_root(codes, args, stack, wox, woy, woz, wdx, wdy, wdz, pt[k], pt[k + 1],
                                            pg[k], pg[k + 1], iso, steps, tol, True)
                    evals += ev
                    # Checked where it lies too: a weak pole (c/D with a small c) passes the
                    # neighbours' test where f's smooth part is large (stress tree 5437).
                    pole, ev = pole_at(codes, args, starts, stops, nden, stack, wox, woy, woz, wdx, wdy, wdz, root,
                                       tol, iso)
                    evals += ev
                    if not pole:
                        return root, evals, poles, splits
                    poles += 1
                    continue
                # Beside a pole bracket, a pair that passed the class test holds no pole by its
                # ends' classes (an untested pair, 2, may: the halving test decides it).
                root, ev = bracket_root(codes, args, stack, wox, woy, woz, wdx, wdy, wdz, pt[k], pt[k + 1], pg[k],
                                        pg[k + 1], iso, steps, tol, npt > 2 and ppole[k] == 0)
                evals += ev
                if root < _INF:
                    pole, ev = pole_at(codes, args, starts, stops, nden, stack, wox, woy, woz, wdx, wdy, wdz, root,
                                       tol, iso)
                    evals += ev
                    if not pole:
                        return root, evals, poles, splits
                poles += 1
            elif ppole[k] == 0 and ((k > 0 and ppole[k - 1] == 1) or (k + 1 < npt - 1 and ppole[k + 1] == 1)):
                # No sign change beside a pole bracket: a root pair may hug the pole.
                root, ev = hugging_root(codes, args, stack, wox, woy, woz, wdx, wdy, wdz, pt[k], pt[k + 1], pg[k],
                                        pg[k + 1], k > 0 and ppole[k - 1] == 1,
                                        k + 1 < npt - 1 and ppole[k + 1] == 1, iso, steps, tol, qt, qg)
                evals += ev
                if root < _INF:
                    pole, ev = pole_at(codes, args, starts, stops, nden, stack, wox, woy, woz, wdx, wdy, wdz, root,
                                       tol, iso)
                    evals += ev
                    if not pole:
                        return root, evals, poles, splits
                    poles += 1
    return _INF, evals, poles, splits


@njit()
def split_scratch(depth, nden):
    """``segment_root``'s scratch for the pole split: the points between two samples (times,
    g, classes, whether the pair from a point to the next is a pole bracket), the two-point
    evaluation's coordinates, values, classes and stack, and :func:`hugging_root`'s probes
    (times, g)."""
    nw = max((nden + 3) // 4, 1)
    pmax = 2 * SPLITS + 2
    return (np.empty(pmax), np.empty(pmax), np.empty((nw, pmax), dtype=np.uint8), np.empty(pmax, dtype=np.uint8),
            np.empty((3, 2)), np.empty(2), np.empty((2, nw), dtype=np.uint8), np.empty((max(depth, 1), 2)),
            np.empty(2 * PROBES), np.empty(2 * PROBES))


@njit()
def cell_may_hold_pole(codes, args, dens, bounds, i, j, k):
    """Whether some denominator's interval bound on cell ``(i, j, k)`` holds 0 (as
    :func:`interval_cells` bounds a cell: its box widened by a millionth of a cell).

    ``dens = (sites, starts, stops)``; ``bounds = (same, slo, shi, snan, spz, snz, ox, oy, oz,
    hx, hy, hz)`` – ``dsr.analytic.same_operands`` of the program, the interval interpreter's
    scratch (depth,) each, and the grid's origin and spacing.
    """
    same, slo, shi, snan, spz, snz, ox, oy, oz, hx, hy, hz = bounds
    _sites, starts, stops = dens
    xlo = ox + i * hx - 1e-6 * hx
    xhi = ox + (i + 1) * hx + 1e-6 * hx
    ylo = oy + j * hy - 1e-6 * hy
    yhi = oy + (j + 1) * hy + 1e-6 * hy
    zlo = oz + k * hz - 1e-6 * hz
    zhi = oz + (k + 1) * hz + 1e-6 * hz
    for q in range(starts.shape[0]):
        a = starts[q]
        b = stops[q]
        lo, hi, _nan, _pz, _nz = interval_box(codes[a:b], args[a:b], same[a:b], xlo, xhi, ylo, yhi, zlo, zhi,
                                              slo, shi, snan, spz, snz)
        if lo <= 0.0 and hi >= 0.0:
            return True
    return False


@njit()
def verified_cast(flat, cand, grid, kinds, codes, args, dens, scratch, ox, oy, oz, dx, dy, dz, wox, woy, woz,
                  wdx, wdy, wdz, tstart, tlimit, iso, exact, per_cell, steps, tally, bounds):
    """:func:`dsr._kernels.cast` with every hit in a flagged cell (``kinds[i, j, k] != 0``)
    checked on the true field (see the module notes).

    ``o``/``d`` the ray in index space (as ``cast``'s), ``wo``/``wd`` the same ray in world
    space (the program's coordinates; one ``t`` for both).  ``tally`` (NV,) int64 is incremented:
    the ray caster's work (columns ``V_CELLS``, ``V_TRANSVERSE``, ``V_BLOCKS``) and the
    verification's (``V_TESTED`` … ``V_EVALUATIONS``).

    The true field is searched on the hit cell's segment widened by one cell's crossing
    (``1 / max |d|``) on either side, never before the ray's origin, the exit of a cell passed
    through, or the end of an earlier window: the grid's
    surface near a pole is displaced from the true one, whose root may lie in the cell before
    or after.  ``per_cell`` samples per cell crossing; ``steps`` bisections (see
    :func:`segment_root`).

    Returns ``(t, i, j, k)``: the hit (``inf``: none) and its cell (the root's, when a root
    moved it).
    """
    t, i, j, k, nc, nt, nb = cast(flat, cand, grid, ox, oy, oz, dx, dy, dz, tstart, tlimit, iso, exact)
    tally[V_CELLS] += nc
    tally[V_TRANSVERSE] += nt
    tally[V_BLOCKS] += nb
    # The search windows start at the ray's origin, not at ``tstart``: where the march starts
    # is the acceleration's business (the tiles' start depths), the true field's roots are not.
    t_from = 0.0
    big = max(abs(dx), abs(dy), abs(dz))
    crossing = 1.0 / big if big > 0.0 else 0.0
    searched = -_INF  # g has no root before this (searched in an earlier round)
    pole_shown = False  # the last window showed a pole (a rejected sign change or a split)
    # Every round leaves the flagged cell for a later one, so the cells of the box bound it.
    nrounds = kinds.shape[0] + kinds.shape[1] + kinds.shape[2] + 3
    for rnd in range(nrounds):
        if not t < _INF:
            break
        kind = kinds[i, j, k]
        if kind == 0:
            # After a rejection the march lands in cells the first pass never hit, whose
            # denominators verify_pass did not bound (interval_cells): bound them here – a pole
            # sheet beside a rejected one is otherwise kept unchecked (bench.poles trees 73, 94).
            if rnd == 0 or dens[1].shape[0] == 0 or not cell_may_hold_pole(codes, args, dens, bounds, i, j, k):
                break
            kind = WEAK_KIND
        tally[V_TESTED] += 1
        ta, tb = cell_segment(ox, oy, oz, dx, dy, dz, i, j, k)
        ta = max(ta, t_from)
        if not ta <= tb:  # rounding: the hit cell's segment is empty; test around the hit's point
            ta = t
            tb = t
        sa = max(ta - crossing, t_from, searched)
        sb = tb + crossing
        # This window goes on where the last one, which showed a pole, ended (see below).
        after_pole = pole_shown and sa <= searched
        searched = sb
        nsub = min(max(int(math.ceil((sb - sa) / crossing * per_cell)), 2), scratch[2].shape[0] - 1)
        root, ev, npole, nsplit = segment_root(codes, args, dens, scratch, wox, woy, woz, wdx, wdy, wdz, sa, sb,
                                               iso, nsub, steps, 1e-5 * crossing)
        tally[V_EVALUATIONS] += ev
        tally[V_SPLITS] += nsplit
        if root < _INF:
            tally[V_ROOTS] += 1
            nci, ncj, nck = kinds.shape
            ri = min(max(int(math.floor(ox + root * dx)), 0), nci - 1)
            rj = min(max(int(math.floor(oy + root * dy)), 0), ncj - 1)
            rk = min(max(int(math.floor(oz + root * dz)), 0), nck - 1)
            return root, ri, rj, rk
        if npole == 0 and nsplit == 0 and kind >= 3 and t >= sa and not after_pole:
            # A weakly flagged cell (suspect, no pole edge) whose window shows no sign change
            # of the true field and no denominator's sign change: nothing tells the grid's hit
            # from a root pair closer than the samples – keep it, as an unflagged cell would.
            # Not where the hit lies before the window, in an earlier one's stretch (searched,
            # and rejected), nor where the window continues one that showed a pole: the grid's
            # hit is then the pole's, one or two cells on, where its huge samples made the cell
            # suspect (stress trees 1179 and 7260: 16 and 9 pole pixels).
            tally[V_ROOTS] += 1
            return t, i, j, k
        pole_shown = npole > 0 or nsplit > 0
        tally[V_REJECTED] += 1
        # On from the cell's exit.  A start on the exit face may round back into the same cell
        # (a zero-length segment there, no hit); a hit in it again means rounding: step on by
        # a millionth of the segment.
        t_from = tb
        t, i2, j2, k2, nc, nt, nb = cast(flat, cand, grid, ox, oy, oz, dx, dy, dz, t_from, tlimit, iso, exact)
        tally[V_CELLS] += nc
        tally[V_TRANSVERSE] += nt
        tally[V_BLOCKS] += nb
        if t < _INF and i2 == i and j2 == j and k2 == k:
            t_from = tb + 1e-6 * max(tb - ta, 1e-9)
            t, i2, j2, k2, nc, nt, nb = cast(flat, cand, grid, ox, oy, oz, dx, dy, dz, t_from, tlimit, iso,
                                             exact)
            tally[V_CELLS] += nc
            tally[V_TRANSVERSE] += nt
            tally[V_BLOCKS] += nb
            if t < _INF and i2 == i and j2 == j and k2 == k:
                return _INF, -1, -1, -1
        i, j, k = i2, j2, k2
    if not t < _INF:
        return _INF, -1, -1, -1
    return t, i, j, k


@njit()
def _unit01(x):
    # As dsr._kernels._clamp01 (a private name of another module: copied, not imported).
    if x < 0.0:
        return 0.0
    if x > 1.0:
        return 1.0
    return x


@njit(parallel=True)
def render_pixels(field, params, flags, samples, shading, work, verify, pixels, out):
    """Render the listed pixels as :func:`dsr._kernels.render_image` does, every sample's hit
    verified (:func:`verified_cast`).

    field, params, flags, samples, shading : as ``render_image``'s.
    work : (spans, tiles) – ``render_image``'s per-row spans and per-tile start depths.
    verify : (kinds, codes, args, depth, shadow_cand, nsub, steps, dens, same) – the cells to
             verify (uint8, shape of the cells), the program (``Tape.codes``/``args``/``depth``),
             the flat occupancy the shadow rays march (flagged cells masked: a pole casts no
             shadow), samples per cell crossing, bisection steps, the denominators
             ``(sites, starts, stops)`` (:func:`segment_root`; empty ``sites``: none), and the
             program's ``same`` (``dsr.analytic.same_operands``: the unflagged cells the march
             reaches after a rejection are bounded, :func:`cell_may_hold_pole`).
    pixels : (rows, cols) int64 (n,) each – absolute image rows, columns.
    out : (rgba, depth, normals, hit, counters) – the render's band outputs, overwritten at the
          listed pixels (row 0 is image row ``flags[F_ROW0]``), and (n, NV) int64 counters.
    """
    values, flat, cand = field
    offsets, weights = samples
    lights, material = shading
    spans, tiles = work
    kinds, codes, args, depth_, shadow_cand, per_cell, steps, dens, same = verify
    prow, pcol = pixels
    rgba, depth, normals, hit, counters = out
    H = spans.shape[0]
    W = depth.shape[1]
    grid = (np.int64(values.shape[0]), np.int64(values.shape[0] * values.shape[1]),
            flags[F_NBX], flags[F_NBXY], flags[F_SHIFT],
            flags[F_BOX], flags[F_BOX + 1], flags[F_BOX + 2],
            flags[F_BOX + 3], flags[F_BOX + 4], flags[F_BOX + 5])
    row0 = flags[F_ROW0]
    exact = flags[F_EXACT] != 0
    want_rgba = flags[F_RGBA] != 0
    want_normals = flags[F_NORMALS] != 0
    iso = params[P_ISO]
    nsamp = weights.shape[0]
    per_pixel = offsets.shape[0] > 1
    ox0 = params[P_ORIGIN]
    oy0 = params[P_ORIGIN + 1]
    oz0 = params[P_ORIGIN + 2]
    hx = params[P_SPACING]
    hy = params[P_SPACING + 1]
    hz = params[P_SPACING + 2]
    ihx = 1.0 / hx
    ihy = 1.0 / hy
    ihz = 1.0 / hz
    start_margin = 0.5 * min(hx, hy, hz)
    sw = 2.0 / W
    sh = 2.0 / H
    ex = params[P_CAM]
    ey = params[P_CAM + 1]
    ez = params[P_CAM + 2]
    fx = params[P_CAM + 3]
    fy = params[P_CAM + 4]
    fz = params[P_CAM + 5]
    rx_u = params[P_CAM + 6]
    ry_u = params[P_CAM + 7]
    rz_u = params[P_CAM + 8]
    rx_v = params[P_CAM + 9]
    ry_v = params[P_CAM + 10]
    rz_v = params[P_CAM + 11]
    parallel = params[P_CAM + 12] != 0.0
    bg0 = params[P_BACKGROUND]
    bg1 = params[P_BACKGROUND + 1]
    bg2 = params[P_BACKGROUND + 2]
    bg3 = params[P_BACKGROUND + 3]
    shin = material[M_EXPONENT]
    shin_int = int(shin) if (shin == math.floor(shin) and shin <= 1024.0) else -1
    n = prow.shape[0]
    # Scratch per chunk of pixels, not per pixel: its ~16 allocations cost as much as a
    # window's evaluation (every pixel sets what it reads).
    nchunks = (n + CHUNK - 1) // CHUNK
    for chunk in prange(nchunks):
        cap = 16 * per_cell + 1  # samples at most: 16 cell crossings (a window is about 3)
        scratch = (np.empty(max(depth_, 1)), np.empty((max(depth_, 1), cap)), np.empty(cap), np.empty(cap),
                   np.empty(cap), np.empty(cap), np.empty(cap),
                   np.empty((cap, max((dens[1].shape[0] + 3) // 4, 1)), dtype=np.uint8),
                   split_scratch(depth_, dens[1].shape[0]))
        d1 = max(depth_, 1)
        bounds = (same, np.empty(d1), np.empty(d1), np.empty(d1, dtype=np.bool_), np.empty(d1, dtype=np.bool_),
                  np.empty(d1, dtype=np.bool_), ox0, oy0, oz0, hx, hy, hz)
        for p in range(chunk * CHUNK, min(n, chunk * CHUNK + CHUNK)):
            row = prow[p]
            col = pcol[p]
            orow = row - row0
            tally = counters[p]
            if col < spans[row, 0] or col >= spans[row, 1]:
                continue  # render_image cast no ray here: nothing can be hit
            pix = orow * W + col
            trow = row >> TILE_SHIFT
            tcol = col >> TILE_SHIFT
            acc_r = 0.0
            acc_g = 0.0
            acc_b = 0.0
            acc_a = 0.0
            for s in range(nsamp):
                wgt = weights[s]
                po = pix if per_pixel else 0
                uu = (col + offsets[po, s, 0]) * sw - 1.0
                vv = 1.0 - (row + offsets[po, s, 1]) * sh
                rx = uu * rx_u + vv * rx_v
                ry = uu * ry_u + vv * ry_v
                rz = uu * rz_u + vv * rz_v
                if parallel:
                    wox = ex + rx
                    woy = ey + ry
                    woz = ez + rz
                    wdx = fx
                    wdy = fy
                    wdz = fz
                else:
                    wox = ex
                    woy = ey
                    woz = ez
                    wdx = fx + rx
                    wdy = fy + ry
                    wdz = fz + rz
                tally[V_RAYS] += 1
                t, ci, cj, ck = verified_cast(
                    flat, cand, grid, kinds, codes, args, dens, scratch,
                    (wox - ox0) * ihx, (woy - oy0) * ihy, (woz - oz0) * ihz,
                    wdx * ihx, wdy * ihy, wdz * ihz, wox, woy, woz, wdx, wdy, wdz,
                    tiles[trow, tcol, 0] - start_margin, tiles[trow, tcol, 1] + start_margin, iso, exact,
                    per_cell, steps, tally, bounds)
                is_hit = t < _INF
                if s == 0:
                    hit[orow, col] = is_hit
                    if is_hit:
                        depth[orow, col] = t * (wdx * fx + wdy * fy + wdz * fz)
                    else:
                        depth[orow, col] = np.nan
                    if want_normals:
                        normals[orow, col, 0] = np.nan
                        normals[orow, col, 1] = np.nan
                        normals[orow, col, 2] = np.nan
                if not is_hit:
                    acc_r += wgt * bg0
                    acc_g += wgt * bg1
                    acc_b += wgt * bg2
                    acc_a += wgt * bg3
                    continue
                if s == 0:
                    tally[V_HITS] += 1
                need_normal = (want_rgba and wgt > 0.0) or (want_normals and s == 0)
                if not need_normal:
                    continue
                gx_w = wox + t * wdx
                gy_w = woy + t * wdy
                gz_w = woz + t * wdz
                inrm = 1.0 / math.sqrt(wdx * wdx + wdy * wdy + wdz * wdz)
                ux = wdx * inrm
                uy = wdy * inrm
                uz = wdz * inrm
                lu = _unit01((gx_w - ox0) * ihx - ci)
                lv = _unit01((gy_w - oy0) * ihy - cj)
                lw = _unit01((gz_w - oz0) * ihz - ck)
                gx, gy, gz = normal_at(values, flat, ci, cj, ck, lu, lv, lw, hx, hy, hz)
                tally[V_NORMALS] += 1
                gl = math.sqrt(gx * gx + gy * gy + gz * gz)
                if gl > 0.0 and gl < _INF:
                    nx_ = gx / gl
                    ny_ = gy / gl
                    nz_ = gz / gl
                else:
                    nx_ = -ux
                    ny_ = -uy
                    nz_ = -uz
                if want_normals and s == 0:
                    normals[orow, col, 0] = nx_
                    normals[orow, col, 1] = ny_
                    normals[orow, col, 2] = nz_
                if not (want_rgba and wgt > 0.0):
                    continue
                out_r, out_g, out_b, ns, nsp, nc, nt, nb = shade(
                    flat, shadow_cand, grid, params, lights, material, shin_int, exact,
                    gx_w, gy_w, gz_w, nx_, ny_, nz_, ux, uy, uz)
                tally[V_SHADOW] += ns
                tally[V_SPECULAR] += nsp
                tally[V_CELLS] += nc
                tally[V_TRANSVERSE] += nt
                tally[V_BLOCKS] += nb
                acc_r += wgt * out_r
                acc_g += wgt * out_g
                acc_b += wgt * out_b
                acc_a += wgt
            if want_rgba:
                rgba[orow, col, 0] = np.uint8(min(max(acc_r, 0.0), 1.0) * 255.0 + 0.5)
                rgba[orow, col, 1] = np.uint8(min(max(acc_g, 0.0), 1.0) * 255.0 + 0.5)
                rgba[orow, col, 2] = np.uint8(min(max(acc_b, 0.0), 1.0) * 255.0 + 0.5)
                rgba[orow, col, 3] = np.uint8(min(max(acc_a, 0.0), 1.0) * 255.0 + 0.5)


@njit()
def select_pixels(hit, depth, params, kinds, row0, height, grow, chosen):
    """Mark in ``chosen`` (band, W) uint8 the hit pixels whose pixel-centre hit point lies in or
    next to (3×3×3 cells) a flagged cell; with ``grow`` also their eight neighbouring pixels.

    ``hit``/``depth`` the ray caster's band outputs (row 0 is image row ``row0`` of ``height``),
    ``params`` its parameter array (camera at ``P_CAM``, depth = ``t · (d · forward)``).
    """
    band, W = hit.shape
    nci, ncj, nck = kinds.shape
    ihx = 1.0 / params[P_SPACING]
    ihy = 1.0 / params[P_SPACING + 1]
    ihz = 1.0 / params[P_SPACING + 2]
    fx = params[P_CAM + 3]
    fy = params[P_CAM + 4]
    fz = params[P_CAM + 5]
    parallel = params[P_CAM + 12] != 0.0
    for rr in range(band):
        for col in range(W):
            chosen[rr, col] = 0
    for rr in range(band):
        vv = 1.0 - (rr + row0 + 0.5) * (2.0 / height)
        for col in range(W):
            if not hit[rr, col]:
                continue
            uu = (col + 0.5) * (2.0 / W) - 1.0
            rx = uu * params[P_CAM + 6] + vv * params[P_CAM + 9]
            ry = uu * params[P_CAM + 7] + vv * params[P_CAM + 10]
            rz = uu * params[P_CAM + 8] + vv * params[P_CAM + 11]
            if parallel:
                ox, oy, oz = params[P_CAM] + rx, params[P_CAM + 1] + ry, params[P_CAM + 2] + rz
                dx, dy, dz = fx, fy, fz
            else:
                ox, oy, oz = params[P_CAM], params[P_CAM + 1], params[P_CAM + 2]
                dx, dy, dz = fx + rx, fy + ry, fz + rz
            along = dx * fx + dy * fy + dz * fz
            t = depth[rr, col] / along
            fi = (ox + t * dx - params[P_ORIGIN]) * ihx
            fj = (oy + t * dy - params[P_ORIGIN + 1]) * ihy
            fk = (oz + t * dz - params[P_ORIGIN + 2]) * ihz
            if not (math.isfinite(fi) and math.isfinite(fj) and math.isfinite(fk)):
                continue
            ci = min(max(int(math.floor(fi)), 0), nci - 1)
            cj = min(max(int(math.floor(fj)), 0), ncj - 1)
            ck = min(max(int(math.floor(fk)), 0), nck - 1)
            near = False
            for a in range(max(ci - 1, 0), min(ci + 2, nci)):
                for b in range(max(cj - 1, 0), min(cj + 2, ncj)):
                    for c in range(max(ck - 1, 0), min(ck + 2, nck)):
                        if kinds[a, b, c] != 0:
                            near = True
            if near:
                chosen[rr, col] = 1
    if grow:
        for rr in range(band):
            for col in range(W):
                if chosen[rr, col] == 1:
                    for a in range(max(rr - 1, 0), min(rr + 2, band)):
                        for b in range(max(col - 1, 0), min(col + 2, W)):
                            if chosen[a, b] == 0:
                                chosen[a, b] = 2


@njit()
def interval_cells(hit, depth, params, kinds, row0, height, program, dens, tested):
    """Bound the denominators on the cells of the hit pixels whose hit cell is not flagged.

    ``hit``/``depth``/``params``/``row0``/``height`` as :func:`select_pixels`'; ``program =
    (codes, args, same, depth)`` with ``same`` as ``dsr.analytic.same_operands``; ``dens =
    (starts, stops)``.  For each such cell, once (``tested`` (cells) uint8, 0 on entry: not yet),
    every denominator is bounded on the cell's box by interval arithmetic
    (``_interval_kernels.interval_box``); ``tested`` becomes 2 where some bound holds 0 (a pole
    may lie in the cell: a nested denominator's, or one that changes sign twice between two
    samples, which the class test of the grid edges cannot see), else 1.

    Returns the number of cells bounded.
    """
    band, W = hit.shape
    nci, ncj, nck = kinds.shape
    codes, args, same, depth_ = program
    starts, stops = dens
    ihx = 1.0 / params[P_SPACING]
    ihy = 1.0 / params[P_SPACING + 1]
    ihz = 1.0 / params[P_SPACING + 2]
    fx = params[P_CAM + 3]
    fy = params[P_CAM + 4]
    fz = params[P_CAM + 5]
    parallel = params[P_CAM + 12] != 0.0
    d1 = max(depth_, 1)
    slo = np.empty(d1)
    shi = np.empty(d1)
    snan = np.empty(d1, dtype=np.bool_)
    spz = np.empty(d1, dtype=np.bool_)
    snz = np.empty(d1, dtype=np.bool_)
    bounded = 0
    for rr in range(band):
        vv = 1.0 - (rr + row0 + 0.5) * (2.0 / height)
        for col in range(W):
            if not hit[rr, col]:
                continue
            uu = (col + 0.5) * (2.0 / W) - 1.0
            rx = uu * params[P_CAM + 6] + vv * params[P_CAM + 9]
            ry = uu * params[P_CAM + 7] + vv * params[P_CAM + 10]
            rz = uu * params[P_CAM + 8] + vv * params[P_CAM + 11]
            if parallel:
                ox, oy, oz = params[P_CAM] + rx, params[P_CAM + 1] + ry, params[P_CAM + 2] + rz
                dx, dy, dz = fx, fy, fz
            else:
                ox, oy, oz = params[P_CAM], params[P_CAM + 1], params[P_CAM + 2]
                dx, dy, dz = fx + rx, fy + ry, fz + rz
            t = depth[rr, col] / (dx * fx + dy * fy + dz * fz)
            fi = (ox + t * dx - params[P_ORIGIN]) * ihx
            fj = (oy + t * dy - params[P_ORIGIN + 1]) * ihy
            fk = (oz + t * dz - params[P_ORIGIN + 2]) * ihz
            if not (math.isfinite(fi) and math.isfinite(fj) and math.isfinite(fk)):
                continue
            ci = min(max(int(math.floor(fi)), 0), nci - 1)
            cj = min(max(int(math.floor(fj)), 0), ncj - 1)
            ck = min(max(int(math.floor(fk)), 0), nck - 1)
            if kinds[ci, cj, ck] != 0 or tested[ci, cj, ck] != 0:
                continue
            bounded += 1
            # The cell's box, widened by a millionth of a cell: the samples' coordinates were
            # rounded their own way.
            px = 1e-6 * params[P_SPACING]
            py = 1e-6 * params[P_SPACING + 1]
            pz = 1e-6 * params[P_SPACING + 2]
            xlo = params[P_ORIGIN] + ci * params[P_SPACING] - px
            xhi = params[P_ORIGIN] + (ci + 1) * params[P_SPACING] + px
            ylo = params[P_ORIGIN + 1] + cj * params[P_SPACING + 1] - py
            yhi = params[P_ORIGIN + 1] + (cj + 1) * params[P_SPACING + 1] + py
            zlo = params[P_ORIGIN + 2] + ck * params[P_SPACING + 2] - pz
            zhi = params[P_ORIGIN + 2] + (ck + 1) * params[P_SPACING + 2] + pz
            mark = np.uint8(1)
            for q in range(starts.shape[0]):
                a = starts[q]
                b = stops[q]
                lo, hi, _nan, _pz, _nz = interval_box(codes[a:b], args[a:b], same[a:b], xlo, xhi, ylo, yhi,
                                                      zlo, zhi, slo, shi, snan, spz, snz)
                if lo <= 0.0 and hi >= 0.0:
                    mark = np.uint8(2)
                    break
            tested[ci, cj, ck] = mark
    return bounded
