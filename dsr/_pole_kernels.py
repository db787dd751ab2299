"""numba pole-cell test (private; :mod:`dsr.poles` is the public wrapper, and ``ga.poles.pole_mask``
the NumPy twin the tests hold it to, cell for cell and counter for counter).

One sequential pass over the grid finds the crossing edges; the denominators are evaluated once
per end point of a crossing edge (a per-point slot table shares the ends of neighbouring edges),
the tested edges are bracketed and decided one by one with the point interpreter, and the cells
around the pole edges are marked.  Every ``t``, every point and every comparison is the twin's
formula, so the two agree bit for bit.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from ._interval_kernels import interval_box, point_value_range
from ._numba_config import njit
# The field and its denominators are evaluated by the voxeliser's own interpreters (the tape's
# block loop, the interval module's point loop): bit-identical to dsr.tape by construction.
from ._tape_kernels import CLASS_N, CLASS_P, CLASS_Z, run_points
from ._tape_kernels import DIVISION_EPSILON as EPS

#: Whether numba compiles (the wrapper silences NumPy's warnings only for the plain-Python run).
JIT_DISABLED = bool(numba.config.DISABLE_JIT)

# Slots of the counters array (dsr.poles.COUNTER_KEYS names them in this order).
C_CROSSING, C_TESTED, C_POLE_EDGES, C_POLE_CELLS, C_POINTS, C_BOXES = range(6)

#: Cells per axis of the blocks over which each denominator is bounded once.
CELLS = 8

#: The bracket of a zero met at an end point or exactly: this fraction of the edge next to it.
TINY = 2.0**-20


@njit(inline=True)
def _cls(d):
    """P = 1, N = -1, Z = 0 (``|d| < eps``), NaN = 2 (no information)."""
    if math.isnan(d):
        return 2
    if abs(d) < EPS:
        return 0
    return 1 if d > 0 else -1


@njit(inline=True)
def _edge(eax, eidx, e, xs, ys, zs):
    """Edge ``e``: its axis, its first end's index ``(i, j, k)`` and point ``(x0, y0, z0)``, and
    the coordinates ``c0, c1`` of its two ends along its axis."""
    axis = eax[e]
    i, j, k = eidx[e, 0], eidx[e, 1], eidx[e, 2]
    if axis == 0:
        c0, c1 = xs[i], xs[i + 1]
    elif axis == 1:
        c0, c1 = ys[j], ys[j + 1]
    else:
        c0, c1 = zs[k], zs[k + 1]
    return axis, i, j, k, xs[i], ys[j], zs[k], c0, c1


#: Points per block of the denominators' evaluation at the crossing edges' ends.
BLOCK = 512


@njit(inline=True)
def _linspace(lo, hi, n):
    """``numpy.linspace(lo, hi, n)`` bit for bit (``i * step + lo``, the last sample ``hi``), n >= 2."""
    out = np.empty(n)
    step = (hi - lo) / (n - 1)
    for i in range(n):
        out[i] = i * step + lo
    out[n - 1] = hi
    return out


@njit(inline=True)
def _den_class_at(classes, q, i, j, k):
    """Denominator ``q``'s class at sample ``(i, j, k)`` as the voxeliser recorded it, mapped to
    :func:`_cls`'s codes (P = 1, N = -1, Z = 0, NaN = 2)."""
    c = (classes[k, j, i, q >> 2] >> (2 * (q & 3))) & 3
    if c == CLASS_P:
        return 1
    if c == CLASS_N:
        return -1
    if c == CLASS_Z:
        return 0
    return 2


@njit()
def pole_cells(values, box, iso, f_codes, f_args, d_codes, d_args, d_lo, d_hi, d_same, classes, depth, steps,
               mask, counts):
    """Mark the cell kinds of ``values`` in ``mask`` (``(nx-1, ny-1, nz-1)`` uint8, all 0 on entry):
    1 a pole cell (a pole edge, no root edge), 2 a mixed cell (a pole edge and a root edge).

    ``values`` (nx, ny, nz) the samples at ``xs[i], ys[j], zs[k]``, the axes spanning ``box``
    ((3, 2): min, max per axis) as ``numpy.linspace`` spaces them; ``f_*`` the field's program;
    denominator ``q``'s program is ``d_codes[d_lo[q]:d_hi[q]]`` (and ``d_args``); ``d_same``
    the interval tightening flags of ``d_codes``; ``depth`` the largest stack of them all;
    ``classes`` (nz, ny, nx, nw) uint8 the denominators' classes per sample as the voxeliser
    recorded them (``dsr.tape.voxelise_tape(sites=...)``), or ``nw = 0``: then the
    denominators are bounded per block and evaluated at the crossing edges' ends here;
    ``counts`` int64 counters (slots ``C_*``), incremented.
    """
    nx, ny, nz = values.shape
    nd = d_lo.shape[0]
    use_classes = classes.shape[3] > 0
    xs = _linspace(box[0, 0], box[0, 1], nx)
    ys = _linspace(box[1, 0], box[1, 1], ny)
    zs = _linspace(box[2, 0], box[2, 1], nz)
    stack = np.empty(max(depth, 1))
    side = _sides(values, iso)
    b0, b1, b2 = _edge_states(side)
    e0 = b0[: nz * ny * (nx - 1)].reshape((nz, ny, nx - 1))
    e1 = b1[: nz * (ny - 1) * nx].reshape((nz, ny - 1, nx))
    e2 = b2[: (nz - 1) * ny * nx].reshape((nz - 1, ny, nx))
    eax, eidx = _list_edges(b0, b1, b2, nx, ny)
    n = eax.shape[0]
    counts[C_CROSSING] += n
    if n == 0:
        return
    bx = np.empty(BLOCK)
    by = np.empty(BLOCK)
    bz = np.empty(BLOCK)
    bout = np.empty(BLOCK)
    bstack = np.empty((max(depth, 1), BLOCK))
    # The tested edges: the first denominator that changes class (or is in the guard band) on
    # each, and its values at the edge's ends.
    t_edge = np.empty(n, dtype=np.int64)
    t_q = np.empty(n, dtype=np.int64)
    t_da = np.empty(n)
    t_db = np.empty(n)
    nt = 0
    if use_classes:
        # Every sample's classes came with the samples: the class test costs no evaluation.
        for e in range(n):
            axis = eax[e]
            i, j, k = eidx[e, 0], eidx[e, 1], eidx[e, 2]
            i1 = i + (1 if axis == 0 else 0)
            j1 = j + (1 if axis == 1 else 0)
            k1 = k + (1 if axis == 2 else 0)
            for q in range(nd):
                ca = _den_class_at(classes, q, i, j, k)
                cb = _den_class_at(classes, q, i1, j1, k1)
                if ca != 2 and cb != 2 and (ca != cb or ca == 0 or cb == 0):
                    t_edge[nt] = e
                    t_q[nt] = q
                    nt += 1
                    break
        # The chosen denominator's values at the tested edges' ends (the bracket starts from
        # them), in blocks of points per denominator.
        order = _by_denominator(t_q, nt, nd)
        for q in range(nd):
            r0, r1 = order[1][q], order[1][q + 1]
            qa, qb = d_lo[q], d_hi[q]
            for b0 in range(2 * r0, 2 * r1, BLOCK):
                nb = min(BLOCK, 2 * r1 - b0)
                for r in range(nb):
                    e = t_edge[order[0][(b0 + r) // 2]]
                    end = (b0 + r) % 2
                    axis = eax[e]
                    i = eidx[e, 0] + (end if axis == 0 else 0)
                    j = eidx[e, 1] + (end if axis == 1 else 0)
                    k = eidx[e, 2] + (end if axis == 2 else 0)
                    bx[r], by[r], bz[r] = xs[i], ys[j], zs[k]
                run_points(d_codes[qa:qb], d_args[qa:qb], bx[:nb], by[:nb], bz[:nb], bstack, bout)
                for r in range(nb):
                    t = order[0][(b0 + r) // 2]
                    if (b0 + r) % 2 == 0:
                        t_da[t] = bout[r]
                    else:
                        t_db[t] = bout[r]
            counts[C_POINTS] += 2 * (r1 - r0)
    else:
        nt = _tested_by_evaluation(xs, ys, zs, eax, eidx, n, d_codes, d_args, d_lo, d_hi, d_same, depth, t_edge,
                                   t_q, t_da, t_db, bx, by, bz, bout, bstack, counts)
    counts[C_TESTED] += nt
    if nt == 0:
        return
    # Bracket each tested edge's denominator zero (Illinois; see ga.poles._locate), all edges of
    # one denominator at once, one block evaluation per step.
    t_lo = np.empty(nt)
    t_hi = np.empty(nt)
    f_lo = np.empty(nt)
    f_hi = np.empty(nt)
    t_open = np.empty(nt, dtype=np.bool_)
    t_zz = np.empty(nt, dtype=np.bool_)
    t_mid = np.empty(nt)
    for t in range(nt):
        da, db = t_da[t], t_db[t]
        z_lo = abs(da) < EPS
        z_hi = abs(db) < EPS
        t_lo[t] = 0.0
        t_hi[t] = 1.0
        if z_lo and not z_hi:
            t_hi[t] = TINY
        if z_hi and not z_lo:
            t_lo[t] = 1.0 - TINY
        f_lo[t] = da
        f_hi[t] = db
        t_open[t] = not (z_lo or z_hi)
        t_zz[t] = z_lo and z_hi
    order = _by_denominator(t_q, nt, nd)
    todo = np.empty(nt, dtype=np.int64)
    for it in range(steps):
        for q in range(nd):
            qa, qb = d_lo[q], d_hi[q]
            nopen = 0
            for r in range(order[1][q], order[1][q + 1]):
                t = order[0][r]
                if t_open[t]:
                    todo[nopen] = t
                    nopen += 1
            for b0 in range(0, nopen, BLOCK):
                nb = min(BLOCK, nopen - b0)
                for r in range(nb):
                    t = todo[b0 + r]
                    lo, hi, fa, fb = t_lo[t], t_hi[t], f_lo[t], f_hi[t]
                    den = fb - fa
                    mid = 0.5 * (lo + hi)
                    if not (den == 0.0 or it % 3 == 2):
                        mid = lo - fa * (hi - lo) / den
                        if not math.isfinite(mid) or mid <= lo or mid >= hi:
                            mid = 0.5 * (lo + hi)
                    t_mid[t] = mid
                    e = t_edge[t]
                    axis, i, j, k, x0, y0, z0, c0, c1 = _edge(eax, eidx, e, xs, ys, zs)
                    bx[r], by[r], bz[r] = x0, y0, z0
                    c = c0 + mid * (c1 - c0)
                    if axis == 0:
                        bx[r] = c
                    elif axis == 1:
                        by[r] = c
                    else:
                        bz[r] = c
                run_points(d_codes[qa:qb], d_args[qa:qb], bx[:nb], by[:nb], bz[:nb], bstack, bout)
                for r in range(nb):
                    t = todo[b0 + r]
                    dm = bout[r]
                    lo, hi, fa, fb, mid = t_lo[t], t_hi[t], f_lo[t], f_hi[t], t_mid[t]
                    zero = abs(dm) < EPS
                    same = (math.copysign(1.0, dm) < 0) == (math.copysign(1.0, fa) < 0) and not zero
                    if same:
                        t_lo[t], t_hi[t] = mid, hi
                        f_lo[t], f_hi[t] = dm, fb * 0.5
                    elif zero:
                        t_lo[t], t_hi[t] = max(lo, mid - TINY), min(hi, mid + TINY)
                        f_lo[t], f_hi[t] = fa, fb
                    else:
                        t_lo[t], t_hi[t] = lo, mid
                        f_lo[t], f_hi[t] = fa * 0.5, dm
                    if zero or not math.isfinite(dm) or t_hi[t] - t_lo[t] <= TINY:
                        t_open[t] = False
                counts[C_POINTS] += nb
    # f − τ at the brackets' ends, in blocks of points (f is the longest program: evaluated
    # point by point it cost more than the rest of the test).
    g_ends = np.empty(2 * nt)
    for b0 in range(0, 2 * nt, BLOCK):
        nb = min(BLOCK, 2 * nt - b0)
        for r in range(nb):
            t = (b0 + r) // 2
            e = t_edge[t]
            axis = eax[e]
            i, j, k = eidx[e, 0], eidx[e, 1], eidx[e, 2]
            sv = t_lo[t] if (b0 + r) % 2 == 0 else t_hi[t]
            bx[r], by[r], bz[r] = xs[i], ys[j], zs[k]
            if axis == 0:
                bx[r] = xs[i] + sv * (xs[i + 1] - xs[i])
            elif axis == 1:
                by[r] = ys[j] + sv * (ys[j + 1] - ys[j])
            else:
                bz[r] = zs[k] + sv * (zs[k + 1] - zs[k])
        run_points(f_codes, f_args, bx[:nb], by[:nb], bz[:nb], bstack, bout)
        for r in range(nb):
            g_ends[b0 + r] = bout[r] - iso
    counts[C_POINTS] += 2 * nt
    npole = 0
    for t in range(nt):
        e = t_edge[t]
        axis, i, j, k, x0, y0, z0, c0, c1 = _edge(eax, eidx, e, xs, ys, zs)
        g_a = np.float64(values[i, j, k]) - iso
        if axis == 0:
            g_b = np.float64(values[i + 1, j, k]) - iso
        elif axis == 1:
            g_b = np.float64(values[i, j + 1, k]) - iso
        else:
            g_b = np.float64(values[i, j, k + 1]) - iso
        g_lo = g_ends[2 * t]
        g_hi = g_ends[2 * t + 1]
        sides = ((g_lo > 0) == (g_a > 0)) and ((g_hi > 0) == (g_b > 0))
        if t_zz[t]:
            # A denominator zero along a grid line: no zero of D to bracket; bracket the sign
            # change of f itself by bisection (see ga.poles._bisect_f).
            b_lo, b_hi = 0.0, 1.0
            g_lo, g_hi = g_a, g_b
            side_a = g_a > 0
            for _ in range(2 * steps):
                mid = 0.5 * (b_lo + b_hi)
                c = c0 + mid * (c1 - c0)
                if axis == 0:
                    gm = point_value_range(f_codes, f_args, 0, f_codes.shape[0], c, y0, z0, stack) - iso
                elif axis == 1:
                    gm = point_value_range(f_codes, f_args, 0, f_codes.shape[0], x0, c, z0, stack) - iso
                else:
                    gm = point_value_range(f_codes, f_args, 0, f_codes.shape[0], x0, y0, c, stack) - iso
                counts[C_POINTS] += 1
                if (gm > 0) == side_a:
                    b_lo, g_lo = mid, gm
                else:
                    b_hi, g_hi = mid, gm
            sides = True
        # NaN makes the comparisons False: a root edge (never drop a surface on doubtful evidence).
        if sides and abs(g_lo) >= 0.5 * abs(g_a) and abs(g_hi) >= 0.5 * abs(g_b):
            npole += 1
            if axis == 0:
                e0[k, j, i] = 2
            elif axis == 1:
                e1[k, j, i] = 2
            else:
                e2[k, j, i] = 2
    counts[C_POLE_EDGES] += npole
    # Candidate cells: the (up to) four around each pole edge; a candidate is a pole cell (1) when
    # none of its 12 edges is a root edge (crossing, not pole), a mixed cell (2) otherwise.
    cx, cy, cz = nx - 1, ny - 1, nz - 1
    cand = np.empty((4 * npole + 4, 3), dtype=np.int64)
    nc = 0
    for t in range(nt):
        e = t_edge[t]
        axis = eax[e]
        i, j, k = eidx[e, 0], eidx[e, 1], eidx[e, 2]
        st = e0 if axis == 0 else (e1 if axis == 1 else e2)
        if st[k, j, i] != 2:
            continue
        for u in range(2):
            for w in range(2):
                ci, cj, ck = i, j, k
                if axis == 0:
                    cj -= u
                    ck -= w
                elif axis == 1:
                    ci -= u
                    ck -= w
                else:
                    ci -= u
                    cj -= w
                if ci < 0 or cj < 0 or ck < 0 or ci >= cx or cj >= cy or ck >= cz:
                    continue
                if mask[ci, cj, ck] == 0:
                    mask[ci, cj, ck] = 1
                    cand[nc, 0] = ci
                    cand[nc, 1] = cj
                    cand[nc, 2] = ck
                    nc += 1
    kept = 0
    for c in range(nc):
        i, j, k = cand[c, 0], cand[c, 1], cand[c, 2]
        root = False
        for u in range(2):
            for w in range(2):
                if e0[k + w, j + u, i] == 1 or e1[k + w, j, i + u] == 1 or e2[k, j + w, i + u] == 1:
                    root = True
        if root:
            mask[i, j, k] = 2
        else:
            kept += 1
    counts[C_POLE_CELLS] += kept


@njit()
def _by_denominator(t_q, nt, nd):
    """The tested edges ``0 .. nt-1`` ordered by denominator (stable counting sort): ``(order,
    starts)``, denominator ``q``'s edges ``order[starts[q]:starts[q + 1]]``."""
    starts = np.zeros(nd + 1, dtype=np.int64)
    for t in range(nt):
        starts[t_q[t] + 1] += 1
    for q in range(nd):
        starts[q + 1] += starts[q]
    fill = starts[:-1].copy()
    order = np.empty(nt, dtype=np.int64)
    for t in range(nt):
        q = t_q[t]
        order[fill[q]] = t
        fill[q] += 1
    return order, starts


@njit()
def _tested_by_evaluation(xs, ys, zs, eax, eidx, n, d_codes, d_args, d_lo, d_hi, d_same, depth, t_edge, t_q, t_da,
                          t_db, bx, by, bz, bout, bstack, counts):
    """The tested edges when the voxeliser recorded no classes: each denominator bounded per
    block of ``CELLS``³ cells, evaluated at the distinct ends of the crossing edges of the blocks
    where it may change class; fills ``t_*`` and returns their number."""
    nx, ny, nz = xs.shape[0], ys.shape[0], zs.shape[0]
    nd = d_lo.shape[0]
    # The ends' slots in a table of the distinct end points, where each denominator is
    # evaluated once (neighbouring edges share ends).
    slot = np.full(nx * ny * nz, -1, dtype=np.int32)
    ends = np.empty((n, 2), dtype=np.int64)
    px = np.empty(2 * n, dtype=np.int64)
    npts = 0
    for e in range(n):
        axis = eax[e]
        i, j, k = eidx[e, 0], eidx[e, 1], eidx[e, 2]
        for end in range(2):
            ii = i + (end if axis == 0 else 0)
            jj = j + (end if axis == 1 else 0)
            kk = k + (end if axis == 2 else 0)
            flat = ii + nx * (jj + ny * kk)
            if slot[flat] < 0:
                slot[flat] = npts
                px[npts] = flat
                npts += 1
            ends[e, end] = slot[flat]
    # Which denominators can change class in which block of ``CELLS``³ cells: one interval
    # bound of D over the block's box (it holds every value the point interpreter computes
    # there).  D bounded away from the guard band, NaN-free, has no tested edge in the block and
    # is not evaluated at its points – most of the surface lies far from most denominators' zeros.
    nbx = (nx - 1) // CELLS + 1  # an edge along y or z may start at i = nx - 1
    nby = (ny - 1) // CELLS + 1
    nbz = (nz - 1) // CELLS + 1
    need = np.zeros((nd, nbx * nby * nbz), dtype=np.int8)  # 0 not yet bounded, 1 evaluate, 2 safe
    eblk = np.empty(n, dtype=np.int64)
    slo = np.empty(max(depth, 1))
    shi = np.empty(max(depth, 1))
    snan = np.empty(max(depth, 1), dtype=np.bool_)
    spz = np.empty(max(depth, 1), dtype=np.bool_)
    snz = np.empty(max(depth, 1), dtype=np.bool_)
    for e in range(n):
        bi, bj, bk = eidx[e, 0] // CELLS, eidx[e, 1] // CELLS, eidx[e, 2] // CELLS
        blk = bi + nbx * (bj + nby * bk)
        eblk[e] = blk
        if need[0, blk] != 0:
            continue
        i0, j0, k0 = bi * CELLS, bj * CELLS, bk * CELLS
        i1, j1, k1 = min(i0 + CELLS, nx - 1), min(j0 + CELLS, ny - 1), min(k0 + CELLS, nz - 1)
        for q in range(nd):
            q0, q1 = d_lo[q], d_hi[q]
            lo, hi, may_nan, _, _ = interval_box(d_codes[q0:q1], d_args[q0:q1], d_same[q0:q1], xs[i0], xs[i1],
                                                 ys[j0], ys[j1], zs[k0], zs[k1], slo, shi, snan, spz, snz)
            away = lo <= hi and (lo >= EPS or hi <= -EPS)
            need[q, blk] = 2 if away and not may_nan else 1
        counts[C_BOXES] += nd
    dv = np.empty((nd, npts))
    mark = np.full(npts, -1, dtype=np.int64)
    todo = np.empty(npts, dtype=np.int64)
    for q in range(nd):
        nt = 0
        for e in range(n):
            if need[q, eblk[e]] != 1:
                continue
            for end in range(2):
                p = ends[e, end]
                if mark[p] != q:
                    mark[p] = q
                    todo[nt] = p
                    nt += 1
        qa, qb = d_lo[q], d_hi[q]
        for b0 in range(0, nt, BLOCK):
            nb = min(BLOCK, nt - b0)
            for r in range(nb):
                flat = px[todo[b0 + r]]
                bx[r] = xs[flat % nx]
                by[r] = ys[(flat // nx) % ny]
                bz[r] = zs[flat // (nx * ny)]
            run_points(d_codes[qa:qb], d_args[qa:qb], bx[:nb], by[:nb], bz[:nb], bstack, bout)
            for r in range(nb):
                dv[q, todo[b0 + r]] = bout[r]
        counts[C_POINTS] += nt
    nt = 0
    for e in range(n):
        for q in range(nd):
            if need[q, eblk[e]] != 1:
                continue
            ca = _cls(dv[q, ends[e, 0]])
            cb = _cls(dv[q, ends[e, 1]])
            if ca != 2 and cb != 2 and (ca != cb or ca == 0 or cb == 0):
                t_edge[nt] = e
                t_q[nt] = q
                t_da[nt] = dv[q, ends[e, 0]]
                t_db[nt] = dv[q, ends[e, 1]]
                nt += 1
                break
    return nt


# The passes over the whole grid are separate functions: compiled on their own, their loops
# vectorise (inside the long kernel they did not, and cost twice as much).
@njit()
def _sides(values, iso):
    """Sides (nz, ny, nx) uint8: 0 f <= τ, 1 f > τ, 2 NaN – an edge crosses exactly when its ends'
    sides sum to 1 (a NaN end never does), so the edge pass is branch-free and NaN needs none."""
    nx, ny, nz = values.shape
    side = np.empty((nz, ny, nx), dtype=np.uint8)
    for k in range(nz):
        for j in range(ny):
            for i in range(nx):
                v = np.float64(values[i, j, k])
                side[k, j, i] = np.uint8(v > iso) + np.uint8(2) * np.uint8(v != v)
    return side


@njit()
def _edge_states(side):
    """Edge states of the three axes, 1 crossing, 0 not: flat buffers of the (nz, ny, nx - 1),
    (nz, ny - 1, nx), (nz - 1, ny, nx) grids padded with zeros to whole 8-byte words (the
    listing skips 8 edges at once)."""
    nz, ny, nx = side.shape
    s0, s1, s2 = nz * ny * (nx - 1), nz * (ny - 1) * nx, (nz - 1) * ny * nx
    b0 = np.zeros((s0 + 7) // 8 * 8, dtype=np.uint8)
    b1 = np.zeros((s1 + 7) // 8 * 8, dtype=np.uint8)
    b2 = np.zeros((s2 + 7) // 8 * 8, dtype=np.uint8)
    e0 = b0[:s0].reshape((nz, ny, nx - 1))
    e1 = b1[:s1].reshape((nz, ny - 1, nx))
    e2 = b2[:s2].reshape((nz - 1, ny, nx))
    for k in range(nz):
        for j in range(ny):
            for i in range(nx - 1):
                e0[k, j, i] = np.uint8(side[k, j, i] + side[k, j, i + 1] == 1)
        for j in range(ny - 1):
            for i in range(nx):
                e1[k, j, i] = np.uint8(side[k, j, i] + side[k, j + 1, i] == 1)
    for k in range(nz - 1):
        for j in range(ny):
            for i in range(nx):
                e2[k, j, i] = np.uint8(side[k, j, i] + side[k + 1, j, i] == 1)
    return b0, b1, b2


@njit()
def _list_edges(b0, b1, b2, nx, ny):
    """The crossing edges as a list: axis (n,) and first end (n, 3); whole zero words skipped."""
    n = 0
    for axis in range(3):
        buf = b0 if axis == 0 else (b1 if axis == 1 else b2)
        words = buf.view(np.uint64)
        for w in range(words.shape[0]):
            if words[w] != 0:
                for f in range(8 * w, 8 * w + 8):
                    n += int(buf[f])
    eax = np.empty(n, dtype=np.int64)
    eidx = np.empty((n, 3), dtype=np.int64)
    m = 0
    for axis in range(3):
        buf = b0 if axis == 0 else (b1 if axis == 1 else b2)
        sx = nx - 1 if axis == 0 else nx
        sy = ny - 1 if axis == 1 else ny
        words = buf.view(np.uint64)
        # (i, j, k) of the word's first edge, carried along (integer division per edge cost
        # more than the rest of the listing).
        i, j, k = 0, 0, 0
        for w in range(words.shape[0]):
            if words[w] != 0:
                ii, jj, kk = i, j, k
                for f in range(8 * w, 8 * w + 8):
                    if buf[f] != 0:
                        eax[m] = axis
                        eidx[m, 0] = ii
                        eidx[m, 1] = jj
                        eidx[m, 2] = kk
                        m += 1
                    ii += 1
                    if ii == sx:
                        ii = 0
                        jj += 1
                        if jj == sy:
                            jj = 0
                            kk += 1
            i += 8
            while i >= sx:
                i -= sx
                j += 1
                if j == sy:
                    j = 0
                    k += 1
    return eax, eidx
