"""numba interval interpreter of postfix programs (private; :mod:`dsr.analytic` is the public
wrapper and ``dsr/_interval_reference.py`` the slow NumPy twin the tests hold it to).

One box at a time, scalar bounds on a small stack: ``lo, hi`` (every non-NaN value the point
interpreter :mod:`dsr._tape_kernels` computes at a point of the box lies in ``[lo, hi]``;
``lo > hi`` means NaN on the whole box), ``nan`` (some point may be NaN) and the two signed-zero
flags (the division guard sends ``+0`` to ``+eps`` and ``-0`` to ``-eps``).  The rules are those of
``workbench.studies.interval`` operation for operation, on the opcodes of :data:`dsr.tape.OPCODES`;
``same[p]`` marks a binary instruction whose two operands are the same sub-program (``u - u`` is
exactly 0, ``u / u`` exactly 1 outside the guard, ``u * u`` is a square, never negative).

The point functions here repeat the protected semantics of ``_tape_kernels`` for one scalar
point (the renderer evaluates one ray at a time); ``tests/dsr/test_dsr_analytic.py`` holds them
bit-identical to :func:`dsr.evaluate_tape`.
"""

from __future__ import annotations

import math

import numpy as np

from ._numba_config import njit, prange

# The opcodes, the limits and the point arithmetic are the point interpreter's (bit-identical).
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
    clamp,
    protected_div,
    protected_pow,
)

# libm's pow is within 1-2 ulp; 8 ulp outward is safe (as workbench.studies.interval).
REL = 8.0 * 2.220446049250313e-16
TINY = 2.2250738585072014e-308

#: An instruction of interval programs only (``dsr.analytic.interval_program``; never in a
#: :class:`dsr.Tape`), of three operands: ``l u c QUARTIC`` bounds ``(l + u ^ 4) − (u · u) · c`` as
#: the tape computes it (libm's power, the square, the product, the sum, the difference; ``l`` a
#: constant 0 for a bare ``u ^ 4 − (u · u) · c``) by the exact range of ``s² − c·s`` over the
#: square's range ``s ∈ [smin, smax]`` (a parabola: its vertex ``−c²/4`` at ``s = c/2`` where that
#: lies inside) – the plain rules bound the terms independently, tens of times too wide near the
#: turning points of Goursat's ``x⁴ − 5x²``.  ``c`` is the instruction before it (a constant).
OP_QUARTIC = 8
#: Beyond these the clamp may bite: the rule gives the whole clamped line.
QUARTIC_LIMIT = 1e140
QUARTIC_SUM_LIMIT = 1e290


@njit(inline=True)
def quartic_bounds(llo, lhi, alo, ahi, c):
    """Bounds of the computed ``(l + u^4) − (u·u)·c`` for every computed ``l`` in ``[llo, lhi]``
    and ``u`` in ``[alo, ahi]`` (both non-empty), ``c`` finite with ``|c| < QUARTIC_LIMIT``.

    Enclosure: at a point the tape computes ``s = fl(u·u)`` (monotone in ``|u|``, so inside
    ``[smin, smax]`` as computed here), ``A = pow(|u|, 4) = s²(1 + ε)`` with ``|ε| <= 4u``
    (``pow`` within 2 ulp, ``s`` within half an ulp of ``u²``; ``u = 2⁻⁵³``), ``B = fl(s·c)``,
    then ``fl(fl(l + A) − B)``: within ``8u·M``, ``M = max|l| + smax² + |c|·smax``, of
    ``l + g(s)``, ``g(s) = s² − c·s``.  ``g``'s range over ``[smin, smax]`` is ``[min(g(smin),
    g(smax)), max(g(smin), g(smax))]``, or down to the vertex ``−c²/4`` where ``c/2`` lies inside;
    these and the sums with ``l``'s bounds are computed within ``4u·M``.  The pad ``4·REL·M``
    (``64u·M``) covers both with a wide margin.
    """
    s1, s2 = alo * alo, ahi * ahi
    smin = 0.0 if (alo <= 0.0 and ahi >= 0.0) else min(s1, s2)
    smax = max(s1, s2)
    lmax = max(abs(llo), abs(lhi))
    if not (smax < QUARTIC_LIMIT and lmax < QUARTIC_SUM_LIMIT):
        return -LIMIT, LIMIT
    g1 = smin * smin - c * smin
    g2 = smax * smax - c * smax
    lo = min(g1, g2)
    hi = max(g1, g2)
    half = 0.5 * c
    if smin < half and half < smax:
        lo = -(half * half)
    pad = 4.0 * REL * (lmax + smax * smax + abs(c) * smax) + TINY
    return (llo + lo) - pad, (lhi + hi) + pad


@njit(inline=True)
def _power(a, c):
    # np.power's IEEE results (0 ** negative = inf, overflow = inf) without Python's exceptions
    # when the kernels run under NUMBA_DISABLE_JIT=1.
    if a == 0.0 and c < 0.0:
        return math.inf
    return np.power(a, c)


@njit(inline=True)
def point_value(codes, args, x, y, z, stack):
    """The program at one point (bit-identical to ``_tape_kernels``); ``stack`` (depth,) scratch."""
    return point_value_range(codes, args, 0, codes.shape[0], x, y, z, stack)


@njit()
def point_value_range(codes, args, start, stop, x, y, z, stack):
    """The program ``codes[start:stop]`` at one point ``(x, y, z)``; ``stack`` (depth,) scratch.

    Offsets rather than a slice: a view per call costs more than a short program (measured 75 ns
    against 100 ns for a 19-instruction program) – ``dsr/_pole_kernels.py`` evaluates one
    denominator of a concatenated program at a time.  Not inlined: it has many call sites, and a
    copy of the interpreter at each would multiply the kernels' compile time.
    """
    top = -1
    for p in range(start, stop):
        code = codes[p]
        if code == OP_VAR:
            top += 1
            which = int(args[p])
            stack[top] = clamp(x if which == 0 else (y if which == 1 else z))
        elif code == OP_CONST:
            top += 1
            stack[top] = args[p]
        elif code == OP_NEG:
            stack[top] = -stack[top]
        else:
            top -= 1
            a = stack[top]
            b = stack[top + 1]
            if code == OP_ADD:
                stack[top] = clamp(a + b)
            elif code == OP_SUB:
                stack[top] = clamp(a - b)
            elif code == OP_MUL:
                stack[top] = clamp(a * b)
            elif code == OP_DIV:
                stack[top] = protected_div(a, b)
            else:
                stack[top] = protected_pow(a, b)
    return stack[0]


@njit(inline=True)
def _min2(a, b):
    # Only an empty operand (±inf bounds) can make a corner NaN, and an empty operand's result
    # is replaced below: no NaN test needed.
    return a if a < b else b


@njit(inline=True)
def _max2(a, b):
    return a if a > b else b


@njit(inline=True)
def _mul_lo(alo, ahi, blo, bhi):
    return _min2(_min2(alo * blo, alo * bhi), _min2(ahi * blo, ahi * bhi))


@njit(inline=True)
def _mul_hi(alo, ahi, blo, bhi):
    return _max2(_max2(alo * blo, alo * bhi), _max2(ahi * blo, ahi * bhi))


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


@njit()
def interval_box(codes, args, same, xlo, xhi, ylo, yhi, zlo, zhi, slo, shi, snan, spz, snz):
    """Bounds of the program on one box; the stacks ``s*`` (depth,) are scratch.

    Returns ``(lo, hi, may_nan, may_pos_zero, may_neg_zero)``.
    """
    top = -1
    for p in range(codes.shape[0]):
        code = codes[p]
        if code == OP_VAR:
            top += 1
            which = int(args[p])
            if which == 0:
                lo, hi = clamp(xlo), clamp(xhi)
            elif which == 1:
                lo, hi = clamp(ylo), clamp(yhi)
            else:
                lo, hi = clamp(zlo), clamp(zhi)
            nan = math.isnan(lo) or math.isnan(hi)
            zero = lo <= 0.0 and hi >= 0.0
            slo[top] = math.inf if nan else lo
            shi[top] = -math.inf if nan else hi
            snan[top] = nan
            spz[top] = zero
            snz[top] = zero
            continue
        if code == OP_CONST:
            top += 1
            v = args[p]
            if math.isnan(v):
                slo[top] = math.inf
                shi[top] = -math.inf
                snan[top] = True
                spz[top] = False
                snz[top] = False
            else:
                v = clamp(v)
                slo[top] = v
                shi[top] = v
                snan[top] = False
                neg = math.copysign(1.0, v) < 0.0
                spz[top] = v == 0.0 and not neg
                snz[top] = v == 0.0 and neg
            continue
        if code == OP_NEG:
            lo = slo[top]
            slo[top] = -shi[top]
            shi[top] = -lo
            pz = spz[top]
            spz[top] = snz[top]
            snz[top] = pz
            continue
        if code == OP_QUARTIC:
            top -= 2
            llo, lhi, alo, ahi = slo[top], shi[top], slo[top + 1], shi[top + 1]
            lo, hi = math.inf, -math.inf
            if not (llo > lhi or alo > ahi):
                lo, hi = quartic_bounds(llo, lhi, alo, ahi, args[p - 1])
                lo = clamp(lo)
                hi = clamp(hi)
            zero = lo <= 0.0 and hi >= 0.0
            slo[top] = lo
            shi[top] = hi
            snan[top] = snan[top] or snan[top + 1]
            spz[top] = zero
            snz[top] = zero
            continue
        top -= 1
        alo, ahi, anan, apz, anz = slo[top], shi[top], snan[top], spz[top], snz[top]
        blo, bhi, bnan, bpz, bnz = slo[top + 1], shi[top + 1], snan[top + 1], spz[top + 1], snz[top + 1]
        if same[p] and code == OP_SUB:
            # u - u is exactly +0 wherever u is not NaN.
            empty = alo > ahi
            slo[top] = math.inf if empty else 0.0
            shi[top] = -math.inf if empty else 0.0
            snan[top] = anan
            spz[top] = not empty
            snz[top] = False
            continue
        nz = False
        if code == OP_ADD:
            lo, hi = alo + blo, ahi + bhi
            nz = anz and bnz
        elif code == OP_SUB:
            lo, hi = alo - bhi, ahi - blo
            nz = anz and bpz
        elif code == OP_MUL:
            if same[p]:
                # u * u >= 0: the square's bounds, not the product's (x·x on [-1, 2] is [0, 4],
                # not [-2, 4]); squaring is correctly rounded and monotone in |u|.
                s1, s2 = alo * alo, ahi * ahi
                lo = 0.0 if (alo <= 0.0 and ahi >= 0.0) else min(s1, s2)
                hi = max(s1, s2)
            else:
                lo, hi = _mul_lo(alo, ahi, blo, bhi), _mul_hi(alo, ahi, blo, bhi)
        elif code == OP_DIV:
            has_pos = bhi > 0.0 or bpz
            has_neg = blo < 0.0 or bnz
            lo, hi = math.inf, -math.inf
            if has_pos:
                # b with a clear sign bit becomes max(b, eps)
                plo, phi = max(blo, EPS), max(bhi, EPS)
                lo = _min2(lo, _min2(_min2(alo / plo, alo / phi), _min2(ahi / plo, ahi / phi)))
                hi = _max2(hi, _max2(_max2(alo / plo, alo / phi), _max2(ahi / plo, ahi / phi)))
            if has_neg:
                nlo, nhi = min(blo, -EPS), min(bhi, -EPS)
                lo = _min2(lo, _min2(_min2(alo / nlo, alo / nhi), _min2(ahi / nlo, ahi / nhi)))
                hi = _max2(hi, _max2(_max2(alo / nlo, alo / nhi), _max2(ahi / nlo, ahi / nhi)))
            if same[p] and (alo >= EPS or ahi <= -EPS):
                lo, hi = 1.0, 1.0
        else:
            lo, hi = -LIMIT, LIMIT
            if blo == bhi:
                c = blo
                zero_in = alo <= 0.0 and ahi >= 0.0
                if np.fmod(c, 2.0) == 0.0:
                    amin = 0.0 if zero_in else min(abs(alo), abs(ahi))
                    amax = max(abs(alo), abs(ahi))
                    e1, e2 = _power(amin, c), _power(amax, c)
                    lo, hi = _min2(e1, e2), _max2(e1, e2)
                elif c > 0.0:
                    lo, hi = _signed_pow(alo, c), _signed_pow(ahi, c)
                elif c < 0.0 and not zero_in:
                    lo, hi = _signed_pow(ahi, c), _signed_pow(alo, c)
            elif alo > 0.0:
                # exp(b ln a) is monotone in a and in b: extremes at the corners.
                c1, c2 = _power(alo, blo), _power(alo, bhi)
                c3, c4 = _power(ahi, blo), _power(ahi, bhi)
                lo = _min2(_min2(c1, c2), _min2(c3, c4))
                hi = _max2(_max2(c1, c2), _max2(c3, c4))
            lo, hi = _pad_lo(lo), _pad_hi(hi)
        nan = anan or bnan
        empty = alo > ahi or blo > bhi
        lo = clamp(lo)
        hi = clamp(hi)
        if empty:
            lo, hi = math.inf, -math.inf
        else:
            if math.isnan(lo):
                lo = -LIMIT
            if math.isnan(hi):
                hi = LIMIT
        zero = lo <= 0.0 and hi >= 0.0
        if code == OP_MUL or code == OP_DIV:
            pa, na = ahi > 0.0 or apz, alo < 0.0 or anz
            pb, nb = bhi > 0.0 or bpz, blo < 0.0 or bnz
            pz = zero and ((pa and pb) or (na and nb))
            nz = zero and ((pa and nb) or (na and pb))
        elif code == OP_ADD or code == OP_SUB:
            pz = zero
            nz = zero and nz
        else:
            pz = zero
            nz = zero
        slo[top] = lo
        shi[top] = hi
        snan[top] = nan
        spz[top] = pz
        snz[top] = nz
    return slo[0], shi[0], snan[0], spz[0], snz[0]


@njit(parallel=True)
def interval_boxes(codes, args, same, depth, boxes, lo, hi, may_nan, pz, nz):
    """:func:`interval_box` over ``boxes`` (n, 6) = ``xlo xhi ylo yhi zlo zhi`` → the five (n,) outputs."""
    n = boxes.shape[0]
    nblocks = (n + 255) // 256
    for blk in prange(nblocks):
        slo = np.empty(max(depth, 1))
        shi = np.empty(max(depth, 1))
        snan = np.empty(max(depth, 1), dtype=np.bool_)
        spz = np.empty(max(depth, 1), dtype=np.bool_)
        snz = np.empty(max(depth, 1), dtype=np.bool_)
        for i in range(blk * 256, min(n, blk * 256 + 256)):
            r = interval_box(codes, args, same, boxes[i, 0], boxes[i, 1], boxes[i, 2], boxes[i, 3],
                             boxes[i, 4], boxes[i, 5], slo, shi, snan, spz, snz)
            lo[i], hi[i], may_nan[i], pz[i], nz[i] = r


# Relative widening of the slope pass's bounds: its plain interval products and quotients are
# rounded to nearest, not outward; 1e-9 covers their few-ulp errors with a wide margin.
SLOPE_PAD = 1e-9
# Beyond this a value may meet the clamp (rule 1), where f stops being differentiable.
SLOPE_LIMIT = 1e299


@njit(inline=True)
def _wide(lo, hi):
    pad = SLOPE_PAD * (abs(lo) + abs(hi)) + TINY
    return lo - pad, hi + pad


@njit()
def slope_box(codes, args, xlo, xhi, ylo, yhi, zlo, zhi, dxlo, dxhi, dylo, dyhi, dzlo, dzhi, vlo, vhi, dlo, dhi):
    """Bounds of ``d/dt f(p + t·v)`` for ``p`` in the box and ``v`` in the box of directions
    ``[dxlo, dxhi] × [dylo, dyhi] × [dzlo, dzhi]``, where f is smooth there.

    Forward-mode interval differentiation of the program along the directions (world units; the
    directions of a tile's rays, or one ray's with ``lo == hi``).  The stacks ``v*`` (values) and ``d*`` (derivatives),
    shape (depth,), are scratch.

    Returns ``(ok, lo, hi)``.  ``ok`` is True only where every instruction is a smooth function
    of its operands on the whole box: no division whose denominator may come within
    ``2·DIVISION_EPSILON`` of 0 (the guard of rule 2 is inactive), no value that may reach the
    clamp (rule 1), powers only with a constant exponent and a base that keeps its sign (or an
    exponent >= 1).  Then f is continuously differentiable on the box and its derivative along
    the direction lies in ``[lo, hi]`` – so ``lo > 0`` or ``hi < 0`` proves f strictly monotone
    along every such segment inside the box.  With ``ok`` False the bounds mean nothing.
    """
    top = -1
    for p in range(codes.shape[0]):
        code = codes[p]
        if code == OP_VAR:
            top += 1
            which = int(args[p])
            if which == 0:
                vlo[top], vhi[top], dlo[top], dhi[top] = xlo, xhi, dxlo, dxhi
            elif which == 1:
                vlo[top], vhi[top], dlo[top], dhi[top] = ylo, yhi, dylo, dyhi
            else:
                vlo[top], vhi[top], dlo[top], dhi[top] = zlo, zhi, dzlo, dzhi
            if not (abs(vlo[top]) < SLOPE_LIMIT and abs(vhi[top]) < SLOPE_LIMIT):
                return False, -math.inf, math.inf
            continue
        if code == OP_CONST:
            top += 1
            v = args[p]
            if not abs(v) < SLOPE_LIMIT:
                return False, -math.inf, math.inf
            vlo[top], vhi[top], dlo[top], dhi[top] = v, v, 0.0, 0.0
            continue
        if code == OP_NEG:
            lo = vlo[top]
            vlo[top] = -vhi[top]
            vhi[top] = -lo
            lo = dlo[top]
            dlo[top] = -dhi[top]
            dhi[top] = -lo
            continue
        top -= 1
        alo, ahi, adlo, adhi = vlo[top], vhi[top], dlo[top], dhi[top]
        blo, bhi, bdlo, bdhi = vlo[top + 1], vhi[top + 1], dlo[top + 1], dhi[top + 1]
        if code == OP_ADD:
            lo, hi = alo + blo, ahi + bhi
            glo, ghi = adlo + bdlo, adhi + bdhi
        elif code == OP_SUB:
            lo, hi = alo - bhi, ahi - blo
            glo, ghi = adlo - bdhi, adhi - bdlo
        elif code == OP_MUL:
            lo, hi = _mul_lo(alo, ahi, blo, bhi), _mul_hi(alo, ahi, blo, bhi)
            # (ab)' = a'b + ab'
            glo = _mul_lo(adlo, adhi, blo, bhi) + _mul_lo(alo, ahi, bdlo, bdhi)
            ghi = _mul_hi(adlo, adhi, blo, bhi) + _mul_hi(alo, ahi, bdlo, bdhi)
        elif code == OP_DIV:
            if not (blo > 2.0 * EPS or bhi < -2.0 * EPS):
                return False, -math.inf, math.inf
            rlo, rhi = 1.0 / bhi, 1.0 / blo  # 1/b, b of one sign
            lo, hi = _mul_lo(alo, ahi, rlo, rhi), _mul_hi(alo, ahi, rlo, rhi)
            qlo, qhi = _wide(lo, hi)
            # (a/b)' = (a' - (a/b)·b') / b
            nlo = adlo - _mul_hi(qlo, qhi, bdlo, bdhi)
            nhi = adhi - _mul_lo(qlo, qhi, bdlo, bdhi)
            glo, ghi = _mul_lo(nlo, nhi, rlo, rhi), _mul_hi(nlo, nhi, rlo, rhi)
        else:
            if not (blo == bhi and bdlo == 0.0 and bdhi == 0.0):
                return False, -math.inf, math.inf
            c = blo
            even = np.fmod(c, 2.0) == 0.0
            zero_in = alo <= 0.0 and ahi >= 0.0
            amin = 0.0 if zero_in else min(abs(alo), abs(ahi))
            amax = max(abs(alo), abs(ahi))
            if zero_in and c < 1.0:
                return False, -math.inf, math.inf  # |a|**c has no bounded slope at 0
            if even:
                lo, hi = _power(amin, c), _power(amax, c)
            elif c > 0.0:
                lo, hi = _signed_pow(alo, c), _signed_pow(ahi, c)
            else:
                lo, hi = _signed_pow(ahi, c), _signed_pow(alo, c)
            # (|a|**c)' = c·|a|**(c-1)·sign(a)·a' ; with the sign of a restored (c not even)
            # the sign factors cancel: c·|a|**(c-1)·a'.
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
        if not (abs(lo) < SLOPE_LIMIT and abs(hi) < SLOPE_LIMIT and abs(glo) < math.inf and abs(ghi) < math.inf):
            return False, -math.inf, math.inf
        vlo[top], vhi[top], dlo[top], dhi[top] = lo, hi, glo, ghi
    return True, dlo[0], dhi[0]


@njit(parallel=True)
def slope_boxes(codes, args, depth, boxes, directions, ok, lo, hi):
    """:func:`slope_box` over ``boxes`` (n, 6) and ``directions`` (n, 3) → ``ok, lo, hi`` (n,)."""
    n = boxes.shape[0]
    nblocks = (n + 255) // 256
    for blk in prange(nblocks):
        vlo = np.empty(max(depth, 1))
        vhi = np.empty(max(depth, 1))
        dlo = np.empty(max(depth, 1))
        dhi = np.empty(max(depth, 1))
        for i in range(blk * 256, min(n, blk * 256 + 256)):
            ok[i], lo[i], hi[i] = slope_box(codes, args, boxes[i, 0], boxes[i, 1], boxes[i, 2], boxes[i, 3],
                                            boxes[i, 4], boxes[i, 5], directions[i, 0], directions[i, 0],
                                            directions[i, 1], directions[i, 1], directions[i, 2], directions[i, 2],
                                            vlo, vhi, dlo, dhi)
