"""numba interpreter of postfix programs (private; :mod:`dsr.tape` is the public wrapper and
``dsr/_tape_reference.py`` the slow NumPy twin the tests hold it to).

A program is two arrays of equal length: ``codes`` (int64 opcodes, :data:`dsr.tape.OPCODES`) and
``args`` (float64: the coordinate index 0/1/2 of a variable, the value of a constant, unused
otherwise).  Evaluation works on *blocks* of points – on a grid, the ``nx`` samples of one row ``(·, j, k)``
(x varies fastest, as in :class:`dsr.Volume`) – so every instruction is one tight loop over a
block held in a small per-thread stack – the dispatch costs once per row, not once per sample, and the stack stays
in cache.  The protected semantics are those of ``ga.evaluate`` (rules 1–5 of its module
docstring), operation for operation, so results are bit-identical to it.
"""

from __future__ import annotations

import math

import llvmlite.ir
import numba
import numba.extending
import numpy as np

from ._numba_config import njit, prange

# Opcodes; dsr.tape.OPCODES names them.
OP_VAR, OP_CONST, OP_NEG, OP_ADD, OP_SUB, OP_MUL, OP_DIV, OP_POW = range(8)

LIMIT = 1e300
DIVISION_EPSILON = 1e-12
#: A denominator's class per sample (2 bits, ``dsr.tape.voxelise_tape(..., sites=...)``): the
#: guard band ``|d| < DIVISION_EPSILON``, positive, negative, NaN.
CLASS_Z, CLASS_P, CLASS_N, CLASS_NAN = 0, 1, 2, 3


@njit(inline=True)
def clamp(v):
    """``v`` clamped to ``[-LIMIT, LIMIT]`` (rule 1); NaN passes (rule 4)."""
    if v > LIMIT:
        return LIMIT
    if v < -LIMIT:
        return -LIMIT
    return v


@njit(inline=True)
def protected_pow(a, b):
    """``a ^ b`` by rule 3 of ``ga.evaluate``: ``|a| ** b``, the sign of ``a`` kept unless ``b`` is an
    even integer, NaN from NaN, clamped."""
    if math.isnan(a) or math.isnan(b):
        return math.nan
    base = abs(a)
    if base == 0.0 and b < 0.0:
        r = math.inf  # IEEE pow(0, negative); clamps to LIMIT
    else:
        r = base ** b
    # Sign of a restored unless b is an even integer (fmod(b, 2) == 0).
    if a < 0.0 or (a == 0.0 and math.copysign(1.0, a) < 0.0):
        if np.fmod(b, 2.0) != 0.0:
            r = -r
    return clamp(r)


#: Veltkamp's splitter for binary64 (2^27 + 1): the plain-Python ``product_error``'s halves.
_SPLIT = 134217729.0
#: Rump's ``ufp`` (unit in the first place, the power of two ``<= x``): ``|q - (1 - 2^-53) q|``, ``q = (2^52 + 1) x``.
_UFP_PHI = 2.0**52 + 1.0
_UFP_KEEP = 1.0 - 2.0**-53
#: ``exact_small_power``'s acceptance: ``|error| <= 0.4 ulp`` (``ulp = ufp 2^-52``).
_ACCEPT = 0.4 * 2.0**-52


def _product_error_python(a, b, p):
    """``a * b - p`` exactly for ``p = fl(a * b)`` by Dekker's product (no fma in Python 3.11's
    ``math``), for ``|a|, |b|`` in ``[1e-60, 1e60]``: the plain-Python twin of the fma below."""
    c = _SPLIT * a
    ah = c - (c - a)
    al = a - ah
    c = _SPLIT * b
    bh = c - (c - b)
    bl = b - bh
    return ((ah * bh - p) + ah * bl + al * bh) + al * bl


if numba.config.DISABLE_JIT:
    product_error = _product_error_python
else:
    @numba.extending.intrinsic
    def _fma(typingctx, a, b, c):
        """``a * b + c`` with one rounding (LLVM's ``llvm.fma.f64``: the CPU's fused multiply-add)."""
        sig = numba.types.float64(numba.types.float64, numba.types.float64, numba.types.float64)

        def codegen(context, builder, signature, args):
            double = llvmlite.ir.DoubleType()
            fn = builder.module.declare_intrinsic("llvm.fma", [double], llvmlite.ir.FunctionType(double, [double] * 3))
            return builder.call(fn, args)

        return sig, codegen

    @njit(inline=True)
    def product_error(a, b, p):
        """``a * b - p`` exactly for ``p = fl(a * b)`` (one fused multiply-add)."""
        return _fma(a, b, -p)


@njit(inline=True)
def exact_small_power(a, b):
    """``(r, done)``: ``r = |a| ** b`` with the sign of ``a`` restored unless ``b`` is even, for the
    exponents 2.0 and 3.0, by multiplication where that is provably the libm's ``pow`` bit for
    bit; ``done`` False elsewhere (``r`` is then meaningless and the caller takes
    ``protected_pow``).  Branch-free (selects), so that a block's loop over it vectorises.

    The product ``p`` (``x²``, or ``x³`` as ``fl(fl(x²) x)``, ``x = |a|`` in ``[1e-60, 1e60]``) is
    taken where its exact error is at most 0.4 ulp(p) (0.4 of the lower binade's ulp where ``p``
    is a power of two): then ``p`` is the only float within 0.6 ulp of ``x ** b``, and a ``pow``
    accurate to better than 0.6 ulp returns it – glibc's to 0.52–0.54 ulp (its ``e_pow.c``).
    glibc's ``pow`` is not correctly rounded (``pow(x, 2.0) != x * x`` for 0.08 % of random
    ``x``), so the ~20 % of products near a rounding midpoint are left to it.  The error of
    ``x²`` is one fma; of ``x³`` ``e3 + e2 x`` (``e2 x`` rounded: ~2^-106 p, inside the margin).
    """
    x = abs(a)
    p2 = x * x
    e2 = product_error(x, x, p2)
    p3 = p2 * x
    e3 = product_error(p2, x, p3) + e2 * x
    cube = b == 3.0
    p = p3 if cube else p2
    e = e3 if cube else e2
    q = _UFP_PHI * p
    ufp = abs(q - _UFP_KEEP * q)
    limit = (0.5 * _ACCEPT if p == ufp else _ACCEPT) * ufp
    done = (cube or b == 2.0) and 1e-60 < x < 1e60 and abs(e) <= limit
    return (-p if (cube and a < 0.0) else p), done


@njit(inline=True)
def protected_div(a, b):
    """``a / b`` by rule 2: a denominator with ``|b| < DIVISION_EPSILON`` divides by ``±eps``."""
    if abs(b) < DIVISION_EPSILON:
        b = math.copysign(DIVISION_EPSILON, b)
    return clamp(a / b)


@njit(parallel=True)
def tape_grid(codes, args, sites, depth, xs, ys, zs, out, store_limit, classes):
    """``out[i, j, k] = program(xs[i], ys[j], zs[k])``; ``out`` (nx, ny, nz), Fortran order.

    Values beyond ``±store_limit`` are stored as ``±store_limit`` (float32 max for float32
    storage, ``dsr.volume.storage_values``).  Slices ``k`` run in parallel, each with its own
    ``(depth, nx)`` stack and row buffer.

    ``sites`` (n,) int64: ``q >= 0`` at a ``/`` (its right operand) or ``^`` (its base) whose
    operand is denominator ``q`` (see :func:`run_points_sites`), -1 elsewhere; ``classes``
    (nz, ny, nx, nw) uint8 receives the denominators' classes per sample (``nw = 0``: none are
    recorded, and the grid costs what it costs without them).
    """
    nx = xs.shape[0]
    ny = ys.shape[0]
    nz = zs.shape[0]
    nw = classes.shape[3]
    for k in prange(nz):
        stack = np.empty((max(depth, 1), nx))
        yrow = np.empty(nx)
        zrow = np.full(nx, zs[k])
        row = np.empty(nx)
        for j in range(ny):
            yrow[:] = ys[j]
            # The row's classes are OR-ed straight into the result (all 0 on entry): a row buffer
            # to clear and copy per row cost as much as the recording itself.
            run_points_sites(codes, args, sites, xs, yrow, zrow, stack, row, classes[k, j])
            for i in range(nx):
                v = row[i]
                if v > store_limit:
                    v = store_limit
                elif v < -store_limit:
                    v = -store_limit
                out[i, j, k] = v


@njit(parallel=True)
def tape_points(codes, args, depth, x, y, z, out, block):
    """``out[p] = program(x[p], y[p], z[p])`` for 1-D arrays, in blocks of ``block`` points."""
    n = x.shape[0]
    nblocks = (n + block - 1) // block
    for b in prange(nblocks):
        start = b * block
        stop = min(start + block, n)
        m = stop - start
        stack = np.empty((max(depth, 1), m))
        _run_points(codes, args, x[start:stop], y[start:stop], z[start:stop], stack, out[start:stop])


@njit(inline=True)
def den_class(d):
    """The class of a denominator's value: :data:`CLASS_Z` (``|d| < eps``, the guard band),
    :data:`CLASS_P` (``d >= eps``), :data:`CLASS_N` (``d <= -eps``), :data:`CLASS_NAN` (the
    rule of ``ga.poles``).  Branch-free (a sum of comparisons, each False for NaN), so that the
    voxeliser's loop over a row stays vectorised: with branches it cost a third of the grid."""
    return (np.uint8(d >= DIVISION_EPSILON) * np.uint8(CLASS_P) + np.uint8(d <= -DIVISION_EPSILON) * np.uint8(CLASS_N)
            + np.uint8(d != d) * np.uint8(CLASS_NAN))


@njit()
def run_points_sites(codes, args, sites, x, y, z, stack, out, crow):
    """Evaluate the program at the points ``(x[i], y[i], z[i])`` → ``out``; one loop per opcode.

    Where ``sites[p] = q >= 0`` (only at ``/`` and ``^``; ``sites`` may be empty), the class of
    the denominator operand there – the right operand of ``/``, the base of ``^`` – is OR-ed into
    ``crow[i, q // 4]`` (a row of the voxeliser's classes) at bits ``2 (q % 4)``: the pole test
    gets every denominator's class at every sample from the one evaluation of f (its values are
    the denominator's own program's, bit for bit: the same operations on the same inputs).
    """
    n = x.shape[0]
    record = sites.shape[0] != 0
    top = -1
    for p in range(codes.shape[0]):
        code = codes[p]
        if code == OP_VAR:
            top += 1
            which = int(args[p])
            src = x if which == 0 else (y if which == 1 else z)
            for i in range(n):
                stack[top, i] = clamp(src[i])
        elif code == OP_CONST:
            top += 1
            v = args[p]
            for i in range(n):
                stack[top, i] = v
        elif code == OP_NEG:
            for i in range(n):
                stack[top, i] = -stack[top, i]
        else:
            top -= 1
            if code == OP_ADD:
                for i in range(n):
                    stack[top, i] = clamp(stack[top, i] + stack[top + 1, i])
            elif code == OP_SUB:
                for i in range(n):
                    stack[top, i] = clamp(stack[top, i] - stack[top + 1, i])
            elif code == OP_MUL:
                for i in range(n):
                    stack[top, i] = clamp(stack[top, i] * stack[top + 1, i])
            elif code == OP_DIV:
                if record and sites[p] >= 0:
                    w, shift = sites[p] // 4, np.uint8(2 * (sites[p] % 4))
                    for i in range(n):
                        crow[i, w] |= den_class(stack[top + 1, i]) << shift
                for i in range(n):
                    stack[top, i] = protected_div(stack[top, i], stack[top + 1, i])
            else:
                if record and sites[p] >= 0:
                    w, shift = sites[p] // 4, np.uint8(2 * (sites[p] % 4))
                    for i in range(n):
                        crow[i, w] |= den_class(stack[top, i]) << shift
                # The random trees' exponents are mostly 2.0 and 3.0: first their exact products
                # (exact_small_power, vectorised), then pow for the rest.  Two loops, so that the
                # compiler never sees pow's exponent known to be 2.0 (LLVM rewrites pow(x, 2.0) as
                # x * x, which is not glibc's pow bit for bit): an operand done is marked by a NaN
                # exponent, dead after this instruction (a NaN exponent's result is NaN at once).
                for i in range(n):
                    a = stack[top, i]
                    b = stack[top + 1, i]
                    r, done = exact_small_power(a, b)
                    stack[top, i] = r if done else (math.nan if b != b else a)
                    stack[top + 1, i] = math.nan if done else b
                for i in range(n):
                    b = stack[top + 1, i]
                    if b == b:
                        stack[top, i] = protected_pow(stack[top, i], b)
    for i in range(n):
        out[i] = stack[0, i]


@njit()
def _run_points(codes, args, x, y, z, stack, out):
    """Evaluate the program at the points ``(x[i], y[i], z[i])`` → ``out`` (no classes recorded).

    The one interpreter, :func:`run_points_sites`, with no sites (empty arrays of the types
    ``tape_grid`` passes: one compiled variant of it)."""
    run_points_sites(codes, args, np.empty(0, dtype=np.int64), x, y, z, stack, out, np.empty((0, 1), dtype=np.uint8))


#: The block interpreter for other kernel modules (``dsr/_refine_kernels.py``): a public name for
#: the one definition, so its semantics cannot drift between the voxeliser and the refinement.
run_points = _run_points
