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
from ._tape_reference import evaluate_reference

__all__ = ["verified_cast_reference", "segment_root_reference"]


def _g(program, o, d, t, iso):
    t = np.atleast_1d(np.asarray(t, dtype=np.float64))
    p = o[None, :] + t[:, None] * d[None, :]
    return evaluate_reference(program.codes, program.args, p[:, 0], p[:, 1], p[:, 2]) - iso


def segment_root_reference(program, o, d, ta: float, tb: float, iso: float, nsub: int, steps: int, tol: float):
    """First root of ``f(o + t d) − τ`` on ``[ta, tb]`` by the rule of the kernel's
    ``segment_root``: ``(t or inf, evaluations, poles)``."""
    q = np.arange(nsub + 1)
    ts = ta + (tb - ta) * (q / nsub)
    ts[-1] = tb
    gs = _g(program, o, d, ts, iso)
    evals, poles = nsub + 1, 0
    for a in range(nsub):
        g0, g1 = gs[a], gs[a + 1]
        side = g0 > 0.0
        if (g1 > 0.0) == side:
            continue
        lo, hi, glo, ghi = ts[a], ts[a + 1], g0, g1
        root = g0 == 0.0 or g1 == 0.0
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
            poles += 1
            continue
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
            return lo, evals, poles
        if ghi == 0.0:
            return hi, evals, poles
        return 0.5 * (lo + hi), evals, poles
    return math.inf, evals, poles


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
                            per_cell: int, steps: int, tlimit: float = math.inf, cap: int | None = None):
    """The first verified hit of the world ray ``o + t d``: ``(t, cell)`` or ``(inf, None)``.

    ``kinds`` flags (non-zero) the cells whose hits are checked; ``per_cell``, ``steps`` and
    ``cap`` (samples at most, default ``16 * per_cell + 1``) as the kernel's.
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
    while True:
        t, cell = cast_reference(values, o, d, iso, exact, tlimit, skip)
        if cell is None:
            return math.inf, None
        if kinds[cell] == 0:
            return t, cell
        ta, tb = _cell_segment(o, d, cell)
        ta = max(ta, t_from)
        if not ta <= tb:
            ta = tb = t
        sa, sb = max(ta - crossing, t_from, searched), tb + crossing
        searched = sb
        nsub = min(max(int(math.ceil((sb - sa) / crossing * per_cell)), 2), cap - 1)
        root, _evals, npole = segment_root_reference(program, o_world, d_world, sa, sb, iso, nsub, steps,
                                                      1e-5 * crossing)
        if root < math.inf:
            p = np.floor(o + root * d).astype(int)
            return root, tuple(int(v) for v in np.clip(p, 0, np.asarray(kinds.shape) - 1))
        if npole == 0 and kinds[cell] >= 3:
            return t, cell
        skip[cell] = True
        t_from = tb
