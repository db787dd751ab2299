"""``method="refine"``: DSR's hits finished on the true field f (issue 15, part 4).

DSR finds the transverse cell and the first hit as ``method="linear"`` does (Jones, section 2);
then the field's *program* – a :class:`dsr.Tape`, ``dsr`` knows no trees – finishes the job for
every hit pixel, in a pass after the ray caster:

1. **Bracket on the true f.**  ``g(s) = f(o + s d) − τ`` is evaluated at DSR's hit ``t`` and at
   a probe: 1.5 Newton steps from ``t`` (to land past the root) with the *grid's* slope along the ray (a central
   difference of the trilinear field, voxel reads only – no derivative program per step),
   clipped to the window ``t ± w`` (``w`` = :data:`WINDOW` cells of depth).  A sign change
   between them is the bracket; else (the grid's slope was too steep, the probe fell short) a
   secant probe – the true g's own slope through ``t`` and the first probe, 1.5 times past its
   root – and after that the window's ends.
   Sides are ``g > 0`` and ``g <= 0``, as in the transverse test.  Where the true g shows no
   sign change around the hit (or is NaN) DSR's interpolated hit is **kept and counted**
   (``counters["refine_kept"]``).
2. **Safeguarded secant steps.**  Illinois regula falsi (a secant step that never leaves the
   bracket, with the Illinois halving against one-sided convergence) on g itself until the
   bracket is narrower than :data:`TOLERANCE` cells or the next secant step (through the latest
   point and the one before) is shorter than :data:`ACCEPT` cells – then that step is taken
   without evaluating its end: convergence is superlinear, so its end is about ``ACCEPT`` times
   the bracket's width from the root, ~1e-6 cells.  DSR's hit is within a few hundredths of a
   cell and the overshooting Newton probe brackets the root with it, so one or two steps do:
   3–4 evaluations of f per hit.
3. **Poles are not roots.**  A sign change of a protected division ``1/u`` across ``u = 0`` is a
   bracket too; it is told from a root by ``|g|`` at the converged point, which for a root is
   below ``|g|`` at both ends of the bracket and for a pole above: such hits are kept
   (``counters["refine_rejected"]``), and so are refined hits that would land in a
   ``cell_mask`` cell.
4. **Normal from the symbolic gradient.**  ``gradient`` – three programs of ∂f/∂x, ∂f/∂y, ∂f/∂z,
   built by ``ga.derivative.gradient`` (iterative symbolic differentiation with the protected
   semantics of ``ga.evaluate``) – evaluated at the refined point.  Symbolic programs rather than
   forward-mode dual numbers in the interpreter: the derivative rules of the protected operators
   (guarded division, sign-preserving power, clamp) then live in one place, ``ga.derivative``,
   already tested there and already used by the analytic renderer's normals – so refine's
   normals are the ground truth's formulas, and ``dsr``'s interpreter stays the one bit-exact
   twin of ``ga.evaluate``.  They cost one evaluation of three programs per *hit*, once, not per
   step.  Without ``gradient`` the normal is the grid's (trilinear voxel gradients, as
   ``linear``) at the refined point.
5. **Re-shading.**  The hit is shaded with the ray caster's own two-sided Blinn–Phong shading
   (``dsr._kernels.shade``), shadow rays through the grid included.

All of it – the hit pixels' rays, the search, the mask check, the gradient and the shading –
is one parallel kernel over chunks of image rows (``dsr._refine_kernels.refine_image``).

Refine's program
----------------
The field's :class:`dsr.Tape` is repacked once per render into a :class:`RefineTape`: the same
protected semantics with fused instructions (a binary operator whose right operand is a constant
or a variable: one pass over the block instead of two) and integer powers ``x ^ n``, ``1 <= n <=
32``, by binary powering instead of a libm ``pow`` (on the heart, whose three cubes cost more
than the rest of its program, refine's evaluations took 4× the time of the sphere's).  Every
instruction but those powers gives the bit-identical result of ``ga.evaluate``; a power differs
from ``ga.evaluate``'s by at most ``n`` ulps in the normal range (relative error ``γ(n−1)`` of
binary powering against ``pow``'s half ulp; tested), so a whole program differs by the
propagation of such relative errors – far below the depth tolerance of a root, and the reason
the voxeliser (which must reproduce ``ga.evaluate`` bit for bit) keeps the plain tape.

Supersampling: with ``scene.samples > 1`` the colour is the supersampled image of ``linear``
(its colour samples hit the grid's surface; refining each would multiply the cost by the sample
count for sub-pixel changes); ``depth``, ``normals`` and ``hit_mask`` – the pixel-centre ray –
are refined.  With one sample everything is refined.
"""

from __future__ import annotations

import numpy as np

from ._layout import M_EXPONENT
from .tape import OPCODES, Tape

__all__ = ["RefineTape", "evaluate_refine_tape", "refine_hits", "refine_pass", "check_program", "WINDOW",
           "TOLERANCE", "ACCEPT", "MAX_STEPS", "STATUS", "MAX_INTEGER_POWER"]

#: Half-width of the search window around DSR's hit, in cells (largest spacing) of depth.
WINDOW = 1.0
#: Width of the final bracket, in cells (smallest spacing) of depth: far below float32 depth.
TOLERANCE = 1e-6
#: The next secant step, in cells of depth, below which it is taken without evaluating its end.
ACCEPT = 1e-3
#: Illinois steps at most per ray (a healthy ray needs 3–6).
MAX_STEPS = 40
#: Half-span, in cells, of the grid's central difference that gives the Newton probe its slope.
_SLOPE_SPAN = 0.5
#: Rays evaluated together by the compiled interpreter (measured on the torus 60³ → 500²: 64 rays
#: 9-10 ms, 256 8 ms, 1024 5-7 ms, 4096 5-7 ms of CPU for its 49k hits).
_BLOCK = 1024
#: Meaning of the ``status`` codes :func:`refine_hits` returns.
STATUS = ("refined", "kept", "rejected")
#: Largest integer exponent :class:`RefineTape` evaluates by multiplication (binary powering:
#: at most 2·log2(n) multiplications; larger exponents keep the protected ``pow``).
MAX_INTEGER_POWER = 32
# Opcodes of RefineTape beyond dsr.tape.OPCODES (the kernel module's, repeated here so that
# packing a program does not import numba).
_OP_VAR, _OP_CONST, _OP_POW = OPCODES["x"], OPCODES["const"], OPCODES["^"]
_BINARY = (OPCODES["+"], OPCODES["-"], OPCODES["*"], OPCODES["/"])
_OP_IPOW, _OP_POWC, _OFFSET_CONST, _OFFSET_VAR = 8, 9, 10, 20


class RefineTape:
    """refine's own packing of a :class:`dsr.Tape`: fused leaf operands, integer powers by
    multiplication (module notes).

    Parameters
    ----------
    tape : Tape

    Attributes
    ----------
    codes : ndarray of int64, shape (m,)
        Opcodes: those of :data:`dsr.tape.OPCODES`; 8 ``top ^ n`` (integer ``n``, by binary
        powering); 9 ``top ^ c`` (another constant, protected ``pow``); 13–16 ``top + − × ÷ c``
        (constant ``c``); 23–26 ``top + − × ÷ v`` (variable ``v``).
    args : ndarray of float64, shape (m,)
        The variable index, the constant or the exponent.
    depth : int
        Largest number of operands on the stack (at most the tape's).
    """

    __slots__ = ("codes", "args", "depth")

    def __init__(self, tape: Tape):
        if not isinstance(tape, Tape):
            raise TypeError(f"expected a dsr.Tape, not {type(tape).__name__}")
        codes: list[int] = []
        args: list[float] = []
        for code, arg in zip(tape.codes.tolist(), tape.args.tolist()):
            # In postfix a leaf just before a binary operator is that operator's whole right operand.
            leaf = codes[-1] if codes and codes[-1] in (_OP_VAR, _OP_CONST) else None
            if leaf is not None and code in _BINARY:
                codes[-1] = code + (_OFFSET_CONST if leaf == _OP_CONST else _OFFSET_VAR)
            elif leaf == _OP_CONST and code == _OP_POW:
                exponent = args[-1]
                integer = 1 <= exponent <= MAX_INTEGER_POWER and exponent == int(exponent)  # NaN: False
                codes[-1] = _OP_IPOW if integer else _OP_POWC
            else:
                codes.append(code)
                args.append(arg)
        self.codes = np.asarray(codes, dtype=np.int64)
        self.args = np.asarray(args, dtype=np.float64)
        depth = top = 0
        for code in codes:
            top += 1 if code in (_OP_VAR, _OP_CONST) else (-1 if code in _BINARY or code == _OP_POW else 0)
            depth = max(depth, top)
        self.depth = depth

    def __len__(self) -> int:
        return int(self.codes.shape[0])

    def __repr__(self) -> str:
        return f"RefineTape({len(self)} instructions, depth {self.depth})"


def evaluate_refine_tape(program, x, y, z) -> np.ndarray:
    """Evaluate refine's program (a :class:`RefineTape`, or a :class:`dsr.Tape` to pack) at the
    points ``(x, y, z)`` (broadcast), in compiled code.

    Returns
    -------
    ndarray of float64, shape ``broadcast(x, y, z).shape``
        f; bit-identical to :func:`dsr.evaluate_tape` except in integer powers (module notes).
    """
    program = program if isinstance(program, RefineTape) else RefineTape(program)
    arrays = [np.asarray(a) for a in (x, y, z)]
    for name, arr in zip("xyz", arrays):
        if arr.dtype.kind not in "biuf":
            raise TypeError(f"{name} must be real numbers, got dtype {arr.dtype}")
    shape = np.broadcast_shapes(*(a.shape for a in arrays))
    flat = [np.array(np.broadcast_to(a, shape), dtype=np.float64, order="C").ravel() for a in arrays]
    out = np.empty(flat[0].shape[0])
    with np.errstate(all="ignore"):  # only reachable without JIT
        _kernels().program_points(program.codes, program.args, program.depth, *flat, out, _BLOCK)
    return out.reshape(shape)


def _kernels():
    from . import _refine_kernels  # numba on first use only

    return _refine_kernels


def check_program(program, gradient):
    """Validate ``render(method="refine")``'s ``program`` and ``gradient``.

    Returns
    -------
    (Tape, tuple of three Tapes or None)

    Raises
    ------
    ValueError
        ``program`` missing (refine needs the field's program), ``gradient`` not three programs.
    TypeError
        Not :class:`dsr.Tape` objects.
    """
    if program is None:
        raise ValueError('method="refine" needs the field\'s program: pass program=dsr.Tape(...) '
                         "(e.g. dsr.Tape(ga.compile_expr(expr).instructions))")
    if not isinstance(program, Tape):
        raise TypeError(f"program must be a dsr.Tape, got {type(program).__name__}")
    if gradient is None:
        return program, None
    gradient = tuple(gradient)
    if len(gradient) != 3:
        raise ValueError(f"gradient must be three programs (d/dx, d/dy, d/dz), got {len(gradient)}")
    for g in gradient:
        if not isinstance(g, Tape):
            raise TypeError(f"gradient must hold dsr.Tape objects, got {type(g).__name__}")
    return program, gradient


def refine_hits(tape: Tape, origins, directions, t, iso: float = 0.0, *, window: float, tolerance: float,
                accept: float | None = None, max_steps: int = MAX_STEPS, slope=None, block: int = _BLOCK):
    """Refine ray hits ``t`` to the crossing of ``f = iso`` of the program, in compiled code.

    Parameters
    ----------
    tape : Tape or RefineTape
        f (a Tape is packed into a :class:`RefineTape`).
    origins, directions : array_like, shape (n, 3)
        Rays ``origin + s · direction`` (world units).
    t : array_like, shape (n,)
        Approximate hits (units of ``|direction|``), e.g. DSR's.
    iso : float
        τ.
    window : float > 0
        The bracket is sought in ``[t − window, t + window]`` (units of ``t``).
    tolerance : float > 0
        Final bracket width (units of ``t``).
    accept : float >= 0, optional
        When the next secant step is shorter than this (units of ``t``) it is taken without
        evaluating its end; default ``tolerance``.
    max_steps : int >= 0
        Secant (Illinois) steps at most.
    slope : array_like, shape (n,), optional
        An estimate of ``d(f − iso)/dt`` at ``t`` (e.g. the grid's, :func:`refine_pass`): the
        first probe is then the Newton step it gives, clipped to the window; NaN or none: the
        probes are the window's ends.  Only where the probes go depends on it – every bracket is
        checked on the true f.
    block : int >= 1
        Rays evaluated together (only the speed depends on it).

    Returns
    -------
    t : ndarray of float64, shape (n,)
        Refined hits; the input ``t`` where not refined.
    status : ndarray of int64, shape (n,)
        0 refined, 1 kept (no sign change of the true f in the window, or NaN), 2 rejected (a pole).
    evaluations : ndarray of int64, shape (n,)
        Point evaluations of the program per ray.
    """
    program = tape if isinstance(tape, RefineTape) else RefineTape(tape)
    window, tolerance, iso = float(window), float(tolerance), float(iso)
    accept = tolerance if accept is None else float(accept)
    if not accept >= 0:
        raise ValueError(f"accept must be >= 0, got {accept}")
    if not (window > 0 and tolerance > 0 and np.isfinite(window) and np.isfinite(tolerance)):
        raise ValueError(f"window and tolerance must be positive, got {window} and {tolerance}")
    if not np.isfinite(iso):
        raise ValueError(f"iso must be finite, got {iso}")
    max_steps, block = int(max_steps), int(block)
    if max_steps < 0 or block < 1:
        raise ValueError(f"max_steps must be >= 0 and block >= 1, got {max_steps} and {block}")
    # Writable C-ordered float64: one kernel signature whatever the caller passes.
    o, d, t = (np.require(np.asarray(a, dtype=np.float64).reshape(shape), requirements=("C", "W"))
               for a, shape in ((origins, (-1, 3)), (directions, (-1, 3)), (t, (-1,))))
    n = t.shape[0]
    if o.shape[0] != n or d.shape[0] != n:
        raise ValueError(f"origins, directions and t differ in length: {o.shape[0]}, {d.shape[0]}, {n}")
    slope = np.full(n, np.nan) if slope is None else np.array(np.broadcast_to(np.asarray(slope, np.float64), (n,)))
    t_out = np.empty(n)
    status = np.empty(n, dtype=np.int64)
    evals = np.empty(n, dtype=np.int64)
    if n:
        with np.errstate(all="ignore"):  # only reachable without JIT
            _kernels().refine_rays(program.codes, program.args, program.depth, o, d, t, slope, window, iso, tolerance, accept,
                                   max_steps, block, t_out, status, evals)
    return t_out, status, evals


def refine_pass(volume, field, grid, params, shading, scene, iso, program, gradient, mask, first, height,
                outputs, colour: bool):
    """The pass ``dsr.render(method="refine")`` runs after the ray caster, in place.

    Parameters
    ----------
    volume : Volume
    field : (values, flat, occupancy) as the ray caster's.
    grid, params : the ray caster's ``grid_tuple`` and parameter array (camera included).
    shading : (lights, material)
    scene, iso
    program, gradient : from :func:`check_program`.
    mask : uint8 ndarray of the cells, or None
    first, height : int
        Image row of the outputs' row 0; rows of the whole image.
    outputs : (rgba, depth, normals, hit)
        ``depth`` and ``hit`` as the ray caster wrote them; ``normals`` (band, W, 3) or None;
        ``rgba`` (band, W, 4) or None – written whole when ``colour``.
    colour : bool
        Shade the image here (one sample per pixel); else ``rgba`` is left as it is.

    Returns
    -------
    dict
        Counters: ``refined``, ``refine_kept``, ``refine_rejected``, ``refine_evaluations``,
        and the shading's ``normals_evaluated``, ``shadow_rays``, ``specular_terms``,
        ``cells_visited``, ``transverse_cells``, ``blocks_skipped``.
    """
    rgba, depth, normals, hit = outputs
    lights, material = shading
    kernels = _kernels()
    f = RefineTape(program)
    partials = None if gradient is None else tuple(RefineTape(g) for g in gradient)
    # Chunks of whole rows of about _BLOCK hits each: the unit of parallel work and of evaluation.
    per_row = np.count_nonzero(hit, axis=1)
    ends = np.cumsum(per_row)
    cuts = np.searchsorted(ends, np.arange(_BLOCK, int(ends[-1]) if ends.size else 0, _BLOCK), side="left") + 1
    chunks = np.unique(np.concatenate([[0], cuts, [hit.shape[0]]])).astype(np.int64)
    shin = float(material[M_EXPONENT])
    shin_int = int(shin) if (shin == np.floor(shin) and shin <= 1024.0) else -1
    background = (np.clip(np.asarray(scene.background, dtype=np.float64), 0.0, 1.0) * 255.0 + 0.5).astype(np.uint8)
    empty_codes, empty_args = np.empty(0, np.int64), np.empty(0)
    grads = (empty_codes, empty_args) * 3 if partials is None else sum(((g.codes, g.args) for g in partials), ())
    stack_depth = max([f.depth] + ([] if partials is None else [g.depth for g in partials]))
    has_mask = mask is not None
    cells = np.ascontiguousarray(mask, dtype=np.uint8) if has_mask else np.zeros((1, 1, 1), np.uint8)
    search = (float(_SLOPE_SPAN * volume.min_spacing), float(WINDOW * max(volume.spacing)), float(iso),
              float(TOLERANCE * volume.min_spacing), float(ACCEPT * volume.min_spacing), int(MAX_STEPS),
              int(stack_depth), has_mask)
    want_normals = normals is not None
    counts = np.zeros((chunks.shape[0] - 1, 10), dtype=np.int64)
    with np.errstate(all="ignore"):  # only reachable without JIT
        kernels.refine_image(field, grid, params, (lights, material, shin_int, background), (f.codes, f.args),
                             grads + (partials is None,), search, chunks, cells,
                             (hit, depth, int(first), int(height),
                              normals if want_normals else np.empty((1, 1, 3), np.float32),
                              rgba if colour else np.empty((1, 1, 4), np.uint8), want_normals, bool(colour)),
                             counts)
    totals = (int(v) for v in counts.sum(axis=0))
    return dict(zip(("refined", "refine_kept", "refine_rejected", "refine_evaluations", "normals_evaluated",
                     "shadow_rays", "specular_terms", "cells_visited", "transverse_cells", "blocks_skipped"), totals))
