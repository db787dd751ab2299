"""Slow, obviously correct NumPy twins of ``dsr/_refine_kernels.py``'s :func:`run_program`,
:func:`refine_block` and the slopes of :func:`gather_rows` (the tests hold the kernels to them):
one instruction at a time over all points, one ray at a time, written from the steps in the
kernel's docstring and :mod:`dsr.refine`."""

from __future__ import annotations

import math

import numpy as np

from ._tape_reference import EPS, LIMIT


def _clamp(v: np.ndarray) -> np.ndarray:
    return np.where(v > LIMIT, LIMIT, np.where(v < -LIMIT, -LIMIT, v))  # NaN passes

REFINED, KEPT, REJECTED = 0, 1, 2
OVERSHOOT = 1.5  # the Newton probe goes 1.5 Newton steps, to land past the root


def _changes(ga: float, gb: float) -> bool:
    return not (math.isnan(ga) or math.isnan(gb)) and (ga > 0) != (gb > 0)


def _power_by_squaring(a: np.ndarray, n: int) -> np.ndarray:
    """``a ** n`` for an integer ``n >= 1``: the bits of ``n`` from the lowest, squaring the base."""
    result, base = np.ones_like(a), a.copy()
    while True:
        if n & 1:
            result = result * base
        n >>= 1
        if n == 0:
            return result
        base = base * base


def evaluate_program_reference(codes, args, x, y, z) -> np.ndarray:
    """A :class:`dsr.refine.RefineTape`'s program at the points ``(x, y, z)`` (1-D float64 arrays):
    each fused instruction unfolded into the push of its operand and :func:`dsr._tape_reference.evaluate_reference`'s
    operator, integer powers by squaring."""
    coords = [_clamp(np.asarray(c, dtype=np.float64)) for c in (x, y, z)]
    n = coords[0].shape[0]
    plain, stack = [], []
    with np.errstate(all="ignore"):
        for code, arg in zip(codes, args):
            code = int(code)
            if code <= 7:
                plain.append((code, arg))
                continue
            # flush the plain run onto the stack, then apply the fused instruction to its top
            if plain:
                stack, plain = _run_plain(plain, coords, stack, n), []
            top = stack.pop()
            if code == 8:
                stack.append(_clamp(_power_by_squaring(top, int(arg))))
                continue
            if code == 9:
                operand, op = np.full(n, arg), 7
            elif code < 20:
                operand, op = np.full(n, arg), code - 10
            else:
                operand, op = coords[int(arg)], code - 20
            stack.append(_binary(op, top, operand))
        if plain:
            stack = _run_plain(plain, coords, stack, n)
    (result,) = stack
    return result


def _run_plain(plain, coords, stack, n):
    """A run of plain Tape instructions on top of ``stack`` (a list of arrays)."""
    for code, arg in plain:
        if code == 0:
            stack.append(coords[int(arg)].copy())
        elif code == 1:
            stack.append(np.full(n, arg))
        elif code == 2:
            stack.append(-stack.pop())
        else:
            b = stack.pop()
            stack.append(_binary(code, stack.pop(), b))
    return stack


def _binary(code, a, b):
    # the rules of ga.evaluate, as evaluate_reference spells them
    if code == 3:
        r = a + b
    elif code == 4:
        r = a - b
    elif code == 5:
        r = a * b
    elif code == 6:
        r = a / np.where(np.abs(b) < EPS, np.copysign(EPS, b), b)
    else:
        r = np.abs(a) ** b
        r = np.where(np.signbit(a) & (np.fmod(b, 2.0) != 0.0), -r, r)
        r = np.where(np.isnan(a) | np.isnan(b), np.nan, r)
    return _clamp(r)


def refine_reference(codes, args, o, d, t, slope, window, iso, tol, accept, max_steps):
    """``(t_out, status, evals)`` as :func:`dsr._refine_kernels.refine_rays` returns them for the
    program ``(codes, args)`` of a :class:`dsr.refine.RefineTape`."""
    n = len(t)
    t_out = np.array(t, dtype=np.float64)
    status = np.full(n, KEPT, dtype=np.int64)
    evals = np.zeros(n, dtype=np.int64)
    for r in range(n):

        def g(s):
            evals[r] += 1
            p = o[r] + s * d[r]
            return float(evaluate_program_reference(codes, args, p[:1], p[1:2], p[2:3])[0]) - iso

        here = g(t[r])
        if here == 0.0:
            status[r] = REFINED
            continue
        if math.isnan(here):
            continue
        lo, hi = t[r] - window, t[r] + window
        newton = math.isfinite(slope[r]) and slope[r] != 0.0
        # First probe: the Newton step on the grid's slope, or the window's near end.
        p1 = min(max(t[r] - OVERSHOOT * here / slope[r], lo), hi) if newton else lo
        g1 = g(p1)
        bracket = None
        if _changes(here, g1):
            bracket = (t[r], here, p1, g1)
        elif math.isnan(g1):
            continue
        elif newton and g1 != here and p1 != t[r]:
            # The secant probe: the line through (t, g(t)) and (p1, g(p1)), 1.5 times past its
            # root from the nearer of the two, compared with that one.
            root = p1 - g1 * (p1 - t[r]) / (g1 - here)
            beyond = (root - t[r]) * (p1 - t[r]) > 0
            ps = min(max((p1 + OVERSHOOT * (root - p1)) if beyond else (t[r] + OVERSHOOT * (root - t[r])), lo), hi)
            if ps not in (p1, t[r]) and math.isfinite(ps):
                gs = g(ps)
                near = (p1, g1) if (ps - t[r]) * (p1 - t[r]) > 0 else (t[r], here)
                if _changes(near[1], gs):
                    bracket = (near[0], near[1], ps, gs)
                elif math.isnan(gs):
                    continue
        if bracket is None:
            # Second probe: the window's end beyond the first (the other end if it sat there).
            p2 = lo if p1 < t[r] else hi
            if p2 == p1:
                p2 = hi if p2 == lo else lo
            g2 = g(p2)
            if _changes(g1, g2):
                bracket = (p1, g1, p2, g2)
            elif math.isnan(g2) or p1 in (lo, hi):
                continue  # both ends tried (or NaN): no sign change of the true g around DSR's hit
            else:
                # Third: the end not tried (the Newton probe went the wrong way), against g(t).
                p3 = hi if p2 == lo else lo
                g3 = g(p3)
                if not _changes(here, g3):
                    continue
                bracket = (t[r], here, p3, g3)
        far, gfar, near, gnear = bracket
        smallest = min(abs(gfar), abs(gnear))
        for step in range(max_steps):
            c = near - gnear * (near - far) / (gnear - gfar)
            c = min(max(c, min(far, near)), max(far, near))
            gc = g(c)
            if math.isnan(gc):
                break
            # error of c estimated by the next secant step through (near, c), not evaluated
            secant = c - gc * (c - near) / (gc - gnear) if gc != gnear else c
            estimate = abs(secant - c) if gc != gnear else math.inf
            if (gc > 0) != (gnear > 0):
                far, gfar = near, gnear
            else:
                gfar *= 0.5
            near, gnear = c, gc
            if gc == 0.0 or estimate <= accept or abs(near - far) <= tol or step == max_steps - 1:
                if abs(gc) <= smallest:
                    t_out[r], status[r] = c, REFINED
                    if gc != 0.0 and estimate <= accept:  # one more secant step, not evaluated
                        t_out[r] = min(max(secant, min(far, near)), max(far, near))
                else:
                    status[r] = REJECTED  # a pole: |g| grew towards the sign change
                break
    return t_out, status, evals


def _trilinear(values, p):
    """The trilinear interpolant of ``values`` (index space) at ``p``, clamped into the grid."""
    shape = np.array(values.shape)
    cell = np.clip(np.floor(p).astype(int), 0, shape - 2)
    u, v, w = np.clip(p - cell, 0.0, 1.0)
    i, j, k = cell
    c = values[i:i + 2, j:j + 2, k:k + 2].astype(np.float64)
    c = c[0] * (1 - u) + c[1] * u
    c = c[0] * (1 - v) + c[1] * v
    return c[0] * (1 - w) + c[1] * w


def grid_slopes_reference(values, origin, spacing, o, d, t, eta):
    """The central difference over ``t ± eta`` of the grid's trilinear field along each ray."""
    out = np.empty(len(t))
    for r in range(len(t)):
        ends = [_trilinear(values, (o[r] + s * d[r] - origin) / spacing) for s in (t[r] - eta, t[r] + eta)]
        out[r] = (ends[1] - ends[0]) / (2 * eta)
    return out
