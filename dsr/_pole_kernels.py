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

import numpy as np

from ._interval_kernels import interval_box, point_value_range
from ._numba_config import njit
# The field and its denominators are evaluated by the voxeliser's own interpreters (the tape's
# block loop, the interval module's point loop): bit-identical to dsr.tape by construction.
from ._tape_kernels import DIVISION_EPSILON as EPS
from ._tape_kernels import run_points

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


@njit()
def pole_cells(values, box, iso, f_codes, f_args, d_codes, d_args, d_same, d_starts, depth, steps, mask, counts):
    """Mark the cell kinds of ``values`` in ``mask`` (``(nx-1, ny-1, nz-1)`` uint8, all 0 on entry):
    1 a pole cell (a pole edge, no root edge), 2 a mixed cell (a pole edge and a root edge).

    ``values`` (nx, ny, nz) the samples at ``xs[i], ys[j], zs[k]``, the axes spanning ``box``
    ((3, 2): min, max per axis) as ``numpy.linspace`` spaces them; ``f_*`` the field's program;
    ``d_*`` the denominators' programs concatenated, denominator ``q`` at
    ``d_starts[q]:d_starts[q + 1]``; ``depth`` the largest stack of them all; ``counts`` int64
    counters (slots ``C_*``), incremented.
    """
    nx, ny, nz = values.shape
    nd = d_starts.shape[0] - 1
    xs = _linspace(box[0, 0], box[0, 1], nx)
    ys = _linspace(box[1, 0], box[1, 1], ny)
    zs = _linspace(box[2, 0], box[2, 1], nz)
    stack = np.empty(max(depth, 1))
    # Sides (1: f > τ, 0: f <= τ or NaN) in one branch-free pass; NaN points are rare and
    # cleared from the edges afterwards, only if there are any.
    side = np.empty((nz, ny, nx), dtype=np.int8)
    nan_seen = False
    for k in range(nz):
        for j in range(ny):
            for i in range(nx):
                v = np.float64(values[i, j, k])
                side[k, j, i] = v > iso
                nan_seen |= v != v
    # Edge states: 0 not crossing, 1 crossing (a root edge unless found to be a pole), 2 pole.
    e0 = np.empty((nz, ny, nx - 1), dtype=np.int8)
    e1 = np.empty((nz, ny - 1, nx), dtype=np.int8)
    e2 = np.empty((nz - 1, ny, nx), dtype=np.int8)
    n = 0
    for k in range(nz):
        for j in range(ny):
            for i in range(nx - 1):
                c = side[k, j, i] ^ side[k, j, i + 1]
                e0[k, j, i] = c
                n += int(c)  # int: an int8 sum would wrap without JIT
        for j in range(ny - 1):
            for i in range(nx):
                c = side[k, j, i] ^ side[k, j + 1, i]
                e1[k, j, i] = c
                n += int(c)  # int: an int8 sum would wrap without JIT
    for k in range(nz - 1):
        for j in range(ny):
            for i in range(nx):
                c = side[k, j, i] ^ side[k + 1, j, i]
                e2[k, j, i] = c
                n += int(c)  # int: an int8 sum would wrap without JIT
    if nan_seen:
        for k in range(nz):
            for j in range(ny):
                for i in range(nx):
                    if values[i, j, k] != values[i, j, k]:
                        if i > 0:
                            e0[k, j, i - 1] = 0
                        if i + 1 < nx:
                            e0[k, j, i] = 0
                        if j > 0:
                            e1[k, j - 1, i] = 0
                        if j + 1 < ny:
                            e1[k, j, i] = 0
                        if k > 0:
                            e2[k - 1, j, i] = 0
                        if k + 1 < nz:
                            e2[k, j, i] = 0
    if nan_seen:
        n = 0
        for k in range(nz):
            for j in range(ny):
                for i in range(nx - 1):
                    n += int(e0[k, j, i])
            for j in range(ny - 1):
                for i in range(nx):
                    n += int(e1[k, j, i])
        for k in range(nz - 1):
            for j in range(ny):
                for i in range(nx):
                    n += int(e2[k, j, i])
    counts[C_CROSSING] += n
    if n == 0:
        return
    # The crossing edges as a list (axis, first end), and their ends' slots in a table of the
    # distinct end points, where each denominator is evaluated once.
    eax = np.empty(n, dtype=np.int64)
    eidx = np.empty((n, 3), dtype=np.int64)
    slot = np.full(nx * ny * nz, -1, dtype=np.int32)
    ends = np.empty((n, 2), dtype=np.int64)
    px = np.empty(2 * n, dtype=np.int64)
    npts = 0
    m = 0
    for axis in range(3):
        st = e0 if axis == 0 else (e1 if axis == 1 else e2)
        sz, sy, sx = st.shape
        for k in range(sz):
            for j in range(sy):
                for i in range(sx):
                    if st[k, j, i] == 0:
                        continue
                    eax[m] = axis
                    eidx[m, 0] = i
                    eidx[m, 1] = j
                    eidx[m, 2] = k
                    for end in range(2):
                        ii = i + (end if axis == 0 else 0)
                        jj = j + (end if axis == 1 else 0)
                        kk = k + (end if axis == 2 else 0)
                        flat = ii + nx * (jj + ny * kk)
                        if slot[flat] < 0:
                            slot[flat] = npts
                            px[npts] = flat
                            npts += 1
                        ends[m, end] = slot[flat]
                    m += 1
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
            q0, q1 = d_starts[q], d_starts[q + 1]
            lo, hi, may_nan, _, _ = interval_box(d_codes[q0:q1], d_args[q0:q1], d_same[q0:q1], xs[i0], xs[i1],
                                                 ys[j0], ys[j1], zs[k0], zs[k1], slo, shi, snan, spz, snz)
            away = lo <= hi and (lo >= EPS or hi <= -EPS)
            need[q, blk] = 2 if away and not may_nan else 1
        counts[C_BOXES] += nd
    dv = np.empty((nd, npts))
    mark = np.full(npts, -1, dtype=np.int64)
    todo = np.empty(npts, dtype=np.int64)
    bx = np.empty(BLOCK)
    by = np.empty(BLOCK)
    bz = np.empty(BLOCK)
    bout = np.empty(BLOCK)
    bstack = np.empty((max(depth, 1), BLOCK))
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
        for b0 in range(0, nt, BLOCK):
            nb = min(BLOCK, nt - b0)
            for r in range(nb):
                flat = px[todo[b0 + r]]
                bx[r] = xs[flat % nx]
                by[r] = ys[(flat // nx) % ny]
                bz[r] = zs[flat // (nx * ny)]
            qa, qb = d_starts[q], d_starts[q + 1]
            run_points(d_codes[qa:qb], d_args[qa:qb], bx[:nb], by[:nb], bz[:nb], bstack, bout)
            for r in range(nb):
                dv[q, todo[b0 + r]] = bout[r]
        counts[C_POINTS] += nt
    # The tested edges: the first denominator that changes class (or is in the guard band) on it;
    # its zero bracketed here, f at the bracket's ends evaluated below, all edges at once.
    t_edge = np.empty(n, dtype=np.int64)
    t_lo = np.empty(n)
    t_hi = np.empty(n)
    t_zz = np.empty(n, dtype=np.bool_)
    nt = 0
    for e in range(n):
        which = -1
        da = 0.0
        db = 0.0
        for q in range(nd):
            if need[q, eblk[e]] != 1:
                continue
            ca = _cls(dv[q, ends[e, 0]])
            cb = _cls(dv[q, ends[e, 1]])
            if ca != 2 and cb != 2 and (ca != cb or ca == 0 or cb == 0):
                which = q
                da = dv[q, ends[e, 0]]
                db = dv[q, ends[e, 1]]
                break
        if which < 0:
            continue
        counts[C_TESTED] += 1
        axis, i, j, k, x0, y0, z0, c0, c1 = _edge(eax, eidx, e, xs, ys, zs)
        d0, d1 = d_starts[which], d_starts[which + 1]
        # Bracket the denominator's zero on the edge (Illinois; see ga.poles._locate).
        s_lo, s_hi = 0.0, 1.0
        f_lo, f_hi = da, db
        z_lo = abs(da) < EPS
        z_hi = abs(db) < EPS
        if z_lo and not z_hi:
            s_hi = TINY
        if z_hi and not z_lo:
            s_lo = 1.0 - TINY
        if not (z_lo or z_hi):
            for it in range(steps):
                lo, hi, fa, fb = s_lo, s_hi, f_lo, f_hi
                den = fb - fa
                bisect = den == 0.0 or it % 3 == 2
                mid = 0.5 * (lo + hi)
                if not bisect:
                    mid = lo - fa * (hi - lo) / den
                    if not math.isfinite(mid) or mid <= lo or mid >= hi:
                        mid = 0.5 * (lo + hi)
                c = c0 + mid * (c1 - c0)
                if axis == 0:
                    dm = point_value_range(d_codes, d_args, d0, d1, c, y0, z0, stack)
                elif axis == 1:
                    dm = point_value_range(d_codes, d_args, d0, d1, x0, c, z0, stack)
                else:
                    dm = point_value_range(d_codes, d_args, d0, d1, x0, y0, c, stack)
                counts[C_POINTS] += 1
                zero = abs(dm) < EPS
                same = (math.copysign(1.0, dm) < 0) == (math.copysign(1.0, fa) < 0) and not zero
                if same:
                    s_lo, s_hi = mid, hi
                    f_lo, f_hi = dm, fb * 0.5
                elif zero:
                    s_lo, s_hi = max(lo, mid - TINY), min(hi, mid + TINY)
                    f_lo, f_hi = fa, fb
                else:
                    s_lo, s_hi = lo, mid
                    f_lo, f_hi = fa * 0.5, dm
                if zero or not math.isfinite(dm) or s_hi - s_lo <= TINY:
                    break
        t_edge[nt] = e
        t_lo[nt] = s_lo
        t_hi[nt] = s_hi
        t_zz[nt] = z_lo and z_hi
        nt += 1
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
            counts[C_POLE_EDGES] += 1
            if axis == 0:
                e0[k, j, i] = 2
            elif axis == 1:
                e1[k, j, i] = 2
            else:
                e2[k, j, i] = 2
    # Candidate cells: the (up to) four around each pole edge; a candidate is a pole cell (1) when
    # none of its 12 edges is a root edge (crossing, not pole), a mixed cell (2) otherwise.
    cx, cy, cz = nx - 1, ny - 1, nz - 1
    cand = np.empty((4 * counts[C_POLE_EDGES] + 4, 3), dtype=np.int64)
    nc = 0
    for e in range(n):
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
                    if nc >= cand.shape[0]:
                        grown = np.empty((2 * cand.shape[0], 3), dtype=np.int64)
                        grown[:nc] = cand[:nc]
                        cand = grown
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
