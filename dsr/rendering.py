"""The public renderer: :func:`render` validates, converts once, and calls the numba kernel."""

from __future__ import annotations

import functools
import math
import operator
import threading
import time
import weakref
from dataclasses import dataclass, field

import numpy as np

from . import _layout as _L
from ._counters import COUNTER_NAMES as _COUNTER_NAMES
from ._png import encode_png
from .camera import Camera
from .refine import check_program, refine_pass
from .scene import Scene
from .verify import COUNTER_KEYS as _VERIFY_KEYS
from .verify import check_verify, verify_pass
from .volume import Volume

__all__ = ["render", "RenderResult", "clear_cache", "transverse_box", "OUTPUTS", "METHODS", "BLOCK_SIZE",
           "PARALLEL_MIN_RAYS"]

#: Names accepted by ``render(outputs=...)``.
OUTPUTS = ("rgba", "depth", "normals", "hit_mask")
#: Accuracy modes of ``render(method=...)`` (``"refine"`` needs ``program=``, :mod:`dsr.refine`).
METHODS = ("linear", "exact", "refine")
#: Renders of fewer rays than this run on one thread unless ``threads`` says otherwise.
PARALLEL_MIN_RAYS = 1 << 15
#: Edge, in cells, of the blocks that let empty space be crossed in one step: 4³ = 64 cells, one
#: bit each in the block's int64 occupancy mask.
BLOCK_SIZE = 4


@dataclass(frozen=True, eq=False)
class RenderResult:
    """What :func:`render` returns.  Outputs not asked for are ``None``.

    Attributes
    ----------
    rgba : ndarray of uint8, shape (H, W, 4), or None
        Shaded image, row 0 at the top.  Alpha is 255 on the surface and the background's alpha
        elsewhere (blended by coverage when several samples per pixel are taken).
    depth : ndarray of float32, shape (H, W), or None
        Eye-space distance of the hit along the direction of projection (``Camera.depth_of``,
        world units; the quantity VTK's depth buffer yields), NaN where the ray hit nothing.
    normals : ndarray of float32, shape (H, W, 3), or None
        Unit surface normal at the hit, world space, NaN where nothing was hit.  It is the
        interpolated gradient of the field, so it points towards values ``> iso`` whichever
        side the ray came from; where the gradient vanishes it is ``-ray_direction``.
    hit_mask : ndarray of bool, shape (H, W), or None
        Whether the ray through the pixel centre hit the surface.
    counters : dict of str to int
        Work done: ``rays`` (primary rays cast, including the pixel-centre ray added for depth
        when several colour samples are taken), ``cells_visited`` (cells stepped through in
        blocks that hold surface) and ``transverse_cells`` (those of them that are transverse,
        i.e. had their voxels read and the span test or cubic applied), both over primary and
        shadow rays,
        ``hits`` (pixel-centre rays that hit), ``shadow_rays``, ``normals_evaluated``,
        ``specular_terms``, ``blocks_skipped`` (empty blocks crossed in one step),
        ``samples_per_pixel`` (colour samples per pixel; 1 when no image is asked for),
        ``masked_cells_tested`` (transverse cells looked up in ``cell_mask``; 0 without one),
        ``masked_cells`` (those of them the mask removed) and ``object_order`` (1 when the
        object-order path drew the image – the same bytes as the march, see ``OBJECT_ORDER`` –
        whose ``cells_visited`` counts (cell, pixel) pairs and ``transverse_cells`` span
        tests); with ``method="refine"`` also
        ``refined``, ``refine_kept``, ``refine_rejected`` (hits moved to the true f's root, kept
        for want of a sign change, kept as poles) and ``refine_evaluations`` (point evaluations
        of the program and its gradient).
    camera : Camera
    iso : float
    method : str
    elapsed : float
        Wall time of the render in seconds (everything after the volume exists).
    rows : (first, stop)
        The rows of ``camera``'s image the arrays hold (the whole image unless a band was asked).
    """

    rgba: np.ndarray | None
    depth: np.ndarray | None
    normals: np.ndarray | None
    hit_mask: np.ndarray | None
    counters: dict = field(default_factory=dict)
    camera: Camera | None = None
    iso: float = 0.0
    method: str = "linear"
    elapsed: float = 0.0
    rows: tuple[int, int] | None = None

    def world_points(self) -> np.ndarray:
        """World positions of the hits, (H, W, 3) float64, NaN where nothing was hit."""
        if self.depth is None or self.camera is None:
            raise ValueError("world_points needs the depth output")
        origins, directions = self.camera.rays()
        if self.rows is not None:
            origins, directions = origins[self.rows[0] : self.rows[1]], directions[self.rows[0] : self.rows[1]]
        forward = self.camera.frame()[0]
        t = self.depth.astype(np.float64) / (directions @ forward)
        return origins + t[..., None] * directions

    def _repr_png_(self) -> bytes | None:
        """PNG of ``rgba`` for IPython's display protocol (a result shows itself in a notebook)."""
        return None if self.rgba is None else encode_png(self.rgba)


@functools.lru_cache(maxsize=1)
def _default_scene() -> Scene:
    return Scene()  # immutable: built once


def _outputs(outputs) -> tuple[str, ...]:
    if outputs is None:
        return OUTPUTS
    if isinstance(outputs, str):
        outputs = (outputs,)
    outputs = tuple(outputs)
    bad = [o for o in outputs if o not in OUTPUTS]
    if bad or not outputs:
        raise ValueError(f"outputs must be a non-empty subset of {OUTPUTS}, got {outputs!r}")
    return outputs


def _light_table(scene: Scene) -> np.ndarray:
    table = np.zeros((len(scene.lights), _L.NLIGHT), dtype=np.float64)
    for row, light in zip(table, scene.lights):
        row[_L.L_KIND] = _L.LIGHT_KINDS.index(light.kind)
        if light.kind == "directional":
            row[_L.L_VEC : _L.L_VEC + 3] = light.direction
        elif light.kind == "point":
            row[_L.L_VEC : _L.L_VEC + 3] = light.position
        row[_L.L_RGB : _L.L_RGB + 3] = np.asarray(light.colour) * light.intensity
        row[_L.L_SHADOWS] = 1.0 if light.casts_shadows else 0.0
    return table


def _material_array(scene: Scene) -> np.ndarray:
    m = scene.material
    out = np.empty(_L.NMATERIAL, dtype=np.float64)
    out[_L.M_AMBIENT] = m.ambient
    out[_L.M_DIFFUSE] = m.diffuse
    out[_L.M_SPECULAR] = m.specular
    out[_L.M_EXPONENT] = m.exponent
    out[_L.M_COLOUR : _L.M_COLOUR + 3] = m.colour
    out[_L.M_BACK : _L.M_BACK + 3] = m.back_colour
    out[_L.M_SPECULAR_COLOUR : _L.M_SPECULAR_COLOUR + 3] = m.specular_colour
    return out


def _cell_mask(cell_mask, volume: Volume) -> np.ndarray | None:
    """``cell_mask`` as a C-ordered uint8 array of the volume's cells (a view where possible)."""
    if cell_mask is None:
        return None
    mask = np.asarray(cell_mask)
    cells = tuple(n - 1 for n in volume.shape)
    if mask.dtype not in (np.bool_, np.uint8):
        raise TypeError(f"cell_mask must be a bool or uint8 array, got dtype {mask.dtype}")
    if mask.shape != cells:
        raise ValueError(f"cell_mask must have the shape of the volume's cells {cells}, "
                         f"got {mask.shape}")
    mask = np.ascontiguousarray(mask)
    return mask.view(np.uint8) if mask.dtype == np.bool_ else mask


def _row_band(rows, height: int) -> tuple[int, int]:
    if rows is None:
        return 0, height
    try:
        first, stop = (operator.index(r) for r in rows)  # int() would truncate 0.5 to row 0
        if any(isinstance(r, (bool, np.bool_)) for r in rows):
            raise TypeError
    except (TypeError, ValueError):
        raise ValueError(f"rows must be two integers (first, stop), got {rows!r}") from None
    if not 0 <= first < stop <= height:
        raise ValueError(f"rows must satisfy 0 <= first < stop <= {height}, got {rows!r}")
    return first, stop


@functools.lru_cache(maxsize=32)
def _interleaved_rows(first: int, height: int, nthreads: int) -> np.ndarray:
    # prange hands each thread one contiguous chunk; interleaving the rows gives every thread a
    # fair share of the surface whatever its position in the image.  Cached (never written to):
    # every render of one image size asks for the same order.
    return first + np.concatenate([np.arange(p, height, nthreads) for p in range(nthreads)]).astype(np.int64)


def _scene_arrays(scene: Scene):
    try:
        return _cached_scene_arrays(scene)
    except TypeError:  # a scene holding something unhashable: build the arrays afresh
        return _cached_scene_arrays.__wrapped__(scene)


@functools.lru_cache(maxsize=16)
def _cached_scene_arrays(scene: Scene):
    """``(lights, material, background)`` float64 arrays of ``scene`` for the kernel, cached per
    scene (scenes are immutable values): a new view of the same scene – the live inspector, a
    generation of tiles – rebuilds none of them.  Never written to; not flagged read-only, as
    numba would compile the kernel again for read-only arrays."""
    return _light_table(scene), _material_array(scene), np.asarray(scene.background, dtype=np.float64)


#: One sample per pixel: its (pattern, weights) for the kernel, shared by every such render.
_ONE_SAMPLE = (np.full((1, 1, 2), 0.5), np.ones(1))
_NO_COLOUR = (np.full((1, 1, 2), 0.5), np.zeros(1))


# Per-volume acceleration data, reused by every render of the same Volume (new views, other
# scenes): the occupancy masks and box of the last iso value and, once a second iso value has
# been asked for, the block min/max that make the masks of further iso values cheap.  Volumes
# are immutable (read-only values), so an entry cannot go stale; it dies with its volume.
_CACHE: "weakref.WeakKeyDictionary[Volume, tuple]" = weakref.WeakKeyDictionary()


def clear_cache() -> None:
    """Forget the per-volume acceleration data that renders reuse (for timing a "new surface"),
    and the calling thread's scratch arrays."""
    _CACHE.clear()
    _SCRATCH.__dict__.pop("arrays", None)


def _volume_acceleration(volume: Volume, values: np.ndarray, iso: float, block: int):
    # Renders may run in several threads at once: every entry is an immutable tuple
    # ``(block, minmax or None, (iso, masks, box))`` replaced in one assignment and read once,
    # so a thread never mixes one iso value's masks with another's.
    entry = _CACHE.get(volume)
    if entry is not None and entry[0] == block and entry[2][0] == iso:
        return entry[2][1], entry[2][2]
    if entry is None or entry[0] != block:
        # A new surface: the masks straight from the voxels in one pass (dsr._kernels.occupancy),
        # cheaper than the block min/max alone (docs/performance.md, "serial8").
        minmax = None
        masks, box = _acceleration(values, iso, block)
    else:
        # Another iso value of a volume rendered before: the block min/max (computed once, by
        # the second iso value) leave only the blocks that bracket the iso value to test.
        from . import _kernels

        minmax = entry[1] if entry[1] is not None else _kernels.block_minmax(values, block)
        masks, box = _acceleration(values, iso, block, minmax)
    _CACHE[volume] = (block, minmax, (iso, masks, box))
    return masks, box


def _acceleration(values: np.ndarray, iso: float, block: int, minmax=None):
    """Per-block occupancy masks (int64, one bit per transverse cell) and the voxel-coordinate
    box ``(lo0, lo1, lo2, hi0, hi1, hi2)`` (int64) of the transverse cells (rays that miss it
    are culled), or ``(masks, None)`` when there are none.

    Without ``minmax`` in one pass over the voxels (:func:`dsr._kernels.occupancy`); with the
    block ``(bmin, bmax)`` of :func:`dsr._kernels.block_minmax`, only for blocks whose voxel
    range brackets ``iso`` (some voxel ``<= iso``, some ``> iso``) – the others cannot hold a
    transverse cell.  The same masks and box either way.
    """
    from . import _kernels

    if block not in (1, 2, 4):
        raise ValueError(f"block size must be 1, 2 or 4, got {block}")
    if minmax is None:
        return _kernels.occupancy(values, block, iso)
    masks = _kernels.block_masks(values, block, *minmax, iso)
    return masks, _kernels.cell_box(masks, block)


def transverse_box(volume: Volume, iso: float):
    """The (cached) exact voxel-coordinate box of the transverse cells of ``volume``, or None."""
    values = np.asfortranarray(volume.values)
    return _volume_acceleration(volume, values, float(iso), BLOCK_SIZE)[1]


def _row_spans(volume: Volume, cand: np.ndarray, box, cam: np.ndarray, H: int, W: int) -> np.ndarray:
    """(H, 2) int64: per row the columns ``[col0, col1)`` whose rays can meet an occupied block
    (the union of the blocks' projected rectangles, a pixel of margin); the whole image when a
    block corner is not in front of the eye (the projection is then unbounded).  Not used by
    :func:`render` since the tiles' pixel boxes (they cull the same rays and more, see
    docs/performance.md); kept for ``python -m bench.start_depths`` and its tests."""
    from . import _kernels

    spans = np.empty((H, 2), dtype=np.int64)
    spans[0, 1] = W
    if not _kernels.row_spans(cand, BLOCK_SIZE.bit_length() - 1, box,
                              np.asarray(volume.origin, np.float64),
                              np.asarray(volume.spacing, np.float64), cam, spans):
        spans[:, 0] = 0
        spans[:, 1] = W
    return spans


@functools.lru_cache(maxsize=32)
def _whole_rows(H: int, W: int) -> np.ndarray:
    """(H, 2) int64 spans ``[0, W)``: the image kernel's per-row spans, left open – the tiles' pixel
    boxes of the transverse cells' rectangles (:func:`_start_depths`) cull within the blocks' row
    spans (:func:`_row_spans`), so computing those too cost more than they culled.  Cached (never
    written to) like the row order."""
    spans = np.empty((H, 2), dtype=np.int64)
    spans[:, 0] = 0
    spans[:, 1] = W
    return spans


def _start_depths(volume: Volume, cand: np.ndarray, box, cam: np.ndarray, H: int, W: int) -> np.ndarray:
    """(ceil(H/8), ceil(W/8), 6) float64: per 8×8 tile of pixels the eye-space depths outside
    which none of its rays can meet a transverse cell (``(+inf, -inf)``: none can – the tile
    takes the background without rays; ``(-inf, +inf)``: unknown), then the columns and the
    rows (two pairs ``[lo, hi)``, image pixels) outside which none of its rays can."""
    from . import _kernels

    t = 1 << _kernels.TILE_SHIFT
    tiles = np.empty(((H + t - 1) // t, (W + t - 1) // t, 6), dtype=np.float64)
    _kernels.cell_depths(cand, BLOCK_SIZE.bit_length() - 1, np.asarray(volume.origin, np.float64),
                         np.asarray(volume.spacing, np.float64), cam, H, W, tiles, _kernels.TILE_SHIFT)
    return tiles


_SCRATCH = threading.local()


def _scratch(band: int, W: int, depth_scratch: bool, hit_scratch: bool):
    """``(depth, hit)`` arrays for a ``band × W`` render: fresh ones for the outputs it returns,
    and this thread's scratch arrays (kept from its last such render, replaced when the size
    changes) for those it does not.

    Freshly allocated pages cost a page fault and zeroing on their first write, and the
    kernels write every pixel of both arrays: at 500² their 1.25 MB cost ~0.3 ms, 2 % of a
    one-thread render (docs/performance.md, "per-hit cost").  Per thread, as renders run in
    several threads at once; a render never runs inside another on the same thread.
    """
    kept = getattr(_SCRATCH, "arrays", None)
    if (depth_scratch or hit_scratch) and (kept is None or kept[0].shape != (band, W)):
        kept = (np.empty((band, W), dtype=np.float32), np.empty((band, W), dtype=bool))
        _SCRATCH.arrays = kept
    depth = kept[0] if depth_scratch else np.empty((band, W), dtype=np.float32)
    hit = kept[1] if hit_scratch else np.empty((band, W), dtype=bool)
    return depth, hit


#: Which renders take the object-order path (dsr/_splat_kernels.py): ``"auto"`` where it pays
#: (:func:`_object_order_pays`), ``"always"`` wherever it applies, ``"never"``.  Both paths draw
#: the same bytes; tests and ``python -m bench.render --only splat`` switch it to compare them.
OBJECT_ORDER = "auto"
#: Object order pays while the view has at most this many transverse cells per pixel rendered:
#: its per-view binning is per cell and serial (A/B, one thread's CPU time: 0.81-0.96× the
#: march from 20³ to 120³ → 500², 60³ → 1000² and 1920×1080, 40³ → 200² – 0.003 to 0.13 cells
#: a pixel; 1.10-1.20× at 256³ → 500², 0.59; docs/performance.md, "object-order DSR").  Re-measured
#: with the vectorised (cell, pixel) test: 0.75-0.95× up to 120³, still 1.17-1.34× at 256³ → 500²
#: ("object order, vectorised"), so the threshold stays between 0.13 and 0.59.
OBJECT_ORDER_CELLS_PER_PIXEL = 0.25


def _object_order_pays(cand: np.ndarray, pixels: int) -> bool:
    # The transverse cells are the set bits of the masks: counted once per masks array (the
    # cached one of a volume and iso value serves every new view).
    global _CELL_COUNT
    ref, n = _CELL_COUNT
    if ref() is not cand:
        n = int(np.bitwise_count(cand.ravel(order="K")).sum())
        _CELL_COUNT = (weakref.ref(cand), n)  # one tuple, replaced whole: safe across threads
    return n <= OBJECT_ORDER_CELLS_PER_PIXEL * pixels


_CELL_COUNT = (lambda: None, 0)  # (weak reference to the last masks counted, their cells)


def _not_a_volume(obj) -> str:
    # dsr never imports VTK or PyVista; recognise their images by their class's module to say
    # where the conversion lives.
    kind = type(obj)
    text = f"volume must be a dsr.Volume, got {kind.__name__}"
    if kind.__module__.split(".")[0] in ("pyvista", "vtkmodules", "vtk"):
        text += (" (a VTK/PyVista image: convert it with workbench.vtk.as_volume(grid), or add it"
                 " to a plotter with workbench.vtk.add_dsr(plotter, grid))")
    return text


def render(
    volume: Volume,
    camera: Camera,
    scene: Scene | None = None,
    *,
    iso: float = 0.0,
    method: str = "linear",
    outputs=None,
    threads: int | None = None,
    rows: tuple[int, int] | None = None,
    cell_mask: np.ndarray | None = None,
    program=None,
    gradient=None,
    verify=None,
) -> RenderResult:
    """Direct Surface Rendering of the iso-surface ``f = iso`` of a volume (Jones, section 2).

    For each pixel a ray is cast and marched through the grid's cells by a 3-D DDA until it
    finds a transverse cell (equation 1: among its eight voxels some are ``> iso`` and some
    ``<= iso``; a cell with a NaN voxel never is).  Within it the ray meets the surface:

    * ``method="linear"`` – exactly the paper's method: the field at the entry and exit points
      α and β on the cell's facets (bilinear interpolation of the facet's voxels), the span test
      ``F(α) <= iso < F(β)`` or ``F(β) <= iso < F(α)``, and the hit γ by linear interpolation
      between them (equation 2).  A ray that enters and leaves the surface within one cell (both
      ends on one side) is missed.
    * ``method="exact"`` – the first root of the trilinear interpolant along the ray inside the
      cell: a cubic in the ray parameter (Parker et al. 1998; Marmitt et al. 2004), split at its
      extrema into monotone pieces and refined by bisection.  Finds the double crossings
      ``linear`` misses and lies exactly on the trilinear surface that VTK's volume mapper and
      a fine marching-cubes mesh approximate.
    * ``method="refine"`` – ``linear``'s transverse cell and hit, then finished on the true field:
      safeguarded secant (Illinois) steps on ``program`` along the ray around the hit, the
      bracket checked on the true f (no sign change there: the interpolated hit is kept and
      counted), the normal from the symbolic ``gradient`` (:mod:`dsr.refine`; counters
      ``refined``, ``refine_kept``, ``refine_rejected``, ``refine_evaluations``).  With
      ``scene.samples > 1`` the colour stays ``linear``'s; depth, normals and the mask are refined.

    The normal is the trilinear interpolation of the voxels' central-difference gradients
    (equation 3, divided by the spacing so anisotropic grids shade right; one-sided on the
    grid's faces).  Where that gradient vanishes or is NaN the normal faces the viewer
    (``-ray_direction``).  Shading is two-sided Phong with a Blinn–Phong specular term (see
    :class:`Material`).

    The render simulates only what ``scene`` and ``outputs`` ask for: normals only when an image
    or normals are asked for, shadow rays only towards lights that cast shadows (and only from
    hits those lights illuminate), the specular term only when its coefficient is non-zero, and
    one ray per pixel unless ``scene.samples > 1``.  ``counters`` proves it.

    Where the time goes (per stage, measured against VTK in the same run) is in
    ``docs/performance.md``, generated from ``python -m bench.render`` and
    ``python -m bench.scaling``.

    Parameters
    ----------
    volume : Volume
        The scalar field; float32 or float64 values (used as they are, no copy).
    camera : Camera
        View and image size (``camera.width`` × ``camera.height`` pixels).
    scene : Scene, optional
        Lights, material, background and sampling; ``Scene()`` (one headlight) by default.
    iso : float, default: 0.0
        The iso-value τ.
    method : {"linear", "exact", "refine"}, default: "linear"
        How the hit inside a transverse cell is found (see above).
    outputs : str or sequence of str, optional
        Any of ``"rgba"``, ``"depth"``, ``"normals"``, ``"hit_mask"``; all by default.  Outputs
        not asked for are ``None`` in the result and, where possible, not computed.
    threads : int, optional
        Threads for the rows of the image (at most numba's thread count).  By default all of
        them for renders of at least ``PARALLEL_MIN_RAYS`` rays (32768: 200×200 is parallel)
        and one below, where waking the pool costs about what the second thread saves.  Pass 1
        when rendering many images from several threads yourself.
    rows : (first, stop), optional
        Render only the image rows ``first <= row < stop`` of ``camera``'s image: the result's
        arrays then hold just that band, with exactly the pixels (and jitter pattern) of those
        rows of the whole render – so bands rendered anywhere stitch into the whole image, for
        any camera, perspective included.  Counters count the band's rays only.
    cell_mask : ndarray of bool or uint8, shape (nx - 1, ny - 1, nz - 1), optional
        Cells of the volume (same axis order as ``volume.values``) that are never hit: rays –
        primary and shadow – pass through a flagged (True / non-zero) cell as if it held no
        crossing.  It is folded into a copy of the occupancy bits before the march, so it costs
        one look-up per transverse cell and nothing per ray; without it
        ``counters["masked_cells_tested"]`` is 0.
    program : dsr.Tape, optional
        The field's program (``method="refine"`` only, where it is required): the volume's
        values are its samples.
    gradient : (Tape, Tape, Tape), optional
        Programs of ∂f/∂x, ∂f/∂y, ∂f/∂z for refine's normals (``ga.derivative.gradient``);
        without them the normal is the grid's, at the refined point.
    verify : (Tape, ndarray of uint8 or bool[, (sites, spans)]), optional
        ``(program, kinds)``: the field's program and, per cell (shape of ``cell_mask``), whether
        its hits are to be checked on the true field (non-zero; e.g. the pole and mixed cells of
        ``dsr.pole_cells(..., kinds=True)``; values >= 3: weakly, the grid's hit is kept unless
        a pole is found).  Such a hit is kept – moved to the true root in
        the cell – or, if the cell's sign change is a pole, passed through (:mod:`dsr.verify`;
        methods ``"linear"`` and ``"exact"``; counters ``verify_pixels``, ``verify_tested``,
        ``verify_roots``, ``verify_rejected``, ``verify_evaluations``, ``verify_splits``).  A
        third element, the program's denominators (``ga.poles.pole_sites``), splits the search
        at their zeros and bounds them on the unflagged hit cells
        (:func:`dsr.verify.check_verify`).  Nothing flagged and no denominators: nothing runs.

    Returns
    -------
    RenderResult

    Raises
    ------
    TypeError
        ``volume``, ``camera``, ``scene`` of the wrong type; ``cell_mask`` not bool or uint8.
    ValueError
        A non-finite ``iso``, an unknown ``method`` or output, bad ``threads`` or ``rows``, a
        ``cell_mask`` of another shape than the volume's cells; ``method="refine"`` without a
        ``program``, or a ``program`` / ``gradient`` with another method.

    References
    ----------
    .. [1] M. W. Jones, "Direct surface rendering of general and genetically bred implicit
       surfaces", University of Wales Swansea, section 2 (equations 1-3).
    .. [2] S. Parker, P. Shirley, Y. Livnat, C. Hansen, P.-P. Sloan, "Interactive ray tracing
       for isosurface rendering", IEEE Visualization 1998.
    .. [3] G. Marmitt, A. Kleer, I. Wald, H. Friedrich, P. Slusallek, "Fast and accurate
       ray-voxel intersection techniques for iso-surface ray tracing", VMV 2004.
    .. [4] J. Amanatides, A. Woo, "A fast voxel traversal algorithm for ray tracing",
       Eurographics 1987 (the 3-D DDA).
    .. [5] J. F. Blinn, "Models of light reflection for computer synthesized pictures",
       SIGGRAPH 1977 (the half-vector specular term).

    Examples
    --------
    >>> import dsr
    >>> vol = dsr.voxelise(lambda x, y, z: x**2 + y**2 + z**2 - 20.0**2, 32)
    >>> cam = dsr.auto_camera(vol, width=64, height=48)
    >>> res = dsr.render(vol, cam)
    >>> res.rgba.shape, res.depth.dtype, bool(res.hit_mask.any())
    ((48, 64, 4), dtype('float32'), True)
    """
    started = time.perf_counter()
    if not isinstance(volume, Volume):
        raise TypeError(_not_a_volume(volume))
    if not isinstance(camera, Camera):
        raise TypeError(f"camera must be a dsr.Camera, got {type(camera).__name__}")
    if scene is None:
        scene = _default_scene()
    elif not isinstance(scene, Scene):
        raise TypeError(f"scene must be a dsr.Scene, got {type(scene).__name__}")
    iso = float(iso)
    if not math.isfinite(iso):
        raise ValueError(f"iso must be finite, got {iso}")
    if threads is not None and (int(threads) != threads or threads < 1):
        raise ValueError(f"threads must be a positive integer, got {threads!r}")
    if method not in METHODS:
        raise ValueError(f"method must be one of {METHODS}, got {method!r}")
    refine = method == "refine"
    if refine:
        program, gradient = check_program(program, gradient)
    elif program is not None or gradient is not None:
        raise ValueError(f'program and gradient are for method="refine", not {method!r}')
    outputs = _outputs(outputs)
    mask = _cell_mask(cell_mask, volume)
    verify = check_verify(verify, volume, method)
    want_rgba = "rgba" in outputs
    want_normals = "normals" in outputs
    want_geometry = any(o in outputs for o in ("depth", "normals", "hit_mask"))
    H, W = camera.height, camera.width
    first, stop = _row_band(rows, H)

    # Samples: sample 0 gives depth / normals / mask and must be the pixel centre; several
    # colour samples get a weightless centre ray in front when geometry is asked for.
    if want_rgba and scene.samples == 1:
        offsets, weights = _ONE_SAMPLE  # the pixel centre, weight 1: what the general case builds
    elif want_rgba:
        offsets = scene.sample_offsets(H, W, rows=(first, stop))  # per-pixel jitter: the band's rows only
        weights = np.full(scene.samples, 1.0 / scene.samples)
        if scene.samples > 1 and want_geometry:
            centre = np.full((offsets.shape[0], 1, 2), 0.5)
            offsets = np.concatenate([centre, offsets], axis=1)
            weights = np.concatenate([[0.0], weights])
    else:
        offsets, weights = _NO_COLOUR
    spp = scene.samples if want_rgba else 1

    values = np.asfortranarray(volume.values)  # a view: Volume already stores F-ordered floats
    from . import _kernels  # numba only now, never at `import dsr`

    cand, box = _volume_acceleration(volume, values, iso, BLOCK_SIZE)
    mask_looked = mask_removed = 0
    verified = dict.fromkeys((*_VERIFY_KEYS, "hits"), 0)
    refined = dict.fromkeys(("refined", "refine_kept", "refine_rejected", "refine_evaluations"), 0)
    if mask is not None and box is not None:
        # The mask is folded into a copy of the occupancy bits: masked cells are simply not
        # transverse any more, so the march pays nothing per ray for it (and no extra compiled
        # signature), and blocks it empties are crossed in one step.
        cand, mask_looked, mask_removed = _kernels.mask_cells(cand, BLOCK_SIZE, mask)
        box = _kernels.cell_box(cand, BLOCK_SIZE)

    band = stop - first
    # The kernels write depth and the hit mask whatever is asked; a render that returns neither
    # writes them to this thread's scratch arrays, so that it pays no fresh pages for them.
    depth, hit = _scratch(band, W, "depth" not in outputs, "hit_mask" not in outputs)
    rgba = np.empty((band, W, 4), dtype=np.uint8) if want_rgba else np.empty((1, 1, 4), np.uint8)
    normals = np.empty((band, W, 3), dtype=np.float32) if want_normals else np.empty((1, 1, 3), np.float32)
    counts = np.zeros((band, len(_COUNTER_NAMES)), dtype=np.int64)
    lights, material, background = _scene_arrays(scene)

    splat = None
    if box is None:
        # No surface at this iso value: every ray is culled at once.
        depth.fill(np.nan)
        hit.fill(False)
        normals.fill(np.nan)
        if want_rgba:
            rgba[:] = np.floor(np.clip(background, 0, 1) * 255.0 + 0.5).astype(np.uint8)
        counts[:, 0] = W * weights.shape[0]
    else:
        eye, forward, half_right, half_up = camera.image_plane()
        cam = np.concatenate(
            [eye, forward, half_right, half_up, [1.0 if camera.parallel_projection else 0.0]]
        ).astype(np.float64)
        params = np.empty(_L.NPARAMS, dtype=np.float64)
        params[_L.P_ORIGIN : _L.P_ORIGIN + 3] = volume.origin
        params[_L.P_SPACING : _L.P_SPACING + 3] = volume.spacing
        params[_L.P_CAM : _L.P_CAM + 13] = cam
        params[_L.P_ISO] = iso
        params[_L.P_SHADOW_BIAS] = scene.shadow_bias * volume.min_spacing
        params[_L.P_BACKGROUND : _L.P_BACKGROUND + 4] = background
        flags = np.empty(_L.NFLAGS, dtype=np.int64)
        flags[_L.F_NBX] = cand.shape[0]
        flags[_L.F_NBXY] = cand.shape[0] * cand.shape[1]
        flags[_L.F_SHIFT] = BLOCK_SIZE.bit_length() - 1
        flags[_L.F_BOX : _L.F_BOX + 6] = box
        flags[_L.F_ROW0] = first
        flags[_L.F_EXACT] = method == "exact"
        # refine shades one-sample images and writes the normals itself, after the march.
        refine_colour = refine and want_rgba and scene.samples == 1
        flags[_L.F_RGBA] = want_rgba and not refine_colour
        flags[_L.F_NORMALS] = want_normals and not refine
        import numba

        previous = available = numba.get_num_threads()
        if threads is None:
            # With the pool's threads sleeping between renders (OMP_WAIT_POLICY=PASSIVE, see
            # _numba_config) a busy second core costs next to nothing: measured on 30 bred
            # surfaces 40³ → 200², 2 threads 45 ms against 1 thread 73-84 ms on an idle machine,
            # 76 ms against 73-84 ms with the other core busy.  (With spinning threads it cost a
            # scheduler tick, 4 ms, per render.)  Below ~32k rays waking the pool is not worth it.
            nthreads = available if band * W * weights.shape[0] >= PARALLEL_MIN_RAYS else 1
        else:
            nthreads = min(int(threads), available)  # 2.0 passes the check; numba wants an int
        row_order = _interleaved_rows(first, band, nthreads)
        if nthreads != previous:
            numba.set_num_threads(nthreads)  # thread-local in numba: other threads are unaffected
        try:
            # Object order (issue 15 part 1, dsr/_splat_kernels.py): the same bytes as the march
            # for one-sample linear renders whose transverse cells all lie in front of the eye.
            if (OBJECT_ORDER != "never" and method == "linear" and verify is None
                    and offsets.shape[:2] == (1, 1) and (not want_rgba or weights[0] == 1.0)
                    and (OBJECT_ORDER == "always" or _object_order_pays(cand, band * W))):
                from . import _splat_kernels

                splat = _splat_kernels.splat_inputs(cand, BLOCK_SIZE, volume.origin, volume.spacing,
                                                    cam, H, W, first, stop, nthreads)
            if splat is not None:
                tile_counts = np.zeros((splat[0].shape[0], len(_COUNTER_NAMES)), dtype=np.int64)
                _splat_kernels.splat_image((values, values.ravel(order="K"), cand.ravel(order="F")),
                                           params, flags, (lights, material), splat,
                                           (rgba, depth, normals, hit, tile_counts))
                counts = tile_counts
            else:
                kernel_inputs = (
                    (values, values.ravel(order="K"), cand.ravel(order="F")),
                    params, flags,
                    (np.ascontiguousarray(offsets, np.float64), np.asarray(weights, np.float64)),
                    (lights, material),
                    (row_order, _whole_rows(H, W),
                     _start_depths(volume, cand, box, cam, H, W)),
                )
                _kernels.render_image(*kernel_inputs, (rgba, depth, normals, hit, counts))
            if verify is not None:
                verified = verify_pass(volume, camera, scene, *verify, kernel_inputs,
                                       (rgba, depth, normals, hit, counts), first, cand, BLOCK_SIZE)
            if refine and (refine_colour or want_normals or "depth" in outputs):  # else: nothing to refine
                refined = refine_pass(
                    volume, (values, values.ravel(order="K"), cand.ravel(order="F")),
                    _kernels.grid_tuple(values.shape, cand.shape, flags[_L.F_SHIFT], box), params,
                    (_light_table(scene), _material_array(scene)), scene, iso, program, gradient,
                    mask, first, H, (rgba, depth, normals if want_normals else None, hit), refine_colour)
        finally:
            if nthreads != previous:
                numba.set_num_threads(previous)
    counters = {name: int(v) for name, v in zip(_COUNTER_NAMES, counts.sum(axis=0))}
    if refine:
        counters.update({k: counters.get(k, 0) + v for k, v in refined.items()})
    counters["samples_per_pixel"] = int(spp)
    counters["object_order"] = int(splat is not None)
    counters["masked_cells_tested"] = mask_looked
    counters["masked_cells"] = mask_removed
    counters["hits"] += verified.pop("hits")
    counters.update(verified)
    return RenderResult(
        rgba=rgba if want_rgba else None,
        depth=depth if "depth" in outputs else None,
        normals=normals if want_normals else None,
        hit_mask=hit if "hit_mask" in outputs else None,
        counters=counters,
        camera=camera,
        iso=iso,
        method=method,
        elapsed=time.perf_counter() - started,
        rows=(first, stop),
    )
