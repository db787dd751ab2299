"""Slow, obviously correct NumPy twin of ``dsr/_tape_kernels.py`` (the tests hold the kernel to it).

One vectorised NumPy operation per instruction over all points at once, written from the rules
in :mod:`dsr.tape` and not from the kernel.
"""

from __future__ import annotations

import numpy as np

LIMIT = 1e300
EPS = 1e-12


def _clamp(v: np.ndarray) -> np.ndarray:
    return np.where(v > LIMIT, LIMIT, np.where(v < -LIMIT, -LIMIT, v))  # NaN passes


def evaluate_reference(codes, args, x, y, z) -> np.ndarray:
    """The program ``(codes, args)`` at the points ``(x, y, z)`` (1-D float64 arrays of one length)."""
    coords = [_clamp(np.asarray(c, dtype=np.float64)) for c in (x, y, z)]
    n = coords[0].shape[0]
    stack: list[np.ndarray] = []
    with np.errstate(all="ignore"):
        for code, arg in zip(codes, args):
            if code == 0:
                stack.append(coords[int(arg)].copy())
            elif code == 1:
                stack.append(np.full(n, arg))
            elif code == 2:
                stack.append(-stack.pop())
            else:
                b = stack.pop()
                a = stack.pop()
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
                    odd = np.fmod(b, 2.0) != 0.0
                    r = np.where(np.signbit(a) & odd, -r, r)
                    r = np.where(np.isnan(a) | np.isnan(b), np.nan, r)
                stack.append(_clamp(r))
    (result,) = stack
    return result
