"""Batched (instruction-major) interval interpreter of postfix programs (private; the tiled search
of :mod:`dsr._analytic_kernels` calls it, :func:`dsr.analytic.interval_tape` exposes it with
``batched=True``, and ``tests/dsr/test_dsr_analytic.py`` holds it to the one-box interpreter
:func:`dsr._interval_kernels.interval_box`).

:func:`interval_box` walks the program once per box, branching on every opcode and keeping five
stacks.  Here the program is walked once per *batch* of boxes: for each instruction one loop over
the batch, the same operation on every box (no branch on the opcode inside it), which LLVM turns
into SIMD code – the structure of Keeter's MPR and of fidget's interval evaluators.  Measured
(``python -m bench.analytic --micro``): see ``docs/accuracy.md``.

The rules are :func:`interval_box`'s operation for operation, in the same order of floating-point
operations, so the bounds are the same bits – with one exception, whose bounds differ in the last
ulps only: a power with a constant integer exponent ``1 <= c <= 16`` is computed by binary
powering, one bit of the exponent at a time over the whole batch (at most 7 rounded products,
within 4 ulp of the exact power, so within 5 ulp of libm's ``pow`` that the point interpreter
calls – inside the 8-ulp pad :data:`dsr._interval_kernels.REL` both interpreters apply).  The bounds are a box's only output
the search uses: the NaN flag is not kept; the signed-zero flags (consumed only by division) are
kept only when the program divides (``signs``).
"""

from __future__ import annotations

import math

import numpy as np

from ._interval_kernels import OP_QUARTIC, REL, SLOPE_LIMIT, SLOPE_PAD, TINY, quartic_bounds
from ._numba_config import njit
from ._tape_kernels import (
    DIVISION_EPSILON as EPS,
    LIMIT,
    OP_ADD,
    OP_CONST,
    OP_DIV,
    OP_MUL,
    OP_NEG,
    OP_SUB,
    OP_VAR,
    run_points,
)

#: Largest integer exponent powered by multiplication (its error, ≤ 2·log2(c) roundings, stays
#: inside the pad).
MAX_INT_POWER = 16


@njit(inline=True)
def _clamp(v):
    return LIMIT if v > LIMIT else (-LIMIT if v < -LIMIT else v)


@njit(inline=True)
def _min2(a, b):
    return a if a < b else b


@njit(inline=True)
def _max2(a, b):
    return a if a > b else b


@njit(inline=True)
def _power(a, c):
    if a == 0.0 and c < 0.0:
        return math.inf
    return np.power(a, c)


@njit(inline=True)
def _signed_pow(a, c):
    out = _power(abs(a), c)
    if math.copysign(1.0, a) < 0.0 and np.fmod(c, 2.0) != 0.0:
        return -out
    return out


@njit(inline=True)
def _pad_lo(lo):
    return 0.0 if lo == 0.0 else lo - (abs(lo) * REL + TINY)


@njit(inline=True)
def _pad_hi(hi):
    return 0.0 if hi == 0.0 else hi + (abs(hi) * REL + TINY)


@njit(inline=True)
def _finish(lo, hi, empty):
    # The common tail of every binary operation (interval_box's), per box.
    lo = _clamp(lo)
    hi = _clamp(hi)
    if empty:
        return math.inf, -math.inf
    if math.isnan(lo):
        lo = -LIMIT
    if math.isnan(hi):
        hi = LIMIT
    return lo, hi


def program_flags(codes, args):
    """``signs``: whether the program divides (then the batch keeps the signed-zero flags)."""
    return bool(np.any(np.asarray(codes) == OP_DIV))


@njit()
def interval_batch(codes, args, same, signs, n, bx, slo, shi, spz, snz):
    """Bounds of the program on the boxes ``i < n``: ``[bx[0, i], bx[1, i]] × [bx[2, i], bx[3, i]] ×
    [bx[4, i], bx[5, i]]`` (``bx`` (6, nmax), world units).

    ``slo``, ``shi`` (depth, nmax) float64 and ``spz``, ``snz`` (depth, nmax) bool are the stacks,
    one row a stack slot (the flags are touched only when ``signs``).  The result is in
    ``slo[0, :n]``, ``shi[0, :n]``: :func:`dsr._interval_kernels.interval_box`'s ``lo, hi``
    (``lo > hi``: NaN on the whole box).
    """
    top = -1
    for p in range(codes.shape[0]):
        code = codes[p]
        if code == OP_VAR:
            top += 1
            which = int(args[p])
            k = 0 if which == 0 else (2 if which == 1 else 4)
            for i in range(n):
                lo = _clamp(bx[k, i])
                hi = _clamp(bx[k + 1, i])
                nan = math.isnan(lo) or math.isnan(hi)
                slo[top, i] = math.inf if nan else lo
                shi[top, i] = -math.inf if nan else hi
            if signs:
                for i in range(n):
                    zero = slo[top, i] <= 0.0 and shi[top, i] >= 0.0
                    spz[top, i] = zero
                    snz[top, i] = zero
            continue
        if code == OP_CONST:
            top += 1
            v = args[p]
            vlo, vhi = math.inf, -math.inf
            zp, zn = False, False
            if not math.isnan(v):
                v = _clamp(v)
                vlo, vhi = v, v
                neg = math.copysign(1.0, v) < 0.0
                zp = v == 0.0 and not neg
                zn = v == 0.0 and neg
            for i in range(n):
                slo[top, i] = vlo
                shi[top, i] = vhi
            if signs:
                for i in range(n):
                    spz[top, i] = zp
                    snz[top, i] = zn
            continue
        if code == OP_NEG:
            for i in range(n):
                lo = slo[top, i]
                slo[top, i] = -shi[top, i]
                shi[top, i] = -lo
            if signs:
                for i in range(n):
                    t = spz[top, i]
                    spz[top, i] = snz[top, i]
                    snz[top, i] = t
            continue
        if code == OP_QUARTIC:
            # l u c QUARTIC: (l + u⁴) − (u·u)·c by the parabola's range (interval_box's rule).
            top -= 2
            c = args[p - 1]
            for i in range(n):
                llo, lhi, alo, ahi = slo[top, i], shi[top, i], slo[top + 1, i], shi[top + 1, i]
                lo, hi = math.inf, -math.inf
                if not (llo > lhi or alo > ahi):
                    lo, hi = quartic_bounds(llo, lhi, alo, ahi, c)
                    lo = _clamp(lo)
                    hi = _clamp(hi)
                slo[top, i] = lo
                shi[top, i] = hi
            if signs:
                for i in range(n):
                    zero = slo[top, i] <= 0.0 and shi[top, i] >= 0.0
                    spz[top, i] = zero
                    snz[top, i] = zero
            continue
        top -= 1
        # The sign flags of the result need the operands' before they are overwritten.
        if signs:
            for i in range(n):
                alo, ahi, blo, bhi = slo[top, i], shi[top, i], slo[top + 1, i], shi[top + 1, i]
                apz, anz, bpz, bnz = spz[top, i], snz[top, i], spz[top + 1, i], snz[top + 1, i]
                if same[p] and code == OP_SUB:
                    spz[top, i] = not (alo > ahi)
                    snz[top, i] = False
                    continue
                if code == OP_ADD:
                    nzf = anz and bnz
                elif code == OP_SUB:
                    nzf = anz and bpz
                else:
                    nzf = False
                # Provisional: the result's zero test needs the result; stash the operand
                # classes in the flags and finish below.
                pa, na = ahi > 0.0 or apz, alo < 0.0 or anz
                pb, nb = bhi > 0.0 or bpz, blo < 0.0 or bnz
                if code == OP_MUL or code == OP_DIV:
                    spz[top, i] = (pa and pb) or (na and nb)
                    snz[top, i] = (pa and nb) or (na and pb)
                elif code == OP_ADD or code == OP_SUB:
                    spz[top, i] = True
                    snz[top, i] = nzf
                else:
                    spz[top, i] = True
                    snz[top, i] = True
            if code == OP_DIV:
                # Division reads the denominator's own flags below: keep them in the b row
                # (untouched above).
                pass
        if same[p] and code == OP_SUB:
            for i in range(n):
                empty = slo[top, i] > shi[top, i]
                slo[top, i] = math.inf if empty else 0.0
                shi[top, i] = -math.inf if empty else 0.0
            continue
        if code == OP_ADD:
            for i in range(n):
                alo, ahi, blo, bhi = slo[top, i], shi[top, i], slo[top + 1, i], shi[top + 1, i]
                lo, hi = _finish(alo + blo, ahi + bhi, alo > ahi or blo > bhi)
                slo[top, i] = lo
                shi[top, i] = hi
        elif code == OP_SUB:
            for i in range(n):
                alo, ahi, blo, bhi = slo[top, i], shi[top, i], slo[top + 1, i], shi[top + 1, i]
                lo, hi = _finish(alo - bhi, ahi - blo, alo > ahi or blo > bhi)
                slo[top, i] = lo
                shi[top, i] = hi
        elif code == OP_MUL:
            if same[p]:
                for i in range(n):
                    alo, ahi = slo[top, i], shi[top, i]
                    s1, s2 = alo * alo, ahi * ahi
                    lo = 0.0 if (alo <= 0.0 and ahi >= 0.0) else min(s1, s2)
                    hi = max(s1, s2)
                    lo, hi = _finish(lo, hi, alo > ahi)
                    slo[top, i] = lo
                    shi[top, i] = hi
            else:
                for i in range(n):
                    alo, ahi, blo, bhi = slo[top, i], shi[top, i], slo[top + 1, i], shi[top + 1, i]
                    p1, p2, p3, p4 = alo * blo, alo * bhi, ahi * blo, ahi * bhi
                    lo = _min2(_min2(p1, p2), _min2(p3, p4))
                    hi = _max2(_max2(p1, p2), _max2(p3, p4))
                    lo, hi = _finish(lo, hi, alo > ahi or blo > bhi)
                    slo[top, i] = lo
                    shi[top, i] = hi
        elif code == OP_DIV:
            for i in range(n):
                alo, ahi, blo, bhi = slo[top, i], shi[top, i], slo[top + 1, i], shi[top + 1, i]
                bpz = spz[top + 1, i] if signs else True
                bnz = snz[top + 1, i] if signs else True
                has_pos = bhi > 0.0 or bpz
                has_neg = blo < 0.0 or bnz
                lo, hi = math.inf, -math.inf
                if has_pos:
                    plo, phi = max(blo, EPS), max(bhi, EPS)
                    lo = _min2(lo, _min2(_min2(alo / plo, alo / phi), _min2(ahi / plo, ahi / phi)))
                    hi = _max2(hi, _max2(_max2(alo / plo, alo / phi), _max2(ahi / plo, ahi / phi)))
                if has_neg:
                    nlo, nhi = min(blo, -EPS), min(bhi, -EPS)
                    lo = _min2(lo, _min2(_min2(alo / nlo, alo / nhi), _min2(ahi / nlo, ahi / nhi)))
                    hi = _max2(hi, _max2(_max2(alo / nlo, alo / nhi), _max2(ahi / nlo, ahi / nhi)))
                if same[p] and (alo >= EPS or ahi <= -EPS):
                    lo, hi = 1.0, 1.0
                lo, hi = _finish(lo, hi, alo > ahi or blo > bhi)
                slo[top, i] = lo
                shi[top, i] = hi
        else:
            # A constant exponent (the previous instruction a constant): the same c in every box.
            const_c = codes[p - 1] == OP_CONST
            c = args[p - 1]
            ci = int(c) if (const_c and c == math.floor(c) and 1.0 <= c <= MAX_INT_POWER) else 0
            if ci > 0:
                # Binary powering one bit at a time over the whole batch (a loop over the
                # exponent's bits inside the loop over boxes would not vectorise).  The
                # exponent's row (a constant, never empty) is the base's scratch; NaN marks an
                # empty operand (the powers of a base >= 0 never make one: 0·inf cannot occur).
                if ci % 2 == 0:
                    k = ci
                    for i in range(n):
                        alo, ahi = slo[top, i], shi[top, i]
                        zero_in = alo <= 0.0 and ahi >= 0.0
                        amin = 0.0 if zero_in else min(abs(alo), abs(ahi))
                        amax = max(abs(alo), abs(ahi))
                        empty = alo > ahi
                        slo[top + 1, i] = math.nan if empty else amin
                        shi[top + 1, i] = math.nan if empty else amax
                        slo[top, i] = 1.0
                        shi[top, i] = 1.0
                else:
                    # Odd: a·|a|**(c-1), increasing in a (both factors grow with |a|, the sign is a's).
                    k = ci - 1
                    for i in range(n):
                        alo, ahi = slo[top, i], shi[top, i]
                        empty = alo > ahi
                        slo[top + 1, i] = math.nan if empty else abs(alo)
                        shi[top + 1, i] = math.nan if empty else abs(ahi)
                        slo[top, i] = math.nan if empty else alo
                        shi[top, i] = math.nan if empty else ahi
                while k > 0:
                    if k & 1:
                        for i in range(n):
                            slo[top, i] = slo[top, i] * slo[top + 1, i]
                            shi[top, i] = shi[top, i] * shi[top + 1, i]
                    k >>= 1
                    if k > 0:
                        for i in range(n):
                            slo[top + 1, i] = slo[top + 1, i] * slo[top + 1, i]
                            shi[top + 1, i] = shi[top + 1, i] * shi[top + 1, i]
                for i in range(n):
                    lo, hi = slo[top, i], shi[top, i]
                    lo, hi = _finish(_pad_lo(lo), _pad_hi(hi), math.isnan(lo))
                    slo[top, i] = lo
                    shi[top, i] = hi
            else:
                for i in range(n):
                    alo, ahi, blo, bhi = slo[top, i], shi[top, i], slo[top + 1, i], shi[top + 1, i]
                    lo, hi = -LIMIT, LIMIT
                    if blo == bhi:
                        cc = blo
                        zero_in = alo <= 0.0 and ahi >= 0.0
                        if np.fmod(cc, 2.0) == 0.0:
                            amin = 0.0 if zero_in else min(abs(alo), abs(ahi))
                            amax = max(abs(alo), abs(ahi))
                            e1, e2 = _power(amin, cc), _power(amax, cc)
                            lo, hi = _min2(e1, e2), _max2(e1, e2)
                        elif cc > 0.0:
                            lo, hi = _signed_pow(alo, cc), _signed_pow(ahi, cc)
                        elif cc < 0.0 and not zero_in:
                            lo, hi = _signed_pow(ahi, cc), _signed_pow(alo, cc)
                    elif alo > 0.0:
                        c1, c2 = _power(alo, blo), _power(alo, bhi)
                        c3, c4 = _power(ahi, blo), _power(ahi, bhi)
                        lo = _min2(_min2(c1, c2), _min2(c3, c4))
                        hi = _max2(_max2(c1, c2), _max2(c3, c4))
                    lo, hi = _finish(_pad_lo(lo), _pad_hi(hi), alo > ahi or blo > bhi)
                    slo[top, i] = lo
                    shi[top, i] = hi
        if signs:
            # The result's flags from the stashed operand classes and the result's zero test.
            for i in range(n):
                if same[p] and code == OP_SUB:
                    continue
                zero = slo[top, i] <= 0.0 and shi[top, i] >= 0.0
                spz[top, i] = zero and spz[top, i]
                snz[top, i] = zero and snz[top, i]


@njit()
def interval_boxes_batched(codes, args, same, signs, depth, boxes, batch, lo, hi):
    """:func:`interval_batch` over ``boxes`` (n, 6) in batches of ``batch`` → ``lo, hi`` (n,)."""
    n = boxes.shape[0]
    dd = max(depth, 1)
    slo = np.empty((dd, batch))
    shi = np.empty((dd, batch))
    spz = np.empty((dd, batch), dtype=np.bool_)
    snz = np.empty((dd, batch), dtype=np.bool_)
    bx = np.empty((6, batch))
    for start in range(0, n, batch):
        m = min(batch, n - start)
        for k in range(6):
            for i in range(m):
                bx[k, i] = boxes[start + i, k]
        interval_batch(codes, args, same, signs, m, bx, slo, shi, spz, snz)
        for i in range(m):
            lo[start + i] = slo[0, i]
            hi[start + i] = shi[0, i]


@njit(inline=True)
def _wide(lo, hi):
    pad = SLOPE_PAD * (abs(lo) + abs(hi)) + TINY
    return lo - pad, hi + pad


@njit(inline=True)
def _mul_lo(alo, ahi, blo, bhi):
    return _min2(_min2(alo * blo, alo * bhi), _min2(ahi * blo, ahi * bhi))


@njit(inline=True)
def _mul_hi(alo, ahi, blo, bhi):
    return _max2(_max2(alo * blo, alo * bhi), _max2(ahi * blo, ahi * bhi))


@njit()
def slope_batch(codes, args, n, bx, dx, vlo, vhi, dlo, dhi, ok):
    """:func:`dsr._interval_kernels.slope_box` on the boxes ``i < n`` (``bx`` (6, nmax)) with the
    direction boxes ``dx`` (6, nmax) (``dxlo dxhi dylo dyhi dzlo dzhi``), instruction-major.

    ``vlo, vhi, dlo, dhi`` (depth, nmax) are the stacks; the result is ``ok[:n]`` and the bounds
    ``dlo[0, :n]``, ``dhi[0, :n]`` (meaningless where not ``ok``).  The same rules and operations
    as :func:`slope_box` (a box's evaluation goes on after it stops being smooth, on values that
    are then ignored), except that a power with a constant integer exponent ``1 <= c <= 16`` is
    computed by binary powering – within a few ulps of ``np.power``, far inside the relative pad
    :data:`dsr._interval_kernels.SLOPE_PAD` both apply.
    """
    for i in range(n):
        ok[i] = True
    top = -1
    for p in range(codes.shape[0]):
        code = codes[p]
        if code == OP_VAR:
            top += 1
            which = int(args[p])
            k = 0 if which == 0 else (2 if which == 1 else 4)
            for i in range(n):
                a, b = bx[k, i], bx[k + 1, i]
                vlo[top, i], vhi[top, i], dlo[top, i], dhi[top, i] = a, b, dx[k, i], dx[k + 1, i]
                ok[i] = ok[i] & (abs(a) < SLOPE_LIMIT) & (abs(b) < SLOPE_LIMIT)
            continue
        if code == OP_CONST:
            top += 1
            v = args[p]
            good = abs(v) < SLOPE_LIMIT
            for i in range(n):
                vlo[top, i], vhi[top, i], dlo[top, i], dhi[top, i] = v, v, 0.0, 0.0
                ok[i] = ok[i] & good
            continue
        if code == OP_NEG:
            for i in range(n):
                lo = vlo[top, i]
                vlo[top, i] = -vhi[top, i]
                vhi[top, i] = -lo
                lo = dlo[top, i]
                dlo[top, i] = -dhi[top, i]
                dhi[top, i] = -lo
            continue
        top -= 1
        ci = 0
        if code != OP_ADD and code != OP_SUB and code != OP_MUL and code != OP_DIV:
            c = args[p - 1]
            if codes[p - 1] == OP_CONST and c == math.floor(c) and 1.0 <= c <= MAX_INT_POWER:
                ci = int(c)
        if ci > 0:
            # |a|**(c-1) at both ends by binary powering over the batch; the exponent's rows (a
            # constant) are the scratch: vlo/vhi[top + 1] the bases, dlo/dhi[top + 1] the powers.
            for i in range(n):
                vlo[top + 1, i] = abs(vlo[top, i])
                vhi[top + 1, i] = abs(vhi[top, i])
                dlo[top + 1, i] = 1.0
                dhi[top + 1, i] = 1.0
            kk = ci - 1
            while kk > 0:
                if kk & 1:
                    for i in range(n):
                        dlo[top + 1, i] = dlo[top + 1, i] * vlo[top + 1, i]
                        dhi[top + 1, i] = dhi[top + 1, i] * vhi[top + 1, i]
                kk >>= 1
                if kk > 0:
                    for i in range(n):
                        vlo[top + 1, i] = vlo[top + 1, i] * vlo[top + 1, i]
                        vhi[top + 1, i] = vhi[top + 1, i] * vhi[top + 1, i]
            cf = float(ci)
            even = ci % 2 == 0
            for i in range(n):
                alo, ahi, adlo, adhi = vlo[top, i], vhi[top, i], dlo[top, i], dhi[top, i]
                plo, phi = dlo[top + 1, i], dhi[top + 1, i]  # |alo|**(c-1), |ahi|**(c-1)
                zero_in = alo <= 0.0 and ahi >= 0.0
                if even:
                    e1, e2 = abs(alo) * plo, abs(ahi) * phi
                    lo = 0.0 if zero_in else min(e1, e2)
                    hi = max(e1, e2)
                else:
                    lo, hi = alo * plo, ahi * phi
                if ci == 1:
                    klo, khi = 1.0, 1.0
                else:
                    emin = 0.0 if zero_in else min(plo, phi)
                    emax = max(plo, phi)
                    klo, khi = _wide(cf * emin, cf * emax)
                if even:
                    if zero_in:
                        klo, khi = min(klo, -khi), max(khi, -klo)
                    elif ahi < 0.0:
                        klo, khi = -khi, -klo
                glo, ghi = _mul_lo(klo, khi, adlo, adhi), _mul_hi(klo, khi, adlo, adhi)
                lo, hi = _wide(lo, hi)
                lo, hi = _wide(lo, hi)
                glo, ghi = _wide(glo, ghi)
                _store(vlo, vhi, dlo, dhi, ok, top, i, lo, hi, glo, ghi, True)
            continue
        if code == OP_ADD:
            for i in range(n):
                lo, hi = _wide(vlo[top, i] + vlo[top + 1, i], vhi[top, i] + vhi[top + 1, i])
                glo, ghi = _wide(dlo[top, i] + dlo[top + 1, i], dhi[top, i] + dhi[top + 1, i])
                _store(vlo, vhi, dlo, dhi, ok, top, i, lo, hi, glo, ghi, True)
        elif code == OP_SUB:
            for i in range(n):
                lo, hi = _wide(vlo[top, i] - vhi[top + 1, i], vhi[top, i] - vlo[top + 1, i])
                glo, ghi = _wide(dlo[top, i] - dhi[top + 1, i], dhi[top, i] - dlo[top + 1, i])
                _store(vlo, vhi, dlo, dhi, ok, top, i, lo, hi, glo, ghi, True)
        elif code == OP_MUL:
            for i in range(n):
                alo, ahi, adlo, adhi = vlo[top, i], vhi[top, i], dlo[top, i], dhi[top, i]
                blo, bhi, bdlo, bdhi = vlo[top + 1, i], vhi[top + 1, i], dlo[top + 1, i], dhi[top + 1, i]
                lo, hi = _wide(_mul_lo(alo, ahi, blo, bhi), _mul_hi(alo, ahi, blo, bhi))
                glo = _mul_lo(adlo, adhi, blo, bhi) + _mul_lo(alo, ahi, bdlo, bdhi)
                ghi = _mul_hi(adlo, adhi, blo, bhi) + _mul_hi(alo, ahi, bdlo, bdhi)
                glo, ghi = _wide(glo, ghi)
                _store(vlo, vhi, dlo, dhi, ok, top, i, lo, hi, glo, ghi, True)
        elif code == OP_DIV:
            for i in range(n):
                alo, ahi, adlo, adhi = vlo[top, i], vhi[top, i], dlo[top, i], dhi[top, i]
                blo, bhi, bdlo, bdhi = vlo[top + 1, i], vhi[top + 1, i], dlo[top + 1, i], dhi[top + 1, i]
                good = (blo > 2.0 * EPS) | (bhi < -2.0 * EPS)
                rlo = 1.0 / bhi if good else 1.0
                rhi = 1.0 / blo if good else 1.0
                lo, hi = _mul_lo(alo, ahi, rlo, rhi), _mul_hi(alo, ahi, rlo, rhi)
                qlo, qhi = _wide(lo, hi)
                nlo = adlo - _mul_hi(qlo, qhi, bdlo, bdhi)
                nhi = adhi - _mul_lo(qlo, qhi, bdlo, bdhi)
                glo, ghi = _mul_lo(nlo, nhi, rlo, rhi), _mul_hi(nlo, nhi, rlo, rhi)
                lo, hi = _wide(lo, hi)
                glo, ghi = _wide(glo, ghi)
                _store(vlo, vhi, dlo, dhi, ok, top, i, lo, hi, glo, ghi, good)
        else:
            for i in range(n):
                alo, ahi, adlo, adhi = vlo[top, i], vhi[top, i], dlo[top, i], dhi[top, i]
                blo, bhi, bdlo, bdhi = vlo[top + 1, i], vhi[top + 1, i], dlo[top + 1, i], dhi[top + 1, i]
                lo, hi, glo, ghi = 0.0, 0.0, 0.0, 0.0
                good = blo == bhi and bdlo == 0.0 and bdhi == 0.0
                c = blo
                zero_in = alo <= 0.0 and ahi >= 0.0
                if zero_in and c < 1.0:
                    good = False
                if good:
                    even = np.fmod(c, 2.0) == 0.0
                    amin = 0.0 if zero_in else min(abs(alo), abs(ahi))
                    amax = max(abs(alo), abs(ahi))
                    if even:
                        lo, hi = _power(amin, c), _power(amax, c)
                    elif c > 0.0:
                        lo, hi = _signed_pow(alo, c), _signed_pow(ahi, c)
                    else:
                        lo, hi = _signed_pow(ahi, c), _signed_pow(alo, c)
                    if c == 1.0:
                        klo, khi = 1.0, 1.0
                    else:
                        e1, e2 = _power(amin, c - 1.0), _power(amax, c - 1.0)
                        klo, khi = c * min(e1, e2), c * max(e1, e2)
                        if klo > khi:
                            klo, khi = khi, klo
                        klo, khi = _wide(klo, khi)
                    if even:
                        if zero_in:
                            klo, khi = min(klo, -khi), max(khi, -klo)
                        elif ahi < 0.0:
                            klo, khi = -khi, -klo
                    glo, ghi = _mul_lo(klo, khi, adlo, adhi), _mul_hi(klo, khi, adlo, adhi)
                    lo, hi = _wide(lo, hi)
                lo, hi = _wide(lo, hi)
                glo, ghi = _wide(glo, ghi)
                _store(vlo, vhi, dlo, dhi, ok, top, i, lo, hi, glo, ghi, good)


@njit(inline=True)
def _store(vlo, vhi, dlo, dhi, ok, top, i, lo, hi, glo, ghi, good):
    # Non-short-circuit tests: no branch in the loop over the batch.
    ok[i] = ok[i] & good & (abs(lo) < SLOPE_LIMIT) & (abs(hi) < SLOPE_LIMIT) & (abs(glo) < math.inf) & \
        (abs(ghi) < math.inf)
    vlo[top, i], vhi[top, i], dlo[top, i], dhi[top, i] = lo, hi, glo, ghi


@njit()
def slope_boxes_batched(codes, args, depth, boxes, directions, batch, ok, lo, hi):
    """:func:`slope_batch` over ``boxes`` (n, 6), one direction ``directions`` (n, 3) each."""
    n = boxes.shape[0]
    dd = max(depth, 1)
    vlo = np.empty((dd, batch))
    vhi = np.empty((dd, batch))
    dlo = np.empty((dd, batch))
    dhi = np.empty((dd, batch))
    okb = np.empty(batch, dtype=np.bool_)
    bx = np.empty((6, batch))
    dx = np.empty((6, batch))
    for start in range(0, n, batch):
        m = min(batch, n - start)
        for k in range(6):
            for i in range(m):
                bx[k, i] = boxes[start + i, k]
                dx[k, i] = directions[start + i, k // 2]
        slope_batch(codes, args, m, bx, dx, vlo, vhi, dlo, dhi, okb)
        for i in range(m):
            ok[start + i] = okb[i]
            lo[start + i] = dlo[0, i]
            hi[start + i] = dhi[0, i]


@njit()
def point_batch(codes, args, n, px, py, pz, stack):
    """The program at the points ``(px[i], py[i], pz[i])``, ``i < n``, instruction-major: ``stack``
    (depth, nmax) is the stack, the values are ``stack[0, :n]`` – the one block interpreter,
    :func:`dsr._tape_kernels.run_points` (bit for bit :func:`dsr._interval_kernels.point_value`:
    the same protected operations in the same order)."""
    run_points(codes, args, px[:n], py[:n], pz[:n], stack, stack[0, :n])
