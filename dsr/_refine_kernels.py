"""numba kernels of ``method="refine"`` (private; :mod:`dsr.refine` is the public wrapper and
``dsr/_refine_reference.py`` the slow NumPy twin the tests hold these kernels to).

* :func:`run_program` – the interpreter of refine's own program (:class:`dsr.refine.RefineTape`):
  :func:`dsr._tape_kernels.run_points`'s block layout and protected semantics, plus fused
  instructions (a binary operator with a constant or variable right operand, one pass over the
  block instead of two) and integer powers by multiplication (``x ^ 4`` is two squarings, not a
  libm ``pow``: the power-heavy surfaces of the library spent most of refine's time there).
* :func:`refine_block` – the safeguarded root search of a block of rays; every step evaluates
  the program once over the block's still-active rays (dispatch once per instruction per block).
* :func:`refine_rays` – :func:`refine_block` over blocks of given rays (``dsr.refine_hits``).
* :func:`refine_image` – the whole pass of ``dsr.render(method="refine")`` in one parallel
  kernel: per chunk of image rows (about a block of hits each), the hit pixels' rays
  (:func:`gather_rows`), the root search, the cell-mask check, the symbolic gradient at the
  final points (three programs, once per hit), and depth, normal and colour written with the ray
  caster's own shading (:func:`dsr._kernels.shade`, shadow rays included).  No per-hit arrays
  leave the kernel and no NumPy pass runs over the image.

Numba's cache does not notice edits to ``dsr/_kernels.py`` or ``dsr/_tape_kernels.py`` (the
callees inlined here): after editing them delete this module's ``__pycache__`` entries.
"""

from __future__ import annotations

import math

import numpy as np

from ._kernels import normal_at, shade
from ._layout import P_CAM, P_ORIGIN, P_SPACING
from ._numba_config import njit, prange
from ._tape_kernels import clamp, protected_div, protected_pow

#: Values of ``status``.
REFINED, KEPT, REJECTED = 0, 1, 2
#: The Newton probe goes this many Newton steps: past the root unless the grid's slope is more
#: than 1.5× too steep, so that it brackets the root with DSR's hit (a probe short of the root
#: would send the next one to the window's end, and the bracket would be a cell wide).
OVERSHOOT = 1.5

# Opcodes of refine's program: those of dsr.tape.OPCODES (0-7), then
OP_VAR, OP_CONST, OP_NEG, OP_ADD, OP_SUB, OP_MUL, OP_DIV, OP_POW = range(8)
#: ``top ^ n`` for an integer constant ``1 <= n <= MAX_INTEGER_POWER`` (arg ``n``), by squaring.
OP_IPOW = 8
#: ``top ^ c`` for any other constant ``c`` (arg ``c``), the protected libm power.
OP_POWC = 9
#: ``top (op) c`` for a constant right operand: OP_ADD + OFFSET_CONST … (arg ``c``).
OFFSET_CONST = 10
#: ``top (op) v`` for a variable right operand: OP_ADD + OFFSET_VAR … (arg the variable's index).
OFFSET_VAR = 20
MAX_INTEGER_POWER = 32


@njit(inline=True)
def integer_power(v, n):
    """``v ^ n`` for an integer ``n >= 1`` by binary powering, clamped; the sign rule of
    ``ga.evaluate`` (odd n keeps v's sign, even n drops it) is that of the product itself.
    Relative error at most ``γ(n−1) = (n−1)u / (1 − (n−1)u)``, ``u = 2⁻⁵³`` (Higham, *Accuracy
    and Stability of Numerical Algorithms*, 2002, §3.1), in the normal range."""
    r = 1.0
    b = v
    k = n
    while True:
        if k & 1:
            r = r * b
        k >>= 1
        if k == 0:
            break
        b = b * b
    return clamp(r)


@njit()
def run_program(codes, args, x, y, z, stack, out):
    """Evaluate refine's program at the points ``(x[i], y[i], z[i])`` → ``out``; one loop per opcode."""
    n = x.shape[0]
    top = -1
    for p in range(codes.shape[0]):
        code = codes[p]
        arg = args[p]
        if code == OP_VAR:
            top += 1
            which = int(arg)
            src = x if which == 0 else (y if which == 1 else z)
            for i in range(n):
                stack[top, i] = clamp(src[i])
        elif code == OP_CONST:
            top += 1
            for i in range(n):
                stack[top, i] = arg
        elif code == OP_NEG:
            for i in range(n):
                stack[top, i] = -stack[top, i]
        elif code <= OP_POW:
            top -= 1
            if code == OP_ADD:
                for i in range(n):
                    stack[top, i] = clamp(stack[top, i] + stack[top + 1, i])
            elif code == OP_SUB:
                for i in range(n):
                    stack[top, i] = clamp(stack[top, i] - stack[top + 1, i])
            elif code == OP_MUL:
                for i in range(n):
                    stack[top, i] = clamp(stack[top, i] * stack[top + 1, i])
            elif code == OP_DIV:
                for i in range(n):
                    stack[top, i] = protected_div(stack[top, i], stack[top + 1, i])
            else:
                for i in range(n):
                    stack[top, i] = protected_pow(stack[top, i], stack[top + 1, i])
        elif code == OP_IPOW:
            k = int(arg)
            # Powers 2, 3, 4 and 8 unrolled (the library's): the same products
            # in the same order as integer_power's binary powering, so the same bits.
            if k == 2:
                for i in range(n):
                    v = stack[top, i]
                    stack[top, i] = clamp(v * v)
            elif k == 3:
                for i in range(n):
                    v = stack[top, i]
                    stack[top, i] = clamp(v * (v * v))
            elif k == 4:
                for i in range(n):
                    v = stack[top, i]
                    v = v * v
                    stack[top, i] = clamp(v * v)
            elif k == 8:
                for i in range(n):
                    v = stack[top, i]
                    v = v * v
                    v = v * v
                    stack[top, i] = clamp(v * v)
            else:
                for i in range(n):
                    stack[top, i] = integer_power(stack[top, i], k)
        elif code == OP_POWC:
            for i in range(n):
                stack[top, i] = protected_pow(stack[top, i], arg)
        elif code < OFFSET_VAR:
            op = code - OFFSET_CONST
            if op == OP_ADD:
                for i in range(n):
                    stack[top, i] = clamp(stack[top, i] + arg)
            elif op == OP_SUB:
                for i in range(n):
                    stack[top, i] = clamp(stack[top, i] - arg)
            elif op == OP_MUL:
                for i in range(n):
                    stack[top, i] = clamp(stack[top, i] * arg)
            else:
                for i in range(n):
                    stack[top, i] = protected_div(stack[top, i], arg)
        else:
            op = code - OFFSET_VAR
            which = int(arg)
            src = x if which == 0 else (y if which == 1 else z)
            if op == OP_ADD:
                for i in range(n):
                    stack[top, i] = clamp(stack[top, i] + clamp(src[i]))
            elif op == OP_SUB:
                for i in range(n):
                    stack[top, i] = clamp(stack[top, i] - clamp(src[i]))
            elif op == OP_MUL:
                for i in range(n):
                    stack[top, i] = clamp(stack[top, i] * clamp(src[i]))
            else:
                for i in range(n):
                    stack[top, i] = protected_div(stack[top, i], clamp(src[i]))
    for i in range(n):
        out[i] = stack[0, i]


@njit(parallel=True)
def program_points(codes, args, depth, x, y, z, out, block):
    """``out[p] = program(x[p], y[p], z[p])`` for 1-D arrays, in blocks of ``block`` points."""
    n = x.shape[0]
    nblocks = (n + block - 1) // block
    for b in prange(nblocks):
        start = b * block
        stop = min(start + block, n)
        stack = np.empty((max(depth, 1), stop - start))
        run_program(codes, args, x[start:stop], y[start:stop], z[start:stop], stack, out[start:stop])


@njit(inline=True)
def _point(o, d, r, s, xs, ys, zs, k):
    xs[k] = o[r, 0] + s * d[r, 0]
    ys[k] = o[r, 1] + s * d[r, 1]
    zs[k] = o[r, 2] + s * d[r, 2]


@njit(inline=True)
def _secant_probe(t, g0, p1, g1, slope, lo, hi):
    """After a Newton probe ``p1`` that did not bracket: the secant through ``(t, g0)`` and
    ``(p1, g1)`` (the true g's own slope) extrapolated ``OVERSHOOT`` times past its root from the
    nearer of the two points, clipped to ``[lo, hi]``; NaN where there is none (no Newton probe,
    g1 NaN or equal to g0, or the probe would repeat a point tried)."""
    if not (math.isfinite(slope) and slope != 0.0) or math.isnan(g1) or g1 == g0 or p1 == t:
        return math.nan
    root = p1 - g1 * (p1 - t) / (g1 - g0)
    if (root - t) * (p1 - t) > 0.0:
        probe = p1 + OVERSHOOT * (root - p1)  # beyond p1 (the root is not between t and p1)
    else:
        probe = t + OVERSHOOT * (root - t)  # behind t
    probe = min(max(probe, lo), hi)
    if probe == p1 or probe == t or not math.isfinite(probe):
        return math.nan
    return probe


@njit(inline=True)
def _changes(ga, gb):
    """Whether the true g has a (NaN-free) sign change between two values (sides ``> 0``, ``<= 0``)."""
    return not (math.isnan(ga) or math.isnan(gb)) and (ga > 0.0) != (gb > 0.0)


@njit()
def refine_block(codes, args, o, d, t, slope, start, m, window, iso, tol, accept, max_steps, stack, t_out, status,
                 evals):
    """Safeguarded root of ``g(s) = program(o + s d) - iso`` near ``s = t`` on every ray.

    Rays ``start … start + m − 1``.  Parameters (all float64 / int64, C order)
    ----------
    codes, args : refine's program (:class:`dsr.refine.RefineTape`); stack : (depth, >= m) scratch.
    o, d : (n, 3) ray origins and directions; t : (n,) DSR's hit parameters.
    slope : (n,) an estimate of dg/ds at ``t`` (the grid's), NaN where none.
    window : half-width of the search window ``[t - window, t + window]`` (units of s).
    iso : τ.  tol : bracket width at which a root is accepted (units of s).
    accept : the estimated error of the latest point (the next secant step through it and the
        point before) below which that secant step is taken, unevaluated, as the root.
    max_steps : Illinois steps at most.
    t_out, status, evals : (n,) outputs – refined parameter (``t`` where not refined), REFINED /
        KEPT (no sign change of the true g found in the window, or NaN) / REJECTED (a sign change
        that is a pole: ``|g|`` at the converged point not below ``|g|`` at the bracket's ends), and
        the number of point evaluations of the program.

    Steps (each one evaluation of the program over the block's rays that need it):

    1. ``g(t)``; zero: refined, NaN: kept.
    2. A probe ``p1``: the Newton step ``t - OVERSHOOT * g(t) / slope`` clipped to the window, or without a
       slope the window's near end ``t - window``.  A sign change between t and p1 is the bracket.
    3. Else, after a Newton probe, the secant probe: the secant through ``(t, g(t))`` and
       ``(p1, g(p1))`` – the true g's slope – extrapolated ``OVERSHOOT`` times past its root from
       the nearer point (:func:`_secant_probe`), compared with ``g(p1)`` if beyond ``p1``, else
       with ``g(t)``: where the grid's slope is too steep (the heart's cusp) it brackets the root
       closely instead of the window's end a cell away.
       Else a probe ``p2`` at the window's end beyond ``p1`` (the other end if p1 is that end); a
       sign change between p1 and p2 is the bracket.  Else, if one end of the window is still
       untried (a Newton probe that went the wrong way), a probe there, against g(t).  No sign
       change at all: the hit is kept.
    4. Illinois regula falsi (Dowell & Jarratt 1971) inside the bracket until it is narrower than
       ``tol``, or the next secant step (through the latest point and the one before) is shorter
       than ``accept``: then that step is taken without evaluating its end (superlinear
       convergence: its end is far closer than ``accept``), clipped into the bracket.

    The sides are ``g > 0`` and ``g <= 0``, as in the transverse test.
    """
    xs = np.empty(m)
    ys = np.empty(m)
    zs = np.empty(m)
    g = np.empty(m)
    a = np.empty(m)
    b = np.empty(m)
    ga = np.empty(m)
    gb = np.empty(m)
    gmin = np.empty(m)
    c = np.empty(m)
    g0 = np.empty(m)
    g1 = np.empty(m)
    p1 = np.empty(m)
    p2 = np.empty(m)
    ps = np.empty(m)
    act = np.empty(m, dtype=np.int64)
    # 1. g at DSR's hit.
    for q in range(m):
        r = start + q
        _point(o, d, r, t[r], xs, ys, zs, q)
    run_program(codes, args, xs, ys, zs, stack, g)
    nact = 0
    for q in range(m):
        r = start + q
        evals[r] = 1
        t_out[r] = t[r]
        status[r] = KEPT
        gq = g[q] - iso
        if gq == 0.0:
            status[r] = REFINED  # DSR's hit is a root of the true g
        elif not math.isnan(gq):
            g0[q] = gq
            act[nact] = q
            nact += 1
    # 2. and 3.: the probes, until a sign change brackets a root.  Stage 1 is the secant probe
    # (only after a Newton probe short of the root); stages 2 and 3 the window's ends.
    ev = np.empty(m, dtype=np.int64)
    for stage in range(4):
        nev = 0
        npass = 0
        for k in range(nact):
            q = act[k]
            r = start + q
            lo = t[r] - window
            hi = t[r] + window
            sq = slope[r]
            if stage == 0:
                if math.isfinite(sq) and sq != 0.0:
                    tq = min(max(t[r] - OVERSHOOT * g0[q] / sq, lo), hi)
                else:
                    tq = lo
                p1[q] = tq
            elif stage == 1:
                tq = _secant_probe(t[r], g0[q], p1[q], g1[q], sq, lo, hi)
                ps[q] = tq
                if math.isnan(tq):
                    act[npass] = q  # not a Newton probe short of the root: straight to stage 2
                    npass += 1
                    continue
            elif stage == 2:
                tq = lo if p1[q] < t[r] else hi  # the window's end beyond the first probe
                if tq == p1[q]:
                    tq = hi if tq == lo else lo
                p2[q] = tq
            else:
                tq = hi if p2[q] == lo else lo  # the end not tried yet (if any)
            c[q] = tq
            ev[nev] = q
            _point(o, d, r, tq, xs, ys, zs, nev)
            nev += 1
        run_program(codes, args, xs[:nev], ys[:nev], zs[:nev], stack, g)
        keep = npass
        for k in range(nev):
            q = ev[k]
            r = start + q
            evals[r] += 1
            gc = g[k] - iso
            # All of [t, p1] is one side: a probe beyond p1 is compared with p1, others with t.
            if stage == 2 or (stage == 1 and (ps[q] - t[r]) * (p1[q] - t[r]) > 0.0):
                ref = g1[q]
                tref = p1[q]
            else:
                ref = g0[q]
                tref = t[r]
            if _changes(ref, gc):
                a[q] = tref
                ga[q] = ref
                b[q] = c[q]
                gb[q] = gc
                gmin[q] = min(abs(ga[q]), abs(gb[q]))
                status[r] = -1  # bracketed
                continue
            if math.isnan(gc):
                continue
            if stage == 0:
                g1[q] = gc
            elif stage == 2:
                lo = t[r] - window
                hi = t[r] + window
                if (p1[q] == lo or p1[q] == hi) and p1[q] != p2[q]:
                    continue  # both ends tried: no sign change anywhere in the window
            elif stage == 3:
                continue
            act[keep] = q
            keep += 1
        nact = keep
    nact = 0
    for q in range(m):
        r = start + q
        if status[r] == -1:
            status[r] = KEPT  # until the bracket converges to a root
            act[nact] = q
            nact += 1
    # 4. Illinois inside the bracket [a, b] (either order).
    for _step in range(max_steps):
        if nact == 0:
            break
        for k in range(nact):
            q = act[k]
            r = start + q
            # Regula falsi point, clipped into the bracket against rounding.
            cq = b[q] - gb[q] * (b[q] - a[q]) / (gb[q] - ga[q])
            cq = min(max(cq, min(a[q], b[q])), max(a[q], b[q]))
            c[q] = cq
            _point(o, d, r, cq, xs, ys, zs, k)
        run_program(codes, args, xs[:nact], ys[:nact], zs[:nact], stack, g)
        keep = 0
        for k in range(nact):
            q = act[k]
            r = start + q
            evals[r] += 1
            gc = g[k] - iso
            if math.isnan(gc):
                continue  # NaN inside the bracket: keep DSR's hit (status stays KEPT)
            # The next secant step, through the two latest points, estimates the error of the
            # new one without evaluating it (superlinear convergence: it is far smaller still).
            dg = gc - gb[q]
            secant = c[q] - gc * (c[q] - b[q]) / dg if dg != 0.0 else c[q]
            est = abs(secant - c[q]) if dg != 0.0 else np.inf
            if (gc > 0.0) != (gb[q] > 0.0):
                a[q] = b[q]
                ga[q] = gb[q]
            else:
                ga[q] *= 0.5  # Illinois: the end kept twice has its value halved
            b[q] = c[q]
            gb[q] = gc
            if gc == 0.0 or est <= accept or abs(b[q] - a[q]) <= tol or _step == max_steps - 1:
                if abs(gc) <= gmin[q]:
                    t_out[r] = c[q]
                    if gc != 0.0 and est <= accept:
                        # That secant step, taken without evaluating its end (its error is
                        # of the order of est times the bracket's), inside the bracket.
                        t_out[r] = min(max(secant, min(a[q], b[q])), max(a[q], b[q]))
                    status[r] = REFINED
                else:
                    # |g| not below the bracket's ends when the search ends: a pole (|g| grows
                    # towards the sign change), not a root – DSR's hit is kept.
                    status[r] = REJECTED
                continue
            act[keep] = q
            keep += 1
        nact = keep


@njit(parallel=True)
def refine_rays(codes, args, depth, o, d, t, slope, window, iso, tol, accept, max_steps, block, t_out, status,
                evals):
    """:func:`refine_block` over the rays in blocks of ``block`` (``depth``: the program's stack depth)."""
    n = t.shape[0]
    nblocks = (n + block - 1) // block
    for bi in prange(nblocks):
        start = bi * block
        m = min(start + block, n) - start
        stack = np.empty((max(depth, 1), m))
        refine_block(codes, args, o, d, t, slope, start, m, window, iso, tol, accept, max_steps, stack, t_out,
                     status, evals)


@njit(inline=True)
def _trilinear_at(values, fi, fj, fk):
    nx, ny, nz = values.shape
    i = min(max(int(math.floor(fi)), 0), nx - 2)
    j = min(max(int(math.floor(fj)), 0), ny - 2)
    k = min(max(int(math.floor(fk)), 0), nz - 2)
    u = _unit01(fi - i)
    v = _unit01(fj - j)
    w = _unit01(fk - k)
    acc = 0.0
    for dk in range(2):
        wk = w if dk == 1 else 1.0 - w
        for dj in range(2):
            wj = v if dj == 1 else 1.0 - v
            for di in range(2):
                wi = u if di == 1 else 1.0 - u
                acc += wi * wj * wk * values[i + di, j + dj, k + dk]
    return acc


@njit(inline=True)
def _unit01(x):
    return 0.0 if x < 0.0 else (1.0 if x > 1.0 else x)


@njit()
def gather_rows(hit, depth, row0, height, params, values, eta, r0, r1, rows, cols, o, d, t, along, slope):
    """The pixel-centre rays of the hit pixels of band rows ``r0 … r1 − 1``, as the ray caster
    builds them, and DSR's hits; returns their number.

    ``hit``/``depth`` (band, W) the ray caster's outputs (row 0 is image row ``row0`` of an image
    ``height`` rows high), ``params`` its parameter array (camera at ``P_CAM``).  Writes per hit,
    from index 0, ``rows``/``cols`` (band coordinates), world ``o``/``d`` (·, 3), ``t = depth /
    along`` (ray parameter) with ``along = d · forward``, and ``slope``: the central difference
    over ``t ± eta`` of the voxels' trilinear interpolant along the ray (the start of refine's
    Newton probe).
    """
    W = hit.shape[1]
    ihx = 1.0 / params[P_SPACING]
    ihy = 1.0 / params[P_SPACING + 1]
    ihz = 1.0 / params[P_SPACING + 2]
    parallel = params[P_CAM + 12] != 0.0
    k = 0
    for rr in range(r0, r1):
        row = rr + row0
        vv = 1.0 - (row + 0.5) * (2.0 / height)
        for col in range(W):
            if not hit[rr, col]:
                continue
            uu = (col + 0.5) * (2.0 / W) - 1.0
            rx = uu * params[P_CAM + 6] + vv * params[P_CAM + 9]
            ry = uu * params[P_CAM + 7] + vv * params[P_CAM + 10]
            rz = uu * params[P_CAM + 8] + vv * params[P_CAM + 11]
            if parallel:
                o[k, 0] = params[P_CAM] + rx
                o[k, 1] = params[P_CAM + 1] + ry
                o[k, 2] = params[P_CAM + 2] + rz
                d[k, 0] = params[P_CAM + 3]
                d[k, 1] = params[P_CAM + 4]
                d[k, 2] = params[P_CAM + 5]
            else:
                o[k, 0] = params[P_CAM]
                o[k, 1] = params[P_CAM + 1]
                o[k, 2] = params[P_CAM + 2]
                d[k, 0] = params[P_CAM + 3] + rx
                d[k, 1] = params[P_CAM + 4] + ry
                d[k, 2] = params[P_CAM + 5] + rz
            al = d[k, 0] * params[P_CAM + 3] + d[k, 1] * params[P_CAM + 4] + d[k, 2] * params[P_CAM + 5]
            along[k] = al
            tk = depth[rr, col] / al
            t[k] = tk
            f0 = 0.0
            f1 = 0.0
            for s in range(2):
                tt = tk + (2 * s - 1) * eta
                fs = _trilinear_at(values, (o[k, 0] + tt * d[k, 0] - params[P_ORIGIN]) * ihx,
                                   (o[k, 1] + tt * d[k, 1] - params[P_ORIGIN + 1]) * ihy,
                                   (o[k, 2] + tt * d[k, 2] - params[P_ORIGIN + 2]) * ihz)
                if s == 0:
                    f0 = fs
                else:
                    f1 = fs
            slope[k] = (f1 - f0) / (2.0 * eta)
            rows[k] = rr
            cols[k] = col
            k += 1
    return k


@njit(inline=True)
def _hit_normal(values, flat, params, px, py, pz, ux, uy, uz, gxq, gyq, gzq, slope_unit, use_grid):
    """The unit normal of a refined hit: the programs' gradient ``(gxq, gyq, gzq)``, or the grid's
    (:func:`dsr._kernels.normal_at`) where ``use_grid`` or where that gradient is NaN or below 1e-3
    of the grid's slope along the unit ray ``slope_unit``; ``-ray`` where both vanish."""
    nx, ny, nz = values.shape
    ox0 = params[P_ORIGIN]
    oy0 = params[P_ORIGIN + 1]
    oz0 = params[P_ORIGIN + 2]
    hx = params[P_SPACING]
    hy = params[P_SPACING + 1]
    hz = params[P_SPACING + 2]
    vx = gxq
    vy = gyq
    vz = gzq
    grid_normal = use_grid
    if not use_grid:
        # A singular curve of the surface (the heart's rim: f has a triple root there and
        # its gradient vanishes) gives a tiny gradient of noisy direction: where the true
        # gradient is below 1e-3 of the grid's slope along the ray, the grid's normal.
        size = max(abs(vx), abs(vy), abs(vz))
        grid_normal = not (size >= 1e-3 * abs(slope_unit))
    if grid_normal:
        fi = (px - ox0) / hx
        fj = (py - oy0) / hy
        fk = (pz - oz0) / hz
        ci = min(max(int(math.floor(fi)), 0), nx - 2)
        cj = min(max(int(math.floor(fj)), 0), ny - 2)
        ck = min(max(int(math.floor(fk)), 0), nz - 2)
        vx, vy, vz = normal_at(values, flat, ci, cj, ck, _unit01(fi - ci), _unit01(fj - cj),
                               _unit01(fk - ck), hx, hy, hz)
    # Scaled by the largest component first: a clamped 1e300 component would square to inf.
    big = max(abs(vx), abs(vy), abs(vz))
    if big > 0.0 and big < np.inf:
        vx /= big
        vy /= big
        vz /= big
        gl = math.sqrt(vx * vx + vy * vy + vz * vz)
        nx_ = vx / gl
        ny_ = vy / gl
        nz_ = vz / gl
    else:
        nx_ = -ux
        ny_ = -uy
        nz_ = -uz
    return nx_, ny_, nz_


@njit(parallel=True)
def refine_image(field, grid, params, shading, program, gradient, search, chunks, mask, image, counts):
    """``dsr.render(method="refine")``'s pass after the ray caster, in place, chunk by chunk of rows.

    Parameters
    ----------
    field : (values, flat, cand) as the ray caster's.
    grid, params : the ray caster's ``grid_tuple`` and parameter array (camera included).
    shading : (lights, material, shin_int, background) – ``background`` (4,) uint8.
    program : (codes, args) refine's program of f.
    gradient : (codes_x, args_x, codes_y, args_y, codes_z, args_z, use_grid) – the programs of
        ∂f/∂x, ∂f/∂y, ∂f/∂z; ``use_grid``: ignore them, the normal is the grid's (trilinear voxel
        gradients, :func:`dsr._kernels.normal_at`) at the refined point.  The grid's normal also
        where the programs' gradient is NaN or below 1e-3 of the grid's slope along the ray (a
        singular curve of the surface, where the true gradient vanishes).
    search : (eta, window, iso, tol, accept, max_steps, stack_depth, has_mask) – the Newton
        slope's half-span, :func:`refine_block`'s settings, the programs' largest stack, and
        whether ``mask`` (uint8, one per cell) is a real cell mask: a refined hit that lands in a
        masked cell keeps DSR's hit and counts as rejected.
    chunks : (nchunks + 1,) int64 – band rows ``chunks[c] … chunks[c + 1] − 1`` form chunk ``c``
        (its hits are evaluated together), ``chunks[-1]`` the band's height.
    image : (hit, depth, row0, height, normals, rgba, want_normals, want_rgba) – the ray caster's
        ``hit`` and ``depth`` (band, W) (depth rewritten here), the band's first image row and the
        image's height, ``normals`` (band, W, 3) and ``rgba`` (band, W, 4) written whole when
        wanted (NaN / the background where nothing is hit).
    counts : (nchunks, 10) int64 – per chunk: refined, kept, rejected, program evaluations,
        normals, shadow rays, specular terms, cells visited, transverse cells, blocks skipped.
    """
    values, flat, cand = field
    lights, material, shin_int, background = shading
    codes, args = program
    gcx, gax, gcy, gay, gcz, gaz, use_grid = gradient
    eta, window, iso, tol, accept, max_steps, stack_depth, has_mask = search
    hit, depth, row0, height, normals, rgba, want_normals, want_rgba = image
    W = hit.shape[1]
    nx, ny, nz = values.shape
    mx, my, mz = mask.shape
    ox0 = params[P_ORIGIN]
    oy0 = params[P_ORIGIN + 1]
    oz0 = params[P_ORIGIN + 2]
    hx = params[P_SPACING]
    hy = params[P_SPACING + 1]
    hz = params[P_SPACING + 2]
    for c in prange(chunks.shape[0] - 1):
        r0 = chunks[c]
        r1 = chunks[c + 1]
        m = 0
        for rr in range(r0, r1):
            for col in range(W):
                if hit[rr, col]:
                    m += 1
                else:
                    if want_rgba:
                        for ch in range(4):
                            rgba[rr, col, ch] = background[ch]
                    if want_normals:
                        for ch in range(3):
                            normals[rr, col, ch] = np.nan
        if m == 0:
            continue
        rows = np.empty(m, dtype=np.int64)
        cols = np.empty(m, dtype=np.int64)
        o = np.empty((m, 3))
        d = np.empty((m, 3))
        t = np.empty(m)
        along = np.empty(m)
        slope = np.empty(m)
        gather_rows(hit, depth, row0, height, params, values, eta, r0, r1, rows, cols, o, d, t, along, slope)
        t_new = np.empty(m)
        status = np.empty(m, dtype=np.int64)
        evals = np.empty(m, dtype=np.int64)
        stack = np.empty((max(stack_depth, 1), m))
        refine_block(codes, args, o, d, t, slope, 0, m, window, iso, tol, accept, max_steps, stack, t_new, status,
                     evals)
        n_eval = 0
        for q in range(m):
            n_eval += evals[q]
            if has_mask and status[q] == REFINED:
                # A refined hit never lands in a masked (pole) cell: such a hit keeps DSR's.
                ci = min(max(int(math.floor((o[q, 0] + t_new[q] * d[q, 0] - ox0) / hx)), 0), mx - 1)
                cj = min(max(int(math.floor((o[q, 1] + t_new[q] * d[q, 1] - oy0) / hy)), 0), my - 1)
                ck = min(max(int(math.floor((o[q, 2] + t_new[q] * d[q, 2] - oz0) / hz)), 0), mz - 1)
                if mask[ci, cj, ck] != 0:
                    status[q] = REJECTED
                    t_new[q] = t[q]
            depth[rows[q], cols[q]] = t_new[q] * along[q]
        gx = np.empty(m)
        gy = np.empty(m)
        gz = np.empty(m)
        want_shading = want_normals or want_rgba
        if want_shading and not use_grid:
            xs = np.empty(m)
            ys = np.empty(m)
            zs = np.empty(m)
            for q in range(m):
                _point(o, d, q, t_new[q], xs, ys, zs, q)
            run_program(gcx, gax, xs, ys, zs, stack, gx)
            run_program(gcy, gay, xs, ys, zs, stack, gy)
            run_program(gcz, gaz, xs, ys, zs, stack, gz)
            n_eval += 3 * m
        n_refined = 0
        n_kept = 0
        n_rejected = 0
        n_shadow = 0
        n_spec = 0
        n_cells = 0
        n_trans = 0
        n_blocks = 0
        for q in range(m):
            s = status[q]
            if s == REFINED:
                n_refined += 1
            elif s == KEPT:
                n_kept += 1
            else:
                n_rejected += 1
            if not want_shading:
                continue
            rr = rows[q]
            cc = cols[q]
            tq = t_new[q]
            px = o[q, 0] + tq * d[q, 0]
            py = o[q, 1] + tq * d[q, 1]
            pz = o[q, 2] + tq * d[q, 2]
            dl = math.sqrt(d[q, 0] ** 2 + d[q, 1] ** 2 + d[q, 2] ** 2)
            ux = d[q, 0] / dl
            uy = d[q, 1] / dl
            uz = d[q, 2] / dl
            nx_, ny_, nz_ = _hit_normal(values, flat, params, px, py, pz, ux, uy, uz, gx[q], gy[q], gz[q],
                                        slope[q] / dl, use_grid)
            if want_normals:
                normals[rr, cc, 0] = nx_
                normals[rr, cc, 1] = ny_
                normals[rr, cc, 2] = nz_
            if want_rgba:
                r_, g_, b_, ns, nsp, nc, nt, nb = shade(flat, cand, grid, params, lights, material, shin_int, False,
                                                        px, py, pz, nx_, ny_, nz_, ux, uy, uz)
                rgba[rr, cc, 0] = np.uint8(min(max(r_, 0.0), 1.0) * 255.0 + 0.5)
                rgba[rr, cc, 1] = np.uint8(min(max(g_, 0.0), 1.0) * 255.0 + 0.5)
                rgba[rr, cc, 2] = np.uint8(min(max(b_, 0.0), 1.0) * 255.0 + 0.5)
                rgba[rr, cc, 3] = 255
                n_shadow += ns
                n_spec += nsp
                n_cells += nc
                n_trans += nt
                n_blocks += nb
        counts[c, 0] = n_refined
        counts[c, 1] = n_kept
        counts[c, 2] = n_rejected
        counts[c, 3] = n_eval
        counts[c, 4] = m if want_shading else 0
        counts[c, 5] = n_shadow
        counts[c, 6] = n_spec
        counts[c, 7] = n_cells
        counts[c, 8] = n_trans
        counts[c, 9] = n_blocks
