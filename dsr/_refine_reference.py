"""Slow, obviously correct NumPy twin of :func:`dsr._refine_kernels.refine_rays` (the tests hold
the kernel to it): one ray at a time, one point at a time, written from the rules in
:mod:`dsr.refine` and not from the kernel."""

from __future__ import annotations

import math

import numpy as np

from ._tape_reference import evaluate_reference

REFINED, KEPT, REJECTED = 0, 1, 2


def refine_reference(codes, args, o, d, t, window, iso, tol, max_steps):
    """``(t_out, status, evals)`` as :func:`dsr._refine_kernels.refine_rays` returns them."""
    n = len(t)
    t_out = np.array(t, dtype=np.float64)
    status = np.full(n, KEPT, dtype=np.int64)
    evals = np.zeros(n, dtype=np.int64)
    for r in range(n):

        def g(s):
            evals[r] += 1
            p = o[r] + s * d[r]
            return float(evaluate_reference(codes, args, p[:1], p[1:2], p[2:3])[0]) - iso

        # The three window points first (the kernel evaluates them together).
        before, here, after = g(t[r] - window), g(t[r]), g(t[r] + window)
        if here == 0.0:
            status[r] = REFINED
            continue
        if math.isnan(here):
            continue
        if not math.isnan(before) and (before > 0) != (here > 0):
            far, gfar = t[r] - window, before
        elif not math.isnan(after) and (here > 0) != (after > 0):
            far, gfar = t[r] + window, after
        else:
            continue  # no sign change of the true g around DSR's hit: keep it
        near, gnear = t[r], here
        smallest = min(abs(gfar), abs(gnear))
        for step in range(max_steps):
            c = near - gnear * (near - far) / (gnear - gfar)
            c = min(max(c, min(far, near)), max(far, near))
            gc = g(c)
            if math.isnan(gc):
                break
            if (gc > 0) != (gnear > 0):
                far, gfar = near, gnear
            else:
                gfar *= 0.5
            near, gnear = c, gc
            if gc == 0.0 or abs(near - far) <= tol or step == max_steps - 1:
                if abs(gc) <= smallest:
                    t_out[r], status[r] = c, REFINED
                else:
                    status[r] = REJECTED
                break
    return t_out, status, evals
