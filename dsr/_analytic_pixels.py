"""numba passes of the analytic renderer around its search (private; :func:`dsr.analytic.render_analytic`
is the public wrapper): the pixels' rays in tile order before it, depth, exact normals and
headlight shading after it.

:func:`tile_rays` is ``dsr.Camera.rays()`` (its operations in its order: the same bits, tested)
written straight in the order of :func:`dsr.analytic.tile_order` – the NumPy rays and their
reordering cost more than the torus's whole tile pass (20 + 8 ms of CPU at 500²).

:func:`shade_hits` is :func:`dsr.analytic.hit_normals` with :func:`dsr.analytic.shade_headlight`
(the NumPy twin the tests hold it to) and ``Camera.depth_of``, per chunk of rays.

The gradient's three programs are evaluated as ``method="refine"`` evaluates them – packed as
:class:`dsr.refine.RefineTape` and run by its block interpreter
(:func:`dsr._refine_kernels.run_program`: fused leaf operands, integer powers by binary
powering), once over each chunk's hits.  So a gradient component differs from
:func:`dsr.evaluate_tape`'s only in integer powers, by the few ulps stated in :mod:`dsr.refine`;
everything else – the point, the depth, the normalisation and the shading – repeats the twin's
operations in the same order.  Per chunk of pixels: no per-hit array leaves the kernel, and no
NumPy pass runs over the image.
"""

from __future__ import annotations

import math

import numpy as np

from ._numba_config import njit, prange
from ._refine_kernels import run_program


@njit(parallel=True)
def tile_rays(eye, forward, half_right, half_up, parallel, width, height, order, o, d):
    """The rays of pixels ``order[j]`` (row-major pixel numbers) → ``o[j]``, ``d[j]`` (world units).

    ``eye, forward, half_right, half_up`` (3,): ``Camera.image_plane()``; ``parallel``: parallel
    projection.  The formulas and their order of operations are ``Camera.pixel_coordinates`` and
    ``Camera.rays``' (the norm a sum of squares from the first component on, as NumPy's).
    """
    n = order.shape[0]
    su = 2.0 / width
    sv = 2.0 / height
    for j in prange(n):
        row = order[j] // width
        col = order[j] - row * width
        u = (float(col) + 0.5) * su - 1.0
        v = 1.0 - (float(row) + 0.5) * sv
        if parallel:
            for c in range(3):
                o[j, c] = eye[c] + (u * half_right[c] + v * half_up[c])
                d[j, c] = forward[c]
        else:
            dx = forward[0] + (u * half_right[0] + v * half_up[0])
            dy = forward[1] + (u * half_right[1] + v * half_up[1])
            dz = forward[2] + (u * half_right[2] + v * half_up[2])
            norm = math.sqrt(dx * dx + dy * dy + dz * dz)
            d[j, 0] = dx / norm
            d[j, 1] = dy / norm
            d[j, 2] = dz / norm
            for c in range(3):
                o[j, c] = eye[c]


@njit(parallel=True)
def shade_hits(o, d, t, order, position, forward, gradient, stack_depth, colour, background, chunk,
               depth_out, normals_out, rgba_out, want_normals, want_rgba):
    """Depth, unit normal and colour of pixel ``order[j]`` from its ray ``j``'s hit ``t[j]`` (NaN: none).

    Parameters
    ----------
    o, d : (n, 3) float64
        The rays (world units), ray ``j`` that of pixel ``order[j]``.
    t : (n,) float64
        Ray parameter of the hit, NaN where none.
    order : (n,) int64
        The pixel (row-major number) of each ray; the outputs are indexed by pixel.
    position, forward : (3,) float64
        The camera's eye and unit view direction (depth is ``(p − position) · forward``).
    gradient : (codes_x, args_x, codes_y, args_y, codes_z, args_z)
        ∂f/∂x, ∂f/∂y, ∂f/∂z as refine's programs; ``stack_depth`` their largest stack.
    colour : (3,) float64
        The surface colour (``ANALYTIC_COLOUR``); ``background`` (3,) uint8 the miss colour.
    chunk : int
        Pixels per parallel chunk (their hits are evaluated together).
    depth_out : (n,) float32; normals_out : (n, 3) float32; rgba_out : (n, 4) uint8
        Written whole: NaN / the background where nothing is hit; normals and colour only when
        ``want_normals`` / ``want_rgba``.
    """
    cx, ax, cy, ay, cz, az = gradient
    n = t.shape[0]
    nchunks = (n + chunk - 1) // chunk
    for c in prange(nchunks):
        start = c * chunk
        stop = min(n, start + chunk)
        m = 0
        for j in range(start, stop):
            if not math.isnan(t[j]):
                m += 1
        idx = np.empty(m, dtype=np.int64)
        xs = np.empty(m)
        ys = np.empty(m)
        zs = np.empty(m)
        k = 0
        for j in range(start, stop):
            ti = t[j]
            i = order[j]
            if math.isnan(ti):
                depth_out[i] = np.float32(np.nan)
                if want_normals:
                    for ch in range(3):
                        normals_out[i, ch] = np.float32(np.nan)
                if want_rgba:
                    for ch in range(3):
                        rgba_out[i, ch] = background[ch]
                    rgba_out[i, 3] = np.uint8(255)
                continue
            px = o[j, 0] + ti * d[j, 0]
            py = o[j, 1] + ti * d[j, 1]
            pz = o[j, 2] + ti * d[j, 2]
            depth_out[i] = np.float32((px - position[0]) * forward[0] + (py - position[1]) * forward[1]
                                      + (pz - position[2]) * forward[2])
            idx[k] = j
            xs[k] = px
            ys[k] = py
            zs[k] = pz
            k += 1
        if m == 0 or not (want_normals or want_rgba):
            continue
        stack = np.empty((max(stack_depth, 1), m))
        gx = np.empty(m)
        gy = np.empty(m)
        gz = np.empty(m)
        run_program(cx, ax, xs, ys, zs, stack, gx)
        run_program(cy, ay, xs, ys, zs, stack, gy)
        run_program(cz, az, xs, ys, zs, stack, gz)
        for q in range(m):
            j = idx[q]
            i = order[j]
            vx, vy, vz = gx[q], gy[q], gz[q]
            # Scaled by the largest component first (hit_normals'): a clamped 1e300 squares to inf.
            big = max(abs(vx), max(abs(vy), abs(vz)))
            finite = not (math.isnan(vx) or math.isnan(vy) or math.isnan(vz))
            if finite and big > 0.0 and big < math.inf:
                vx = vx / big
                vy = vy / big
                vz = vz / big
                length = math.sqrt(vx * vx + vy * vy + vz * vz)
                ux, uy, uz = vx / length, vy / length, vz / length
            else:
                ux, uy, uz = -d[j, 0], -d[j, 1], -d[j, 2]  # the documented fallback: never NaN
            if want_normals:
                normals_out[i, 0] = np.float32(ux)
                normals_out[i, 1] = np.float32(uy)
                normals_out[i, 2] = np.float32(uz)
            if want_rgba:
                # shade_headlight's two-sided headlight Phong, its operations in its order.
                ndotl = abs(ux * -d[j, 0] + uy * -d[j, 1] + uz * -d[j, 2])
                spec = ndotl ** 30.0
                value = 0.1 + 0.75 * ndotl
                for ch in range(3):
                    v = np.rint((value * colour[ch] + 0.25 * spec) * 255.0)
                    rgba_out[i, ch] = np.uint8(min(max(v, 0.0), 255.0))
                rgba_out[i, 3] = np.uint8(255)
