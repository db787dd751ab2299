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
from ._layout import P_ORIGIN, P_SPACING
from ._numba_config import njit, prange
from ._tape_kernels import run_points

#: Values of ``status``.
REFINED, KEPT, REJECTED = 0, 1, 2


@njit(parallel=True)
def refine_rays(codes, args, depth, o, d, t, window, iso, tol, max_steps, block, t_out, status, evals):
    """Safeguarded root of ``g(s) = program(o + s d) - iso`` near ``s = t`` on every ray.

    Parameters (all float64 / int64, C order)
    ----------
    codes, args, depth : the program (:class:`dsr.Tape`).
    o, d : (n, 3) ray origins and directions; t : (n,) DSR's hit parameters.
    window : half-width of the search window ``[t - window, t + window]`` (units of s).
    iso : τ.  tol : bracket width at which a root is accepted (units of s).
    max_steps : Illinois steps at most.  block : rays evaluated together.
    t_out, status, evals : (n,) outputs – refined parameter (``t`` where not refined), REFINED /
        KEPT (no sign change of the true g in the window, or NaN) / REJECTED (a sign change that
        is a pole: ``|g|`` at the converged point not below ``|g|`` at the bracket's ends), and
        the number of point evaluations of the program.

    The bracket is ``[t - window, t]`` when the true g changes sign there (the earlier crossing
    is the first hit), else ``[t, t + window]``; the sides are ``g > 0`` and ``g <= 0``, as in the
    transverse test.  Illinois regula falsi (Dowell & Jarratt 1971) then shrinks it below ``tol``.
    """
    n = t.shape[0]
    nblocks = (n + block - 1) // block
    for bi in prange(nblocks):
        start = bi * block
        m = min(start + block, n) - start
        size = 3 * m
        stack = np.empty((max(depth, 1), size))
        xs = np.empty(size)
        ys = np.empty(size)
        zs = np.empty(size)
        g = np.empty(size)
        a = np.empty(m)
        b = np.empty(m)
        ga = np.empty(m)
        gb = np.empty(m)
        gmin = np.empty(m)
        c = np.empty(m)
        act = np.empty(m, dtype=np.int64)
        for q in range(m):
            r = start + q
            for s in range(3):
                tt = t[r] + (s - 1) * window
                xs[3 * q + s] = o[r, 0] + tt * d[r, 0]
                ys[3 * q + s] = o[r, 1] + tt * d[r, 1]
                zs[3 * q + s] = o[r, 2] + tt * d[r, 2]
        run_points(codes, args, xs, ys, zs, stack, g)
        nact = 0
        for q in range(m):
            r = start + q
            evals[r] = 3
            t_out[r] = t[r]
            status[r] = KEPT
            g0 = g[3 * q] - iso
            g1 = g[3 * q + 1] - iso
            g2 = g[3 * q + 2] - iso
            if g1 == 0.0:
                status[r] = REFINED  # DSR's hit is a root of the true g
                continue
            if math.isnan(g1):
                continue
            if not math.isnan(g0) and (g0 > 0.0) != (g1 > 0.0):
                a[q] = t[r] - window
                ga[q] = g0
            elif not math.isnan(g2) and (g1 > 0.0) != (g2 > 0.0):
                a[q] = t[r] + window
                ga[q] = g2
            else:
                continue
            b[q] = t[r]
            gb[q] = g1
            gmin[q] = min(abs(ga[q]), abs(gb[q]))
            act[nact] = q
            nact += 1
        for _step in range(max_steps):
            if nact == 0:
                break
            for k in range(nact):
                q = act[k]
                r = start + q
                # Regula falsi point, clipped into the bracket against rounding.
                cq = b[q] - gb[q] * (b[q] - a[q]) / (gb[q] - ga[q])
                lo = min(a[q], b[q])
                hi = max(a[q], b[q])
                cq = min(max(cq, lo), hi)
                c[q] = cq
                xs[k] = o[r, 0] + cq * d[r, 0]
                ys[k] = o[r, 1] + cq * d[r, 1]
                zs[k] = o[r, 2] + cq * d[r, 2]
            run_points(codes, args, xs[:nact], ys[:nact], zs[:nact], stack, g)
            keep = 0
            for k in range(nact):
                q = act[k]
                r = start + q
                evals[r] += 1
                gc = g[k] - iso
                if math.isnan(gc):
                    continue  # NaN inside the bracket: keep DSR's hit (status stays KEPT)
                if (gc > 0.0) != (gb[q] > 0.0):
                    a[q] = b[q]
                    ga[q] = gb[q]
                else:
                    ga[q] *= 0.5  # Illinois: the end kept twice has its value halved
                b[q] = c[q]
                gb[q] = gc
                if gc == 0.0 or abs(b[q] - a[q]) <= tol or _step == max_steps - 1:
                    if abs(gc) <= gmin[q]:
                        t_out[r] = c[q]
                        status[r] = REFINED
                    else:
                        status[r] = REJECTED  # |g| grew towards the crossing: a pole, not a root
                    continue
                act[keep] = q
                keep += 1
            nact = keep


@njit(inline=True)
def _unit01(x):
    return 0.0 if x < 0.0 else (1.0 if x > 1.0 else x)


@njit(parallel=True)
def shade_hits(values, flat, cand, grid, params, lights, material, shin_int, points, dirs, grads,
               use_grid, want_rgba, colours, normals, counts):
    """Normal and colour of each refined hit.

    ``points`` (n, 3) world hits, ``dirs`` (n, 3) ray directions (any length), ``grads`` (n, 3)
    the field's gradient there (ignored when ``use_grid``: then the trilinear interpolation of
    the voxel gradients at the point, :func:`dsr._kernels.normal_at`, as the ray caster's own
    normals).  Writes ``normals`` (n, 3, unit; ``-direction`` where the gradient vanishes or is
    not finite), ``colours`` (n, 3, in [0, 1], when ``want_rgba``) and ``counts`` (n, 5: normals,
    shadow rays, specular terms, cells, transverse cells, blocks skipped → columns 0..5).
    """
    n = points.shape[0]
    nx, ny, nz = values.shape
    ox0 = params[P_ORIGIN]
    oy0 = params[P_ORIGIN + 1]
    oz0 = params[P_ORIGIN + 2]
    hx = params[P_SPACING]
    hy = params[P_SPACING + 1]
    hz = params[P_SPACING + 2]
    for p in prange(n):
        px = points[p, 0]
        py = points[p, 1]
        pz = points[p, 2]
        dl = math.sqrt(dirs[p, 0] ** 2 + dirs[p, 1] ** 2 + dirs[p, 2] ** 2)
        ux = dirs[p, 0] / dl
        uy = dirs[p, 1] / dl
        uz = dirs[p, 2] / dl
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
        normals[p, 0] = nx_
        normals[p, 1] = ny_
        normals[p, 2] = nz_
        counts[p, 0] = 1
        if want_rgba:
            r_, g_, b_, ns, nsp, nc, nt, nb = shade(flat, cand, grid, params, lights, material, shin_int, False,
                                                    px, py, pz, nx_, ny_, nz_, ux, uy, uz)
            colours[p, 0] = r_
            colours[p, 1] = g_
            colours[p, 2] = b_
            counts[p, 1] = ns
            counts[p, 2] = nsp
            counts[p, 3] = nc
            counts[p, 4] = nt
            counts[p, 5] = nb
