"""Compiled evaluation of postfix programs: a field f(x, y, z) that ``dsr`` evaluates in numba.

``dsr`` knows nothing of expression trees (``ga`` owns them).  What it accepts instead is a
*program*: the postfix instructions of f as plain ``(name, value)`` pairs – ``("x", None)``,
``("const", 2.5)``, ``("neg", None)``, ``("+", None)`` … – which any tree library can emit
(``ga.CompiledExpr.instructions`` does).  :class:`Tape` checks such a program once and packs it
into two arrays; :func:`evaluate_tape` and :func:`voxelise_tape` run it in compiled code, one
instruction at a time over blocks of points (no Python per point, no full-size temporaries), on
all cores.

Semantics
---------
The *protected* arithmetic of ``ga.evaluate`` (its module docstring, rules 1–5), operation for
operation, so values are **bit-identical** to ``ga.evaluate`` for every input (tested on random
trees and on nasty values): every result, constant and input clamped to ``[-1e300, 1e300]``;
``a / b`` with ``|b| < 1e-12`` divides by ``copysign(1e-12, b)``; ``a ^ b`` is ``|a| ** b`` with the
sign of ``a`` restored unless ``b`` is an even integer; NaN only from NaN input.

:func:`dsr.voxelise` takes this path by itself for a function that carries its program (an
``instructions`` attribute), so ``dsr.voxelise(ga.compile_expr(e), 60)`` is compiled.

References
----------
.. [1] M. Keeter, "Massively Parallel Rendering of Complex Closed-Form Implicit Surfaces",
   ACM Trans. Graph. 39(4), 2020 – the tape layout (a flat postfix program evaluated over many
   points per instruction).
"""

from __future__ import annotations

import math
from typing import Iterable

import numpy as np

__all__ = ["CLASS_N", "CLASS_NAN", "CLASS_P", "CLASS_Z", "OPCODES", "Tape", "evaluate_tape", "voxelise_tape"]

#: Instruction name → opcode of the packed program (``Tape.codes``).
OPCODES = {"x": 0, "y": 0, "z": 0, "const": 1, "neg": 2, "+": 3, "-": 4, "*": 5, "/": 6, "^": 7}
_VAR_INDEX = {"x": 0.0, "y": 1.0, "z": 2.0}
_LIMIT = 1e300
#: Points per block of :func:`evaluate_tape` (a block's stack of ``depth`` rows stays in L2).
_BLOCK = 2048


class Tape:
    """A checked postfix program, packed for the compiled evaluator.

    Parameters
    ----------
    instructions : iterable of (str, float or None)
        Postfix order.  Names: ``"x" "y" "z"`` (value ignored), ``"const"`` (value: the constant),
        ``"neg"`` (unary minus), ``"+" "-" "*" "/" "^"`` (binary).

    Attributes
    ----------
    codes : ndarray of int64, shape (n,)
        Opcodes (:data:`OPCODES`).
    args : ndarray of float64, shape (n,)
        Variable index (0, 1, 2) or the constant (clamped to ±1e300); 0 for operators.
    depth : int
        Largest number of operands on the stack.

    Raises
    ------
    ValueError
        An unknown name, an operator short of operands, or not exactly one result.

    Examples
    --------
    >>> import numpy as np
    >>> from dsr.tape import Tape, evaluate_tape
    >>> sphere = Tape([("x", None), ("x", None), ("*", None), ("y", None), ("y", None),
    ...                ("*", None), ("+", None), ("const", 1.0), ("-", None)])
    >>> evaluate_tape(sphere, np.array([0.0, 1.0, 2.0]), 0.0, 0.0)
    array([-1.,  0.,  3.])
    """

    __slots__ = ("codes", "args", "depth")

    def __init__(self, instructions: Iterable):
        codes, args = [], []
        depth = max_depth = 0
        for position, item in enumerate(instructions):
            try:
                name, value = item
            except (TypeError, ValueError):
                raise ValueError(f"instruction {position} must be a (name, value) pair, got {item!r}") from None
            if name not in OPCODES:
                raise ValueError(f"instruction {position}: unknown name {name!r}")
            if name in _VAR_INDEX:
                args.append(_VAR_INDEX[name])
                depth += 1
            elif name == "const":
                value = float(value)
                args.append(value if math.isnan(value) else min(max(value, -_LIMIT), _LIMIT))
                depth += 1
            else:
                need = 1 if name == "neg" else 2
                if depth < need:
                    raise ValueError(f"instruction {position}: {name!r} needs {need} operands, has {depth}")
                depth -= need - 1
                args.append(0.0)
            codes.append(OPCODES[name])
            max_depth = max(max_depth, depth)
        if depth != 1:
            raise ValueError(f"a program must leave exactly one value, leaves {depth}")
        self.codes = np.asarray(codes, dtype=np.int64)
        self.args = np.asarray(args, dtype=np.float64)
        self.depth = max_depth

    def __len__(self) -> int:
        return int(self.codes.shape[0])

    def slice(self, start: int, stop: int) -> "Tape":
        """The sub-program ``instructions[start:stop]`` as a Tape of its own (e.g. a subtree's:
        a denominator of f), checked to leave exactly one value, without a Python loop.

        Raises
        ------
        ValueError
            The span is empty, out of range, or not a whole program (an operator short of
            operands, or not exactly one result).
        """
        start, stop = int(start), int(stop)
        if not 0 <= start < stop <= len(self):
            raise ValueError(f"span {start}:{stop} is not inside a program of {len(self)} instructions")
        codes = self.codes[start:stop]
        # Stack effect per instruction: +1 for a variable or constant, 0 for neg, -1 for a binary
        # operator; before each operator the stack must hold its operands.
        effect = np.where(codes <= OPCODES["const"], 1, np.where(codes == OPCODES["neg"], 0, -1))
        depth = np.cumsum(effect)
        if depth[-1] != 1 or np.any(depth < 1):
            raise ValueError(f"span {start}:{stop} is not a whole program (it must leave exactly one value)")
        sub = Tape.__new__(Tape)
        sub.codes = codes.copy()
        sub.args = self.args[start:stop].copy()
        sub.depth = int(depth.max())
        return sub

    def __repr__(self) -> str:
        return f"Tape({len(self)} instructions, depth {self.depth})"


def _kernels():
    from . import _tape_kernels  # numba only on first use, never at `import dsr`

    return _tape_kernels


def evaluate_tape(tape: Tape, x, y, z) -> np.ndarray:
    """Evaluate ``tape`` at the points ``(x, y, z)`` (broadcast), in compiled code.

    Parameters
    ----------
    tape : Tape
    x, y, z : array_like of real numbers
        Coordinates, broadcast against each other.

    Returns
    -------
    ndarray of float64, shape ``broadcast(x, y, z).shape``
        The field, with the protected semantics (module docstring).
    """
    if not isinstance(tape, Tape):
        raise TypeError(f"expected a dsr.tape.Tape, not {type(tape).__name__}")
    arrays = [np.asarray(a) for a in (x, y, z)]
    for name, arr in zip("xyz", arrays):
        if arr.dtype.kind not in "biuf":
            raise TypeError(f"{name} must be real numbers, got dtype {arr.dtype}")
    shape = np.broadcast_shapes(*(a.shape for a in arrays))
    # Writable C-contiguous float64 copies: one kernel signature whatever the caller passes.
    flat = [np.array(np.broadcast_to(a, shape), dtype=np.float64, order="C").ravel() for a in arrays]
    out = np.empty(flat[0].shape[0])
    with np.errstate(all="ignore"):  # only reachable without JIT (NUMBA_DISABLE_JIT=1)
        _kernels().tape_points(tape.codes, tape.args, tape.depth, *flat, out, _BLOCK)
    return out.reshape(shape)


def voxelise_tape(tape: Tape, axes, dtype=np.float32, *, sites=None):
    """The grid ``values[i, j, k] = f(axes[0][i], axes[1][j], axes[2][k])``, Fortran order.

    Parameters
    ----------
    tape : Tape
    axes : three 1-D float64 arrays
        Sample coordinates along x, y and z (world units).
    dtype : {float32, float64}, default: float32
        Storage type; for float32 a value beyond float32's range is stored as ±float32 max,
        exactly as :func:`dsr.volume.storage_values` stores it.
    sites : sequence of int, shape (len(tape),), optional
        Denominators whose class to record while evaluating: ``sites[p] = q >= 0`` at a ``/``
        (its right operand is denominator ``q``) or a ``^`` (its base), -1 elsewhere; the ``q``
        are ``0 .. nd - 1``.  A caller that knows which operands are denominators (a tree
        library: ``ga.poles.pole_sites``) gets their classes at every sample from the one
        evaluation (measured: ~50 µs per denominator on a 40³ grid, against ~1.3 ms for f).

    Returns
    -------
    values : ndarray, shape (nx, ny, nz), Fortran-contiguous
    classes : ndarray of uint8, shape (nz, ny, nx, (nd + 3) // 4), C order, read-only
        Only with ``sites``: denominator ``q``'s class at sample ``(i, j, k)`` is
        ``(classes[k, j, i, q // 4] >> 2 (q % 4)) & 3`` – :data:`CLASS_Z` (``|d| < 1e-12``, the
        guard band of rule 2), :data:`CLASS_P` (``d >= 1e-12``), :data:`CLASS_N`
        (``d <= -1e-12``), :data:`CLASS_NAN`; from the very values the program divides by.

    Raises
    ------
    ValueError
        ``sites`` of the wrong length, with a ``q`` out of range or not at a ``/`` or ``^``.
    """
    xs, ys, zs = (np.array(a, dtype=np.float64, order="C").ravel() for a in axes)
    dtype = np.dtype(dtype)
    out = np.empty((xs.shape[0], ys.shape[0], zs.shape[0]), dtype=dtype, order="F")
    limit = float(np.finfo(np.float32).max) if dtype == np.float32 else np.inf
    if sites is None:
        site_array = np.empty(0, dtype=np.int64)
        classes = np.empty((zs.shape[0], ys.shape[0], xs.shape[0], 0), dtype=np.uint8)
    else:
        site_array = _check_sites(tape, sites)
        nw = (int(site_array.max()) + 4) // 4 if site_array.size else 0
        classes = np.zeros((zs.shape[0], ys.shape[0], xs.shape[0], nw), dtype=np.uint8)  # OR-ed into
    with np.errstate(all="ignore"):
        _kernels().tape_grid(tape.codes, tape.args, site_array, tape.depth, xs, ys, zs, out, limit, classes)
    if sites is None:
        return out
    classes.flags.writeable = False  # read-only, as dsr.pole_cells takes them (no copy there)
    return out, classes


#: Denominator classes of :func:`voxelise_tape` (2 bits per denominator and sample).
CLASS_Z, CLASS_P, CLASS_N, CLASS_NAN = 0, 1, 2, 3


def _check_sites(tape: Tape, sites) -> np.ndarray:
    arr = np.array(sites, dtype=np.int64).ravel()
    if arr.shape[0] != len(tape):
        raise ValueError(f"sites must have one entry per instruction ({len(tape)}), got {arr.shape[0]}")
    # The bounds the kernel relies on (a number q picks word q // 4 of nw = max + 1 over 4); a
    # number left out only leaves its class 0 – the caller's numbering is the caller's.  A loop
    # over plain ints: this runs once per voxelised tree, and eight NumPy calls on a program of
    # a few dozen instructions cost ~15 µs, the loop ~3 µs.
    div, pow_ = OPCODES["/"], OPCODES["^"]
    for q, code in zip(arr.tolist(), tape.codes.tolist()):
        if q != -1 and (q < -1 or (code != div and code != pow_)):
            raise ValueError("sites must be -1, or a denominator number >= 0 at a '/' or '^' instruction")
    return arr
