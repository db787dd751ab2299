"""Is a bred surface worth a tile?  Cheap fingerprints and the breeder's viability screen.

Issue 12: about half of every generation used to be wasted on empty frames, planes, sheets cut
by the box and near-copies of a parent.  Before a child takes a tile, :class:`Screen` (the
:class:`ga.breeding.Screen` of the workbench) looks at a **fingerprint** of it and refuses it
when it

(a) has no surface in its domain – fewer than ``min_pixels`` of the fingerprint image hit;
(b) has only poles as "surface": every cell it crosses is a pole cell of ``ga.poles``
    (:func:`pole_only_surface`, issue 13's rule), or most of its picture is – from more than
    :data:`POLE_HITS` of the hits Newton finds no zero of the field close by;
(c) is a plane or a union of planes – at ``plane_share`` of the hit points the surface is
    flat: its curvature there (the shape operator of the level set, from central differences
    of the field at the hit, :func:`hit_curvatures`) times the box's longest side is below
    ``plane_curvature``.  Any number of planes in any directions (``x*y*z``, a stack
    ``sin``-like in one variable, ``y²/z² = 1``) is flat everywhere but on its crossing lines;
    a gently curved sheet whose normals turn by a few degrees over the box is not, and is kept;
(d) repeats a sibling, a parent or an elite – :func:`similarity` of the fingerprints at least
    ``similarity``;
(e) shows debris around its poles: ``debris_fragments`` or more *fragments* – small separate
    pieces of surface next to pole cells (:func:`pole_report`, :data:`DEBRIS_SIZE`,
    :data:`DEBRIS_NEAR`).  They are the specks and scraps a tile shows around a pole sheet:
    roots that hug the pole within a cell, and cells the pole rule keeps because a root edge
    shares them, which the grid resolves into small pieces (issue 12: on about a quarter of the
    random-start tiles, the main visible flaw of the sheets).  A surface that merely crosses a
    pole sheet (``(x² + y² + z² − r²)/x``, ``1/x − y/10``) has none;
(f) shows fringes along a pole seam: more than ``fringe_share`` of its tile's hits lie next to
    a pole or mixed cell and are shaded with a normal more than :data:`FRINGE_ANGLE` off the
    surface's (:func:`fringe_share`) – roots hugging a pole that the grid cannot resolve, drawn
    as serrated fringes joined to the shape (connected to it, so rule (e) does not see them).

Rules (c) and (f) are judged, last, on the child's own tile as well (:func:`tile_hits`: its
tile's grid, samples, pole cells and framing, fewer rays): the fingerprint's 16³ grid can miss a
plane whose field is steep and skewed (``ViabilityParams.tile_planes``; refused as ``"plane
(render)"``), and fringes only show at the tile's resolution.  That volume is then rendered as
the tile (:func:`workbench.render.generation.offer_volume`), so the check costs a 64² render and
the derivatives at its hits, not another voxelisation.

and, when the user prefers closed surfaces, softly refuses one cut by the box (kept if every
re-draw is cut too).  Every rule is a field of :class:`ViabilityParams`.

Fingerprint (:func:`fingerprint`)
---------------------------------
The function is evaluated by ``ga`` on a ``grid³`` lattice of its domain (16³ = 4096 points),
giving the *sign grid* (inside ``f <= τ``), and that lattice is DSR-rendered into an ``image²``
(32²) picture framed as the tiles are (:func:`workbench.render.tasks.fit_camera`: on the
transverse cells), giving a silhouette, a normalised depth map and the hit normals.  About 3 ms
a surface on this machine.  Because tiles are framed on their surface, two surfaces that differ
only in size or position *look* alike; the image part of the similarity says so, the sign-grid
part catches a repeat even when its picture is too small to judge.

Closed or cut (:func:`is_closed`)
---------------------------------
A surface is closed when its transverse cells keep off the domain's faces: no transverse cell in
the outer layer of cells.  Tiles show it (``closed`` / ``cut``); the camera framing on the
transverse cells already makes a small closed surface fill its tile.
"""

from __future__ import annotations

import itertools
import math
import time
from dataclasses import dataclass, field, fields, replace
from typing import Callable, Sequence

import numpy as np
from scipy import ndimage

import dsr

from ga.breeding import Verdict
from ga.evaluate import compile_expr, evaluate
from ga.poles import has_denominators
from ga.tree import Expr
from workbench.render.generation import generation_settings, offer_volume
from workbench.render.tasks import (fit_camera, kernel_guard, pole_render_keywords, volume_pole_kinds, volume_pole_mask,
                                    voxelise_expr)

__all__ = [
    "ViabilityParams",
    "Fingerprint",
    "Screen",
    "fingerprint",
    "similarity",
    "similarities",
    "silhouette_iou",
    "is_closed",
    "surface_kind",
    "tile_badge",
    "is_planar",
    "is_flat",
    "hit_normals",
    "hit_curvatures",
    "pole_only_surface",
    "TileHits",
    "tile_hits",
    "fringe_share",
    "FRINGE_ANGLE",
    "POLE_GRID",
    "PoleReport",
    "pole_report",
    "DEBRIS_SIZE",
    "DEBRIS_NEAR",
    "POLE_HITS",
    "REPEAT_COST",
    "NEWTON_STEP",
    "CURVATURE_STEPS",
    "CONVERGED",
]


@dataclass(frozen=True)
class ViabilityParams:
    """The viability rules of the breeder (issue 12, part 1); each can be turned off.

    Parameters
    ----------
    empty : bool, default: True
        Rule (a): refuse a child with no surface in its domain.
    poles : bool, default: True
        Rule (b): refuse a child whose only "surface" is poles (:func:`pole_only_surface`).
    planes : bool, default: True
        Rule (c): refuse a plane or a union of planes.
    repeats : bool, default: True
        Rule (d): refuse a child that looks like a sibling, a parent or an elite.
    debris : bool, default: True
        Rule (e): refuse a child with ``debris_fragments`` or more fragments next to its poles.
    prefer_closed : bool, default: False
        Softly refuse a child cut by the box (kept when every re-draw is cut as well).
    similarity : float, default: 0.9
        Two fingerprints at least this similar (:func:`similarity`, 0..1) are repeats.
    retries : int, default: 6
        Re-draws per description line (then newcomers as many times, see
        :func:`ga.breeding.breed`).
    grid : int, default: 16
        Lattice points per axis of the fingerprint's sign grid and volume.
    image : int, default: 32
        Pixels per side of the fingerprint image.
    min_pixels : int, default: 4
        Fewer hit pixels than this in the fingerprint image: no surface.
    plane_curvature : float, default: 0.25
        Rule (c): a hit is flat when the surface's curvature there (Frobenius norm of the shape
        operator, 1/world units) times the box's longest side L is below this.  0.25: a sheet
        across the box bows by κL²/8 < L/32 from its tangent plane, about one voxel of a 40³
        tile, and its normals turn by less than 15° across the box – on a tile it looks like
        a plane (a paraboloid z = r²/400 across a box of 59 is 0.41 and is kept; the
        hyperbolic sheet y·(x + 2y) = 1 across a box of 3 is 0.22 and is refused).  A plane
        computes to about 1e-9.
    plane_share : float, default: 0.85
        Share of the hits (with a finite curvature) that must be flat for a plane.  The share
        the screen sees is an estimate from ``plane_points`` hits of a 32² image, whose standard
        error at a share of 0.9 is sqrt(0.9 · 0.1 / 256) ≈ 0.019; 0.85 lies 2.6 of them below
        0.9, so that a surface flat at 90 % of its tile's own hits (the benchmark's measure,
        ``bench.breeding``) is refused although its fingerprint shows fewer: the sheets
        ``33.8 z x² = 0.003 r² − 1`` the default breeder bred, folded along x = 0 and flat
        elsewhere, read 88 % here.  What 0.85 refuses besides is flat at 85–90 % of its hits:
        a plane with a crease, not a shape.
    plane_points : int, default: 256
        Hits (an even subsample of the fingerprint image's) whose curvature is computed.
    debris_fragments : int, default: 3
        Rule (e): this many fragments next to poles (:func:`pole_report`) or more are debris.
        3: of the children the default breeder showed (bench.breeding, 400 tiles) 27 had three
        or more on the pole grid, and every one of them showed specks or scraps on its 40³
        tile; one or two are often a single scrap where a sheet meets a pole.
    tile_planes : bool, default: True
        Rule (c) once more (with ``planes`` only), on the child's own tile, for a child every
        other rule passed: it is
        voxelised on its tile's grid (:attr:`Screen.grid`, the session's) and rendered as its
        tile is (framed on the surface without its pole cells, pole and mixed cells verified on
        the true field; :func:`tile_hits`) at ``tile_image``² pixels, and the plane rule
        (``plane_curvature``, ``plane_share``, ``plane_points``) judges those hits; such a child
        is refused as ``"plane (render)"``.  The fingerprint's 16³ grid can place its hits far
        off a surface whose field is steep and skewed (issue 12: a tilted plane whose
        fingerprint hits lay |f| ≈ 10 off it, where Newton carried them 1.7 units onto a curved
        part of the surface – 30 % of them flat, 99 % of its tile's own).  The volume is handed
        to the tile's render (:func:`workbench.render.generation.offer_volume`): the tile is not
        voxelised twice.
    fringes : bool, default: True
        Rule (f), on the same render of the child's tile: refuse a child more than
        ``fringe_share`` of whose tile's hits are fringe (:func:`fringe_share`) – next to a pole
        or mixed cell and shaded with a normal more than :data:`FRINGE_ANGLE` off the
        surface's: roots hugging a pole that the grid draws as serrated fringes along the pole
        seam.
    fringe_share : float, default: 0.1
        0.1: the children of the random start whose tiles showed such fringes (bench.breeding,
        default breeder, seeds 0 and 4) had 0.12–0.19 of their hits fringe, those that looked
        clean 0–0.03, and a real surface beside its pole 0.04–0.05 (the branches of
        ``1/x − y/10`` close to their asymptote, lobes of ``x²/(zy) + z² = 1``, the plane
        through the pole lines of ``z/(xy)``); 0.06 is a seam with a short fringe.
    tile_image : int, default: 64
        Pixels per side of that render.  64² gives some 600–1300 hits on a tile, of which
        ``plane_points`` (evenly spread) are judged; the tile's 200² would spread the judged
        hits the same way at ten times the rays.
    """

    empty: bool = True
    poles: bool = True
    planes: bool = True
    repeats: bool = True
    prefer_closed: bool = False
    similarity: float = 0.9
    retries: int = 6
    grid: int = 16
    image: int = 32
    min_pixels: int = 4
    plane_curvature: float = 0.25
    plane_share: float = 0.85
    plane_points: int = 256
    debris: bool = True
    debris_fragments: int = 3
    tile_planes: bool = True
    tile_image: int = 64
    fringes: bool = True
    fringe_share: float = 0.1

    def __post_init__(self):
        if not 0.0 < float(self.similarity) <= 1.0:
            raise ValueError(f"similarity must lie in (0, 1], got {self.similarity}")
        for name, low in (("retries", 0), ("grid", 4), ("image", 8), ("min_pixels", 1),
                          ("plane_points", 8), ("debris_fragments", 1), ("tile_image", 8)):
            value = getattr(self, name)
            if isinstance(value, bool) or int(value) != value or int(value) < low:
                raise ValueError(f"{name} must be an integer >= {low}, got {value!r}")
        if not float(self.plane_curvature) > 0.0:
            raise ValueError(f"plane_curvature must be positive, got {self.plane_curvature}")
        if not 0.0 < float(self.plane_share) <= 1.0:
            raise ValueError(f"plane_share must lie in (0, 1], got {self.plane_share}")
        if not 0.0 < float(self.fringe_share) <= 1.0:
            raise ValueError(f"fringe_share must lie in (0, 1], got {self.fringe_share}")

    @classmethod
    def from_dict(cls, values: dict) -> "ViabilityParams":
        """The parameters named in ``values`` (others default); unknown names are refused."""
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(values) - known)
        if unknown:
            raise ValueError(f"unknown viability parameter(s) {unknown}; known: {sorted(known)}")
        return cls(**values)


@dataclass(frozen=True, eq=False)
class Fingerprint:
    """A cheap picture of one surface (see the module notes).

    Attributes
    ----------
    inside : ndarray of bool, shape (grid, grid, grid)
        ``f <= τ`` on the lattice, flipped so that it is the smaller side (a field and its
        negation have one fingerprint).
    hits : ndarray of bool, shape (image, image)
        Silhouette of the fingerprint image.
    depth : ndarray of float, shape (image, image)
        Hit depth scaled to [0, 1] over the silhouette (0 elsewhere).
    normals : ndarray of float, shape (m, 3)
        Unit normals of the field at an even subsample of the hits (``m <= plane_points``).
    closed : bool
        :func:`is_closed` of the lattice.
    curvatures : ndarray of float, shape (m,)
        The surface's curvature at those hits times the box's longest side
        (:func:`hit_curvatures`; NaN where the field's derivatives are not finite).  Empty
        when made with ``curvatures=False``.
    points : ndarray of float, shape (m, 3)
        Those hits, world units.
    """

    inside: np.ndarray
    hits: np.ndarray
    depth: np.ndarray
    normals: np.ndarray
    closed: bool
    curvatures: np.ndarray = field(default_factory=lambda: np.zeros(0))
    points: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))

    def __post_init__(self):
        # Kept for the comparisons: a screen compares every child with some 25 others.
        object.__setattr__(self, "_inside_flat", np.ascontiguousarray(self.inside).ravel())
        object.__setattr__(self, "_grown", _dilated(self.hits))
        object.__setattr__(self, "_count", int(np.count_nonzero(self.hits)))

    @property
    def pixels(self) -> int:
        """Number of hit pixels."""
        return self._count


def _lattice(domain, n: int):
    axes = [np.linspace(float(lo), float(hi), n) for lo, hi in domain]
    x, y, z = np.meshgrid(*axes, indexing="ij")
    origin = tuple(float(lo) for lo, _ in domain)
    spacing = tuple((float(hi) - float(lo)) / (n - 1) for lo, hi in domain)
    return x, y, z, origin, spacing


def fingerprint(expr: Expr, domain, iso: float = 0.0, params: ViabilityParams | None = None,
                *, curvatures: bool = True) -> Fingerprint:
    """The fingerprint of the surface ``expr = iso`` in ``domain``.

    Parameters
    ----------
    expr : ga.Expr
    domain : ((xmin, xmax), (ymin, ymax), (zmin, zmax))
        World units.
    iso : float, default: 0.0
    params : ViabilityParams, optional
        ``grid``, ``image`` and ``plane_points`` sizes.
    curvatures : bool, default: True
        Compute the normals and curvatures at the hits (:func:`hit_curvatures`, most of the
        cost); False leaves them empty – the screen asks for them only when its plane rule
        needs them.

    Returns
    -------
    Fingerprint
    """
    params = params or ViabilityParams()
    n, size = int(params.grid), int(params.image)
    x, y, z, origin, spacing = _lattice(domain, n)
    with np.errstate(all="ignore"):
        values = np.asarray(evaluate(expr, x, y, z), dtype=np.float32).reshape(n, n, n)
    above = values > iso
    inside = ~above
    if inside.mean() > 0.5:
        inside = ~inside
    if not (above.any() and (values <= iso).any()):
        # No transverse cell, so no ray can hit: the render would only confirm the empty frame.
        empty = np.zeros((size, size), bool)
        return Fingerprint(inside, empty, np.zeros(empty.shape), np.zeros((0, 3)), False)
    volume = dsr.Volume(values, origin, spacing)
    camera = fit_camera(volume, replace(generation_settings(n, size), iso=float(iso)))
    with kernel_guard():
        result = dsr.render(volume, camera, iso=iso, outputs=("depth", "hit_mask"))
    hits = np.asarray(result.hit_mask, bool)
    depth = np.zeros(hits.shape)
    normals, curv, points = np.zeros((0, 3)), np.zeros(0), np.zeros((0, 3))
    if hits.any():
        d = np.asarray(result.depth, float)[hits]
        span = float(d.max() - d.min())
        depth[hits] = (d - d.min()) / span if span > 0 else 0.0
        points = result.world_points()[hits]
        points = points[_even_subsample(len(points), int(params.plane_points))]
        if curvatures:
            normals, curv = hit_curvatures(expr, points, domain, iso)
    return Fingerprint(inside, hits, depth, normals, is_closed(values, iso), curv, points)


def _even_subsample(n: int, most: int) -> np.ndarray:
    # Evenly spread indices (deterministic): the hits come in image order, so this keeps every
    # part of the picture.
    if n <= most:
        return np.arange(n)
    return np.unique(np.linspace(0, n - 1, most).round().astype(np.intp))


#: Offsets of the 19-point stencil of :func:`hit_curvatures` (in steps): the centre, ±e_i, and
#: the four diagonal neighbours of each pair of axes.
_PAIRS = ((0, 1), (0, 2), (1, 2))
_STENCIL = np.vstack([np.zeros((1, 3)), np.eye(3), -np.eye(3)]
                     + [np.array([[a, b] for a in (1, -1) for b in (1, -1)], float) @ np.eye(3)[[i, j]]
                        for i, j in _PAIRS])


#: Steps of :func:`hit_curvatures`, in units of the box's shortest side: the Newton steps'
#: gradient, and the 19-point stencils of the curvature.  One step does not suit every hit: next
#: to a pole the field changes on the scale of the hit's distance to it, and the differences of
#: ``z/x`` near ``x = 0`` at 1/1000 of the box call a pencil of planes curved (issue 12: a stack
#: of near-pole planes passed the screen that way), while at 1e-7 rounding in large terms does.
#: Both errors only add to the norm of a flat surface's shape operator (zero): a smaller step's
#: estimate replaces a larger one's when it is less than half of it; on a curved surface away
#: from poles they agree, and the largest step's (the least rounded) stands.  The Newton steps'
#: gradient needs no second differences, so its step is small: at 1/1000 of the box its
#: differences straddled a pole 0.02 away and sent the hit to a root on the pole's far side.
NEWTON_STEP = 1e-5
CURVATURE_STEPS = (1e-3, 1e-5, 1e-7)

#: A hit from which Newton's residual distance |f − τ|/|∇f| has not shrunk after its steps is
#: not near a zero of f, whatever the distance moved: at a pole ``a/y`` Newton doubles |y| (the
#: residual grows), at a root of any multiplicity m it shrinks by (1 − 1/m) or faster.  Below
#: this many box sides the residual counts as converged (rounding).
CONVERGED = 1e-8


def hit_curvatures(expr: Expr, points: np.ndarray, domain, iso: float = 0.0, *, program=None
                   ) -> tuple[np.ndarray, np.ndarray]:
    """Unit normals and scaled curvatures of the surface ``expr = iso`` near ``points``.

    Each point is first moved onto the surface by two Newton steps along the gradient (a DSR
    hit interpolates between samples, and the level set through a point just off ``x*y = 0`` is a
    sharply curved hyperbola, not the plane).  There the field's gradient g and Hessian H are
    central differences (19 points, at each step of :data:`CURVATURE_STEPS` of the box's
    shortest side; a smaller step's norm is kept when it halves a larger one's, see there).
    With n = g/|g| and P = I − n nᵀ, S = P H P / |g| is the shape operator of the level set – a
    property of the surface, not of how its field is written: zero on any plane, whatever f
    does off it (``x*y`` on ``x = 0``, ``(x−3)³``, ``y²/z² − 1``).  Its Frobenius norm is
    sqrt(κ₁² + κ₂²) of the principal curvatures.

    A hit is *lost* (NaN curvature) when Newton did not find a zero of f near it: its residual
    distance ``|f − τ| / |∇f|`` did not shrink over the steps (:data:`CONVERGED`; a sign change
    across a pole, which Newton walks away from), or it moved more than 5 % of the box.

    Parameters
    ----------
    expr : ga.Expr
    points : ndarray, shape (m, 3)
        World points on or near the surface (a render's hits).
    domain : ((xmin, xmax), (ymin, ymax), (zmin, zmax))
        The box: it sets the steps and the scale.
    iso : float, default: 0.0
    program : dsr.Tape, optional
        ``expr``'s compiled program: the field is then evaluated in compiled code (within an
        ulp of ``ga.evaluate``; twice as fast on a tree of a hundred nodes).

    Returns
    -------
    normals : ndarray, shape (k, 3)
        Unit normals where the gradient is finite and non-zero (k <= m).
    curvatures : ndarray, shape (k,)
        ``|S|_F`` times the box's longest side (dimensionless); NaN where the Hessian is not
        finite or Newton found no zero near the point (a pole, a vanishing gradient).
    """
    p = np.asarray(points, float).reshape(-1, 3)
    sides = [float(hi) - float(lo) for lo, hi in domain]
    newton = NEWTON_STEP * min(sides)
    m = len(p)
    if m == 0:
        return np.zeros((0, 3)), np.zeros(0)
    start = p.copy()
    with np.errstate(all="ignore"):
        residual = None
        for _ in range(2):
            v, g = _values_and_gradient(expr, p, newton, _STENCIL[:7], program)
            if residual is None:
                residual = np.abs(v[0] - iso) / np.linalg.norm(g, axis=1)
            p = p - ((v[0] - iso) / np.einsum("ij,ij->i", g, g))[:, None] * g
        # One evaluation for every stencil: the centre, then 18 offsets per step.
        steps = [s * min(sides) for s in CURVATURE_STEPS]
        offsets = np.vstack([np.zeros((1, 3))] + [s * _STENCIL[1:] for s in steps])
        q = (p[None, :, :] + offsets[:, None, :]).reshape(-1, 3)
        values = _field(expr, program, q).reshape(len(offsets), m)
        g, curv = None, np.full(m, np.nan)
        for k, step in enumerate(steps):
            v = np.vstack([values[:1], values[1 + 18 * k: 19 + 18 * k]])
            gk, ck = _shape_norm(v, step)
            g = gk if g is None else g  # the normal from the largest step (least rounding)
            # A smaller step replaces the estimate only when it halves it: truncation next to
            # a pole overstates by far more, while rounding moves a curved surface's value by
            # a fraction of a per cent either way (the larger step is exact to 1e-5 there).
            better = np.isfinite(ck) & ~(ck >= 0.5 * curv)
            curv = np.where(better, ck, curv)
        length = np.linalg.norm(g, axis=1)
        ok = np.isfinite(length) & (length > 0)
        n = g[ok] / length[ok, None]
        curv = curv[ok] * max(sides)
        # A hit is within a cell of the surface: a longer Newton path went somewhere else.
        moved = np.linalg.norm(p - start, axis=1)[ok]
        left = (np.abs(values[0] - iso) / length)[ok]
        converged = (left < residual[ok]) | (left <= CONVERGED * min(sides))
    far = ~(moved <= 0.05 * min(sides)) | ~converged
    return n, np.where(np.isfinite(curv) & ~far, curv, np.nan)


def _shape_norm(v: np.ndarray, step: float) -> tuple[np.ndarray, np.ndarray]:
    # The central-difference gradient and |P H P| / |g| (1/world units) from the 19 values of
    # _STENCIL at one step; NaN where they are not finite.
    g = (v[1:4] - v[4:7]).T / (2 * step)
    m = v.shape[1]
    hess = np.empty((m, 3, 3))
    for i in range(3):
        hess[:, i, i] = (v[1 + i] - 2 * v[0] + v[4 + i]) / step**2
    for k, (i, j) in enumerate(_PAIRS):
        pp, pm, mp, mm = v[7 + 4 * k: 11 + 4 * k]
        hess[:, i, j] = hess[:, j, i] = (pp - pm - mp + mm) / (4 * step**2)
    length = np.linalg.norm(g, axis=1)
    n = g / length[:, None]
    proj = np.eye(3)[None] - n[:, :, None] * n[:, None, :]
    shape = proj @ hess @ proj / length[:, None, None]
    norm = np.linalg.norm(shape.reshape(-1, 9), axis=1)
    return g, np.where(np.isfinite(norm), norm, np.nan)


def _values_and_gradient(expr: Expr, p: np.ndarray, step: float, stencil: np.ndarray, program=None):
    # The field at p + step * stencil (rows: stencil points) and the central-difference gradient.
    q = (p[None, :, :] + step * stencil[:, None, :]).reshape(-1, 3)
    v = _field(expr, program, q).reshape(len(stencil), len(p))
    return v, (v[1:4] - v[4:7]).T / (2 * step)


def _field(expr: Expr, program, q: np.ndarray) -> np.ndarray:
    # f at the points q (n, 3), float64: by ga, or by the tree's compiled program when given.
    if program is not None:
        return dsr.evaluate_tape(program, q[:, 0], q[:, 1], q[:, 2])
    return np.asarray(evaluate(expr, q[:, 0], q[:, 1], q[:, 2]), float)


def is_flat(curvatures: np.ndarray, *, tolerance: float = 0.25, share: float = 0.9) -> bool:
    """Rule (c): True when ``share`` of the finite ``curvatures`` (:func:`hit_curvatures`) are
    below ``tolerance`` – a plane or a union of planes.  No finite curvature: not flat (there is
    nothing to judge).

    Parameters
    ----------
    curvatures : ndarray, shape (m,)
        Scaled curvatures (dimensionless).
    """
    c = np.asarray(curvatures, float).ravel()
    c = c[np.isfinite(c)]
    if len(c) == 0:
        return False
    return bool(np.count_nonzero(c < float(tolerance)) >= float(share) * len(c))


def hit_normals(expr: Expr, result, domain) -> np.ndarray:
    """Unit normals of ``expr`` at the hit points of a DSR render (``dsr.RenderResult``).

    Central differences of the field itself at the hits (step 1/1000 of the box), not the
    lattice's gradients, so that the normals of a plane stay exact next to a pole or where two
    planes cross.

    Returns
    -------
    ndarray, shape (n, 3)
        One unit vector per hit pixel with a finite, non-zero gradient.
    """
    hits = np.asarray(result.hit_mask, bool)
    if not hits.any():
        return np.zeros((0, 3))
    step = 1e-3 * min(float(hi) - float(lo) for lo, hi in domain)
    return _field_normals(expr, result.world_points()[hits], step)


def _field_normals(expr: Expr, points: np.ndarray, step: float) -> np.ndarray:
    # Central differences of the field itself at the hit points (one evaluation of 6 n points):
    # the coarse lattice's gradients blur the normals near a pole or where two planes cross,
    # which would hide a union of planes.
    n = len(points)
    offsets = np.repeat(np.vstack([np.eye(3), -np.eye(3)]) * step, n, axis=0)
    p = np.tile(points, (6, 1)) + offsets
    with np.errstate(all="ignore"):
        v = np.asarray(evaluate(expr, p[:, 0], p[:, 1], p[:, 2]), float).reshape(6, n)
    g = (v[:3] - v[3:]).T
    length = np.linalg.norm(g, axis=1)
    ok = np.isfinite(length) & (length > 0)
    return g[ok] / length[ok, None]


def silhouette_iou(a: np.ndarray, b: np.ndarray) -> float:
    """Intersection over union of two boolean masks (1.0 for two empty ones).

    Parameters
    ----------
    a, b : ndarray of bool, same shape
    """
    a, b = np.asarray(a, bool), np.asarray(b, bool)
    union = int(np.count_nonzero(a | b))
    return 1.0 if union == 0 else int(np.count_nonzero(a & b)) / union


def _dilated(mask: np.ndarray) -> np.ndarray:
    out = mask.copy()
    out[1:, :] |= mask[:-1, :]
    out[:-1, :] |= mask[1:, :]
    out[:, 1:] |= mask[:, :-1]
    out[:, :-1] |= mask[:, 1:]
    return out


def _tolerant_overlap(a: np.ndarray, b: np.ndarray, grown_a=None, grown_b=None) -> float:
    # The share of each silhouette's pixels that the other one covers within one pixel: on a
    # 32² image one pixel of framing is a large part of an outline, which plain IoU would count.
    total = int(np.count_nonzero(a)) + int(np.count_nonzero(b))
    if total == 0:
        return 1.0
    grown_a = _dilated(a) if grown_a is None else grown_a
    grown_b = _dilated(b) if grown_b is None else grown_b
    return (int(np.count_nonzero(a & grown_b)) + int(np.count_nonzero(b & grown_a))) / total


def similarity(a: Fingerprint, b: Fingerprint) -> float:
    """How alike two fingerprints are, 0..1: the larger of the sign-grid and the image similarity.

    * sign grid: intersection over union of the (smaller) inside sets;
    * image: the silhouettes' overlap (each one's share of pixels the other covers within one
      pixel) times one minus half the mean depth difference over the common silhouette – two
      tiles that would look the same.
    """
    ia, ib = a._inside_flat, b._inside_flat
    union = int(np.count_nonzero(ia | ib))
    sign = 1.0 if union == 0 else int(np.count_nonzero(ia & ib)) / union
    sil = _tolerant_overlap(a.hits, b.hits, a._grown, b._grown)
    if sil <= sign:
        return sign  # the depth factor is at most 1: the sign grid decides
    both = a.hits & b.hits
    # Half weight on depth: framing on a 20³ lattice shifts depths by a few per cent between two
    # copies of one shape, while different shapes with one outline differ by 20 % and more.
    common = int(np.count_nonzero(both))
    if common == 0:
        return sign
    depth = 1.0 - 0.5 * float(np.sum(np.abs(a.depth - b.depth), where=both)) / common
    return max(sign, sil * depth)


def similarities(fp: Fingerprint, others: Sequence[Fingerprint]) -> np.ndarray:
    """:func:`similarity` of ``fp`` with each of ``others`` at once (the screen's inner loop).

    Returns
    -------
    ndarray of float, shape (len(others),)
    """
    if not others:
        return np.zeros(0)
    inside = np.stack([o._inside_flat for o in others])
    hits = np.stack([o.hits.ravel() for o in others])
    grown = np.stack([o._grown.ravel() for o in others])
    depth = np.stack([o.depth.ravel() for o in others])
    return _similarities(fp, inside, hits, grown, depth)


def _similarities(fp: Fingerprint, inside, hits, grown, depth) -> np.ndarray:
    union = np.count_nonzero(inside | fp._inside_flat, axis=1)
    common_inside = np.count_nonzero(inside & fp._inside_flat, axis=1)
    sign = np.where(union == 0, 1.0, common_inside / np.maximum(union, 1))
    h, g = fp.hits.ravel(), fp._grown.ravel()
    total = fp._count + np.count_nonzero(hits, axis=1)
    covered = np.count_nonzero(h & grown, axis=1) + np.count_nonzero(hits & g, axis=1)
    sil = np.where(total == 0, 1.0, covered / np.maximum(total, 1))
    both = hits & h
    common = np.count_nonzero(both, axis=1)
    diff = np.sum(np.abs(depth - fp.depth.ravel()), axis=1, where=both)
    image = np.where(common == 0, 0.0, sil * (1.0 - 0.5 * diff / np.maximum(common, 1)))
    return np.maximum(sign, image)


def is_closed(values: np.ndarray, iso: float = 0.0) -> bool:
    """True when the surface has transverse cells and none of them touches the grid's faces.

    Parameters
    ----------
    values : ndarray, shape (nx, ny, nz)
        Samples of the field on a lattice (a ``dsr.Volume``'s values).
    iso : float, default: 0.0
    """
    v = np.asarray(values)
    above = v > iso
    below = v <= iso  # NaN is neither: a cell with a NaN is never transverse (dsr's rule)
    shape = tuple(s - 1 for s in v.shape)
    any_above = np.zeros(shape, bool)
    any_below = np.zeros(shape, bool)
    for di in (0, 1):
        for dj in (0, 1):
            for dk in (0, 1):
                sl = (slice(di, di + shape[0]), slice(dj, dj + shape[1]), slice(dk, dk + shape[2]))
                any_above |= above[sl]
                any_below |= below[sl]
    transverse = any_above & any_below
    if not transverse.any():
        return False
    shell = np.ones(shape, bool)
    shell[1:-1, 1:-1, 1:-1] = False
    return not transverse[shell].any()


def surface_kind(values: np.ndarray, iso: float = 0.0) -> str:
    """``"closed"``, ``"cut"`` (by the box) or ``"empty"`` for a lattice of samples."""
    v = np.asarray(values)
    if not (np.any(v > iso) and np.any(v <= iso)):
        return "empty"
    return "closed" if is_closed(v, iso) else "cut"


def tile_badge(tile) -> str:
    """``"closed"``, ``"cut"`` or ``""`` for a rendered tile (:class:`~workbench.render.generation.Tile`).

    Uses the tile's volume only if it is here already (never voxelises: a remote tile has none
    until the mesh view asks for it); ``""`` without one or for an empty volume.
    """
    volume = getattr(tile, "voxelised", None)
    if volume is None:
        return ""
    kind = surface_kind(volume.values, float(getattr(getattr(tile, "result", None), "iso", 0.0) or 0.0))
    return "" if kind == "empty" else kind


def is_planar(normals: np.ndarray, *, tolerance: float = 6.0, directions: int = 3,
              share: float = 0.9) -> bool:
    """True when ``share`` of the unit ``normals`` lie within ``tolerance`` degrees of at most
    ``directions`` directions (a normal and its opposite are one direction).

    The first plane rule, no longer the screen's (:func:`is_flat` is): it misses unions of
    planes in more than ``directions`` directions and refuses gently curved sheets and flat
    ellipsoids, whose normals stay within the tolerance.

    Greedy: the direction shared by most normals is taken first, then the next among the rest.

    Parameters
    ----------
    normals : ndarray, shape (n, 3)
        Unit vectors (an empty array is not planar: there is no surface to judge).
    """
    n = np.asarray(normals, float).reshape(-1, 3)
    if len(n) == 0:
        return False
    cos_tol = math.cos(math.radians(float(tolerance)))
    left = n
    # A subsample picks candidate directions (a 32² image has up to 1024 normals).
    for _ in range(int(directions)):
        if len(left) <= (1.0 - share) * len(n):
            return True
        candidates = left[:: max(1, len(left) // 64)]
        close = np.abs(candidates @ left.T) >= cos_tol
        best = candidates[int(np.argmax(close.sum(axis=1)))]
        left = left[np.abs(left @ best) < cos_tol]
    return len(left) <= (1.0 - share) * len(n)


#: Rule (b) at the hits: more than this share of the fingerprint's hits without a zero of the
#: field close by (:func:`hit_curvatures` NaN) – the picture is mostly a pole.
POLE_HITS = 0.5

#: :attr:`ga.breeding.Verdict.cost` of a repeat (the other hard refusals cost 1): when every draw
#: of a line is refused, a child that looks like another is kept before one that shows nothing,
#: a plane or poles.
REPEAT_COST = 0.5

#: Grid of :func:`pole_report` and :func:`pole_only_surface` by default: fine enough that a real
#: root beside a pole has cells of its own, and that the fragments a 40³ tile shows next to a
#: pole sheet show (at 24³ half of them merged or vanished).  The screen judges rules (b) and
#: (e) on the child's tile volume instead (:attr:`Screen.grid`, 40³ by default): the fragments
#: it counts are its tile's, and the volume is voxelised once for every rule and the tile.
POLE_GRID = 32

#: Rule (e): a *fragment* is a connected piece of the surface's cells (26-neighbours, pole cells
#: left out) with fewer than this share of those cells, within :data:`DEBRIS_NEAR` cells of a
#: pole cell.
DEBRIS_SIZE = 0.02
DEBRIS_NEAR = 2


@dataclass(frozen=True)
class PoleReport:
    """What the pole rule finds on a :data:`POLE_GRID`³ voxelisation (:func:`pole_report`).

    Attributes
    ----------
    crossing : int
        Transverse cells (the cells a voxel renderer could draw).
    poles : int
        Those of them that are pole cells (``dsr.pole_cells``, the rule of :mod:`ga.poles`).
    fragments : int
        Fragments next to poles: connected pieces of the other crossing cells smaller than
        :data:`DEBRIS_SIZE` of them within :data:`DEBRIS_NEAR` cells of a pole cell.
    fragment_cells : int
        Cells in those fragments.
    """

    crossing: int
    poles: int
    fragments: int
    fragment_cells: int

    @property
    def pole_only(self) -> bool:
        """Rule (b): there are crossing cells and every one is a pole cell."""
        return self.crossing > 0 and self.poles == self.crossing


def pole_report(expr: Expr, domain, iso: float = 0.0, grid: int = POLE_GRID, *, volume=None) -> PoleReport | None:
    """The pole cells and the fragments beside them of ``expr = iso`` in ``domain``.

    The tree is voxelised on a ``grid``³ lattice (compiled, :func:`dsr.voxelise` of its
    program) and its pole cells come from the compiled rule
    (:func:`workbench.render.tasks.volume_pole_mask`, the cells of :func:`ga.poles.pole_mask`).
    A fragment (rule (e)) is what a 40³ tile shows as specks and scraps around a pole sheet: the
    sign changes of roots that hug the pole within a cell, or of pole cells the rule keeps
    because a root edge shares them, which the grid resolves into small separate pieces.

    Parameters
    ----------
    expr : ga.Expr
    domain : ((xmin, xmax), (ymin, ymax), (zmin, zmax))
    iso : float, default: 0.0
    grid : int, default: :data:`POLE_GRID`
        Voxels per axis.
    volume : dsr.Volume, optional
        ``expr`` voxelised already (:func:`workbench.render.tasks.voxelise_expr`; the screen's
        tile volume): ``grid`` is then its own.

    Returns
    -------
    PoleReport or None
        None for a tree without denominators (a walk over its nodes; nothing evaluated).
    """
    if not has_denominators(expr):
        return None
    if volume is None:
        volume = dsr.voxelise(compile_expr(expr), int(grid), domain)
    crossing = dsr.transverse_cells(volume, iso)
    total = int(np.count_nonzero(crossing))
    if total == 0:
        return PoleReport(0, 0, 0, 0)
    mask = volume_pole_mask(expr, volume, iso)
    if mask is None:
        return PoleReport(total, 0, 0, 0)
    mask = mask & crossing
    poles = int(np.count_nonzero(mask))
    rest = crossing & ~mask
    if poles == 0 or not rest.any():
        return PoleReport(total, poles, 0, 0)
    cube = np.ones((3, 3, 3), bool)
    labels, n = ndimage.label(rest, structure=cube)
    sizes = np.bincount(labels.ravel(), minlength=n + 1)[1:]
    near = ndimage.binary_dilation(mask, structure=cube, iterations=DEBRIS_NEAR)
    touching = np.zeros(n + 1, bool)
    touching[labels[near & rest]] = True
    small = (sizes < DEBRIS_SIZE * int(sizes.sum())) & touching[1:]
    return PoleReport(total, poles, int(np.count_nonzero(small)), int(sizes[small].sum()))


def pole_only_surface(expr: Expr, domain, iso: float = 0.0) -> bool:
    """Rule (b): True when every sign change of ``expr - iso`` in ``domain`` is a pole.

    A sign change across a pole (``1/x`` changes sign at ``x = 0`` without crossing 0) renders
    as a surface unless the renderer masks it.  On a :data:`POLE_GRID`³ grid, the cells the
    surface crosses are compared with the pole cells of the compiled rule
    (:func:`pole_report`; the rule every renderer honours): a child whose crossing cells are all
    pole cells has nothing to show.  A tree without denominators costs one check of its nodes
    and is never refused here.
    """
    report = pole_report(expr, domain, iso)
    return report is not None and report.pole_only


@dataclass(frozen=True, eq=False)
class TileHits:
    """A child rendered as its tile is, on its tile's grid (:func:`tile_hits`).

    Attributes
    ----------
    points : ndarray of float, shape (m, 3)
        The hit points, world units, in image order.
    near_poles : ndarray of bool, shape (m,)
        Whether each hit lies in or next to (26-neighbours) a pole or mixed cell of the grid.
    normals : ndarray of float, shape (m, 3)
        The normals the tile is shaded with (the grid's, unit vectors).
    program : dsr.Tape
        The tree's compiled program (what the volume was sampled with).
    volume : dsr.Volume
        The tile's volume (``grid``³ samples of the tree, as :func:`workbench.render.tasks.voxelise_task`
        makes them).
    """

    points: np.ndarray
    near_poles: np.ndarray
    normals: np.ndarray
    program: object
    volume: object


def tile_hits(expr: Expr, domain, iso: float = 0.0, grid: int = 40, image: int = 64, *, volume=None) -> TileHits:
    """Render ``expr = iso`` as a tile of ``grid``³ voxels is rendered, at ``image``² pixels.

    The same samples (:func:`workbench.render.tasks.voxelise_expr`), pole cells
    (:func:`~workbench.render.tasks.volume_pole_kinds`), framing (the surface's cells without
    the pole cells) and per-hit verification (:func:`~workbench.render.tasks.pole_render_keywords`,
    linear interpolation) as :func:`~workbench.render.tasks.render_equation_task`: these are the
    tile's own hits, on fewer rays.

    Parameters
    ----------
    expr : ga.Expr
    domain : ((xmin, xmax), (ymin, ymax), (zmin, zmax))
        World units.
    iso : float, default: 0.0
    grid : int, default: 40
        Voxels per axis (the session's tile grid).
    image : int, default: 64
        Pixels per side.
    volume : dsr.Volume, optional
        ``voxelise_expr(expr, grid, domain)`` made already.

    Returns
    -------
    TileHits
    """
    if volume is None:
        volume = voxelise_expr(expr, int(grid), domain)
    kinds, program = volume_pole_kinds(expr, volume, iso)
    tape = program if program is not None else dsr.Tape(compile_expr(expr).instructions)
    keywords = pole_render_keywords(kinds, program, "linear", volume)
    settings = replace(generation_settings(int(grid), int(image)), iso=float(iso))
    camera = fit_camera(volume, settings, None if kinds is None else kinds == dsr.poles.POLE)
    with kernel_guard():
        result = dsr.render(volume, camera, iso=iso, outputs=("depth", "hit_mask", "normals"), **keywords)
    hit = np.asarray(result.hit_mask, bool)
    points, normals = result.world_points()[hit], np.asarray(result.normals, float)[hit]
    if kinds is None or len(points) == 0:
        return TileHits(points, np.zeros(len(points), bool), normals, tape, volume)
    # The 27 cells around each hit's cell (a padded grid: no bounds tests), not a dilation of
    # the whole grid – a tile has some 1000 hits and 60,000 cells.
    flagged = np.pad(kinds != dsr.poles.NO_POLE, 1)
    origin, spacing = np.asarray(volume.origin, float), np.asarray(volume.spacing, float)
    cells = np.floor((points - origin) / spacing).astype(np.intp)
    cells = np.clip(cells, 0, np.asarray(kinds.shape) - 1) + 1  # a hit on the box's far faces
    near = np.zeros(len(points), bool)
    for di, dj, dk in itertools.product((-1, 0, 1), repeat=3):
        near |= flagged[cells[:, 0] + di, cells[:, 1] + dj, cells[:, 2] + dk]
    return TileHits(points, near, normals, tape, volume)


#: Rule (f): a hit next to a pole is unresolved when the normal its tile is shaded with is more
#: than this many degrees off the field's own normal there.
FRINGE_ANGLE = 30.0


def fringe_share(expr: Expr, hits: TileHits, domain, *, program=None) -> float:
    """Rule (f): the share of a tile's hits that are *fringe* – next to a pole or mixed cell, and
    shaded with a normal more than :data:`FRINGE_ANGLE` off the surface's.

    A root that hugs a pole (``g + a/h = 0`` where ``g`` is large: ``h = -a/g``, close to the
    pole sheet ``h = 0``) is a real surface, but its field changes sign within a fraction of a
    cell, and the grid draws it as a serrated fringe joined to the shape along the pole seam –
    connected to it, so rule (e) does not see it.  Where the grid resolves the surface its
    interpolated gradient is the field's within a few degrees; in a fringe it points anywhere.
    The field's normal is a central difference of the tree at ``NEWTON_STEP`` of the box.

    Parameters
    ----------
    expr : ga.Expr
    hits : TileHits
        :func:`tile_hits` of ``expr``.
    domain : ((xmin, xmax), (ymin, ymax), (zmin, zmax))
    program : dsr.Tape, optional
        ``expr``'s compiled program (see :func:`hit_curvatures`).

    Returns
    -------
    float
        0..1 (0 without hits, or without hits next to poles: nothing is evaluated then).
    """
    near = np.flatnonzero(hits.near_poles)
    if len(hits.points) == 0 or len(near) == 0:
        return 0.0
    step = NEWTON_STEP * min(float(hi) - float(lo) for lo, hi in domain)
    p = hits.points[near]
    q = (p[None, :, :] + step * _STENCIL[1:7, None, :]).reshape(-1, 3)
    with np.errstate(all="ignore"):
        v = _field(expr, program, q).reshape(6, len(p))
        g = (v[:3] - v[3:6]).T
        shaded = hits.normals[near]
        cosine = np.abs(np.einsum("ij,ij->i", g, shaded)) / (np.linalg.norm(g, axis=1)
                                                             * np.linalg.norm(shaded, axis=1))
    # NaN (no finite gradient: on the pole itself) counts as unresolved
    off = ~(cosine >= math.cos(math.radians(FRINGE_ANGLE)))
    return float(np.count_nonzero(off)) / len(hits.points)


#: Counter of a refusal whose reason's first word is not its rule's counter.
_COUNTER_OF = {"plane (render)": "plane_render"}


@dataclass
class Screen:
    """The breeder's viability screen (:class:`ga.breeding.Screen`; see the module notes).

    Parameters
    ----------
    params : ViabilityParams
    domain_of : callable (description line) -> domain
        The box a child of that line lives in (its first parent's; a newcomer's is the lead's).
    iso : float, default: 0.0
    known : sequence of (label, ga.Expr, domain)
        Surfaces a child must not repeat: the ranked parents (labels such as ``"parent 3"``).
    pole_check : callable (expr, domain, iso) -> bool, default: :func:`pole_only_surface`
    grid : int, default: 40
        Voxels per axis of the tiles (the session's ``grid``): the grid of the rules judged on
        the child's tile (``ViabilityParams.tile_planes``).

    Attributes
    ----------
    counters : dict
        ``checked``, ``refused``, and refusals per rule (``empty``, ``poles``, ``plane``,
        ``plane_render`` – the plane rule on the tile's own hits –, ``repeat``, ``debris``,
        ``fringes``, ``cut``), ``seconds`` spent fingerprinting and rendering.
    """

    params: ViabilityParams
    domain_of: Callable[[str], tuple]
    iso: float = 0.0
    known: Sequence[tuple[str, Expr, tuple]] = ()
    pole_check: Callable[[Expr, tuple, float], bool] = pole_only_surface
    counters: dict = field(default_factory=dict)
    grid: int = 40

    def __post_init__(self):
        self.counters = {"checked": 0, "refused": 0, "empty": 0, "poles": 0, "plane": 0, "plane_render": 0,
                         "repeat": 0, "debris": 0, "fringes": 0, "cut": 0, "seconds": 0.0}
        self._seen: list[tuple[str, Fingerprint]] = []
        self._last: tuple[Expr, Fingerprint] | None = None
        self._last_volume = None  # (expr, domain, volume) of the last check's tile render
        self._stack = None
        self._taken = 0
        if self.params.repeats:
            for label, expr, domain in self.known:
                self._seen.append((label, self._fingerprint(expr, domain)))

    def _similar_to(self, fp: Fingerprint) -> np.ndarray:
        if self._stack is None or len(self._stack[0]) != len(self._seen):
            others = [o for _, o in self._seen]
            self._stack = (np.stack([o._inside_flat for o in others]),
                           np.stack([o.hits.ravel() for o in others]),
                           np.stack([o._grown.ravel() for o in others]),
                           np.stack([o.depth.ravel() for o in others]))
        return _similarities(fp, *self._stack)

    def _fingerprint(self, expr: Expr, domain) -> Fingerprint:
        start = time.perf_counter()
        fp = fingerprint(expr, domain, self.iso, self.params, curvatures=False)
        self.counters["seconds"] += time.perf_counter() - start
        return fp

    def check(self, expr: Expr, line: str) -> Verdict | None:
        """None when ``expr`` (bred by ``line``) may take a tile, else the :class:`Verdict`."""
        p = self.params
        domain = self.domain_of(line)
        fp = self._fingerprint(expr, domain)
        self._last = (expr, fp)
        self.counters["checked"] += 1
        verdict = None
        if p.empty and fp.pixels < p.min_pixels:
            verdict = Verdict("empty")
        elif p.repeats and self._seen:
            sims = self._similar_to(fp)
            k = int(np.argmax(sims))
            if sims[k] >= p.similarity:
                # A repeat is still a surface: kept before a plane or a pole sliver when every
                # draw of a line is refused (ga.breeding's fallback).
                verdict = Verdict(f"repeat of {self._seen[k][0]}", cost=REPEAT_COST)
        # Curvatures are most of a fingerprint's cost: only for a child that is no repeat.
        if verdict is None and (p.planes or p.poles):
            start = time.perf_counter()
            # In compiled code: the hits' stencils are some 14,000 points of a tree of up to a
            # few hundred nodes (ga.evaluate's NumPy passes cost twice as much there).
            program = dsr.Tape(compile_expr(expr).instructions)
            _, curvatures = hit_curvatures(expr, fp.points, domain, self.iso, program=program)
            self.counters["seconds"] += time.perf_counter() - start
            # Hits from which Newton finds no zero of the field close by are sign changes
            # across a pole: when they are most of the picture, it shows poles (rule b).
            lost = len(fp.points) - int(np.count_nonzero(np.isfinite(curvatures)))
            if p.poles and lost > POLE_HITS * len(fp.points):
                verdict = Verdict("poles")
            elif p.planes and is_flat(curvatures, tolerance=p.plane_curvature, share=p.plane_share):
                verdict = Verdict("plane")
        # The pole rules and the tile rules judge the child's tile volume (voxelised from the
        # tree the tile's Individual holds – canonical constant names –, so that its render finds
        # the volume's pole inputs): the dearest checks go last, one volume for all of them.
        renamed, volume = expr.renamed_constants(), None
        if verdict is None and (p.poles or p.debris):
            start = time.perf_counter()
            report = None
            if p.debris or self.pole_check is pole_only_surface:
                if has_denominators(expr):
                    volume = voxelise_expr(renamed, self.grid, domain)
                    report = pole_report(renamed, domain, self.iso, volume=volume)
            if p.poles and (report is not None and report.pole_only if self.pole_check is pole_only_surface
                            else self.pole_check(expr, domain, self.iso)):
                verdict = Verdict("poles")
            elif p.debris and report is not None and report.fragments >= p.debris_fragments:
                verdict = Verdict("debris")
            self.counters["seconds"] += time.perf_counter() - start
        # The child rendered as its tile will be: the last check, for a child every other rule
        # took (most of them), its volume then kept for the tile's render.
        self._last_volume = None
        tile_planes = p.planes and p.tile_planes
        if verdict is None and (tile_planes or p.fringes):
            start = time.perf_counter()
            tile = tile_hits(renamed, domain, self.iso, self.grid, p.tile_image, volume=volume)
            self._last_volume = (expr, renamed, domain, tile.volume)
            if tile_planes:
                points = tile.points[_even_subsample(len(tile.points), int(p.plane_points))]
                _, curvatures = hit_curvatures(expr, points, domain, self.iso, program=tile.program)
                if is_flat(curvatures, tolerance=p.plane_curvature, share=p.plane_share):
                    verdict = Verdict("plane (render)")
            if verdict is None and p.fringes and fringe_share(expr, tile, domain, program=tile.program) > p.fringe_share:
                verdict = Verdict("fringes")
            self.counters["seconds"] += time.perf_counter() - start
        if verdict is None and p.prefer_closed and not fp.closed:
            verdict = Verdict("cut", soft=True)
        if verdict is not None:
            self.counters["refused"] += 1
            self.counters[_COUNTER_OF.get(verdict.reason, verdict.reason.split()[0])] += 1
        return verdict

    def take(self, expr: Expr, line: str) -> None:
        """``expr`` (bred by ``line``) took the next tile: later children must not repeat it."""
        self._taken += 1
        last = self._last_volume
        if last is not None and last[0] is expr:
            # The tile's render takes the volume the check voxelised (same tree, box and grid).
            offer_volume(last[1], last[2], self.grid, last[3])
        if not self.params.repeats:
            return
        if self._last is not None and self._last[0] is expr:
            fp = self._last[1]
        else:  # an elite, never checked
            fp = self._fingerprint(expr, self.domain_of(line))
        self._seen.append((f"sibling {self._taken}", fp))
