"""Interval arithmetic over expression trees: guaranteed bounds of f on boxes.

:func:`interval_evaluate` walks the postfix tuple of a :class:`ga.Expr` once – a loop with a
stack, no recursion – and returns, for every box ``[xlo, xhi] × [ylo, yhi] × [zlo, zhi]`` of a
batch, an interval ``[lo, hi]`` that contains the value :func:`ga.evaluate.evaluate` computes at
**every** point of the box, together with whether some point might evaluate to NaN.  The analytic
renderer (:mod:`workbench.studies.analytic`) uses it to discard ray segments on which f − τ cannot change
sign.

Containment, not tightness, is what matters:

* a bound is never crossed by a *computed* value: ``+ - * /`` are correctly rounded and rounding
  is monotone, so the rounded values at the corners bound the rounded value at every point;
  powers (libm, not correctly rounded) are widened by a few ulps;
* two identical operands are recognised: ``u − u`` is exactly 0 and ``u / u`` exactly 1 (outside
  the division guard) – the commonest dependency problem in bred trees (``x − x``, ``(y − y)·z``),
  whose naive bounds ``[−w, w]`` would never exclude a flat ``f ≡ τ``;
* the protected operators are bounded exactly as :mod:`ga.evaluate` defines them: values
  clamped to ``[-LIMIT, LIMIT]``, a denominator in the guard band replaced by ``±eps`` (so a
  quotient's bounds stay finite even when the denominator's interval holds 0), the
  sign-preserving power; where an operation cannot be bounded usefully (a variable exponent on a
  base that may be negative, a negative odd power of an interval holding 0) the result is the
  whole clamped line ``[-LIMIT, LIMIT]``, which contains whatever the evaluator returns;
* the bounds describe the points where the value is **not** NaN; ``may_nan`` says whether other
  points exist.  NaN means "no surface" to every renderer, so a segment on which f is NaN or
  certainly on one side of τ holds no crossing.

The sign of zero is followed too (``may_pos_zero``, ``may_neg_zero``): the division guard sends
``+0`` to ``+eps`` and ``-0`` to ``-eps``, so ``1 / ((a − y)·(y − y))`` – a constant ``±1/eps``
on either side of ``y = a`` – is bounded on one side of the guard only, and the jump at ``y = a``
is found like any other crossing.

The protected semantics mirrored here are those of :mod:`ga.evaluate` (see its module docstring);
:func:`check_containment` is the test's tool for holding the two together on random boxes.
"""

from __future__ import annotations

import numpy as np

from ga.evaluate import LIMIT, evaluate
from ga.tree import ARITY, Expr

__all__ = ["interval_evaluate", "check_containment"]

_INF = np.inf
# Relative outward padding per operation: libm's pow/exp/log are within 1-2 ulp; 8 ulp is safe.
_REL = 8.0 * np.finfo(np.float64).eps
_TINY = np.finfo(np.float64).tiny


def _pad_lo(lo: np.ndarray) -> np.ndarray:
    return lo - (np.abs(lo) * _REL + _TINY)


def _pad_hi(hi: np.ndarray) -> np.ndarray:
    return hi + (np.abs(hi) * _REL + _TINY)


def interval_evaluate(expr: Expr, xlo, xhi, ylo, yhi, zlo, zhi, *, zero_signs: bool = False):
    """Bounds of ``evaluate(expr, x, y, z)`` over axis-aligned boxes.

    Parameters
    ----------
    expr : ga.Expr
        The function.
    xlo, xhi, ylo, yhi, zlo, zhi : ndarray, shape (n,)
        The boxes, world units, ``lo <= hi``.
    zero_signs : bool, default: False
        Also return which signed zeros the value may take.

    Returns
    -------
    lo, hi : ndarray, shape (n,), float64
        For every box, every non-NaN value of f at a point of the box lies in ``[lo, hi]``.
        ``lo > hi`` (``+inf, -inf``) means f is NaN on the whole box.
    may_nan : ndarray, shape (n,), bool
        False only where f is certainly not NaN on the box.
    may_pos_zero, may_neg_zero : ndarray, shape (n,), bool
        Only with ``zero_signs``: False where f is certainly not ``+0.0`` (``-0.0``) on the box.

    Notes
    -----
    Mirrors the rules of :mod:`ga.evaluate`: every value clamped to ``[-LIMIT, LIMIT]``;
    denominators with ``|b| < DIVISION_EPSILON`` replaced by ``copysign(DIVISION_EPSILON, b)``;
    ``a ^ b = ±|a| ** b`` with the sign of ``a`` kept unless ``b`` is an even integer; NaN only
    from NaN input.  The sign of zero is followed through ``neg + - * /`` (IEEE: ``-0`` from
    ``+`` only if both operands are ``-0``; a product's or quotient's sign is the exclusive or of
    its operands'), because the division guard maps ``+0`` to ``+eps`` and ``-0`` to ``-eps``.
    """
    boxes = [np.asarray(a, dtype=np.float64) for a in (xlo, xhi, ylo, yhi, zlo, zhi)]
    n = np.broadcast(*boxes).shape
    boxes = [np.broadcast_to(np.clip(a, -LIMIT, LIMIT), n) for a in boxes]
    var_bounds = {"x": (boxes[0], boxes[1]), "y": (boxes[2], boxes[3]), "z": (boxes[4], boxes[5])}
    nan_in = [np.isnan(a) for a in boxes]
    var_nan = {"x": nan_in[0] | nan_in[1], "y": nan_in[2] | nan_in[3], "z": nan_in[4] | nan_in[5]}
    false = np.zeros(n, dtype=bool)
    # Stack entries: (lo, hi, may_nan, may_pos_zero, may_neg_zero).
    stack: list[tuple] = []
    nodes = expr.nodes
    starts = expr.starts
    with np.errstate(all="ignore"):
        for index, node in enumerate(nodes):
            arity = ARITY[node.kind]
            if arity == 0:
                if node.kind == "var":
                    lo, hi = var_bounds[node.name]
                    nan = var_nan[node.name]
                    zero = (lo <= 0) & (hi >= 0)  # a coordinate may be either zero
                    stack.append((np.where(nan, _INF, lo), np.where(nan, -_INF, hi), nan, zero, zero))
                else:
                    v = float(node.value)
                    if np.isnan(v):
                        stack.append((np.full(n, _INF), np.full(n, -_INF), ~false, false, false))
                    else:
                        v = min(max(v, -LIMIT), LIMIT)
                        pz = np.full(n, v == 0 and not np.signbit(v))
                        nz = np.full(n, v == 0 and bool(np.signbit(v)))
                        stack.append((np.full(n, v), np.full(n, v), false, pz, nz))
                continue
            if arity == 1:
                lo, hi, nan, pz, nz = stack.pop()
                stack.append((-hi, -lo, nan, nz, pz))
                continue
            b = stack.pop()
            a = stack.pop()
            kind = node.kind
            same = kind in ("-", "/") and _same_operands(nodes, starts, index)
            if same and kind == "-":
                # u - u is exactly +0 at every point where u is not NaN (the same float minus
                # itself), whatever u's interval: the dependency problem's commonest case in bred
                # trees (crossover and mutation make x - x, (y - y)*z, ...).
                zero = np.zeros(n)
                empty = a[0] > a[1]
                stack.append((np.where(empty, _INF, zero), np.where(empty, -_INF, zero), a[2], ~empty, false))
                continue
            if kind == "+":
                lo, hi = a[0] + b[0], a[1] + b[1]
                nz = a[4] & b[4]
            elif kind == "-":
                lo, hi = a[0] - b[1], a[1] - b[0]
                nz = a[4] & b[3]
            elif kind == "*":
                lo, hi = _mul(a[0], a[1], b[0], b[1])
            elif kind == "/":
                lo, hi = _div(a[0], a[1], b[0], b[1], _may_be_positive(b), _may_be_negative(b))
                if same:
                    # u / u is exactly 1 where u is outside the division guard.
                    from ga.evaluate import DIVISION_EPSILON as eps

                    unguarded = (a[0] >= eps) | (a[1] <= -eps)
                    lo = np.where(unguarded, 1.0, lo)
                    hi = np.where(unguarded, 1.0, hi)
            else:
                lo, hi = _pow(a[0], a[1], b[0], b[1], LIMIT)
            nan = a[2] | b[2]
            empty = (a[0] > a[1]) | (b[0] > b[1])
            # Clamp as the evaluator does (rule 1); an operand that is NaN on the whole box makes
            # the result NaN on the whole box.  No padding for + - * /: they are correctly
            # rounded and rounding is monotone, so the rounded corner values bound the rounded
            # value at every point (powers, computed by libm, are padded in _pow).
            lo = np.clip(lo, -LIMIT, LIMIT)
            hi = np.clip(hi, -LIMIT, LIMIT)
            lo = np.where(empty, _INF, np.where(np.isnan(lo), -LIMIT, lo))
            hi = np.where(empty, -_INF, np.where(np.isnan(hi), LIMIT, hi))
            zero = (lo <= 0) & (hi >= 0)
            if kind in ("*", "/"):
                pa, na = _may_be_positive(a), _may_be_negative(a)
                pb, nb = _may_be_positive(b), _may_be_negative(b)
                pz = zero & ((pa & pb) | (na & nb))
                nz = zero & ((pa & nb) | (na & pb))
            elif kind in ("+", "-"):
                pz, nz = zero, zero & nz
            else:
                pz = nz = zero
            stack.append((lo, hi, nan, pz, nz))
    lo, hi, nan, pz, nz = stack.pop()
    lo = np.array(np.broadcast_to(lo, n), dtype=np.float64)
    hi = np.array(np.broadcast_to(hi, n), dtype=np.float64)
    nan = np.array(np.broadcast_to(nan, n))
    if zero_signs:
        return lo, hi, nan, np.array(np.broadcast_to(pz, n)), np.array(np.broadcast_to(nz, n))
    return lo, hi, nan


def _may_be_positive(v) -> np.ndarray:
    """Some value may have a clear sign bit: positive, or +0."""
    return (v[1] > 0) | v[3]


def _may_be_negative(v) -> np.ndarray:
    """Some value may have its sign bit set: negative, or -0."""
    return (v[0] < 0) | v[4]


def _same_operands(nodes, starts, index: int) -> bool:
    """Whether the two operands of binary node ``index`` are the same subtree (bitwise)."""
    b = index - 1
    a = starts[b] - 1
    size = b - starts[b] + 1
    return a - starts[a] + 1 == size and nodes[starts[a] : a + 1] == nodes[starts[b] : b + 1]


def _corners(alo, ahi, blo, bhi, op):
    c1, c2, c3, c4 = op(alo, blo), op(alo, bhi), op(ahi, blo), op(ahi, bhi)
    lo = np.minimum(np.minimum(c1, c2), np.minimum(c3, c4))
    hi = np.maximum(np.maximum(c1, c2), np.maximum(c3, c4))
    return lo, hi


def _mul(alo, ahi, blo, bhi):
    # Operands are finite (clamped), so no 0 * inf; an overflowing corner is ±inf, clamped later.
    return _corners(alo, ahi, blo, bhi, np.multiply)


def _div(alo, ahi, blo, bhi, has_pos, has_neg):
    from ga.evaluate import DIVISION_EPSILON as eps

    # The protected denominator: b with a clear sign bit maps to max(b, eps), b with its sign bit
    # set (negative, -0.0) to min(b, -eps); has_pos / has_neg say which kinds occur.
    p_lo, p_hi = _corners(alo, ahi, np.maximum(blo, eps), np.maximum(bhi, eps), np.divide)
    n_lo, n_hi = _corners(alo, ahi, np.minimum(blo, -eps), np.minimum(bhi, -eps), np.divide)
    lo = np.minimum(np.where(has_pos, p_lo, _INF), np.where(has_neg, n_lo, _INF))
    hi = np.maximum(np.where(has_pos, p_hi, -_INF), np.where(has_neg, n_hi, -_INF))
    return lo, hi


def _signed_pow(a, c):
    # ga.evaluate rule 3: |a| ** c, negated for a negative base unless c is an even integer.
    out = np.power(np.abs(a), c)
    flip = np.signbit(a) & (np.fmod(c, 2.0) != 0.0)
    return np.where(flip, -out, out)


def _pow(alo, ahi, blo, bhi, limit):
    n = alo.shape
    lo = np.full(n, -limit)
    hi = np.full(n, limit)
    point = blo == bhi
    c = np.where(point, blo, 1.0)
    # Variable exponent, base certainly positive: a^b = exp(b ln a) is monotone in a and in b,
    # so the extremes are at the corners.  Anything else with a variable exponent: unbounded.
    pos = ~point & (alo > 0)
    if np.any(pos):
        plo, phi = _corners(alo, ahi, blo, bhi, np.power)
        lo = np.where(pos, plo, lo)
        hi = np.where(pos, phi, hi)
    if not np.any(point):
        return _pad_power(lo, hi)
    even = point & (np.fmod(c, 2.0) == 0.0)
    zero_in = (alo <= 0) & (ahi >= 0)
    glo, ghi = _signed_pow(alo, c), _signed_pow(ahi, c)
    # Even integer c: |a| ** c, a function of |a| (c = 0 gives 1 everywhere, 0^0 included).
    amin = np.where(zero_in, 0.0, np.minimum(np.abs(alo), np.abs(ahi)))
    amax = np.maximum(np.abs(alo), np.abs(ahi))
    e1, e2 = np.power(amin, c), np.power(amax, c)
    lo = np.where(even, np.minimum(e1, e2), lo)
    hi = np.where(even, np.maximum(e1, e2), hi)
    # Otherwise sign(a)|a|^c, odd in a: increasing for c > 0; for c < 0 decreasing on each side
    # of 0 with a jump from -inf to +inf (clamped) at 0.
    odd_pos = point & ~even & (c > 0)
    lo = np.where(odd_pos, glo, lo)
    hi = np.where(odd_pos, ghi, hi)
    odd_neg = point & ~even & (c < 0) & ~zero_in
    lo = np.where(odd_neg, ghi, lo)
    hi = np.where(odd_neg, glo, hi)
    return _pad_power(lo, hi)


def _pad_power(lo, hi):
    # libm's pow is not correctly rounded: widen by a few ulps.  An exact 0 bound stays 0 (pow
    # returns 0 exactly for 0^c, c > 0, and a sign-definite result stays on its side), so that
    # (x - x)^2 is still exactly [0, 0].
    lo = np.where(lo == 0.0, 0.0, _pad_lo(lo))
    hi = np.where(hi == 0.0, 0.0, _pad_hi(hi))
    return lo, hi


def check_containment(expr: Expr, rng: np.random.Generator, n_boxes: int = 64, samples: int = 16, scale: float = 3.0):
    """Sample points in random boxes and return those whose value escapes the interval.

    A test helper: returns ``(boxes_index, values, lo, hi)`` of violations (empty when the
    interval evaluator is conservative for this tree).
    """
    centre = rng.uniform(-scale, scale, size=(n_boxes, 3))
    half = rng.uniform(0, scale, size=(n_boxes, 3)) * rng.choice([1e-6, 1e-2, 1.0], size=(n_boxes, 1))
    lo3, hi3 = centre - half, centre + half
    lo, hi, may_nan, pz, nz = interval_evaluate(
        expr, lo3[:, 0], hi3[:, 0], lo3[:, 1], hi3[:, 1], lo3[:, 2], hi3[:, 2], zero_signs=True
    )
    u = rng.uniform(0, 1, size=(n_boxes, samples, 3))
    u[:, 0, :] = 0.0  # the corners are where bounds are attained
    u[:, 1, :] = 1.0
    # Clipped: lo + 1 * (hi - lo) can round past hi.
    pts = np.clip(lo3[:, None, :] + u * (hi3 - lo3)[:, None, :], lo3[:, None, :], hi3[:, None, :])
    vals = evaluate(expr, pts[..., 0], pts[..., 1], pts[..., 2])
    finite = ~np.isnan(vals)
    escaped = finite & ((vals < lo[:, None]) | (vals > hi[:, None]))
    nan_bad = ~finite & ~may_nan[:, None]
    zero = vals == 0
    sign_bad = zero & np.where(np.signbit(vals), ~nz[:, None], ~pz[:, None])
    bad = escaped | nan_bad | sign_bad
    idx = np.nonzero(bad.any(axis=1))[0]
    return idx, vals[idx], lo[idx], hi[idx]
