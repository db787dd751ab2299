"""Voxel-free rendering of a postfix program: interval bounds and the first root along rays.

The compiled engines of ``workbench.studies.analytic`` (whose module docstring states the
algorithm and the **guarantee**): :func:`first_roots` searches every ray's segment ``[t0, t1]``
front to back with a segment tree bounded by interval arithmetic, brackets the first sign change
of f − τ at the leaves (length ``δ = (t1 − t0) / branching**levels``), rejects poles and jumps (a
bracket whose ``|f − τ|`` does not shrink under ``jump_steps`` bisections), and refines the
crossing by Illinois regula falsi – in numba.

Two algorithms (``first_roots(algorithm=...)``):

``"rays"``
    One ray per loop iteration, rays in parallel; a tile of neighbouring rays whose whole hull is
    bounded away from τ is skipped at once.  Computes every ``t`` and every point with the NumPy
    twin's formulas, so the two report the same hits bit for bit – the reference.
``"tiles"`` (default)
    Keeter's tile subdivision (*Massively Parallel Rendering of Complex Closed-Form Implicit
    Surfaces*, SIGGRAPH 2020) on the same leaf grid.  A run of ``tile`` rays (8×8 pixels in
    :func:`tile_order`), then its quarters and theirs (4×4, 2×2: Z order), × depth slabs halved
    front to back: a slab is dropped when f's interval on the box holding all the group's rays'
    segments over it excludes τ, kept whole once it is about as short as the box is wide, and
    flagged **monotone** when the interval of f's derivative along every direction of the group
    (:func:`slope_tape`, forward-mode interval differentiation, defined only where f is smooth)
    excludes 0.  A monotone range needs two point values per ray and the refinement; the rest is
    searched ray by ray, on the leaves that meet it, with the same slope shortcut on each node.
    Brackets are refined by Dekker's safeguarded secant (Brent's bisection guard; a step shorter
    than half the tolerance is lengthened to it, so that the bracket closes from both sides).
    Hits agree with ``"rays"`` within ``2 · tolerance · (t1 − t0)`` or are earlier crossings the
    slope test proves inside a sub-δ pair (module notes of ``workbench.studies.analytic``).
    Evaluated in batches, instruction-major (``dsr/_batch_kernels.py``, as Keeter's MPR and
    fidget do): each level of the tile pass runs for all the tile's groups at once, its slabs
    subdivided breadth-first and bounded 128 at a time (interval and slope batches), and the
    tile's brackets are refined in lockstep, each round's points one batch – the same ranges,
    points and hits as one box and one point at a time (``first_roots(batched=False)``).
    Every interval bound of the tiled search is taken on :func:`interval_program`: the tape with
    each ``(l + u⁴) − c·u²`` as one instruction bounded by the exact range of the parabola
    ``s² − c·s`` over ``u²``'s range – still an enclosure of what the tape computes, rounding
    included (``dsr._interval_kernels.quartic_bounds``), and on Goursat's surface 4× fewer boxes
    (``first_roots(tight=False)``: the plain rules, for A/B measurement).

:func:`render_analytic` turns the hits into :func:`dsr.render`'s outputs (depth, normals from the
exact gradient's programs, headlight shading): ``--method analytic``.  The rays (generated straight
in tile order) and the pass after the search (the gradient's programs by refine's interpreter,
normalisation, shading) are compiled too (``dsr/_analytic_pixels.py``; :func:`hit_normals` and
:func:`shade_headlight` are its NumPy twin).

:func:`interval_tape` is the interval interpreter on its own: bounds of a :class:`dsr.Tape` over
boxes that contain every value :func:`dsr.evaluate_tape` computes in the box.

``dsr`` knows no trees: the program is a :class:`dsr.Tape`, and identical operands (``u − u`` is
exactly 0, ``u / u`` exactly 1, ``u * u`` a square) are recognised on the program itself (:func:`same_operands`).
"""

from __future__ import annotations

import functools
import time

import numpy as np

from .domain import Domain
from .refine import RefineTape
from .rendering import RenderResult

from .tape import OPCODES, Tape, evaluate_tape

__all__ = ["ANALYTIC_COLOUR", "OP_QUARTIC", "camera_roots", "clip_rays", "first_roots", "hit_normals",
           "interval_program", "interval_tape",
           "clip_rays_compiled", "render_analytic", "same_operands", "shade_headlight", "slope_tape", "tile_order"]

_BINARY = {OPCODES[k] for k in ("+", "-", "*", "/", "^")}
_SAME_OPS = (OPCODES["-"], OPCODES["/"], OPCODES["*"])


def _kernels():
    from . import _analytic_kernels, _interval_kernels  # numba on first use only

    return _interval_kernels, _analytic_kernels


def _batch_kernels():
    from . import _batch_kernels  # numba on first use only

    return _batch_kernels


def same_operands(tape: Tape) -> np.ndarray:
    """Which ``-``, ``/`` and ``*`` instructions have two bitwise-identical operand sub-programs.

    Parameters
    ----------
    tape : Tape

    Returns
    -------
    ndarray of bool, shape (len(tape),)
        True at instruction ``p`` when its operands are the same sub-program (same opcodes, same
        argument bits), so that they evaluate to the same float at every point.
    """
    if not isinstance(tape, Tape):
        raise TypeError(f"expected a dsr.Tape, not {type(tape).__name__}")
    return _same_flags(tape.codes, tape.args)


def _same_flags(codes, args) -> np.ndarray:
    bits = args.view(np.int64)
    n = codes.shape[0]
    starts = np.empty(n, dtype=np.int64)
    same = np.zeros(n, dtype=bool)
    # One pass, no recursion: a sub-program ending at p starts where its first operand starts.
    for p in range(n):
        code = int(codes[p])
        if code in _BINARY:
            b = p - 1
            a = starts[b] - 1
            starts[p] = starts[a]
            if code in _SAME_OPS and a - starts[a] == b - starts[b]:
                sa, sb = starts[a], starts[b]
                same[p] = bool(np.array_equal(codes[sa : a + 1], codes[sb : b + 1])
                               and np.array_equal(bits[sa : a + 1], bits[sb : b + 1]))
        elif code == OPCODES["neg"]:
            starts[p] = starts[p - 1]
        else:
            starts[p] = p
    return same


#: The opcode of ``u c QUARTIC`` in interval programs (:func:`interval_program`); the kernels'.
OP_QUARTIC = 8
_POW, _MUL, _SUB, _CONST = OPCODES["^"], OPCODES["*"], OPCODES["-"], OPCODES["const"]


def interval_program(tape: Tape, same=None):
    """f's program for interval bounds: the tape with each ``(l + u ^ 4) − (u · u) · c`` and each
    bare ``u ^ 4 − (u · u) · c`` (also ``c · (u · u)``; the three ``u`` the same sub-program, ``c``
    a finite constant) as the one instruction ``l u c QUARTIC`` (``l`` a constant 0 when bare).

    The point interpreter still runs the tape; only the bounds change: QUARTIC is bounded by the
    exact range of ``s² − c·s`` over the square's range (``dsr._interval_kernels.quartic_bounds``:
    an enclosure of what the tape computes, rounding included), where the plain rules bound ``u⁴``
    and ``c·u²`` independently (on Goursat's ``x⁴ − 5x²`` near ``x² = 5/2``: tens of times wider).

    Parameters
    ----------
    tape : Tape
    same : array_like of bool, shape (len(tape),), optional
        The tape's identical-operand flags (default :func:`same_operands`).

    Returns
    -------
    codes : ndarray of int64, shape (m,)
        ``dsr.tape.OPCODES`` and :data:`OP_QUARTIC`.
    args : ndarray of float64, shape (m,)
    same : ndarray of bool, shape (m,)
        The flags of the instructions kept (a rewrite maps distinct sub-programs to distinct
        ones), False at the new ones.
    depth : int
        The program's largest stack (a bare pattern needs one slot more than the tape).
    """
    if not isinstance(tape, Tape):
        raise TypeError(f"expected a dsr.Tape, not {type(tape).__name__}")
    if same is None:
        # Cached on the program's bytes: 0.7 ms of Python a call, paid by every render otherwise.
        return _interval_program_cached(tape.codes.tobytes(), tape.args.tobytes(), int(tape.depth))
    return _interval_program(tape.codes, tape.args, _same(tape, same), int(tape.depth))


@functools.lru_cache(maxsize=64)
def _interval_program_cached(codes: bytes, args: bytes, depth: int):
    # Writeable copies (a read-only array is another type to numba: another compile of the
    # search); nothing writes them.
    codes_a = np.frombuffer(codes, dtype=np.int64).copy()
    args_a = np.frombuffer(args, dtype=np.float64).copy()
    return _interval_program(codes_a, args_a, _same_flags(codes_a, args_a), depth)


def _interval_program(codes, args, same, depth):
    bits = args.view(np.int64)
    n = codes.shape[0]
    starts = np.empty(n, dtype=np.int64)
    for p in range(n):  # where the sub-program ending at p starts (as same_operands)
        code = int(codes[p])
        if code in _BINARY:
            starts[p] = starts[starts[p - 1] - 1]
        elif code == OPCODES["neg"]:
            starts[p] = starts[p - 1]
        else:
            starts[p] = p

    def equal(a, b):  # the sub-programs ending at a and at b, bit for bit
        sa, sb = starts[a], starts[b]
        return (a - sa == b - sb and np.array_equal(codes[sa:a + 1], codes[sb:b + 1])
                and np.array_equal(bits[sa:a + 1], bits[sb:b + 1]))

    def fourth_power(q):  # u 4 ^ ending at q: the end of u, else -1
        return q - 2 if q >= 2 and codes[q] == _POW and codes[q - 1] == _CONST and args[q - 1] == 4.0 else -1

    drop = np.zeros(n, dtype=bool)
    zero_before = set()  # a constant 0 (the bare pattern's l) goes before these instructions
    quartic = {}
    for p in range(n):
        if codes[p] != _SUB:
            continue
        b = p - 1
        a = starts[b] - 1
        # The right operand: (u u *) c *  or  c (u u *) *, the square flagged same.
        if codes[b] != _MUL:
            continue
        if codes[b - 1] == _CONST:
            c, sq = float(args[b - 1]), b - 2
        elif starts[b - 1] - 1 == starts[b] and codes[starts[b]] == _CONST:
            c, sq = float(args[starts[b]]), b - 1
        else:
            continue
        if not (codes[sq] == _MUL and same[sq] and np.isfinite(c) and abs(c) < 1e140):
            continue
        v = sq - 1  # the end of the square's u
        # The left operand: u 4 ^  or  l (u 4 ^) +.
        u_end = fourth_power(a)
        bare = u_end >= 0
        if not bare and codes[a] == OPCODES["+"]:
            u_end = fourth_power(a - 1)
        if u_end < 0 or not equal(u_end, v):
            continue
        if bare:
            zero_before.add(int(starts[u_end]))
            drop[a - 1 : a + 1] = True
        else:
            drop[a - 2 : a + 1] = True
        drop[starts[b] : b + 1] = True
        quartic[p] = c
    if not quartic:
        return codes, args, same, depth
    out_codes, out_args, out_same = [], [], []
    top_depth = top = 0
    for p in range(n):
        if p in zero_before and not drop[p]:
            out_codes.append(_CONST)
            out_args.append(0.0)
            out_same.append(False)
        if drop[p]:
            continue
        if p in quartic:
            out_codes += [_CONST, OP_QUARTIC]
            out_args += [quartic[p], 0.0]
            out_same += [False, False]
        else:
            out_codes.append(int(codes[p]))
            out_args.append(float(args[p]))
            out_same.append(bool(same[p]))
    for code in out_codes:
        top += 1 if code in (OPCODES["x"], _CONST) else (-2 if code == OP_QUARTIC else (-1 if code in _BINARY else 0))
        top_depth = max(top_depth, top)
    return (np.asarray(out_codes, dtype=np.int64), np.asarray(out_args, dtype=np.float64),
            np.asarray(out_same, dtype=np.bool_), max(top_depth, depth))


def _same(tape: Tape, same) -> np.ndarray:
    if same is None:
        return same_operands(tape)
    same = np.ascontiguousarray(same, dtype=np.bool_)
    if same.shape != (len(tape),):
        raise ValueError(f"same must have shape ({len(tape)},), got {same.shape}")
    return same


def interval_tape(tape: Tape, boxes, *, same=None, batch: int = 0, tight: bool = False):
    """Bounds of the program over axis-aligned boxes, in compiled code.

    Parameters
    ----------
    tape : Tape
    boxes : array_like, shape (n, 6)
        ``xlo, xhi, ylo, yhi, zlo, zhi`` per box (world units, ``lo <= hi``).
    same : array_like of bool, shape (len(tape),), optional
        Identical-operand flags; default :func:`same_operands`.  Passing all False gives the
        plain (wider) bounds; a True where the operands differ breaks containment.
    batch : int, default: 0
        0: one box at a time.  ``> 0``: the batched interpreter the tiled search uses (each
        instruction over ``batch`` boxes at once, branch-free and SIMD; ``dsr._batch_kernels``):
        the same bounds but for integer powers (binary powering, within the same pad); it keeps
        no NaN flag, so ``may_nan``, ``may_pos_zero`` and ``may_neg_zero`` are all True.
    tight : bool, default: False
        Bounds on :func:`interval_program` (the tiled search's: ``u⁴ − c·u²`` by its exact
        range) instead of the tape's plain rules.

    Returns
    -------
    lo, hi : ndarray, shape (n,), float64
        Every non-NaN value of f at a point of the box lies in ``[lo, hi]``; ``lo > hi`` where f
        is NaN on the whole box.
    may_nan, may_pos_zero, may_neg_zero : ndarray, shape (n,), bool
        False where f is certainly not NaN (``+0.0``, ``-0.0``) on the box.
    """
    if not isinstance(tape, Tape):
        raise TypeError(f"expected a dsr.Tape, not {type(tape).__name__}")
    boxes = np.array(boxes, dtype=np.float64, order="C")
    if boxes.ndim != 2 or boxes.shape[1] != 6:
        raise ValueError(f"boxes must have shape (n, 6), got {boxes.shape}")
    n = boxes.shape[0]
    lo, hi = np.empty(n), np.empty(n)
    nan, pz, nz = (np.empty(n, dtype=np.bool_) for _ in range(3))
    batch = int(batch)
    if batch < 0:
        raise ValueError(f"batch must be >= 0, got {batch}")
    codes, args, same, depth = (interval_program(tape, same) if tight
                                else (tape.codes, tape.args, _same(tape, same), tape.depth))
    if batch:
        bk = _batch_kernels()
        nan[:], pz[:], nz[:] = True, True, True
        with np.errstate(all="ignore"):  # only reachable without JIT
            bk.interval_boxes_batched(codes, args, same, bk.program_flags(codes, args), depth, boxes, batch, lo, hi)
        return lo, hi, nan, pz, nz
    interval, _ = _kernels()
    with np.errstate(all="ignore"):  # only reachable without JIT
        interval.interval_boxes(codes, args, same, depth, boxes, lo, hi, nan, pz, nz)
    return lo, hi, nan, pz, nz


def slope_tape(tape: Tape, boxes, directions, *, batch: int = 0):
    """Bounds of the derivative of the program along ``directions`` over ``boxes``, where smooth.

    Parameters
    ----------
    tape : Tape
    boxes : array_like, shape (n, 6)
        ``xlo, xhi, ylo, yhi, zlo, zhi`` per box (world units).
    directions : array_like, shape (n, 3)
        One direction per box (world units; ``t`` of ``p + t · direction``).
    batch : int, default: 0
        0: one box at a time; ``> 0``: instruction-major over ``batch`` boxes at once (the tiled
        search's; integer powers by binary powering, inside the same relative pad).

    Returns
    -------
    ok : ndarray of bool, shape (n,)
        True where every operation is smooth on the whole box (no division guard, no clamp, no
        power at its base's zero); elsewhere the bounds mean nothing.
    lo, hi : ndarray, shape (n,)
        Where ``ok``: ``d/dt f(p + t · direction)`` lies in ``[lo, hi]`` for every ``p`` of the
        box, so ``lo > 0`` or ``hi < 0`` proves f strictly monotone along the direction there.
    """
    if not isinstance(tape, Tape):
        raise TypeError(f"expected a dsr.Tape, not {type(tape).__name__}")
    boxes = np.array(boxes, dtype=np.float64, order="C")
    dirs = np.array(directions, dtype=np.float64, order="C")
    if boxes.ndim != 2 or boxes.shape[1] != 6:
        raise ValueError(f"boxes must have shape (n, 6), got {boxes.shape}")
    if dirs.shape != (boxes.shape[0], 3):
        raise ValueError(f"directions must have shape ({boxes.shape[0]}, 3), got {dirs.shape}")
    n = boxes.shape[0]
    ok, lo, hi = np.empty(n, dtype=np.bool_), np.empty(n), np.empty(n)
    batch = int(batch)
    if batch < 0:
        raise ValueError(f"batch must be >= 0, got {batch}")
    with np.errstate(all="ignore"):  # only reachable without JIT
        if batch:
            _batch_kernels().slope_boxes_batched(tape.codes, tape.args, tape.depth, boxes, dirs, batch, ok, lo, hi)
        else:
            _kernels()[0].slope_boxes(tape.codes, tape.args, tape.depth, boxes, dirs, ok, lo, hi)
    return ok, lo, hi


def tile_order(height: int, width: int, tile: int = 8) -> np.ndarray:
    """A permutation of the ``height × width`` pixels (row-major) that lists them tile by tile.

    Consecutive runs of ``tile**2`` pixels of the result are ``tile × tile`` squares of the image
    (smaller at the right and bottom edges), which :func:`first_roots` culls as a whole.  Inside
    a tile the pixels follow the Z (Morton) order, so that in a whole tile every aligned run of
    ``tile**2 / 4`` and ``tile**2 / 16`` pixels is a square too (the tiled search's sub-tiles).

    Returns
    -------
    ndarray of int64, shape (height * width,)
        Read-only (cached per size).
    """
    return _tile_order(int(height), int(width), int(tile))


@functools.lru_cache(maxsize=8)
def _tile_order(height: int, width: int, tile: int) -> np.ndarray:
    rows, cols = np.divmod(np.arange(height * width, dtype=np.int64), width)
    r, c = rows % tile, cols % tile
    z = np.zeros_like(r)
    nbits = max(1, int(tile - 1).bit_length())
    for bit in range(nbits):
        z |= ((c >> bit) & 1) << (2 * bit) | ((r >> bit) & 1) << (2 * bit + 1)
    key = ((rows // tile) * ((width + tile - 1) // tile) + cols // tile) * (1 << (2 * nbits)) + z
    order = np.argsort(key, kind="stable")
    order.flags.writeable = False  # cached: shared by every render of this size
    return order


def first_roots(
    tape: Tape,
    origins,
    directions,
    iso: float = 0.0,
    *,
    t0,
    t1,
    branching: int = 8,
    levels: int = 8,
    tolerance: float = 1e-10,
    max_steps: int = 4000,
    jump_steps: int = 30,
    tile: int = 64,
    same=None,
    algorithm: str = "tiles",
    batched: bool = True,
    tight: bool = True,
    slab_floor: float | None = None,
    slab_budget: int | None = None,
):
    """The first crossing of ``f = iso`` on each ray segment ``[t0, t1]``, in compiled code.

    Parameters
    ----------
    tape : Tape
        f.
    origins, directions : array_like, shape (n, 3)
        Rays ``origin + t · direction`` (world units; t in units of ``|direction|``).
    iso : float
        τ; a point is above the surface where ``f > τ``.
    t0, t1 : array_like, shape (n,)
        Search range per ray; rays with ``t1 <= t0`` are misses.
    branching, levels, tolerance, max_steps, jump_steps
        As ``workbench.studies.analytic.first_roots`` (children per segment 2..16, depth of the
        segment tree, final bracket width relative to ``t1 − t0``, search steps per ray before it
        is given up, bisections of the pole/jump test).
    tile : int, default: 64
        Consecutive rays culled together when the interval of f on the hull of their segments
        excludes τ (order rays with :func:`tile_order` so that a run is a square of pixels).
    same : array_like of bool, optional
        Identical-operand flags (:func:`same_operands`).
    algorithm : {"tiles", "rays"}, default: "tiles"
        ``tiles``: the tile pass first (each run of ``tile`` rays is a tile whose depth range is
        halved front to back, slabs culled by f's interval on the box holding all its rays'
        segments), then every ray searches only the leaves of its segment tree that meet the
        tile's kept slabs, with the slope test (a node on which f is proved strictly monotone
        along the ray goes straight to refinement).  ``rays``: the search of every leaf of
        every ray's tree, the tile only culled as a whole – the reference the tiled search is
        tested against.  See the module notes for what the two share and where they may differ.
    batched : bool, default: True
        ``tiles`` only: run each level of the tile pass for all the tile's groups at once, the
        slabs' interval bounds evaluated in batches (instruction-major, SIMD); False runs it
        group by group, one box at a time (the same ranges; kept for A/B measurement).
    tight : bool, default: True
        ``tiles`` only: every interval bound on :func:`interval_program` (tighter bounds of
        ``u⁴ − c·u²``); False: on the tape itself, the plain rules (kept for A/B measurement).
    slab_floor, slab_budget : float, int, optional
        Default ``2**-12`` and 4096 (``dsr._analytic_kernels.SLAB_FLOOR``, ``SLAB_BUDGET``).
        ``tiles`` only: the tile pass's bounds on its own work, whatever the tree.  A group's slab
        is not split below ``slab_floor`` times the group's depth range (its rays' ``t`` hull ×
        ``max|d|``), however little its rays spread; a group that needs more than
        ``slab_budget`` boxes (intervals and slopes) on one level hands its parent's ranges,
        clipped, to the next level (or its rays) – sound (those hold every crossing), only more
        per-ray work.  So the tile pass evaluates at most ``21 · slab_budget`` boxes a tile of 64
        rays – its 1 + 4 + 16 groups of 8×8, 4×4 and 2×2 rays; a ``tile`` of other size has its
        own count of groups – (``42 ·`` when the batched pass hands an over-budget group to the group-by-group one,
        which decides it: the same ranges).  ``slab_budget = 0`` skips the tile pass (every ray
        searches its whole segment, slope test on).

    Returns
    -------
    t : ndarray, shape (n,)
        Hit parameter, NaN where none.
    counters : dict
        ``iterations`` (largest number of search steps of a ray), ``intervals_evaluated``,
        ``points_evaluated``, ``unresolved`` (rays out of budget), ``poles_rejected``,
        ``monotone_brackets`` (nodes the slope test settled; 0 for ``rays``).
    """
    if not isinstance(tape, Tape):
        raise TypeError(f"expected a dsr.Tape, not {type(tape).__name__}")
    branching, levels, max_steps, jump_steps, tile = (int(v) for v in (branching, levels, max_steps, jump_steps, tile))
    if not 2 <= branching <= 16:
        raise ValueError(f"branching must be 2..16, got {branching}")
    if levels < 1 or branching**levels > 2**52:
        raise ValueError(f"levels must be >= 1 with branching**levels <= 2**52, got {levels}")
    if algorithm not in ("tiles", "rays"):
        raise ValueError(f"algorithm must be 'tiles' or 'rays', got {algorithm!r}")
    if max_steps < 0 or jump_steps < 0 or tile < 1:
        raise ValueError("max_steps and jump_steps must be >= 0 and tile >= 1")
    _, kernels = _kernels()
    slab_floor = float(kernels.SLAB_FLOOR if slab_floor is None else slab_floor)
    slab_budget = int(kernels.SLAB_BUDGET if slab_budget is None else slab_budget)
    if not 0.0 <= slab_floor <= 1.0 or slab_budget < 0:
        raise ValueError(f"slab_floor must be in [0, 1] and slab_budget >= 0, got {slab_floor} and {slab_budget}")
    tolerance = float(tolerance)
    iso = float(iso)
    if not np.isfinite(iso):
        raise ValueError(f"iso must be finite, got {iso}")
    o = np.ascontiguousarray(origins, dtype=np.float64).reshape(-1, 3)
    d = np.ascontiguousarray(directions, dtype=np.float64).reshape(-1, 3)
    n = o.shape[0]
    if d.shape[0] != n:
        raise ValueError(f"origins and directions differ in length: {n} and {d.shape[0]}")
    t0 = np.ascontiguousarray(np.broadcast_to(np.asarray(t0, dtype=np.float64), (n,)))
    t1 = np.ascontiguousarray(np.broadcast_to(np.asarray(t1, dtype=np.float64), (n,)))
    t = np.empty(n)
    counts = np.zeros((n, 6), dtype=np.int64)
    with np.errstate(all="ignore"):  # only reachable without JIT
        if algorithm == "rays":
            kernels.first_roots_kernel(tape.codes, tape.args, _same(tape, same), tape.depth, o, d, iso, t0, t1,
                                       branching, levels, tolerance, max_steps, jump_steps, tile, t, counts)
        else:
            icodes, iargs, isame, depth = (interval_program(tape, same) if tight
                                           else (tape.codes, tape.args, _same(tape, same), tape.depth))
            import numba  # with the kernels: numba is loaded already

            # The workers (each a share of the tiles, interleaved) taken one at a time by whichever
            # thread is free, not in two fixed halves: the surface fills some workers' tiles more
            # than others' (heart at 500²: 54 / 46 % of the evaluations in the halves).
            previous = numba.set_parallel_chunksize(1)
            try:
                kernels.tiled_first_roots_kernel(tape.codes, tape.args, icodes, iargs, isame, depth, o, d, iso, t0,
                                                 t1, branching, levels, tolerance, max_steps, jump_steps, tile, t,
                                                 counts, bool(batched), bool(np.any(tape.codes == OPCODES["/"])),
                                                 slab_floor, slab_budget)
            finally:
                numba.set_parallel_chunksize(previous)
    total = _column_totals(counts)
    counters = {
        "iterations": int(counts[:, 2].max(initial=0)),
        "intervals_evaluated": int(total[0]),
        "points_evaluated": int(total[1]),
        "unresolved": int(total[3]),
        "poles_rejected": int(total[4]),
        "monotone_brackets": int(total[5]),
    }
    return t, counters


def _column_totals(counts: np.ndarray) -> np.ndarray:
    """``counts.sum(axis=0)`` of an (n, k) int64 array, the same integers, ~6× faster: NumPy's
    reduction over the long axis of a narrow C array runs k-wide rows (6.6 ms for the search's
    (250,000, 6) counters, 1.1 ms as rows of 128·k)."""
    n, k = counts.shape
    whole = n - n % 128
    wide = counts[:whole].reshape(-1, 128 * k).sum(axis=0).reshape(128, k).sum(axis=0)
    return wide + counts[whole:].sum(axis=0)


def clip_rays(origins, directions, box) -> tuple[np.ndarray, np.ndarray]:
    """Parameter range ``[t0, t1]`` of each ray inside an axis-aligned box, ``t >= 0``.

    Parameters
    ----------
    origins, directions : array_like, shape (n, 3)
        Rays ``origin + t * direction``.  Zero and −0.0 direction components are handled: such a
        ray is inside the slab for every t or for none.
    box : ((xmin, xmax), (ymin, ymax), (zmin, zmax))

    Returns
    -------
    t0, t1 : ndarray, shape (n,)
        ``t0 > t1`` (both NaN-free) where the ray misses the box.
    """
    box = np.asarray(box, dtype=float).reshape(3, 2)
    o = np.asarray(origins, dtype=float)
    d = np.asarray(directions, dtype=float)
    t0 = np.zeros(o.shape[0])
    t1 = np.full(o.shape[0], np.inf)
    for axis in range(3):
        lo, hi = box[axis]
        da = d[:, axis]
        oa = o[:, axis]
        flat = da == 0.0  # true for -0.0 as well
        with np.errstate(divide="ignore", invalid="ignore"):
            ta = (lo - oa) / np.where(flat, 1.0, da)
            tb = (hi - oa) / np.where(flat, 1.0, da)
        near = np.where(flat, np.where((oa >= lo) & (oa <= hi), -np.inf, np.inf), np.minimum(ta, tb))
        far = np.where(flat, np.where((oa >= lo) & (oa <= hi), np.inf, -np.inf), np.maximum(ta, tb))
        t0 = np.maximum(t0, near)
        t1 = np.minimum(t1, far)
    t1 = np.where(np.isfinite(t1), t1, -1.0)  # only a zero direction leaves it infinite
    return t0, t1


def clip_rays_compiled(origins, directions, box) -> tuple[np.ndarray, np.ndarray]:
    """:func:`clip_rays` in compiled code (the same values bit for bit; rays in parallel)."""
    o = np.ascontiguousarray(origins, dtype=np.float64).reshape(-1, 3)
    d = np.ascontiguousarray(directions, dtype=np.float64).reshape(-1, 3)
    if d.shape != o.shape:
        raise ValueError(f"origins and directions differ in shape: {o.shape} and {d.shape}")
    box = np.ascontiguousarray(box, dtype=np.float64).reshape(3, 2)
    t0, t1 = np.empty(o.shape[0]), np.empty(o.shape[0])
    _, kernels = _kernels()
    with np.errstate(all="ignore"):  # only reachable without JIT
        kernels.clip_kernel(o, d, box, t0, t1)
    return t0, t1


def camera_roots(tape: Tape, camera, iso: float = 0.0, *, domain, algorithm: str = "tiles", rays=None, **search):
    """The first crossing of ``f = iso`` along every pixel's ray of ``camera`` inside ``domain``.

    Rays are clipped to the box (:func:`clip_rays`), ordered tile by tile (:func:`tile_order`,
    8×8 pixels) and searched by :func:`first_roots`.

    Parameters
    ----------
    tape : Tape
    camera : dsr.Camera
    iso : float
    domain : dsr.Domain or ((xmin, xmax), (ymin, ymax), (zmin, zmax))
    algorithm : {"tiles", "rays"}
    rays : (origins, directions), optional
        ``camera.rays()`` when the caller has them already; by default they are generated in
        compiled code straight in tile order (the same bits as ``camera.rays()``).
    **search
        ``branching``, ``levels``, ``tolerance``, ``max_steps``, ``jump_steps``, ``batched`` of :func:`first_roots`.

    Returns
    -------
    t : ndarray, shape (H, W), float64
        Ray parameter of the hit (``camera.rays()``), NaN where none.
    counters : dict
        As :func:`first_roots`.
    """
    order, _, _, tt, counters = _tile_search(tape, camera, iso, domain, algorithm, rays, search)
    t = np.empty(order.shape[0])
    t[order] = tt
    return t.reshape(camera.height, camera.width), counters


def _tile_search(tape, camera, iso, domain, algorithm, rays, search):
    """``order``, the rays ``o, d`` (n, 3) in tile order (ray ``j`` is pixel ``order[j]``), their
    hits ``t`` (n,) and the counters of :func:`first_roots`."""
    box = np.array(Domain(domain), dtype=float)
    h, w = camera.height, camera.width
    order = tile_order(h, w, 8)  # runs of 64 rays are 8×8 pixel tiles
    if rays is None:
        o, d = _tile_rays(camera, order)
    else:
        o, d = (np.asarray(a, dtype=np.float64).reshape(-1, 3)[order] for a in rays)
    t0, t1 = clip_rays_compiled(o, d, box)
    t, counters = first_roots(tape, o, d, iso, t0=t0, t1=t1, tile=64, algorithm=algorithm, **search)
    return order, o, d, t, counters


def _tile_rays(camera, order):
    """``camera.rays()`` of the pixels ``order`` (row-major numbers), in compiled code: (n, 3) each."""
    from . import _analytic_pixels  # numba on first use only

    eye, forward, half_right, half_up = camera.image_plane()
    n = order.shape[0]
    o, d = np.empty((n, 3)), np.empty((n, 3))
    with np.errstate(all="ignore"):  # only reachable without JIT
        _analytic_pixels.tile_rays(*(np.ascontiguousarray(a, dtype=np.float64) for a in (eye, forward, half_right,
                                                                                          half_up)),
                                   bool(camera.parallel_projection), int(camera.width), int(camera.height), order,
                                   o, d)
    return o, d


#: Colour of the analytic renderer's surface (RGB in [0, 1]); ambient 0.1, diffuse 0.75,
#: specular 0.25 with exponent 30 – a fixed two-sided headlight Phong.
ANALYTIC_COLOUR = (0.85, 0.80, 0.70)


def shade_headlight(normals, directions) -> np.ndarray:
    """Two-sided headlight Phong of unit ``normals`` (n, 3) seen along ``directions`` (n, 3).

    Ambient 0.1, diffuse 0.75 and specular 0.25 with exponent 30 (the headlight's half vector is
    the view direction) on :data:`ANALYTIC_COLOUR`.

    Returns
    -------
    ndarray of uint8, shape (n, 3)
    """
    normals = np.asarray(normals, dtype=float)
    light = -np.asarray(directions, dtype=float)
    ndotl = np.abs(np.sum(normals * light, axis=-1))
    spec = ndotl**30
    value = 0.1 + 0.75 * ndotl
    rgb = value[:, None] * np.asarray(ANALYTIC_COLOUR)[None, :] + 0.25 * spec[:, None]
    return np.clip(np.round(rgb * 255), 0, 255).astype(np.uint8)


def hit_normals(tape: Tape, points, directions, *, gradient=None, scale: float = 1.0):
    """Unit normals at hit ``points`` (n, 3): the gradient of f, towards increasing f.

    Parameters
    ----------
    tape : Tape
        f (for central differences when ``gradient`` is None).
    points, directions : array_like, shape (n, 3)
        Hits and their rays' directions.
    gradient : (Tape, Tape, Tape), optional
        ∂f/∂x, ∂f/∂y, ∂f/∂z as programs (the exact gradient); default central differences of f
        with step ``1e-6 · scale``.
    scale : float
        World size of the scene (the domain's largest edge).

    Returns
    -------
    unit : ndarray, shape (n, 3), float64
        Where the gradient vanishes or is not finite: ``-direction`` (never NaN).
    """
    p = np.ascontiguousarray(points, dtype=np.float64).reshape(-1, 3)
    d = np.asarray(directions, dtype=np.float64).reshape(-1, 3)
    x, y, z = p[:, 0], p[:, 1], p[:, 2]
    if gradient is not None:
        grad = np.stack([evaluate_tape(g, x, y, z) for g in gradient], axis=-1)
    else:
        h = 1e-6 * float(scale)
        grad = np.empty_like(p)
        for axis in range(3):
            plus, minus = p.copy(), p.copy()
            plus[:, axis] += h
            minus[:, axis] -= h
            grad[:, axis] = (evaluate_tape(tape, *plus.T) - evaluate_tape(tape, *minus.T)) / (2 * h)
    # Scale by the largest component first: a clamped gradient of 1e300 squares to inf.
    big = np.max(np.abs(grad), axis=-1) if grad.size else np.zeros(0)
    good = np.isfinite(big) & (big > 0)
    scaled = grad / np.where(good, big, 1.0)[:, None]
    length = np.linalg.norm(scaled, axis=-1)
    return np.where(good[:, None], scaled / np.where(good, length, 1.0)[:, None], -d)


#: Pixels per parallel chunk of the compiled shading pass (their hits evaluated together).
_SHADE_CHUNK = 2048


def _gradient_programs(gradient):
    """The gradient's programs packed as refine packs them (``dsr.refine.RefineTape``) and their
    largest stack."""
    packed = [RefineTape(g) for g in gradient]
    programs = (packed[0].codes, packed[0].args, packed[1].codes, packed[1].args, packed[2].codes, packed[2].args)
    return programs, max(p.depth for p in packed)


def _shade_compiled(o, d, t, order, camera, gradient, back, want_normals, want_rgba):
    """Depth (n,) float32, normals (n, 3) float32 and rgba (n, 4) uint8, by pixel, of the hits
    ``t`` (n,) of the rays ``o, d`` of pixels ``order``."""
    from . import _analytic_pixels  # numba on first use only

    n = t.shape[0]
    if gradient is None:  # depth only
        empty = (np.zeros(1, dtype=np.int64), np.zeros(1))
        programs, depth_stack = (empty[0], empty[1]) * 3, 1
        want_normals = want_rgba = False
    else:
        programs, depth_stack = _gradient_programs(gradient)
    forward, _, _ = camera.frame()
    depth = np.empty(n, dtype=np.float32)
    normals = np.empty((n, 3) if want_normals else (1, 3), dtype=np.float32)
    rgba = np.empty((n, 4) if want_rgba else (1, 4), dtype=np.uint8)
    with np.errstate(all="ignore"):  # only reachable without JIT
        _analytic_pixels.shade_hits(o, d, t, order,
                                    np.asarray(camera.position, dtype=np.float64),
                                    np.ascontiguousarray(forward, dtype=np.float64), programs, depth_stack,
                                    np.asarray(ANALYTIC_COLOUR, dtype=np.float64), back, _SHADE_CHUNK,
                                    depth, normals, rgba, want_normals, want_rgba)
    return depth, normals, rgba


def render_analytic(tape: Tape, camera, scene=None, *, iso: float = 0.0, domain, gradient=None, outputs=None,
                    algorithm: str = "tiles", **search):
    """Render ``f = iso`` without voxels: the first root of f − τ along every pixel's ray.

    The voxel-free counterpart of :func:`dsr.render`, with the same outputs: the hits of
    :func:`camera_roots` (the guarantee of the module notes), normals from ``gradient`` (or
    central differences, :func:`hit_normals`), shaded by :func:`shade_headlight` on the scene's
    background.

    Parameters
    ----------
    tape : Tape
    camera : dsr.Camera
    scene : dsr.Scene, optional
        Only ``scene.background`` is used.
    iso : float, default: 0.0
    domain : dsr.Domain or ((xmin, xmax), (ymin, ymax), (zmin, zmax))
        The box searched (world units).
    gradient : (Tape, Tape, Tape), optional
        The exact gradient's programs.
    outputs : str or sequence of {"rgba", "depth", "normals", "hit_mask"}, optional
        All by default; the gradient is evaluated only for ``rgba`` or ``normals``.
    algorithm, **search
        As :func:`camera_roots`.

    Returns
    -------
    dsr.RenderResult
        ``method="analytic"``; counters as :func:`first_roots` plus ``rays``, ``hits``,
        ``normals_evaluated``, ``samples_per_pixel`` (1) and ``cells_visited``,
        ``transverse_cells``, ``shadow_rays`` (0: there are no cells).
    """
    if not isinstance(tape, Tape):
        raise TypeError(f"expected a dsr.Tape, not {type(tape).__name__}")
    if gradient is not None:
        gradient = tuple(gradient)
        if len(gradient) != 3 or not all(isinstance(g, Tape) for g in gradient):
            raise TypeError("gradient must be three dsr.Tape programs")
    outputs = ("rgba", "depth", "normals", "hit_mask") if outputs is None else (
        (outputs,) if isinstance(outputs, str) else tuple(outputs))
    unknown = set(outputs) - {"rgba", "depth", "normals", "hit_mask"}
    if unknown:
        raise ValueError(f"unknown outputs {sorted(unknown)}; expected rgba, depth, normals, hit_mask")
    start = time.perf_counter()
    box = np.array(Domain(domain), dtype=float)
    order, o, d, t, counters = _tile_search(tape, camera, iso, box, algorithm, None, search)
    h, w = camera.height, camera.width
    n_hits = int(np.count_nonzero(~np.isnan(t)))
    background = np.asarray(getattr(scene, "background", (0.0, 0.0, 0.0)), dtype=float)[:3]
    back = np.clip(np.round(background * 255), 0, 255).astype(np.uint8)
    want_normals, want_rgba = "normals" in outputs, "rgba" in outputs
    shaded = want_normals or want_rgba
    normals = rgba = None
    if gradient is not None or not shaded:
        # Compiled: depth, the exact gradient by refine's interpreter, shading (module notes of
        # dsr._analytic_pixels); hit_normals and shade_headlight are its NumPy twin.
        depth, normals, rgba = _shade_compiled(o, d, t, order, camera, gradient, back, want_normals, want_rgba)
    else:
        o_img, d_img, t_img = (np.empty_like(a) for a in (o, d, t))
        o_img[order], d_img[order], t_img[order] = o, d, t
        hit = ~np.isnan(t_img)
        points = o_img[hit] + t_img[hit, None] * d_img[hit]
        depth = np.full(h * w, np.nan, dtype=np.float32)
        if n_hits:
            depth[hit] = camera.depth_of(points).astype(np.float32)
        unit = hit_normals(tape, points, d_img[hit], gradient=None, scale=float(np.max(box[:, 1] - box[:, 0])))
        normals = np.full((h * w, 3), np.nan, dtype=np.float32)
        normals[hit] = unit.astype(np.float32)
        if want_rgba:
            rgba = np.zeros((h * w, 4), dtype=np.uint8)
            rgba[:, :3] = back
            rgba[:, 3] = 255
            rgba[hit, :3] = shade_headlight(unit, d_img[hit])
    hit = ~np.isnan(depth)  # by pixel (t is by ray): a hit's depth is finite
    n_normals = n_hits if shaded else 0
    rgba = rgba.reshape(h, w, 4) if want_rgba else None
    normals = normals.reshape(h, w, 3) if want_normals else None
    counters = {"rays": int(h * w), "hits": n_hits, "cells_visited": 0, "transverse_cells": 0,
                "shadow_rays": 0, "normals_evaluated": n_normals, "normals_symbolic": int(gradient is not None),
                "samples_per_pixel": 1, **counters}
    return RenderResult(
        rgba=rgba,
        depth=depth.reshape(h, w) if "depth" in outputs else None,
        normals=normals,
        hit_mask=hit.reshape(h, w) if "hit_mask" in outputs else None,
        counters=counters, camera=camera, iso=float(iso), method="analytic",
        elapsed=time.perf_counter() - start, rows=(0, h),
    )
