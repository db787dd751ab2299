"""numba pole-cell test (private; :mod:`dsr.poles` is the public wrapper, and ``ga.poles.pole_mask``
the NumPy twin the tests hold it to, cell for cell and counter for counter).

One pass over the grid, slab by slab (:func:`_scan`), computes the sides of the samples, finds the
crossing edges eight at a time in word operations and – with the classes the voxeliser recorded
– lists only the *tested* edges with their denominator, ordered by denominator once; the edges
of a denominator that agree in the coordinates it reads share one bracket of its zero
(:func:`_representatives`: D's program never loads the others, so its values along them are the
same numbers); then, in blocks of points per denominator, D at the representatives' ends
(:func:`_den_at_ends`), D's Illinois steps on them (:func:`_illinois`), f at every tested edge's
bracket ends (:func:`_f_at_brackets`: the second end only where the first passes the test) or,
where D vanishes along a grid line, f's own bisection (:func:`_bisect_f`); the decision, and the
cells around the pole edges marked (:func:`_mark`).  Without classes the denominators are bounded
per block of cells and evaluated at the crossing edges' ends (:func:`_tested_by_evaluation`).  Every ``t``, every point
and every comparison is the twin's formula, so the two agree bit for bit.

Performance notes (each measured, ``docs/poles.md``): indices computed in the grid loops, and
indices read from arrays (edge numbers, packed edges), are unsigned (numba checks a signed index
for wrap-around on every access; in the grid loops that check also kept them scalar); per-point helpers
take scalars, never arrays (each array argument costs a reference count per call); lists that
grow inside a hot loop are slab buffers appended after the slab; packed edges are unpacked by
shifts (a 64-bit division costs ~40 cycles).
"""

from __future__ import annotations

import math

import numba
import numpy as np

from ._interval_kernels import interval_box
from ._numba_config import njit
# The field and its denominators are evaluated by the voxeliser's own interpreters (the tape's
# block loop, the interval module's point loop): bit-identical to dsr.tape by construction.
from ._tape_kernels import CLASS_NAN, CLASS_Z, OP_VAR, run_points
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
def pole_cells(values, x0, x1, y0, y1, z0, z1, iso, f_codes, f_args, d_codes, d_args, d_lo, d_hi, d_same, classes, depth, steps,
               mask, counts):
    """Mark the cell kinds of ``values`` in ``mask`` (``(nx-1, ny-1, nz-1)`` uint8, all 0 on entry):
    1 a pole cell (a pole edge, no root edge), 2 a mixed cell (a pole edge and a root edge).

    ``values`` (nx, ny, nz) the samples at ``xs[i], ys[j], zs[k]``, the axes spanning
    ``[x0, x1] × [y0, y1] × [z0, z1]`` as ``numpy.linspace`` spaces them; ``f_*`` the field's program;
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
    xs = _linspace(x0, x1, nx)
    ys = _linspace(y0, y1, ny)
    zs = _linspace(z0, z1, nz)
    # One pass over the grid: the sides, the crossing edges and (with classes) their class test.
    nxp = (nx + 7) // 8 * 8
    # 2 ("NaN") in the rows' padding; rows without padding are written whole by the scan
    side = np.empty(nxp * ny * nz, dtype=np.uint8) if nxp == nx else np.full(nxp * ny * nz, 2, dtype=np.uint8)
    nw = classes.shape[3]
    zmask = np.empty(max(nw, 1), dtype=np.uint8)
    for w in range(nw):
        used = max(min(4, nd - 4 * w), 0)
        zmask[w] = np.uint8(0x55 & ((1 << (2 * used)) - 1))
    n, m, codes, eq = _scan(values, iso, classes.reshape((nz * ny * nx, nw)), nd, zmask, side)
    counts[C_CROSSING] += n
    if n == 0:
        return
    bx = np.empty(BLOCK)
    by = np.empty(BLOCK)
    bz = np.empty(BLOCK)
    bout = np.empty(BLOCK)
    bstack = np.empty((max(depth, 1), BLOCK))
    # The tested edges (packed as the scan packs them): the first denominator that changes class
    # (or is in the guard band) on each, and its values at the edge's ends.
    if use_classes:
        # Every sample's classes came with the samples: the scan listed only the tested edges.
        nt = m
        t_code, t_q = codes, eq
        t_da = t_db = np.empty(0)  # D at the ends: on the representative edges (below)
    else:
        eax, eidx = _unpack(codes, m)
        t_edge = np.empty(m, dtype=np.int64)
        t_q = np.empty(m, dtype=np.int64)
        t_da = np.empty(m)
        t_db = np.empty(m)
        nt = _tested_by_evaluation(xs, ys, zs, eax, eidx, m, d_codes, d_args, d_lo, d_hi, d_same, depth, t_edge,
                                   t_q, t_da, t_db, bx, by, bz, bout, bstack, counts)
        t_code = np.empty(nt, dtype=np.int64)
        for t in range(nt):
            t_code[t] = codes[t_edge[t]]
    counts[C_TESTED] += nt
    if nt == 0:
        return
    # Ordered by denominator once (a stable counting sort: each denominator's edges in scan
    # order), so that every later stage walks one contiguous range per denominator.
    starts = np.zeros(nd + 1, dtype=np.int64)
    starts[nd] = nt
    if nd > 1:
        order = _by_denominator(t_q, nt, nd, starts)
        t_code = t_code[order]
        if not use_classes:
            t_da = t_da[order]
            t_db = t_db[order]
    # Each tested edge's geometry, once: its axis, its first end (point and side-table index)
    # and its ends' coordinates along its axis (a point at s along it is the first end with
    # that coordinate c0 + s (c1 - c0)); f − τ at its ends as the samples store it.
    t_ax = np.empty(nt, dtype=np.int64)
    t_s = np.empty(nt, dtype=np.uint64)  # unsigned: an index read from an array, no wrap-around check
    t_p = np.empty((nt, 3))
    t_c = np.empty((nt, 2))
    g_a = np.empty(nt)
    g_b = np.empty(nt)
    unxp, uny, m20, two, one = np.uint64(nxp), np.uint64(ny), np.uint64(0xFFFFF), np.uint64(2), np.uint64(1)
    for t in range(nt):
        # unpacked unsigned: the indices below then need no wrap-around check
        code = np.uint64(t_code[t])
        axis = np.int64(code & np.uint64(3))
        i = (code >> two) & m20
        j = (code >> np.uint64(22)) & m20
        k = code >> np.uint64(42)
        t_ax[t] = axis
        t_s[t] = i + unxp * (j + uny * k)
        t_p[t, 0], t_p[t, 1], t_p[t, 2] = xs[i], ys[j], zs[k]
        g_a[t] = np.float64(values[i, j, k]) - iso
        if axis == 0:
            t_c[t, 0], t_c[t, 1] = xs[i], xs[i + one]
            g_b[t] = np.float64(values[i + one, j, k]) - iso
        elif axis == 1:
            t_c[t, 0], t_c[t, 1] = ys[j], ys[j + one]
            g_b[t] = np.float64(values[i, j + one, k]) - iso
        else:
            t_c[t, 0], t_c[t, 1] = zs[k], zs[k + one]
            g_b[t] = np.float64(values[i, j, k + one]) - iso
    # D's bracket on an edge depends only on the coordinates D reads: the edges of one
    # denominator that agree in those (a pole sheet's edges along the axes D does not read) share
    # one – found on a representative edge each, and handed to the others.
    reps, r_starts, rep_of = _representatives(t_code, starts, _reads(d_codes, d_args, d_lo, d_hi), nx, ny, nz)
    r_ax = t_ax[reps]
    r_p = t_p[reps]
    r_c = t_c[reps]
    nr = reps.shape[0]
    if use_classes:
        r_da = np.empty(nr)
        r_db = np.empty(nr)
        _den_at_ends(r_ax, r_p, r_c, r_starts, d_codes, d_args, d_lo, d_hi, r_da, r_db, bx, by, bz, bout, bstack,
                     counts)
    else:
        r_da = t_da[reps]
        r_db = t_db[reps]
    r_lo = np.empty(nr)
    r_hi = np.empty(nr)
    r_zz = np.empty(nr, dtype=np.bool_)
    _illinois(r_ax, r_p, r_c, r_da, r_db, r_starts, d_codes, d_args, d_lo, d_hi, steps, r_lo, r_hi, r_zz, bx, by, bz,
              bout, bstack, counts)
    t_lo = r_lo[rep_of]
    t_hi = r_hi[rep_of]
    t_zz = r_zz[rep_of]
    # f − τ at the ends of each bracket (of D's zero; of f's own sign change where D vanishes
    # along a grid line), in blocks of points.
    g_lo = np.empty(nt)
    g_hi = np.empty(nt)
    _f_at_brackets(t_ax, t_p, t_c, t_lo, t_hi, t_zz, g_a, f_codes, f_args, iso, g_lo, g_hi, bx, by, bz, bout, bstack,
                   counts)
    _bisect_f(t_ax, t_p, t_c, t_zz, g_a, g_b, 2 * steps, f_codes, f_args, iso, g_lo, g_hi, bx, by, bz, bout, bstack,
              counts)
    npole = 0
    # pole[s] bit a: the edge along axis a from sample s (of the side table) is a pole edge.
    pole = np.zeros(nxp * ny * nz, dtype=np.uint8)
    for t in range(nt):
        # The sign change must sit at the zero (each bracket end on its grid end's side; the
        # bisection of f keeps that by construction), and |f − τ| must not shrink towards it.
        # NaN makes the comparisons False: a root edge (never drop a surface on doubtful evidence).
        sides = t_zz[t] or (((g_lo[t] > 0) == (g_a[t] > 0)) and ((g_hi[t] > 0) == (g_b[t] > 0)))
        if sides and abs(g_lo[t]) >= 0.5 * abs(g_a[t]) and abs(g_hi[t]) >= 0.5 * abs(g_b[t]):
            npole += 1
            pole[t_s[t]] |= np.uint8(1 << t_ax[t])
    counts[C_POLE_EDGES] += npole
    if npole:
        counts[C_POLE_CELLS] += _mark(side, pole, nxp, ny, nz, t_code, t_ax, t_s, nt, npole, mask)


@njit(inline=True)
def _at(axis, x0, y0, z0, c0, c1, s):
    """The point at ``s`` in [0, 1] along an edge from ``(x0, y0, z0)`` whose ends' coordinates
    along its ``axis`` are ``c0``, ``c1`` (scalars only: array arguments cost a reference count
    per call)."""
    c = c0 + s * (c1 - c0)
    if axis == 0:
        return c, y0, z0
    if axis == 1:
        return x0, c, z0
    return x0, y0, c


@njit()
def _den_at_ends(t_ax, t_p, t_c, starts, d_codes, d_args, d_lo, d_hi, t_da, t_db, bx, by, bz, bout, bstack, counts):
    """The chosen denominator's values at the tested edges' ends (the bracket starts from them),
    in blocks of points per denominator (denominator ``q``'s edges ``starts[q]:starts[q + 1]``):
    ``t_da``, ``t_db``."""
    nd = d_lo.shape[0]
    for q in range(nd):
        r0, r1 = starts[q], starts[q + 1]
        qa, qb = d_lo[q], d_hi[q]
        for b0 in range(r0, r1, BLOCK // 2):
            nb = min(BLOCK // 2, r1 - b0)
            for r in range(nb):
                t = b0 + r
                # the grid points themselves (c0 + 1 (c1 - c0) need not be c1)
                bx[2 * r], by[2 * r], bz[2 * r] = t_p[t, 0], t_p[t, 1], t_p[t, 2]
                bx[2 * r + 1], by[2 * r + 1], bz[2 * r + 1] = t_p[t, 0], t_p[t, 1], t_p[t, 2]
                if t_ax[t] == 0:
                    bx[2 * r + 1] = t_c[t, 1]
                elif t_ax[t] == 1:
                    by[2 * r + 1] = t_c[t, 1]
                else:
                    bz[2 * r + 1] = t_c[t, 1]
            run_points(d_codes[qa:qb], d_args[qa:qb], bx[:2 * nb], by[:2 * nb], bz[:2 * nb], bstack, bout)
            for r in range(nb):
                t = b0 + r
                t_da[t] = bout[2 * r]
                t_db[t] = bout[2 * r + 1]
        counts[C_POINTS] += 2 * (r1 - r0)


@njit()
def _illinois(t_ax, t_p, t_c, t_da, t_db, starts, d_codes, d_args, d_lo, d_hi, steps, t_lo, t_hi, t_zz, bx, by, bz,
              bout, bstack, counts):
    """Bracket each tested edge's denominator zero, ``[t_lo, t_hi]`` (Illinois; see
    ``ga.poles._locate``), all open edges of one denominator advancing one step per block
    evaluation; ``t_zz``: both ends in the guard band (no zero of D to bracket)."""
    nt = t_lo.shape[0]
    nd = d_lo.shape[0]
    f_lo = np.empty(nt)
    f_hi = np.empty(nt)
    t_open = np.empty(nt, dtype=np.bool_)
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
    # Unsigned edge numbers: indices read from an array cost numba a wrap-around check per
    # access when signed (nine arrays are indexed by each).
    todo = np.empty(nt, dtype=np.uint64)
    for it in range(steps):
        secant = it % 3 != 2  # every third step a bisection, so that a bracket always shrinks
        for q in range(nd):
            qa, qb = d_lo[q], d_hi[q]
            nopen = 0
            for t in range(np.uint64(starts[q]), np.uint64(starts[q + 1])):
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
                    if secant and den != 0.0:
                        mid = lo - fa * (hi - lo) / den
                        if not math.isfinite(mid) or mid <= lo or mid >= hi:
                            mid = 0.5 * (lo + hi)
                    t_mid[t] = mid
                    bx[r], by[r], bz[r] = _at(t_ax[t], t_p[t, 0], t_p[t, 1], t_p[t, 2], t_c[t, 0], t_c[t, 1], mid)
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


@njit()
def _f_at_brackets(t_ax, t_p, t_c, t_lo, t_hi, t_zz, g_a, f_codes, f_args, iso, g_lo, g_hi, bx, by, bz, bout, bstack,
                   counts):
    """f − τ at the ends of each bracket of D's zero (not where D vanishes along the edge: there
    f's own sign change is bisected), in blocks of points (f is the longest program: evaluated
    point by point it cost more than the rest of the test).

    The first end everywhere, the second only where the first passes the rule's test (on its
    grid end's side, ``|g|`` not shrunk below half): elsewhere the edge is a root edge whatever
    the second end holds, and ``g_hi`` is NaN (which fails the test too)."""
    nt = t_lo.shape[0]
    todo = np.empty(nt, dtype=np.uint64)  # unsigned: no wrap-around check per access
    nb = 0
    for t in range(nt):
        if not t_zz[t]:
            todo[nb] = t
            nb += 1
    _f_at(todo, nb, t_lo, t_ax, t_p, t_c, f_codes, f_args, iso, g_lo, bx, by, bz, bout, bstack, counts)
    nhi = 0
    for r in range(nb):
        t = todo[r]
        g_hi[t] = math.nan
        if ((g_lo[t] > 0) == (g_a[t] > 0)) and abs(g_lo[t]) >= 0.5 * abs(g_a[t]):
            todo[nhi] = t
            nhi += 1
    _f_at(todo, nhi, t_hi, t_ax, t_p, t_c, f_codes, f_args, iso, g_hi, bx, by, bz, bout, bstack, counts)


@njit()
def _f_at(todo, n, t_s, t_ax, t_p, t_c, f_codes, f_args, iso, g, bx, by, bz, bout, bstack, counts):
    """``g[t] = f − τ`` at ``t_s[t]`` along edge ``t`` for the edges ``todo[:n]``, in blocks of points."""
    for b0 in range(0, n, BLOCK):
        nb = min(BLOCK, n - b0)
        for r in range(nb):
            t = todo[b0 + r]
            bx[r], by[r], bz[r] = _at(t_ax[t], t_p[t, 0], t_p[t, 1], t_p[t, 2], t_c[t, 0], t_c[t, 1], t_s[t])
        run_points(f_codes, f_args, bx[:nb], by[:nb], bz[:nb], bstack, bout)
        for r in range(nb):
            g[todo[b0 + r]] = bout[r] - iso
        counts[C_POINTS] += nb


@njit()
def _reads(d_codes, d_args, d_lo, d_hi):
    """Which coordinates each denominator's program reads: bit ``a`` for axis ``a`` (nd,)."""
    nd = d_lo.shape[0]
    out = np.zeros(nd, dtype=np.int64)
    for q in range(nd):
        for p in range(d_lo[q], d_hi[q]):
            if d_codes[p] == OP_VAR:
                out[q] |= 1 << int(d_args[p])
    return out


@njit()
def _representatives(t_code, starts, reads, nx, ny, nz):
    """The tested edges grouped by what D's bracket on them depends on: their denominator, axis,
    index along the axis and their indices along the other axes that D reads (``reads[q]``
    bits) – D's values along two edges of a group are the same numbers (its program never
    loads the coordinates they differ in), so its Illinois steps are too.

    Returns ``(reps, r_starts, rep_of)``: the representative edges (each group's first, in
    order; denominator ``q``'s ``reps[r_starts[q]:r_starts[q + 1]]``) and each tested edge's
    group, an index into ``reps``."""
    nt = t_code.shape[0]
    nd = reads.shape[0]
    dom = max(nx * ny, ny * nz, nx * nz)  # the most keys of a group over two axes
    # A slot holds a representative's number; one of an earlier denominator's (below this one's
    # first, r0) counts as empty: the table is filled once, not once per denominator (3 × a face
    # of the grid each time).
    table = np.full(3 * dom, -1, dtype=np.int64)
    reps = np.empty(nt, dtype=np.int64)
    rep_of = np.empty(nt, dtype=np.int64)
    r_starts = np.zeros(nd + 1, dtype=np.int64)
    nr = 0
    for q in range(nd):
        if reads[q] == 7:  # D reads x, y and z: every edge its own bracket
            for t in range(starts[q], starts[q + 1]):
                reps[nr] = t
                rep_of[t] = nr
                nr += 1
            r_starts[q + 1] = nr
            continue
        r0 = nr
        for t in range(starts[q], starts[q + 1]):
            code = t_code[t]
            axis = code & 3
            kept = reads[q] | (1 << axis)
            if kept == 7:
                reps[nr] = t
                rep_of[t] = nr
                nr += 1
                continue
            # the group's key: the kept indices (at most two axes) as one flat index
            key = 0
            scale = 1
            if kept & 1:
                key += ((code >> 2) & 0xFFFFF) * scale
                scale *= nx
            if kept & 2:
                key += ((code >> 22) & 0xFFFFF) * scale
                scale *= ny
            if kept & 4:
                key += (code >> 42) * scale
            slot = axis * dom + key
            if table[slot] < r0:
                table[slot] = nr
                reps[nr] = t
                nr += 1
            rep_of[t] = table[slot]
        r_starts[q + 1] = nr
    return reps[:nr], r_starts, rep_of


@njit()
def _bisect_f(t_ax, t_p, t_c, t_zz, g_a, g_b, rounds, f_codes, f_args, iso, g_lo, g_hi, bx, by, bz, bout, bstack,
              counts):
    """Where D vanishes along a whole edge (``t_zz``): f − τ at the ends of the bracket of f's own
    sign change after ``rounds`` bisections (``ga.poles._bisect_f``), all such edges advancing
    one bisection per block evaluation: ``g_lo`` on the first end's side, ``g_hi``."""
    nt = t_zz.shape[0]
    nz = 0
    for t in range(nt):
        nz += t_zz[t]
    if nz == 0:
        return
    zz = np.empty(nz, dtype=np.uint64)
    b_lo = np.zeros(nz)
    b_hi = np.ones(nz)
    u = 0
    for t in range(nt):
        if t_zz[t]:
            zz[u] = t
            g_lo[t], g_hi[t] = g_a[t], g_b[t]
            u += 1
    for _ in range(rounds):
        for b0 in range(0, nz, BLOCK):
            nb = min(BLOCK, nz - b0)
            for r in range(nb):
                t = zz[b0 + r]
                bx[r], by[r], bz[r] = _at(t_ax[t], t_p[t, 0], t_p[t, 1], t_p[t, 2], t_c[t, 0], t_c[t, 1],
                                          0.5 * (b_lo[b0 + r] + b_hi[b0 + r]))
            run_points(f_codes, f_args, bx[:nb], by[:nb], bz[:nb], bstack, bout)
            for r in range(nb):
                t = zz[b0 + r]
                mid = 0.5 * (b_lo[b0 + r] + b_hi[b0 + r])
                gm = bout[r] - iso
                if (gm > 0) == (g_a[t] > 0):
                    b_lo[b0 + r], g_lo[t] = mid, gm
                else:
                    b_hi[b0 + r], g_hi[t] = mid, gm
            counts[C_POINTS] += nb


@njit()
def _by_denominator(t_q, nt, nd, starts):
    """The tested edges ``0 .. nt-1`` ordered by denominator (stable counting sort): ``order``;
    ``starts`` (nd + 1,) receives the ranges, denominator ``q``'s edges ``order[starts[q]:starts[q + 1]]``."""
    starts[:] = 0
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
    return order


@njit()
def _unpack(codes, m):
    """The scan's packed edges ``codes[:m]`` as axis ``eax`` (m,) and first end ``eidx`` (m, 3)."""
    eax = np.empty(m, dtype=np.int64)
    eidx = np.empty((m, 3), dtype=np.int64)
    for e in range(m):
        code = codes[e]
        eax[e] = code & 3
        eidx[e, 0] = (code >> 2) & 0xFFFFF
        eidx[e, 1] = (code >> 22) & 0xFFFFF
        eidx[e, 2] = code >> 42
    return eax, eidx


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


@njit()
def _grow(codes, qs, need):
    """The scan's edge list with room for at least ``need`` entries (doubling), entries kept."""
    cap = max(2 * codes.shape[0], need)
    c = np.empty(cap, dtype=np.int64)
    q = np.empty(cap, dtype=np.int64)
    c[: codes.shape[0]] = codes
    q[: qs.shape[0]] = qs
    return c, q


#: Bytes of the side table per byte of a word; the crossing bits of a word of eight sides.
LOW = np.uint64(0x0101010101010101)
#: The index of a word's lowest set bit from the bit alone (de Bruijn: ``(bit * MAGIC) >> 58``
#: is distinct for each of the 64 bits; integer operations only, so it also runs without numba).
_DEBRUIJN_MAGIC = np.uint64(0x03F79D71B4CB0A89)
_DEBRUIJN = np.zeros(64, dtype=np.uint8)
for _b in range(64):
    _DEBRUIJN[((1 << _b) * 0x03F79D71B4CB0A89 & 0xFFFFFFFFFFFFFFFF) >> 58] = _b
del _b
#: A word of eight sides of padding (2, "NaN": never an end of a crossing edge).
PAD = np.uint64(0x0202020202020202)


@njit(inline=True)
def _crossings(a, b):
    """Bit 0 of byte ``r`` of the result: sides ``a`` and ``b`` (words of eight) cross at byte
    ``r`` – one is 0, the other 1 (``a ^ b == 1``; NaN, 2, never)."""
    x = a ^ b
    return x & ~(x >> np.uint64(1)) & LOW


@njit()
def _scan(values, iso, cls2, nd, zmask, side):
    """The one pass over the grid, slab by slab: the sides, the crossing edges and, with classes,
    their class test.

    ``side`` (nz * ny * nxp,) uint8, ``nxp`` = nx rounded up to whole words of 8, its rows'
    padding 2 on entry, receives the sides row by row (x fastest, rows padded with 2): 0 f <= τ, 1 f > τ, 2
    NaN – an edge crosses exactly when its ends' sides are 0 and 1, so eight edges are tested in
    one word operation and NaN needs no branch.  ``cls2`` (nz * ny * nx, nw) the recorded
    classes (``nw = 0``: none), ``zmask[w]`` the low bits of word ``w``'s fields in use (a field
    0 is the guard band).  Returns ``(n, m, codes, eq)``: ``n`` crossing edges; the ``m``
    listed – every crossing edge without classes, the *tested* ones with classes (the first
    denominator ``eq`` that changes class or is in the guard band on the edge, NaN ends
    excluded) – packed ``axis | i << 2 | j << 22 | k << 42`` (the edge's axis and first end).  A row's edges along x, to
    the row before (y) and to the slab before (z) are found while its sides are cache-hot.
    """
    nx, ny, nz = values.shape
    nxp = (nx + 7) // 8 * 8
    nwx = nxp // 8
    nw = cls2.shape[1]
    use = nw > 0
    sw = side.view(np.uint64)
    # The samples as one flat array (x fastest; indexing the 3-D array the loop did not vectorise).
    flat = values.T.reshape(nx * ny * nz)
    # A slab's crossing words, then its edges: two tight loops (one loop doing both cost twice as
    # much), the edges into a buffer of a slab's capacity appended to the list after the slab.
    cw_words = np.empty(nwx * ny, dtype=np.uint64)
    cw_at = np.empty(nwx * ny, dtype=np.uint64)
    buf = np.empty(3 * nx * ny, dtype=np.int64)
    bufq = np.empty(3 * nx * ny, dtype=np.int64)
    codes = np.empty(3 * nx * ny, dtype=np.int64)
    qs = np.empty(3 * nx * ny, dtype=np.int64)
    n = 0
    m = 0
    # Unsigned indices in the grid loops: numba checks a signed index for wrap-around (negative
    # from the end), and that branch kept these loops from vectorising (2x slower).
    unx, unxp, uny, unwx = np.uint64(nx), np.uint64(nxp), np.uint64(ny), np.uint64(nwx)
    uslab = uny * unwx
    one = np.uint64(1)
    cw = np.empty(nwx * ny, dtype=np.uint64)
    for k in range(nz):
        uk = np.uint64(k)
        if nxp == nx:  # rows without padding: the slab's sides in one loop (no loop set-up per row)
            src = uk * uny * unx
            for i in range(uny * unx):
                v = np.float64(flat[src + i])
                side[src + i] = np.uint8(v > iso) | (np.uint8(v != v) << np.uint8(1))
        else:
            for j in range(uny):
                src = (uk * uny + j) * unx
                dst = (uk * uny + j) * unxp
                for i in range(unx):
                    v = np.float64(flat[src + i])
                    side[dst + i] = np.uint8(v > iso) | (np.uint8(v != v) << np.uint8(1))
        # The slab's crossing words in flat loops over its words (they vectorise): byte r of word
        # w of row j – bit 0 the x edge from sample 8w + r, bit 1 the y edge to it from row j - 1,
        # bit 2 the z edge to it from slab k - 1.
        base = uk * uslab
        for w in range(uslab - one):
            a = sw[base + w]
            cw[w] = _crossings(a, (a >> np.uint64(8)) | (sw[base + w + one] << np.uint64(56)))
        a = sw[base + uslab - one]
        cw[uslab - one] = _crossings(a, (a >> np.uint64(8)) | (PAD << np.uint64(56)))
        if nxp == nx:  # no padding: a row's last x edge would run into the next row
            for j in range(uny):
                cw[j * unwx + unwx - one] &= ~(one << np.uint64(56))
        for w in range(unwx, uslab):
            cw[w] |= _crossings(sw[base + w - unwx], sw[base + w]) << one
        if k > 0:
            for w in range(uslab):
                cw[w] |= _crossings(sw[base + w - uslab], sw[base + w]) << np.uint64(2)
        nc = np.uint64(0)
        for j in range(uny):
            r0 = j * unwx
            for w in range(unwx):
                cw_words[nc] = cw[r0 + w]
                cw_at[nc] = (j << np.uint64(32)) | w  # no division to unpack (64-bit idiv: ~40 cycles)
                nc += np.uint64(cw[r0 + w] != 0)
        nb = 0
        for t in range(nc):
            c = cw_words[t]
            j = np.int64(cw_at[t] >> np.uint64(32))
            w = np.int64(cw_at[t] & np.uint64(0xFFFFFFFF))
            row = nx * (j + ny * k)  # the row's first sample, in the classes' numbering
            # The word's set bits, lowest first (bit 8 r + a: the edge along axis a to byte r's
            # sample): one iteration per crossing edge, not 24 tests per word.
            while c != np.uint64(0):
                low = c & (~c + one)
                c ^= low
                bit = np.int64(_DEBRUIJN[(low * _DEBRUIJN_MAGIC) >> np.uint64(58)])
                axis = bit & 7
                i = 8 * w + (bit >> 3)
                s1 = i + row
                s0 = s1 - (0 if axis == 0 else (nx if axis == 1 else nx * ny))
                sb = s1 + (1 if axis == 0 else 0)
                n += 1
                q = -1
                if use:
                    q = _first_class_change(cls2, nd, zmask, np.uint64(s0), np.uint64(sb))
                    if q < 0:
                        continue
                # axis | i << 2 | j << 22 | k << 42 of the edge's first end (unpacked by shifts)
                buf[nb] = axis | (i << 2) | ((j - (axis == 1)) << 22) | ((k - (axis == 2)) << 42)
                bufq[nb] = q
                nb += 1
        if m + nb > codes.shape[0]:
            codes, qs = _grow(codes, qs, m + nb)
        codes[m:m + nb] = buf[:nb]
        qs[m:m + nb] = bufq[:nb]
        m += nb
    return n, m, codes[:m], qs[:m]


@njit()
def _first_class_change(cls2, nd, zmask, s0, s1):
    """The first denominator whose recorded class differs between samples ``s0`` and ``s1`` or
    is the guard band at one of them (NaN at either: no evidence), or -1."""
    for cw in range(cls2.shape[1]):
        xa = cls2[s0, cw]
        xb = cls2[s1, cw]
        zm = zmask[cw]
        if xa == xb and ((xa | (xa >> 1)) & zm) == zm:
            continue  # no denominator of this word changes class or vanishes
        for fld in range(min(4, nd - 4 * cw)):
            ca = (xa >> (2 * fld)) & 3
            cb = (xb >> (2 * fld)) & 3
            if ca != CLASS_NAN and cb != CLASS_NAN and (ca != cb or ca == CLASS_Z or cb == CLASS_Z):
                return 4 * cw + fld
    return -1


@njit()
def _mark(side, pole, nx, ny, nz, t_code, t_ax, t_s, nt, npole, mask):
    """Mark the cells around the pole edges (``pole[s]`` bit ``a``: the edge along axis ``a`` from
    sample ``s`` of the table ``side``, rows of ``nx`` – padded – entries; the tested edges packed
    in ``t_code``, their axes ``t_ax`` and first ends' samples ``t_s``): 1 when none of a cell's 12
    edges is a root edge (crossing – by ``side`` – and not a pole edge), 2 otherwise; returns the
    number of pole cells (1)."""
    cx, cy, cz = mask.shape[0], ny - 1, nz - 1
    # Candidates as flat indices, unsigned (a signed computed index costs numba a wrap-around
    # check per access): the cell's first corner in the side table, the cell in the mask.
    cand_s = np.empty(4 * npole, dtype=np.uint64)
    cand_m = np.empty(4 * npole, dtype=np.uint64)
    mflat = mask.reshape(cx * cy * cz)
    nc = 0
    for t in range(nt):
        axis = t_ax[t]
        if (pole[t_s[t]] >> axis) & 1 == 0:
            continue
        code = t_code[t]
        i, j, k = (code >> 2) & 0xFFFFF, (code >> 22) & 0xFFFFF, code >> 42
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
                cm = np.uint64((ci * cy + cj) * cz + ck)
                if mflat[cm] == 0:
                    mflat[cm] = 1
                    cand_s[nc] = np.uint64(ci + nx * (cj + ny * ck))
                    cand_m[nc] = cm
                    nc += 1
    kept = 0
    dy, dz, one = np.uint64(nx), np.uint64(nx * ny), np.uint64(1)
    for c in range(nc):
        s = cand_s[c]
        # The cell's 12 edges from its 8 corners' sides; a root edge crosses and is no pole edge.
        a, b = side[s], side[s + one]
        cc, d = side[s + dy], side[s + dy + one]
        e, f = side[s + dz], side[s + dz + one]
        g, h = side[s + dy + dz], side[s + dy + dz + one]
        root = ((a + b == 1 and pole[s] & 1 == 0) or (cc + d == 1 and pole[s + dy] & 1 == 0)
                or (e + f == 1 and pole[s + dz] & 1 == 0) or (g + h == 1 and pole[s + dy + dz] & 1 == 0)
                or (a + cc == 1 and pole[s] & 2 == 0) or (b + d == 1 and pole[s + one] & 2 == 0)
                or (e + g == 1 and pole[s + dz] & 2 == 0) or (f + h == 1 and pole[s + dz + one] & 2 == 0)
                or (a + e == 1 and pole[s] & 4 == 0) or (b + f == 1 and pole[s + one] & 4 == 0)
                or (cc + g == 1 and pole[s + dy] & 4 == 0) or (d + h == 1 and pole[s + dy + one] & 4 == 0))
        if root:
            mflat[cand_m[c]] = 2
        else:
            kept += 1
    return kept
