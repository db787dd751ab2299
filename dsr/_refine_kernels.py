"""numba kernels of ``method="refine"`` (private; :mod:`dsr.refine` is the public wrapper and
``dsr/_refine_reference.py`` the slow NumPy twin the tests hold :func:`refine_rays` to).

:func:`refine_rays` finishes DSR's hits on the true field: rays are taken in blocks of ``block``
and every step evaluates the program once over all still-active rays of the block (the tape
interpreter's dispatch is paid once per instruction per block, not per ray – the same layout as
:func:`dsr._tape_kernels.tape_points`).  :func:`shade_hits` gives the refined hits their normal
and colour with the ray caster's own shading (:func:`dsr._kernels.shade`, shadow rays included).

Numba's cache does not notice edits to ``dsr/_kernels.py`` or ``dsr/_tape_kernels.py`` (the
callees inlined here): after editing them delete this module's ``__pycache__`` entries.
"""

from __future__ import annotations

import math

import numpy as np

from ._kernels import normal_at, shade
from ._layout import P_CAM, P_ORIGIN, P_SPACING
from ._numba_config import njit, prange
from ._tape_kernels import run_points

#: Values of ``status``.
REFINED, KEPT, REJECTED = 0, 1, 2
#: The Newton probe goes this many Newton steps: past the root unless the grid's slope is more
#: than 1.5× too steep, so that it brackets the root with DSR's hit (a probe short of the root
#: would send the next one to the window's end, and the bracket would be a cell wide).
OVERSHOOT = 1.5


@njit(inline=True)
def _point(o, d, r, s, xs, ys, zs, k):
    xs[k] = o[r, 0] + s * d[r, 0]
    ys[k] = o[r, 1] + s * d[r, 1]
    zs[k] = o[r, 2] + s * d[r, 2]


@njit(inline=True)
def _changes(ga, gb):
    """Whether the true g has a (NaN-free) sign change between two values (sides ``> 0``, ``<= 0``)."""
    return not (math.isnan(ga) or math.isnan(gb)) and (ga > 0.0) != (gb > 0.0)


@njit(parallel=True)
def refine_rays(codes, args, depth, o, d, t, slope, window, iso, tol, accept, max_steps, block, t_out, status,
                evals):
    """Safeguarded root of ``g(s) = program(o + s d) - iso`` near ``s = t`` on every ray.

    Parameters (all float64 / int64, C order)
    ----------
    codes, args, depth : the program (:class:`dsr.Tape`).
    o, d : (n, 3) ray origins and directions; t : (n,) DSR's hit parameters.
    slope : (n,) an estimate of dg/ds at ``t`` (the grid's), NaN where none.
    window : half-width of the search window ``[t - window, t + window]`` (units of s).
    iso : τ.  tol : bracket width at which a root is accepted (units of s).
    accept : the estimated error of the latest point (the next secant step through it and the
        point before) below which that secant step is taken, unevaluated, as the root.
    max_steps : Illinois steps at most.  block : rays evaluated together.
    t_out, status, evals : (n,) outputs – refined parameter (``t`` where not refined), REFINED /
        KEPT (no sign change of the true g found in the window, or NaN) / REJECTED (a sign change
        that is a pole: ``|g|`` at the converged point not below ``|g|`` at the bracket's ends), and
        the number of point evaluations of the program.

    Steps (each one evaluation of the program over the block's rays that need it):

    1. ``g(t)``; zero: refined, NaN: kept.
    2. A probe ``p1``: the Newton step ``t - OVERSHOOT * g(t) / slope`` clipped to the window, or without a
       slope the window's near end ``t - window``.  A sign change between t and p1 is the bracket.
    3. Else a probe ``p2`` at the window's end beyond ``p1`` (the other end if p1 is that end); a
       sign change between p1 and p2 is the bracket.  Else, if one end of the window is still
       untried (a Newton probe that went the wrong way), a probe there, against g(t).  No sign
       change at all: the hit is kept.
    4. Illinois regula falsi (Dowell & Jarratt 1971) inside the bracket until it is narrower than
       ``tol``, or the next secant step (through the latest point and the one before) is shorter
       than ``accept``: then that step is taken without evaluating its end (superlinear
       convergence: its end is far closer than ``accept``), clipped into the bracket.

    The sides are ``g > 0`` and ``g <= 0``, as in the transverse test.
    """
    n = t.shape[0]
    nblocks = (n + block - 1) // block
    for bi in prange(nblocks):
        start = bi * block
        m = min(start + block, n) - start
        stack = np.empty((max(depth, 1), m))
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
        act = np.empty(m, dtype=np.int64)
        # 1. g at DSR's hit.
        for q in range(m):
            r = start + q
            _point(o, d, r, t[r], xs, ys, zs, q)
        run_points(codes, args, xs, ys, zs, stack, g)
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
        # 2. and 3.: the probes, until a sign change brackets a root.
        for probe in range(3):
            for k in range(nact):
                q = act[k]
                r = start + q
                lo = t[r] - window
                hi = t[r] + window
                sq = slope[r]
                if probe == 0:
                    if math.isfinite(sq) and sq != 0.0:
                        tq = min(max(t[r] - OVERSHOOT * g0[q] / sq, lo), hi)
                    else:
                        tq = lo
                    p1[q] = tq
                elif probe == 1:
                    tq = lo if p1[q] < t[r] else hi  # the window's end beyond the first probe
                    if tq == p1[q]:
                        tq = hi if tq == lo else lo
                    p2[q] = tq
                else:
                    tq = hi if p2[q] == lo else lo  # the end not tried yet (if any)
                c[q] = tq
                _point(o, d, r, tq, xs, ys, zs, k)
            run_points(codes, args, xs[:nact], ys[:nact], zs[:nact], stack, g)
            keep = 0
            for k in range(nact):
                q = act[k]
                r = start + q
                evals[r] += 1
                gc = g[k] - iso
                # Probe 1 is compared with probe 0 (all of [t, p1] is one side), the others with g(t).
                if probe == 1:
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
                if probe == 0:
                    g1[q] = gc
                elif probe == 1:
                    lo = t[r] - window
                    hi = t[r] + window
                    if (p1[q] == lo or p1[q] == hi) and p1[q] != p2[q]:
                        continue  # both ends tried: no sign change anywhere in the window
                else:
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
            run_points(codes, args, xs[:nact], ys[:nact], zs[:nact], stack, g)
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


@njit(parallel=True)
def gather_hits(hit, depth, row0, height, params, values, eta, starts, rows, cols, o, d, t, along, slope):
    """The pixel-centre rays of the hit pixels, as the ray caster builds them, and DSR's hits.

    ``hit``/``depth`` (band, W) the ray caster's outputs (row 0 is image row ``row0`` of an image
    ``height`` rows high), ``params`` its parameter array (camera at ``P_CAM``), ``starts`` (band,)
    the index of each row's first hit in the outputs.  Writes per hit ``rows``/``cols`` (band
    coordinates), world ``o``/``d`` (n, 3), ``t = depth / along`` (ray parameter) with ``along =
    d · forward``, and ``slope``: the central difference over ``t ± eta`` of the voxels' trilinear
    interpolant along the ray (the start of refine's Newton probe).
    """
    band, W = hit.shape
    ihx = 1.0 / params[P_SPACING]
    ihy = 1.0 / params[P_SPACING + 1]
    ihz = 1.0 / params[P_SPACING + 2]
    parallel = params[P_CAM + 12] != 0.0
    for rr in prange(band):
        k = starts[rr]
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


@njit(parallel=True)
def shade_hits(values, flat, cand, grid, params, lights, material, shin_int, hits, grads, use_grid, want_rgba,
               want_normals, image):
    """Depth, normal and colour of each refined hit, written into the render's outputs.

    ``hits = (rows, cols, o, d, t, along)``: band pixel, world ray (``d`` any length), refined
    ray parameter and ``d · forward`` per hit.  ``grads`` (n, 3) the field's gradient at the hits
    (ignored when ``use_grid``: then the trilinear interpolation of the voxel gradients at the
    point, :func:`dsr._kernels.normal_at`, as the ray caster's own normals).  ``image = (depth,
    normals, rgba, counts)``: writes ``depth`` (``t · along``), ``normals`` (unit; ``-direction``
    where the gradient vanishes or is not finite) when ``want_normals``, ``rgba`` (opaque) when
    ``want_rgba``, and ``counts`` (n, 6: normals, shadow rays, specular terms, cells, transverse
    cells, blocks skipped).
    """
    rows, cols, o, d, t, along = hits
    depth, normals, rgba, counts = image
    n = t.shape[0]
    nx, ny, nz = values.shape
    ox0 = params[P_ORIGIN]
    oy0 = params[P_ORIGIN + 1]
    oz0 = params[P_ORIGIN + 2]
    hx = params[P_SPACING]
    hy = params[P_SPACING + 1]
    hz = params[P_SPACING + 2]
    for p in prange(n):
        rr = rows[p]
        cc = cols[p]
        depth[rr, cc] = t[p] * along[p]
        if not (want_normals or want_rgba):
            continue
        px = o[p, 0] + t[p] * d[p, 0]
        py = o[p, 1] + t[p] * d[p, 1]
        pz = o[p, 2] + t[p] * d[p, 2]
        dl = math.sqrt(d[p, 0] ** 2 + d[p, 1] ** 2 + d[p, 2] ** 2)
        ux = d[p, 0] / dl
        uy = d[p, 1] / dl
        uz = d[p, 2] / dl
        if use_grid:
            fi = (px - ox0) / hx
            fj = (py - oy0) / hy
            fk = (pz - oz0) / hz
            ci = min(max(int(math.floor(fi)), 0), nx - 2)
            cj = min(max(int(math.floor(fj)), 0), ny - 2)
            ck = min(max(int(math.floor(fk)), 0), nz - 2)
            gx, gy, gz = normal_at(values, flat, ci, cj, ck, _unit01(fi - ci), _unit01(fj - cj),
                                   _unit01(fk - ck), hx, hy, hz)
        else:
            gx = grads[p, 0]
            gy = grads[p, 1]
            gz = grads[p, 2]
        # Scaled by the largest component first: a clamped 1e300 component would square to inf.
        big = max(abs(gx), abs(gy), abs(gz))
        if big > 0.0 and big < np.inf:
            gx /= big
            gy /= big
            gz /= big
            gl = math.sqrt(gx * gx + gy * gy + gz * gz)
            nx_ = gx / gl
            ny_ = gy / gl
            nz_ = gz / gl
        else:
            nx_ = -ux
            ny_ = -uy
            nz_ = -uz
        if want_normals:
            normals[rr, cc, 0] = nx_
            normals[rr, cc, 1] = ny_
            normals[rr, cc, 2] = nz_
        counts[p, 0] = 1
        if want_rgba:
            r_, g_, b_, ns, nsp, nc, nt, nb = shade(flat, cand, grid, params, lights, material, shin_int, False,
                                                    px, py, pz, nx_, ny_, nz_, ux, uy, uz)
            rgba[rr, cc, 0] = np.uint8(min(max(r_, 0.0), 1.0) * 255.0 + 0.5)
            rgba[rr, cc, 1] = np.uint8(min(max(g_, 0.0), 1.0) * 255.0 + 0.5)
            rgba[rr, cc, 2] = np.uint8(min(max(b_, 0.0), 1.0) * 255.0 + 0.5)
            rgba[rr, cc, 3] = 255
            counts[p, 1] = ns
            counts[p, 2] = nsp
            counts[p, 3] = nc
            counts[p, 4] = nt
            counts[p, 5] = nb
