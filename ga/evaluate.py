"""Vectorised, protected, low-memory evaluation of expression trees.

Bred equations divide by zero, raise negative numbers to fractional powers and overflow; the
voxeliser and renderer downstream want a number at every grid point and no warnings.  So every
operator here is *protected*: evaluation never raises for any numeric input and never lets a
NumPy floating-point warning escape (all of them are silenced with :func:`numpy.errstate`
inside evaluation only).

Protected semantics
-------------------
All arithmetic is float64.  ``L = LIMIT = 1e300`` and ``eps = DIVISION_EPSILON = 1e-12``.

1. **Clamping.**  Every operator's result, every constant and every input coordinate is clamped
   to ``[-L, L]``: ``±inf`` (overflow, ``0^-1``, inputs of ``±inf``) becomes ``±L``.  Because
   operands are then always finite, ``inf - inf`` and ``0 * inf`` can never arise:
   **for inputs without NaN, every result is finite and in [-L, L].**
2. **Division** ``a / b``: a denominator with ``|b| < eps`` is replaced by ``copysign(eps, b)``
   (so ``+0`` becomes ``+eps`` and ``-0`` becomes ``-eps``).  ``0/0`` is therefore ``0``, never
   NaN, and ``a/0`` is a large finite number of the sign IEEE arithmetic would give.  For
   ``|b| >= eps`` this is exact division.
3. **Power** ``a ^ b``: ``|a| ** b`` with the sign of ``a`` restored unless ``b`` is an even
   integer, i.e.

   * ``b`` integer-valued: the real power, sign kept (``(-2)^3 = -8``, ``(-2)^2 = 4``);
   * ``a < 0`` and ``b`` not an integer: **sign-preserving**, ``-(|a| ** b)``.  So ``x^(1/3)``
     is the real cube root, the field stays finite (no NaN that the renderer, the normals and
     VTK's contouring would all need special cases for), it is continuous in ``a``, and it agrees
     with the real power at every odd integer exponent, which is where a mutated or crossed-over
     exponent such as the heart's ``^3`` came from.  (The alternative, NaN for "no surface
     there", would make a sixth of all random exponents blank out half of space.)
   * ``0 ^ b`` with ``b < 0`` is ``±inf`` in IEEE arithmetic and so clamps to ``±L`` (rule 1);
     ``0 ^ 0 = 1``.
4. **NaN propagates**: a NaN coordinate (or a NaN constant) gives NaN wherever it is used, also
   through ``^`` (where IEEE would return ``pow(1, nan) = pow(nan, 0) = 1``).  NaN is the only
   non-finite value evaluation can return, and only from NaN input; later stages treat NaN as
   "outside".
5. Unary negation, ``+``, ``-`` and ``*`` are ordinary IEEE arithmetic followed by rule 1.

Memory
------
Evaluation is a postfix stack machine run over chunks of at most ``chunk_size`` points (a
:class:`numpy.nditer` over the broadcast inputs, so broadcast inputs such as the axes of a grid
are never expanded).  Operators work in place on a pool of chunk-sized buffers, and constant
subtrees are folded once at compile time.  Peak memory is the output array plus about
``(max stack depth + 3) * chunk_size * 8`` bytes.  By default the chunk size is chosen so that
the buffers stay within :data:`BUFFER_BUDGET` (32 MiB), between 4 Ki and 256 Ki points: large
chunks amortise Python's per-operator overhead, the budget bounds deep trees.  For a 256³ grid
and a 200-node tree that is one 128 MiB output plus at most 32 MiB of buffers, not 200
full-size arrays (``python -m bench.evaluate`` measures it).

Examples
--------
>>> import numpy as np
>>> from ga.postfix import parse_postfix
>>> from ga.evaluate import evaluate, compile_expr
>>> sphere = parse_postfix("xx*yy*+zz*+a1-", {"a1": 1.0})
>>> evaluate(sphere, np.array([0.0, 1.0, 2.0]), 0.0, 0.0)
array([-1.,  0.,  3.])
>>> float(evaluate(parse_postfix("xy/", {}), 1.0, 0.0, 0.0))
1000000000000.0
>>> f = compile_expr(sphere)     # f(x, y, z), e.g. for dsr.voxelise(f, 40, domain)
>>> float(f(0.0, 0.0, 0.5))
-0.75
"""

from __future__ import annotations

import math

import numpy as np

from .tree import Expr

__all__ = ["evaluate", "compile_expr", "CompiledExpr", "LIMIT", "DIVISION_EPSILON", "BUFFER_BUDGET"]

#: Results, constants and inputs are clamped to ``[-LIMIT, LIMIT]`` (rule 1).
LIMIT = 1e300
#: Denominators smaller than this in magnitude are replaced by a signed ``DIVISION_EPSILON``.
DIVISION_EPSILON = 1e-12
#: Bytes of chunk buffers the default chunk size aims at (see Memory above).
BUFFER_BUDGET = 32 * 1024 * 1024
_MIN_CHUNK, _MAX_CHUNK = 4096, 262144

# Instruction codes of the compiled program.
_VAR, _CONST, _NEG, _ADD, _SUB, _MUL, _DIV, _POW = range(8)
_BINARY_CODE = {"+": _ADD, "-": _SUB, "*": _MUL, "/": _DIV, "^": _POW}
_VAR_INDEX = {"x": 0, "y": 1, "z": 2}


def _clamp_scalar(v: float) -> float:
    if v > LIMIT:
        return LIMIT
    if v < -LIMIT:
        return -LIMIT
    return v  # NaN passes: comparisons with NaN are False


def _binary(code: int, a, b, out):
    """``out = a (op) b`` with the protected semantics; ``a``, ``b`` arrays or floats.

    ``out`` may be ``a`` or ``b`` (ufuncs are safe element-wise in place) or ``None`` (scalars).
    """
    if code == _ADD:
        out = np.add(a, b, out=out)
    elif code == _SUB:
        out = np.subtract(a, b, out=out)
    elif code == _MUL:
        out = np.multiply(a, b, out=out)
    elif code == _DIV:
        small = np.abs(b) < DIVISION_EPSILON
        if np.any(small):
            b = np.where(small, np.copysign(DIVISION_EPSILON, b), b)
        out = np.divide(a, b, out=out)
    else:  # _POW
        # Everything that depends on a and b is computed before out (which may alias them).
        flip = np.signbit(a) & (np.fmod(b, 2.0) != 0.0)
        nan = np.isnan(a) | np.isnan(b)
        out = np.power(np.abs(a), b, out=out)
        if np.ndim(flip):
            np.negative(out, out=out, where=flip)
        elif flip:
            out = np.negative(out, out=out) if isinstance(out, np.ndarray) else -out
        if np.any(nan):
            if np.ndim(out):
                out[np.broadcast_to(nan, out.shape)] = np.nan
            else:
                out = np.float64(np.nan)
    if np.ndim(out):
        return np.clip(out, -LIMIT, LIMIT, out=out)
    return np.float64(_clamp_scalar(float(out)))


class CompiledExpr:
    """An expression compiled for repeated evaluation: ``f(x, y, z) -> ndarray``.

    Made by :func:`compile_expr`.  Calling it is :func:`evaluate` without the compile step; it
    is a plain vectorised function of three coordinate arrays, so ``dsr.voxelise(f, 40, domain)``
    samples the surface without knowing what a tree is.

    Attributes
    ----------
    expr : Expr
        The compiled tree.
    chunk_size : int
        Default points per chunk (from :data:`BUFFER_BUDGET` unless given).
    max_depth : int
        Largest number of operands on the stack (buffers needed per chunk, at most).
    """

    __slots__ = ("expr", "chunk_size", "_program", "max_depth", "_constant")

    def __init__(self, expr: Expr, chunk_size: int | None = None):
        if not isinstance(expr, Expr):
            raise TypeError(f"expected a ga.Expr, not {type(expr).__name__}")
        self.expr = expr
        program: list[tuple[int, object]] = []
        with np.errstate(all="ignore"):
            for node in expr.nodes:
                kind = node.kind
                if kind == "var":
                    program.append((_VAR, _VAR_INDEX[node.name]))
                elif kind == "const":
                    program.append((_CONST, _clamp_scalar(float(node.value))))
                elif kind == "neg":
                    if program[-1][0] == _CONST:  # fold -constant
                        program[-1] = (_CONST, -program[-1][1])
                    else:
                        program.append((_NEG, None))
                else:
                    code = _BINARY_CODE[kind]
                    # Two constants on top of the stack are the last two instructions: fold.
                    if len(program) >= 2 and program[-1][0] == _CONST and program[-2][0] == _CONST:
                        b = program.pop()[1]
                        a = program.pop()[1]
                        value = float(_binary(code, np.float64(a), np.float64(b), None))
                        program.append((_CONST, value))
                    else:
                        program.append((code, None))
        depth = max_depth = 0
        for code, _ in program:
            depth += 1 if code in (_VAR, _CONST) else (0 if code == _NEG else -1)
            max_depth = max(max_depth, depth)
        self._program = tuple(program)
        self.max_depth = max_depth
        if chunk_size is None:
            chunk_size = min(_MAX_CHUNK, max(_MIN_CHUNK, BUFFER_BUDGET // (8 * (max_depth + 3))))
        self.chunk_size = _check_chunk(chunk_size)
        self._constant = program[0][1] if len(program) == 1 and program[0][0] == _CONST else None

    @property
    def instructions(self) -> tuple[tuple[str, float | None], ...]:
        """The compiled program as postfix ``(name, value)`` pairs, constants folded.

        Names are ``"x" "y" "z"``, ``"const"`` (value: the clamped constant), ``"neg"`` and
        ``"+" "-" "*" "/" "^"``: the program format of ``dsr.tape.Tape``, so that
        ``dsr.voxelise(f, ...)`` evaluates ``f`` in compiled code with these same semantics.
        """
        names = {_NEG: "neg", **{code: op for op, code in _BINARY_CODE.items()}}
        program = []
        for code, arg in self._program:
            if code == _VAR:
                program.append(("xyz"[arg], None))
            elif code == _CONST:
                program.append(("const", arg))
            else:
                program.append((names[code], None))
        return tuple(program)

    def __call__(self, x, y, z, *, chunk_size: int | None = None) -> np.ndarray:
        """Evaluate at points ``(x, y, z)``; see :func:`evaluate`."""
        chunk = self.chunk_size if chunk_size is None else _check_chunk(chunk_size)
        arrays = []
        for name, value in zip("xyz", (x, y, z)):
            arr = np.asarray(value)
            if arr.dtype.kind not in "biuf":
                raise TypeError(f"{name} must be real numbers, got dtype {arr.dtype}")
            arrays.append(arr)
        with np.errstate(all="ignore"):
            it = np.nditer(
                arrays + [None],
                flags=["external_loop", "buffered", "zerosize_ok"],
                op_flags=[["readonly"]] * 3 + [["writeonly", "allocate"]],
                op_dtypes=[np.float64] * 4,
                casting="safe",
                buffersize=chunk,
            )
            pool: list[np.ndarray] = []  # chunk-sized buffers, reused across chunks
            with it:
                for cx, cy, cz, cout in it:
                    cout[...] = self._run((cx, cy, cz), chunk, pool)
                result = it.operands[3]
        return result

    def _run(self, inputs, chunk: int, pool: list):
        if self._constant is not None:
            return self._constant
        n = inputs[0].shape[0]
        coords = []
        for c in inputs:
            if np.any(np.abs(c) > LIMIT):  # ±inf and beyond-limit inputs clamp (rule 1)
                c = np.clip(c, -LIMIT, LIMIT)
            coords.append(c)
        stack: list = []  # operands: float, input view, or view of a pool buffer
        owner: list = []  # the full-size pool buffer behind each operand, or None
        for code, arg in self._program:
            if code == _VAR:
                stack.append(coords[arg])
                owner.append(None)
            elif code == _CONST:
                stack.append(arg)
                owner.append(None)
            elif code == _NEG:
                base = owner[-1]
                if base is None:
                    base = pool.pop() if pool else np.empty(chunk)
                    owner[-1] = base
                stack[-1] = np.negative(stack[-1], out=base[:n])
            else:
                b, bb = stack.pop(), owner.pop()
                a, ab = stack[-1], owner[-1]
                if ab is not None:
                    out = ab
                    if bb is not None:
                        pool.append(bb)
                elif bb is not None:
                    out = bb
                else:
                    out = pool.pop() if pool else np.empty(chunk)
                owner[-1] = out
                stack[-1] = _binary(code, a, b, out[:n])
        if owner[0] is not None:
            pool.append(owner[0])  # its contents are copied out before the next chunk
        return stack[0]


def _check_chunk(chunk_size) -> int:
    chunk = int(chunk_size)
    if chunk < 1:
        raise ValueError(f"chunk_size must be a positive integer, got {chunk_size!r}")
    return chunk


def compile_expr(expr: Expr, *, chunk_size: int | None = None) -> CompiledExpr:
    """Compile ``expr`` into a vectorised function ``f(x, y, z) -> ndarray``.

    Parameters
    ----------
    expr : Expr
        The tree.
    chunk_size : int, optional
        Points per chunk; default from :data:`BUFFER_BUDGET` (see Memory in :mod:`ga.evaluate`).

    Returns
    -------
    CompiledExpr
        Callable; usable as ``dsr.voxelise(compile_expr(e), 40, domain)``.
    """
    return CompiledExpr(expr, chunk_size)


def evaluate(expr: Expr, x, y, z, *, chunk_size: int | None = None) -> np.ndarray:
    """Evaluate ``expr`` at the points ``(x, y, z)`` with protected semantics.

    Parameters
    ----------
    expr : Expr
        The tree.
    x, y, z : array_like of real numbers
        Coordinates, broadcast against each other (e.g. grid axes of shapes ``(n, 1, 1)``,
        ``(1, n, 1)``, ``(1, 1, n)``; they are not expanded in memory).
    chunk_size : int, optional
        Points evaluated at once; peak memory beyond the output is about
        ``(stack depth + 3) * chunk_size * 8`` bytes.  Default: as many as fit
        :data:`BUFFER_BUDGET`, within 4 Ki..256 Ki.

    Returns
    -------
    ndarray of float64, shape ``broadcast(x, y, z).shape``
        ``f(x, y, z)``: finite, in ``[-LIMIT, LIMIT]``, wherever the inputs are not NaN; NaN
        where a NaN input was used.  A 0-d array for scalar inputs.

    Raises
    ------
    TypeError
        Only for wrong types (not an ``Expr``; complex or non-numeric coordinates).
    ValueError
        Only if the coordinates do not broadcast.  Never for any numeric *values*.
    """
    return CompiledExpr(expr, chunk_size)(x, y, z)
