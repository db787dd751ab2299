"""Slow NumPy twin of ``dsr/_verify_kernels.verified_cast`` (tests only).

The march is :func:`dsr._reference.cast_reference` (the ray caster's own twin); a hit in a
flagged cell is checked on the true field with the tape's NumPy twin
(:func:`dsr._tape_reference.evaluate_reference`), and a pole's cell is passed through by adding
it to the cells the next march leaves out – the cells after it along the ray are exactly those
the kernel's march from the cell's exit visits.
"""

from __future__ import annotations

import math

import numpy as np

from ._reference import cast_reference
from ._tape_reference import EPS as DIVISION_EPSILON
from ._tape_reference import evaluate_reference

__all__ = ["verified_cast_reference", "segment_root_reference"]


def _g(program, o, d, t, iso):
    t = np.atleast_1d(np.asarray(t, dtype=np.float64))
    p = o[None, :] + t[:, None] * d[None, :]
    return evaluate_reference(program.codes, program.args, p[:, 0], p[:, 1], p[:, 2]) - iso


def _bracket_reference(program, o, d, lo, hi, glo, ghi, iso, steps, tol, trusted=False):
    """The kernel's ``bracket_root``: the root in ``[lo, hi]`` or inf, and the evaluations."""
    side = glo > 0.0
    g0, g1 = glo, ghi
    evals = 0
    root = trusted  # an exact 0 at an end is decided by the halving test too (0/0 protected to 0)
    for _ in range(steps):
        if root:
            break
        m = 0.5 * (lo + hi)
        gm = _g(program, o, d, m, iso)[0]
        evals += 1
        if (gm > 0.0) == side:
            lo, glo = m, gm
        else:
            hi, ghi = m, gm
        root = abs(glo) < 0.5 * abs(g0) or abs(ghi) < 0.5 * abs(g1)
    if not root:
        return math.inf, evals
    # Plain bisection to the tolerance (the kernel's Illinois gets there faster).
    while abs(hi - lo) > tol and glo != 0.0 and ghi != 0.0:
        m = 0.5 * (lo + hi)
        gm = _g(program, o, d, m, iso)[0]
        evals += 1
        if (gm > 0.0) == side:
            lo, glo = m, gm
        else:
            hi, ghi = m, gm
    if glo == 0.0:
        return lo, evals
    if ghi == 0.0:
        return hi, evals
    return 0.5 * (lo + hi), evals


PROBES = 16  # the kernel's


def _hugging_reference(program, o, d, a, b, ga, gb, pole_a, pole_b, iso, steps, tol):
    """The kernel's ``hugging_root``: g probed at distances halving towards each pole end (from
    the middle when both are), until below two ``tol``, or ``|g|`` not shrunk since the point
    before with its sign kept, or (along the ray) at a sign change; the first sign change
    between neighbours (in ray order) bisected, trusted."""
    probes = []
    half = pole_a and pole_b
    w = 0.5 * (b - a) if half else b - a
    for end, direction, on, far in ((a, 1.0, pole_a, gb), (b, -1.0, pole_b, ga)):
        if not on:
            continue
        dist, prev = 0.5 * w, (math.nan if half else far)
        for _ in range(PROBES):
            if not dist > 2.0 * tol:
                break
            t = end + direction * dist
            g = float(_g(program, o, d, t, iso)[0])
            probes.append((t, g))
            if prev == prev:
                if (g > 0.0) == (prev > 0.0):
                    if abs(g) >= abs(prev):
                        break
                elif direction < 0.0:
                    break
            prev, dist = g, 0.5 * dist
    points = [(a, ga)] + sorted(probes) + [(b, gb)]
    for (t0, g0), (t1, g1) in zip(points[:-1], points[1:]):
        if (g0 > 0.0) != (g1 > 0.0):
            root, _ev = _bracket_reference(program, o, d, t0, t1, g0, g1, iso, steps, tol, trusted=True)
            if root < math.inf:
                return root
    return math.inf


def _den_class(v):
    """The class of a denominator's value (``_tape_kernels.den_class``): 0 guard band, 1 +, 2 −, 3 NaN."""
    if v != v:
        return 3
    return 1 if v >= DIVISION_EPSILON else (2 if v <= -DIVISION_EPSILON else 0)


def _positive(v):
    """The side of a denominator's value as the protected division sees it: +0 divides by +eps."""
    return math.copysign(1.0, v) > 0.0


def _zero_bracket(den, lo, hi, a, b, side, width):
    """The kernel's ``denominator_zero``: a regula falsi step (a bisection where it leaves the
    bracket or the last three evaluations did not halve it), then a probe 1.5 × the secant's
    predicted distance past it (at least half a width; 4 × more after a probe that fell short).
    ``a``, ``b``: the denominator at ``lo``, ``hi``.  Returns ``(lo, hi)``, no wider than ``width``."""
    checkpoint, since, factor = hi - lo, 0, 1.5
    for _ in range(128):
        if not hi - lo > width:
            break
        step = b - a
        m = hi - b * (hi - lo) / step if step != 0.0 and step == step else 0.5 * (lo + hi)
        if not lo < m < hi or (since >= 3 and hi - lo > 0.5 * checkpoint):
            m = 0.5 * (lo + hi)
            if not lo < m < hi:
                break
        if since >= 3:
            since, checkpoint = 0, hi - lo
        dm = den(m)
        since += 1
        up = _positive(dm) == side
        if up:
            x_o, d_o, lo, a = hi, b, m, dm
        else:
            x_o, d_o, hi, b = lo, a, m, dm
        if not hi - lo > width:
            break
        slope = (d_o - dm) / (x_o - m)
        e = abs(dm / slope) if slope != 0.0 and slope == slope else math.inf
        delta = max(0.5 * width, factor * e)
        if not delta < 0.5 * (hi - lo):
            continue
        p = m + delta if up else m - delta
        dp = den(p)
        since += 1
        same = _positive(dp) == side
        if same:
            lo, a = p, dp
        else:
            hi, b = p, dp
        factor = 4.0 * factor if same == up else 1.5
    return lo, hi


def _pole_at(program, dens, o, d, t, tol, iso):
    """The kernel's ``pole_at``: some denominator is in its guard band at both ``t ± tol`` (the
    protected ``N/eps``: no root, as the measure's rule), or some denominator changes sign across
    ``[t − tol, t + tol]`` (sign bits; NaN: no information) or is in its guard band at ``t``, and
    ``|g|`` does not shrink towards ``t`` (its larger value at ``t ± tol`` not below that at
    ``t ± 4 tol``)."""
    values = [[float(v) for v in _g(den, o, d, [t - tol, t, t + tol], 0.0)] for den in dens]
    if any(abs(a) < DIVISION_EPSILON and abs(b) < DIVISION_EPSILON for a, _m, b in values):
        return True
    if not any((a == a and b == b and _positive(a) != _positive(b)) or abs(m) < DIVISION_EPSILON
               for a, m, b in values):
        return False
    g = np.abs(_g(program, o, d, [t - tol, t + tol, t - 4.0 * tol, t + 4.0 * tol], iso))
    return not max(g[0], g[1]) < max(g[2], g[3])


def _split(program, dens, o, d, t0, t1, g0, g1, iso, width, pmax):
    """The points between the samples ``t0 < t1``: the samples and, wherever a denominator's
    class differs between two neighbouring points and its sign changes, its zero bracketed on the
    denominator to ``width`` – both ends added, their neighbours tested again (at most
    ``pmax`` points).  Returns ``(points, values, pole)``: ``pole[k]`` for the pair ``k, k + 1``."""
    points, values, pole = [t0, t1], [g0, g1], [0]  # per pair: 0 tested, 1 a pole bracket, 2 untested
    dv = {}  # the denominators' values at the points (each evaluated on its own program)

    def den(q, t):
        if (q, t) not in dv:
            dv[q, t] = float(_g(dens[q], o, d, t, 0.0)[0])
        return dv[q, t]

    k = 0
    while dens and k < len(points) - 1:
        if pole[k]:
            k += 1
            continue
        if len(points) + 2 > pmax:  # scratch full: a pair whose classes differ is left untested
            if any(_den_class(den(q, points[k])) != _den_class(den(q, points[k + 1])) for q in range(len(dens))):
                pole[k] = 2
            k += 1
            continue
        near = False  # a zero within a width of a point: the pair is untested (2)
        for q in range(len(dens)):
            a, b = den(q, points[k]), den(q, points[k + 1])
            if _den_class(a) == _den_class(b) or a != a or b != b or _positive(a) == _positive(b):
                continue
            lo, hi, side = points[k], points[k + 1], _positive(a)
            lo, hi = _zero_bracket(lambda t, q=q: den(q, t), lo, hi, a, b, side, width)
            inside_lo, inside_hi = lo - width > points[k], hi + width < points[k + 1]
            if inside_lo and inside_hi:
                # The ends a width further out, off the zero itself (as the kernel's split).
                lo, hi = lo - width, hi + width
                points[k + 1:k + 1] = [lo, hi]
                values[k + 1:k + 1] = [float(v) for v in _g(program, o, d, [lo, hi], iso)]
                pole[k:k + 1] = [0, 1, 0]
            elif inside_lo and lo - 2.0 * width > points[k]:
                # The zero within a width of the right end: that point ends the pole bracket.
                points[k + 1:k + 1] = [lo - width]
                values[k + 1:k + 1] = [float(_g(program, o, d, lo - width, iso)[0])]
                pole[k:k + 1] = [0, 1]
            elif inside_hi and hi + 2.0 * width < points[k + 1]:
                points[k + 1:k + 1] = [hi + width]  # the mirror image
                values[k + 1:k + 1] = [float(_g(program, o, d, hi + width, iso)[0])]
                pole[k:k + 1] = [1, 0]
            else:
                near = True  # both ends within a width of the zero: not split at, untested
                continue
            break
        else:
            if near:
                pole[k] = 2
            k += 1
    return points, values, pole


def segment_root_reference(program, o, d, ta: float, tb: float, iso: float, nsub: int, steps: int, tol: float,
                           denominators=None, splits_max: int = 8):
    """First root of ``f(o + t d) − τ`` on ``[ta, tb]`` by the rule of the kernel's
    ``segment_root``: ``(t or inf, evaluations, poles, splits)``.

    ``denominators``: ``(sites, spans)`` of ``ga.poles.pole_sites`` (the sites are the kernel's
    way of recording the classes; here each denominator is evaluated on its own).
    Evaluations are not counted as the kernel's (its Illinois takes fewer).
    """
    dens = [] if denominators is None else [program.slice(a, b) for a, b in denominators[1]]
    q = np.arange(nsub + 1)
    ts = ta + (tb - ta) * (q / nsub)
    ts[-1] = tb
    gs = _g(program, o, d, ts, iso)
    evals, poles, splits = nsub + 1, 0, 0
    for a in range(nsub):
        points, values, pole = _split(program, dens, o, d, ts[a], ts[a + 1], gs[a], gs[a + 1], iso, tol,
                                      2 * splits_max + 2)
        splits += sum(v == 1 for v in pole)
        for k in range(len(points) - 1):
            if (values[k] > 0.0) == (values[k + 1] > 0.0):
                pole_a, pole_b = k > 0 and pole[k - 1] == 1, k + 1 < len(pole) and pole[k + 1] == 1
                if not pole[k] and (pole_a or pole_b):  # a root pair may hug the pole beside
                    root = _hugging_reference(program, o, d, points[k], points[k + 1], values[k], values[k + 1],
                                              pole_a, pole_b, iso, steps, tol)
                    if root < math.inf:
                        if not _pole_at(program, dens, o, d, root, tol, iso):
                            return root, evals, poles, splits
                        poles += 1
                continue
            if pole[k] == 1:
                # A removable singularity shrinks towards the denominator's zero; a pole grows, and
                # a neighbour that is another pole bracket's end is no reference.
                # Beside another pole bracket: bisected, and decided where the sign change lies.
                beside = (k >= 2 and pole[k - 2] == 1) or (k + 2 < len(pole) and pole[k + 2] == 1)
                # A bracket ending on a sample has a neighbour on one side only.
                ref = min([abs(values[i]) for i in (k - 1, k + 2) if 0 <= i < len(values)] + [math.inf])
                if not beside and not max(abs(values[k]), abs(values[k + 1])) < 0.5 * ref:
                    poles += 1
                    continue
                root, ev = _bracket_reference(program, o, d, points[k], points[k + 1], values[k], values[k + 1],
                                              iso, steps, tol, trusted=True)
                evals += ev
                if not _pole_at(program, dens, o, d, root, tol, iso):  # where it lies, beside or not
                    return root, evals, poles, splits
                poles += 1
                continue
            root, ev = _bracket_reference(program, o, d, points[k], points[k + 1], values[k], values[k + 1], iso,
                                          steps, tol, trusted=len(points) > 2 and pole[k] == 0)
            evals += ev
            if root < math.inf and not _pole_at(program, dens, o, d, root, tol, iso):
                return root, evals, poles, splits
            poles += 1
    return math.inf, evals, poles, splits


def _cell_segment(o, d, cell):
    ta, tb = -math.inf, math.inf
    for a in range(3):
        if d[a] == 0.0:
            if not cell[a] <= o[a] <= cell[a] + 1:
                return math.inf, -math.inf
            continue
        t0, t1 = sorted(((cell[a] - o[a]) / d[a], (cell[a] + 1 - o[a]) / d[a]))
        ta, tb = max(ta, t0), min(tb, t1)
    return ta, tb


def verified_cast_reference(volume, program, kinds, o_world, d_world, iso: float, exact: bool,
                            per_cell: int, steps: int, tlimit: float = math.inf, cap: int | None = None,
                            denominators=None, weak=None):
    """The first verified hit of the world ray ``o + t d``: ``(t, cell)`` or ``(inf, None)``.

    ``kinds`` flags (non-zero) the cells whose hits are checked; ``per_cell``, ``steps``, ``cap``
    (samples at most, default ``16 * per_cell + 1``) and ``denominators`` (``(sites, spans)``)
    as the kernel's.  ``weak``: bool (cells), the cells whose denominators' interval bounds hold
    0 – an unflagged cell the march reaches after a rejection is verified weakly there (the
    kernel bounds it then, ``cell_may_hold_pole``).
    """
    values = np.asarray(volume.values, dtype=np.float64)
    origin, spacing = np.asarray(volume.origin), np.asarray(volume.spacing)
    o_world = np.asarray(o_world, dtype=np.float64)
    d_world = np.asarray(d_world, dtype=np.float64)
    inverse = 1.0 / spacing  # as the kernel: by the inverse, so that both windows round alike
    o, d = (o_world - origin) * inverse, d_world * inverse
    cap = 16 * per_cell + 1 if cap is None else cap
    crossing = 1.0 / np.abs(d).max()
    skip = np.zeros(kinds.shape, dtype=bool)
    t_from, searched = 0.0, -math.inf
    rejected = False
    pole_shown = False
    while True:
        t, cell = cast_reference(values, o, d, iso, exact, tlimit, skip)
        if cell is None:
            return math.inf, None
        kind = int(kinds[cell])
        if kind == 0:
            if not (rejected and denominators is not None and len(denominators[1]) and weak is not None
                    and weak[cell]):
                return t, cell
            kind = 4  # dsr.verify.WEAK
        ta, tb = _cell_segment(o, d, cell)
        ta = max(ta, t_from)
        if not ta <= tb:
            ta = tb = t
        sa, sb = max(ta - crossing, t_from, searched), tb + crossing
        after_pole = pole_shown and sa <= searched  # on from a window that showed a pole
        searched = sb
        nsub = min(max(int(math.ceil((sb - sa) / crossing * per_cell)), 2), cap - 1)
        root, _evals, npole, nsplit = segment_root_reference(program, o_world, d_world, sa, sb, iso, nsub, steps,
                                                              1e-5 * crossing, denominators)
        if root < math.inf:
            p = np.floor(o + root * d).astype(int)
            return root, tuple(int(v) for v in np.clip(p, 0, np.asarray(kinds.shape) - 1))
        # Kept weakly: not in an earlier window's stretch, nor on from a window that showed a pole.
        if npole == 0 and nsplit == 0 and kind >= 3 and t >= sa and not after_pole:
            return t, cell
        pole_shown = npole > 0 or nsplit > 0
        skip[cell] = True
        rejected = True
        t_from = tb
