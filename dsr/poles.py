"""Pole cells of a sampled program, in compiled code: where a sign change of f − τ is a jump.

``dsr`` knows no trees: the rule that tells a pole from a root is stated, and implemented in
NumPy, by ``ga.poles`` (its module docstring is the reference, and ``ga.poles.pole_mask`` the
slow twin this is tested against cell for cell).  This module applies the same rule to a grid of
samples of a :class:`dsr.Tape` ``f`` given ``f``'s denominators as Tapes of their own (a tree
library finds them; ``ga.poles.pole_programs`` does), in one numba pass:

1. the crossing edges of the grid (f − τ ``> 0`` at one end, ``<= 0`` at the other, no NaN);
2. each denominator at the distinct end points of those edges (the surface's edges, not the
   grid: a few thousand points at 40³);
3. every crossing edge on which a denominator changes sign or vanishes is *tested*: the
   denominator's zero bracketed by Illinois regula falsi, f at the bracket's ends, and the edge
   is a **pole edge** when ``|f − τ|`` does not shrink towards the zero on either side;
4. a cell touching a pole edge and no root edge is a **pole cell**.

A tree without denominators never comes here (the caller returns ``None`` for it, at no cost).
"""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np

from .domain import Domain
from .tape import Tape

__all__ = ["COUNTER_KEYS", "DEFAULT_STEPS", "MIXED", "NO_POLE", "POLE", "pole_cells"]

#: Illinois iterations locating a denominator's zero on a tested edge (``ga.poles.DEFAULT_STEPS``).
DEFAULT_STEPS = 4
#: Cell kinds of ``pole_cells(..., kinds=True)`` (uint8; ``ga.poles.NO_POLE, POLE, MIXED``).
NO_POLE, POLE, MIXED = 0, 1, 2
#: Keys of the ``counters`` dict :func:`pole_cells` fills, in the kernel's slot order.
COUNTER_KEYS = ("crossing_edges", "tested_edges", "pole_edges", "pole_cells", "points_evaluated",
                "boxes_bounded")


def _kernels():
    from . import _pole_kernels  # numba on first use only, never at `import dsr`

    return _pole_kernels


def _box(domain) -> np.ndarray:
    """``domain`` as a (3, 2) float64 array, accepted exactly when :class:`dsr.Domain` accepts it
    (whose message a bad one gets); a plain check first, because this runs once per tree."""
    try:
        box = np.array(domain, dtype=np.float64)
    except (TypeError, ValueError):
        box = None
    if box is None or box.shape != (3, 2) or not np.isfinite(box).all() or not (box[:, 0] < box[:, 1]).all():
        box = np.array(Domain(domain), dtype=np.float64)  # raises the Domain's error
    return box


def pole_cells(
    values,
    domain,
    field: Tape,
    denominators: Sequence[Tape],
    iso: float = 0.0,
    *,
    steps: int = DEFAULT_STEPS,
    counters: dict | None = None,
    kinds: bool = False,
) -> np.ndarray:
    """Per-cell pole mask of the samples ``values`` of ``field`` (rule: ``ga.poles``).

    Parameters
    ----------
    values : ndarray of float32 or float64, shape (nx, ny, nz)
        The samples the renderer uses, ``values[i, j, k] = field(x_i, y_j, z_k)`` with
        ``x_i = Domain(domain).axes(values.shape)[0][i]`` (as :func:`dsr.voxelise` stores them;
        e.g. ``volume.values``), so that the side test is exactly the renderer's.
    domain : dsr.Domain or ((xmin, xmax), (ymin, ymax), (zmin, zmax))
        World box whose corners are the first and last samples, world units.
    field : Tape
        The program sampled (f).
    denominators : sequence of Tape
        f's denominators, in the order the rule tries them.
    iso : float, default: 0.0
        τ.
    steps : int, default: DEFAULT_STEPS
        Illinois iterations per tested edge.
    counters : dict, optional
        Incremented in place (keys :data:`COUNTER_KEYS`).
    kinds : bool, default: False
        Return the cell kinds instead of the mask.

    Returns
    -------
    ndarray of bool or uint8, shape (nx - 1, ny - 1, nz - 1)
        ``kinds=False``: True for pole cells (renderers must not hit there); all False without
        denominators.  ``kinds=True``: uint8 per cell, :data:`NO_POLE` (0, no pole edge),
        :data:`POLE` (1, a pole edge and no root edge: the mask's True) or :data:`MIXED` (2, a
        pole edge and a root edge – a cell that holds a root and a pole).

    Raises
    ------
    TypeError
        ``field`` or a denominator is not a :class:`Tape`, or ``values`` are not float32/float64.
    ValueError
        ``values`` not 3-D with at least 2 samples per axis, a bad ``domain``, a non-finite
        ``iso`` or ``steps < 1``.
    """
    if not isinstance(field, Tape):
        raise TypeError(f"field must be a dsr.Tape, not {type(field).__name__}")
    dens = list(denominators)
    for q, d in enumerate(dens):
        if not isinstance(d, Tape):
            raise TypeError(f"denominator {q} must be a dsr.Tape, not {type(d).__name__}")
    arr = np.asarray(values)
    if arr.dtype not in (np.float32, np.float64):
        raise TypeError(f"values must be float32 or float64, got dtype {arr.dtype}")
    if arr.ndim != 3 or min(arr.shape) < 2:
        raise ValueError(f"values must be a 3-D grid with at least 2 samples per axis, got shape {arr.shape}")
    box = _box(domain)
    iso = float(iso)
    if not math.isfinite(iso):
        raise ValueError(f"iso must be finite, got {iso}")
    steps = int(steps)
    if steps < 1:
        raise ValueError(f"steps must be >= 1, got {steps}")
    # One kernel signature per dtype: Fortran order (as dsr.Volume stores it; a copy otherwise)
    # and a read-only view (numba types writable and read-only arrays apart).
    arr = np.asfortranarray(arr).view()
    arr.flags.writeable = False
    mask = np.zeros(tuple(n - 1 for n in arr.shape), dtype=np.uint8)
    counts = np.zeros(len(COUNTER_KEYS), dtype=np.int64)
    if dens:
        d_codes = np.concatenate([d.codes for d in dens])
        d_args = np.concatenate([d.args for d in dens])
        # Plain interval arithmetic (no same-operand tightening): bounds stay valid, only looser.
        d_same = np.zeros(d_codes.shape[0], dtype=np.bool_)
        d_starts = np.cumsum([0] + [len(d) for d in dens]).astype(np.int64)
        depth = max([field.depth] + [d.depth for d in dens])
        with np.errstate(all="ignore"):  # only reachable without JIT (NUMBA_DISABLE_JIT=1)
            _kernels().pole_cells(arr, box, iso, field.codes, field.args, d_codes, d_args, d_same, d_starts,
                                  depth, steps, mask, counts)
    if counters is not None:
        for key, v in zip(COUNTER_KEYS, counts):
            counters[key] = counters.get(key, 0) + int(v)
    return mask if kinds else mask == POLE
