"""Pole cells of a sampled program, in compiled code: where a sign change of f − τ is a jump.

``dsr`` knows no trees: the rule that tells a pole from a root is stated, and implemented in
NumPy, by ``ga.poles`` (its module docstring is the reference, and ``ga.poles.pole_mask`` the
slow twin this is tested against cell for cell).  This module applies the same rule to a grid of
samples of a :class:`dsr.Tape` ``f`` given ``f``'s denominators as Tapes of their own (a tree
library finds them; ``ga.poles.pole_programs`` does), in one numba pass:

1. the crossing edges of the grid (f − τ ``> 0`` at one end, ``<= 0`` at the other, no NaN),
   found in one pass over the samples, eight edges per word operation; with the classes the
   voxeliser recorded (``classes=``), the same pass reads which denominator changes class on
   each, and only those edges are listed;
2. without classes, each denominator bounded per block of cells and evaluated at the distinct
   end points of the crossing edges (the surface's edges, not the grid: a few thousand points
   at 40³);
3. every crossing edge on which a denominator changes sign or vanishes is *tested*: the
   denominator's zero bracketed by Illinois regula falsi (once for all the edges that agree in
   the coordinates the denominator reads: the same numbers), f at the bracket's ends, and the edge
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


_KERNELS = []


def _kernels():
    # numba on first use only, never at `import dsr`; kept, because an import statement per call
    # cost 9 µs of a call that must stay cheap.
    if not _KERNELS:
        from . import _pole_kernels

        _KERNELS.append(_pole_kernels)
    return _KERNELS[0]


def _box(domain) -> tuple:
    """``domain`` as six floats ``(xmin, xmax, ymin, ymax, zmin, zmax)``, accepted exactly when
    :class:`dsr.Domain` accepts it (whose message a bad one gets); a plain check first, because
    this runs once per tree."""
    if type(domain) is tuple and len(domain) == 3:
        # the common case, a volume's bounds: plain floats checked in one expression (~1 µs;
        # no array: the kernel takes the six floats)
        try:
            (a, b), (c, d), (e, f) = domain
            if type(a) is type(b) is type(c) is type(d) is type(e) is type(f) is float and (
                    -math.inf < a < b < math.inf and -math.inf < c < d < math.inf and -math.inf < e < f < math.inf):
                return a, b, c, d, e, f
        except (TypeError, ValueError):
            pass
    try:
        (a, b), (c, d), (e, f) = domain
        lows, highs = (float(a), float(c), float(e)), (float(b), float(d), float(f))
        if all(math.isfinite(lo) and math.isfinite(hi) and lo < hi for lo, hi in zip(lows, highs)):
            return lows[0], highs[0], lows[1], highs[1], lows[2], highs[2]
    except (TypeError, ValueError):
        pass
    (a, b), (c, d), (e, f) = np.array(Domain(domain), dtype=np.float64).tolist()  # raises the Domain's error
    return a, b, c, d, e, f


#: Samples per axis the kernel's packed edge indices hold (a grid that size could not be allocated).
_MAX_AXIS = 2**20

_NO_CLASSES = np.zeros((1, 1, 1, 0), dtype=np.uint8)
_NO_CLASSES.flags.writeable = False
#: Stack effect of each opcode (dsr.tape.OPCODES order): variables and constants push, neg keeps.
_EFFECT = (1, 1, 0, -1, -1, -1, -1, -1)


def _check_spans(field: Tape, spans) -> tuple:
    """The spans of ``field`` as two lists of ints, starts and stops, each span checked to be a whole
    program (else the kernel's stack would underflow).  One list of the field's codes for all
    (this runs once per tree: per-span slices and conversions cost ~4 µs a span)."""
    codes = field.codes.tolist()
    n = len(codes)
    lows, highs = [], []
    for q, span in enumerate(spans):
        try:
            start, stop = span
            if type(start) is not int or type(stop) is not int:
                start, stop = int(start), int(stop)
        except (TypeError, ValueError):
            raise TypeError(f"denominator {q} must be a dsr.Tape or a (start, stop) span of the field, "
                            f"not {span!r}") from None
        if not 0 <= start < stop <= n:
            raise ValueError(f"denominator {q}: span {start}:{stop} is not inside the field's {n} instructions")
        depth = 0
        for code in codes[start:stop]:
            depth += _EFFECT[code]
            if depth < 1:
                break
        if depth != 1:
            raise ValueError(f"denominator {q}: span {start}:{stop} is not a whole program of the field")
        lows.append(start)
        highs.append(stop)
    return lows, highs


def _check_classes(classes, shape, nd: int) -> np.ndarray:
    cls = np.asarray(classes)
    nx, ny, nz = shape
    if cls.dtype != np.uint8 or cls.ndim != 4 or cls.shape[:3] != (nz, ny, nx) or cls.shape[3] < (nd + 3) // 4:
        raise ValueError(f"classes must be uint8 of shape ({nz}, {ny}, {nx}, >= {(nd + 3) // 4}) "
                         f"(dsr.tape.voxelise_tape's), got {cls.dtype} {cls.shape}")
    # One kernel signature: C order, read-only (as dsr.tape.voxelise_tape returns them: no copy).
    if cls.flags.c_contiguous and not cls.flags.writeable:
        return cls
    cls = np.ascontiguousarray(cls).view()
    cls.flags.writeable = False
    return cls


def pole_cells(
    values,
    domain,
    field: Tape,
    denominators: Sequence,
    iso: float = 0.0,
    *,
    steps: int = DEFAULT_STEPS,
    counters: dict | None = None,
    kinds: bool = False,
    classes=None,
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
    denominators : sequence of Tape, or of (start, stop)
        f's denominators, in the order the rule tries them: programs of their own, or spans of
        ``field``'s instructions (a denominator is a subtree of f: no second program needed).
    iso : float, default: 0.0
        τ.
    steps : int, default: DEFAULT_STEPS
        Illinois iterations per tested edge.
    counters : dict, optional
        Incremented in place (keys :data:`COUNTER_KEYS`).
    kinds : bool, default: False
        Return the cell kinds instead of the mask.
    classes : ndarray of uint8, shape (nz, ny, nx, nw), optional
        The denominators' classes at every sample, as :func:`dsr.tape.voxelise_tape` records
        them (``sites`` numbering these denominators in this order), from the evaluation that
        made ``values``.  With them the crossing edges' class test is free; without, each
        denominator is bounded per block of cells and evaluated at the crossing edges' ends.
        Either way the result is the same.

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
    spans = bool(dens) and not isinstance(dens[0], Tape)
    if spans:
        lows, highs = _check_spans(field, dens)
    else:
        for q, d in enumerate(dens):
            if not isinstance(d, Tape):
                raise TypeError(f"denominator {q} must be a dsr.Tape, not {type(d).__name__}")
    arr = np.asarray(values)
    if arr.dtype not in (np.float32, np.float64):
        raise TypeError(f"values must be float32 or float64, got dtype {arr.dtype}")
    if arr.ndim != 3 or min(arr.shape) < 2:
        raise ValueError(f"values must be a 3-D grid with at least 2 samples per axis, got shape {arr.shape}")
    if max(arr.shape) >= _MAX_AXIS:  # the kernel packs an edge's indices in 20 bits each
        raise ValueError(f"values must have fewer than {_MAX_AXIS} samples per axis, got shape {arr.shape}")
    box = _box(domain)
    iso = float(iso)
    if not math.isfinite(iso):
        raise ValueError(f"iso must be finite, got {iso}")
    steps = int(steps)
    if steps < 1:
        raise ValueError(f"steps must be >= 1, got {steps}")
    # One kernel signature per dtype: Fortran order (as dsr.Volume stores it; a copy otherwise)
    # and a read-only view (numba types writable and read-only arrays apart).
    if not (arr.flags.f_contiguous and not arr.flags.writeable):  # a dsr.Volume's values already are
        arr = np.asfortranarray(arr).view()
        arr.flags.writeable = False
    nx, ny, nz = arr.shape
    mask = np.zeros((nx - 1, ny - 1, nz - 1), dtype=np.uint8)
    counts = np.zeros(len(COUNTER_KEYS), dtype=np.int64)
    if dens:
        if spans:
            d_codes, d_args = field.codes, field.args
            d_lo = np.array(lows, dtype=np.int64)
            d_hi = np.array(highs, dtype=np.int64)
            depth = field.depth  # a subtree's stack never outgrows its tree's
        else:
            d_codes = np.concatenate([d.codes for d in dens])
            d_args = np.concatenate([d.args for d in dens])
            d_hi = np.cumsum([len(d) for d in dens]).astype(np.int64)
            d_lo = d_hi - np.array([len(d) for d in dens], dtype=np.int64)
            depth = max([field.depth] + [d.depth for d in dens])
        # Plain interval arithmetic (no same-operand tightening): bounds stay valid, only looser.
        d_same = np.zeros(d_codes.shape[0], dtype=np.bool_)
        cls = _NO_CLASSES if classes is None else _check_classes(classes, arr.shape, len(dens))
        kernels = _kernels()
        args = (arr, *box, iso, field.codes, field.args, d_codes, d_args, d_lo, d_hi, d_same, cls, depth, steps, mask,
                counts)
        if kernels.JIT_DISABLED:
            with np.errstate(all="ignore"):  # plain Python floats would warn (NUMBA_DISABLE_JIT=1)
                kernels.pole_cells(*args)
        else:
            kernels.pole_cells(*args)
    if counters is not None:
        for key, v in zip(COUNTER_KEYS, counts.tolist()):
            counters[key] = counters.get(key, 0) + v
    return mask if kinds else mask == POLE
