"""``render(verify=(program, kinds))``: DSR's hits in pole and mixed cells checked on the true field
(issue 13, part 4).

A per-cell pole mask (``render(cell_mask=...)``, :func:`dsr.pole_cells`) keeps or drops a
cell's whole trilinear surface.  Where a cell holds both a root and a pole of f – a *mixed*
cell, or a pole cell that a root passes through – neither is right: dropping it loses the root
pixels, keeping it draws the pole's.  ``verify`` makes the decision per hit instead:

1. The ray caster runs as without it, on the whole occupancy (flagged cells are *not* masked).
2. The hit pixels whose hit point lies in, or within one cell of, a flagged cell
   (``kinds != 0``: pole and mixed cells, ``dsr.pole_cells(..., kinds=True)``) are cast again by
   a small compiled pass (``dsr/_verify_kernels.py``) with the same ray caster, in which every
   hit in a flagged cell is checked on the true f along the ray's segment through that cell:
   ``g = f − τ`` at :data:`SAMPLES_PER_CELL` points per cell crossing, each sign change bisected
   until ``|g|`` at an end falls below half its starting value (a root), or for :data:`STEPS`
   bisections without (a pole or a jump: the analytic renderer's rule – a root shrinks, a pole
   grows, a jump stays).  The first root found is the hit (at the final bracket's midpoint, a few 1e-10 cells
   from the true root); no root: the hit was a pole's, and the march goes on from the cell's exit.
3. Normal and shading are the ray caster's own (``dsr._kernels.normal_at``, ``shade``), so a
   re-cast pixel none of whose hits was in a flagged cell has exactly the first pass's bytes.

With f's denominators (``verify=(program, kinds, (sites, spans))``, ``ga.poles.pole_sites``):

4. **Split at the poles.**  The samples' evaluation of f records every denominator's class (as
   the voxeliser does); between two neighbouring points where a denominator's class differs and
   its sign changes, its zero is bracketed on its own program (a regula falsi step and a probe past
   it, ``_verify_kernels.denominator_zero``) to 1e-5 of a cell, and
   both ends become points – their new neighbours tested again, so nested denominators are
   split too.  A sign change between a pole bracket's end and its neighbour is a root (no
   denominator changes sign there); the pole bracket's own sign change is a root only where
   ``|g|`` shrinks towards it (a removable singularity).  So a root hugging a pole closer than
   the samples – both sign changes between two samples, neither seen – is found
   (``counters["verify_splits"]``).  A pair of points beside a pole bracket with ``g`` of the
   same sign at both ends may still hold a root *pair* (where a root sheet meets a pole sheet:
   the smooth part's root and one hugging the pole); it is probed at distances halving towards
   the pole bracket's end until ``|g|`` stops shrinking (``_verify_kernels.hugging_root``: one
   probe for a pure pole), and the first sign change found is bisected.
   A root found by a bisection the class test let through – beside a pole bracket, in the
   probes, or in a pair left untested because the split's scratch was full (more than
   ``SPLITS`` pole brackets between two samples: such a pair is decided by the halving test,
   not trusted) – is checked once more (``_verify_kernels.pole_at``): where a denominator
   changes sign within a bracket's width of it, or is in its guard band there, and ``|g|`` does
   not shrink towards it (at ``± tol`` against ``± 4 tol``), it is a pole's (two poles side by
   side, a denominator changing sign twice between two points, ``y/(y·y)``'s band); so is one
   where a denominator is in its guard band at both ``± tol`` (the protected ``N/eps``: no root
   by the measure's rule, ``ga.poles.hit_kinds`` – a tree whose denominator is identically 0,
   ``(z + x)/(x − x)``, draws nothing).  A pole bracket whose neighbour is another pole
   bracket's end (that neighbour's ``|g|`` is no reference) is bisected and decided by
   ``pole_at`` where its sign change lies.  A denominator's zero within a bracket's width of a
   point makes that point the end of its pole bracket, a point a width off the zero on the
   pair's other side the other end (a sample on ``y = 0`` of ``a/(b/y)``: the next sample, not
   the point on the zero, is the removable-singularity test's reference); a pair too short for
   that is left untested.
   An exact 0 is no root by itself: where a sample lands on a protected ``0/0`` (numerator and
   denominator vanishing together, ``g = 0/eps = 0`` at one point) a bracket ending there is
   decided by the halving test as any other (a root's ``|g|`` shrinks towards it, a pole's grows).
5. **Bound the unflagged hit cells.**  Before the pass, each hit pixel's cell that no flag
   covers has its denominators bounded by interval arithmetic
   (``_interval_kernels.interval_box``, once per cell); a cell where a bound holds 0 may hold a
   pole the class test of the grid's edges cannot see (a nested denominator's, or one changing
   sign twice between two samples) and is verified weakly (:data:`WEAK`): a hit there is
   dropped only where the true field shows a pole – in its window, or in the window just before
   it, which its own goes on from, or where the grid's hit lies before its window (in an earlier
   one, searched and rejected).  A cell whose bounds exclude 0 has f continuous on it: its sign
   change is a root.  The unflagged cells the march reaches after a rejection (never hit by the first pass,
   so not bounded before it) are bounded there and then, the same way
   (``_verify_kernels.cell_may_hold_pole``): a pole sheet beside a rejected one is verified too.

Supersampling (``scene.samples > 1``): every sample of a re-cast pixel is verified; the pixels
re-cast are those whose pixel-centre hit is near a flagged cell and their eight neighbours
(a sample lies within its pixel, between the centres of the neighbours).  A sample that hits a
pole sheet in a pixel whose centre ray and all eight neighbours' centre rays miss it keeps it
(a sliver at the silhouette of a pole sheet, tested in ``tests/dsr/test_dsr_verify.py``).

Shadows: when a light casts shadows, shadow rays march the occupancy with the flagged cells
masked (a pole casts no shadow; nor does a root inside a flagged cell), and every hit pixel is
re-shaded by the pass, so that all pixels see the same shadows.

Without a flagged cell and without denominators nothing of this runs
(``counters["verify_pixels"] == 0``; the kernel module is not even imported).
"""

from __future__ import annotations

import numpy as np

from .tape import OPCODES, Tape

__all__ = ["check_verify", "verify_pass", "SAMPLES_PER_CELL", "STEPS", "COUNTER_KEYS", "WEAK"]

#: Samples of g per cell crossing of the ray along the searched window (sign changes between
#: neighbours are the brackets: a root and a pole closer than 1/4 of a cell along the ray, with no
#: sign change between them at the samples, are both missed; more cost 1 evaluation each).
SAMPLES_PER_CELL = 4
#: Bisections without ``|g|`` halving at an end before a bracket is called a pole or a jump (a
#: root's halves within one or two; a pole's ``|g|`` doubles with each, a jump's stays).  A root
#: hugging a pole just past the bracket's end halves only once the bisections reach it: with 4
#: (the analytic renderer's first guess) ``bench.poles`` lost tree 63's roots 0.002 cells from
#: its pole and most of tree 73's (74 and 39 pixels; 12 and 2 with 8; 2 and 2 with 12).  Stopping
#: early where ``|g|`` had grown 4× at an end lost more of them (131 on tree 73).
STEPS = 12
#: The counters ``render(verify=...)`` adds to the result.
COUNTER_KEYS = ("verify_pixels", "verify_tested", "verify_roots", "verify_rejected", "verify_evaluations",
                "verify_splits")
#: The kind a hit cell gets when the denominators' interval bounds on it hold 0 (a weak flag,
#: as ``kinds >= 3``: the grid's hit is dropped only where the true field shows a pole).
WEAK = 4


def check_verify(verify, volume, method: str):
    """Validate ``render(verify=...)``.

    Parameters
    ----------
    verify : (Tape, ndarray of uint8 or bool[, (sites, spans)]) or None
        f's program and the cells to verify (shape of the volume's cells, non-zero: verify);
        optionally f's denominators on that program, as ``ga.poles.pole_sites`` gives them:
        ``sites`` (one int per instruction, ``q`` at the ``/`` or ``^`` whose operand is
        denominator ``q``, -1 elsewhere) and ``spans`` (``(start, stop)`` per denominator: it is
        ``program[start:stop]``).  With them the search splits its samples at the denominators'
        zeros, and the hit cells not flagged are bounded for poles too (:func:`verify_pass`).

    Returns
    -------
    (Tape, ndarray of uint8, C-ordered, (sites, starts, stops) int64 arrays or None) or None
        None also when no cell is flagged and no denominators are given: there is nothing to
        verify.

    Raises
    ------
    ValueError
        Not a pair or a triple, kinds of another shape, denominators that do not fit the
        program, or a method other than ``"linear"`` / ``"exact"`` (``"refine"`` checks its
        hits on the program already).
    TypeError
        Not a :class:`dsr.Tape`, kinds of another dtype.
    """
    if verify is None:
        return None
    try:
        program, kinds, *rest = verify
    except (TypeError, ValueError):
        rest = [None, None]
    if len(rest) > 1:
        raise ValueError("verify must be a pair (program, kinds) or a triple (program, kinds, (sites, spans)): the "
                         "field's dsr.Tape, its cells' kinds (dsr.pole_cells(..., kinds=True)) and its "
                         "denominators (ga.poles.pole_sites)")
    if method not in ("linear", "exact"):
        raise ValueError(f'verify is for method="linear" or "exact", not {method!r}')
    if not isinstance(program, Tape):
        raise TypeError(f"verify's program must be a dsr.Tape, got {type(program).__name__}")
    kinds = np.asarray(kinds)
    if kinds.dtype not in (np.bool_, np.uint8):
        raise TypeError(f"verify's kinds must be a bool or uint8 array, got dtype {kinds.dtype}")
    cells = tuple(n - 1 for n in volume.shape)
    if kinds.shape != cells:
        raise ValueError(f"verify's kinds must have the shape of the volume's cells {cells}, got {kinds.shape}")
    kinds = np.ascontiguousarray(kinds).view(np.uint8) if kinds.dtype == np.bool_ else np.ascontiguousarray(kinds)
    dens = _denominators(rest[0], program) if rest and rest[0] is not None else None
    if dens is None and not kinds.any():
        return None
    return program, kinds, dens


def _denominators(denominators, program: Tape):
    """``(sites, starts, stops)`` int64 arrays of ``pole_sites``' pair, checked against the
    program; None for no denominator."""
    try:
        sites, spans = denominators
        sites = np.asarray(sites, dtype=np.int64).reshape(-1)
        spans = np.asarray(spans, dtype=np.int64).reshape(-1, 2)
    except (TypeError, ValueError):
        raise ValueError("verify's denominators must be a pair (sites, spans), as ga.poles.pole_sites gives "
                         "them") from None
    n = len(program)
    m = spans.shape[0]
    if m == 0:
        return None
    if sites.shape[0] != n:
        raise ValueError(f"verify's denominator sites must have one entry per instruction ({n}), got {sites.shape[0]}")
    if not ((sites >= -1) & (sites < m)).all():
        raise ValueError(f"verify's denominator sites must lie in -1 .. {m - 1}")
    if not ((spans[:, 0] >= 0) & (spans[:, 0] < spans[:, 1]) & (spans[:, 1] <= n)).all():
        raise ValueError(f"verify's denominator spans must lie inside the program's {n} instructions")
    return sites, np.ascontiguousarray(spans[:, 0]), np.ascontiguousarray(spans[:, 1])


_BINARY = frozenset(OPCODES[k] for k in ("+", "-", "*", "/", "^"))
_SAME_OPS = frozenset(OPCODES[k] for k in ("-", "/", "*"))


def _same_operands(tape: Tape) -> np.ndarray:
    """``dsr.analytic.same_operands`` (the interval interpreter's ``same``: ``-``, ``/``, ``*``
    of two bitwise-identical operand sub-programs), the same rule in this module: importing
    :mod:`dsr.analytic` here would close an import cycle through :mod:`dsr.rendering`
    (``tests/dsr/test_dsr_verify.py`` holds the two equal)."""
    codes = tape.codes
    bits = tape.args.view(np.int64)
    n = codes.shape[0]
    starts = np.empty(n, dtype=np.int64)
    same = np.zeros(n, dtype=bool)
    neg = OPCODES["neg"]
    for p in range(n):  # one pass, no recursion: a sub-program ending at p starts at its first operand's start
        code = int(codes[p])
        if code in _BINARY:
            b = p - 1
            a = starts[b] - 1
            starts[p] = starts[a]
            if code in _SAME_OPS and a - starts[a] == b - starts[b]:
                sa, sb = starts[a], starts[b]
                same[p] = bool(np.array_equal(codes[sa:a + 1], codes[sb:b + 1])
                               and np.array_equal(bits[sa:a + 1], bits[sb:b + 1]))
        elif code == neg:
            starts[p] = starts[p - 1]
        else:
            starts[p] = p
    return same


def _selected(kernels, hit, depth, params, kinds, first: int, height: int, supersampled: bool, everything: bool):
    """Band pixels to re-cast: (rows, cols) int64, rows absolute."""
    if everything:
        chosen = hit.copy()
        if supersampled:
            grown = chosen.copy()
            grown[1:] |= chosen[:-1]
            grown[:-1] |= chosen[1:]
            chosen = grown.copy()
            chosen[:, 1:] |= grown[:, :-1]
            chosen[:, :-1] |= grown[:, 1:]
    else:
        chosen = np.empty(hit.shape, dtype=np.uint8)
        kernels.select_pixels(hit, depth, params, kinds, np.int64(first), np.int64(height), supersampled, chosen)
    rows, cols = np.nonzero(chosen)
    return (rows + first).astype(np.int64), cols.astype(np.int64)


def verify_pass(volume, camera, scene, program: Tape, kinds: np.ndarray, denominators, kernel_inputs, outputs,
                first: int, occupancy: np.ndarray, block: int) -> dict:
    """The pass ``dsr.render(verify=...)`` runs after the ray caster, in place.

    Parameters
    ----------
    volume : Volume
    camera : Camera
    scene : Scene
    program, kinds, denominators : from :func:`check_verify`.
    kernel_inputs : (field, params, flags, samples, shading, work)
        What the ray caster was given (``work`` = its ``(rows, spans, tiles)``).
    outputs : (rgba, depth, normals, hit, counts)
        The ray caster's outputs, overwritten at the re-cast pixels.
    first : int
        Image row of the outputs' row 0.
    occupancy : ndarray of int64, shape (nbx, nby, nbz), F-ordered
        The per-block occupancy masks the ray caster marched (``field``'s flat buffer is their
        ravel), from which the shadow rays' are made.
    block : int
        Their block size.

    Returns
    -------
    dict
        :data:`COUNTER_KEYS`, and ``hits`` – the change in pixel-centre hits (≤ 0).
    """
    from . import _kernels, _verify_kernels  # numba only now

    field, params, flags, samples, shading, work = kernel_inputs
    rgba, depth, normals, hit, _counts = outputs
    values, flat, cand = field
    out = dict.fromkeys(COUNTER_KEYS, 0)
    out["hits"] = 0
    same = _same_operands(program) if denominators is not None else np.zeros(len(program), dtype=bool)
    if denominators is not None:
        sites, starts, stops = denominators
        if hit.any():
            # The hit cells no pole edge flagged: a pole the class test of the grid's edges cannot
            # see (a nested denominator's, or one changing sign twice between two samples) is
            # found by bounding the denominators on the cell; such cells are verified weakly.
            tested = np.zeros(kinds.shape, dtype=np.uint8)
            _verify_kernels.interval_cells(
                hit, depth, params, kinds, np.int64(first), np.int64(camera.height),
                (program.codes, program.args, same, np.int64(program.depth)), (starts, stops),
                tested)
            flagged = tested == 2
            if flagged.any():
                kinds = kinds.copy()
                kinds[flagged] = WEAK
        dens = (sites, starts, stops)
    else:
        empty = np.zeros(0, dtype=np.int64)
        dens = (empty, empty, empty)
    if not kinds.any():
        return out
    shadows = scene.casts_shadows
    supersampled = samples[1].shape[0] > 1
    rows, cols = _selected(_verify_kernels, hit, depth, params, kinds, first, camera.height, supersampled, shadows)
    if rows.size == 0:
        return out
    shadow_cand = cand
    if shadows:
        masked, _looked, _removed = _kernels.mask_cells(occupancy, block, (kinds != 0).view(np.uint8))
        shadow_cand = masked.ravel(order="F")
    before = int(np.count_nonzero(hit[rows - first, cols]))
    tallies = np.zeros((rows.size, _verify_kernels.NV), dtype=np.int64)
    with np.errstate(all="ignore"):  # only reachable without JIT
        _verify_kernels.render_pixels(
            field, params, flags, samples, shading, (work[1], work[2]),
            (kinds, program.codes, program.args, np.int64(program.depth), shadow_cand, np.int64(SAMPLES_PER_CELL),
             np.int64(STEPS), dens, same),
            (rows, cols), (rgba, depth, normals, hit, tallies))
    total = tallies.sum(axis=0)
    out["verify_pixels"] = int(rows.size)
    out["verify_tested"] = int(total[_verify_kernels.V_TESTED])
    out["verify_roots"] = int(total[_verify_kernels.V_ROOTS])
    out["verify_rejected"] = int(total[_verify_kernels.V_REJECTED])
    out["verify_evaluations"] = int(total[_verify_kernels.V_EVALUATIONS])
    out["verify_splits"] = int(total[_verify_kernels.V_SPLITS])
    out["hits"] = int(np.count_nonzero(hit[rows - first, cols])) - before
    return out
