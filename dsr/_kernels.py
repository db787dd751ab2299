"""The numba ray caster behind :func:`dsr.render` (private; see ``dsr/_reference.py`` for its
slow NumPy twin, which the tests hold it to).

Everything here works in *grid index space*: a world point ``p`` is ``(p - origin) / spacing``,
so cell ``(i, j, k)`` is the unit cube ``[i, i+1] x [j, j+1] x [k, k+1]`` whose corners are the
voxels ``values[i:i+2, j:j+2, k:k+2]``.  A ray ``o + t d`` maps to ``o' + t d'`` with
``d' = d / spacing``, so the ray parameter ``t`` is the same in both spaces.  Primary rays are
not normalised: a perspective ray's direction is ``forward + u*half_right + v*half_up``, whose
component along ``forward`` is 1, so ``t`` *is* the eye-space depth (VTK's depth) and rays that
hit nothing never pay for a square root.

Inputs are normalised by the wrapper (``values`` float32 or float64 Fortran-ordered, everything
else float64/int64 arrays), so each kernel compiles for at most two signatures.  The image kernel
takes them bundled – seven arguments whose slots ``dsr/_layout.py`` names (see
:func:`render_image`) – and shades in a function of its own (:func:`shade`).  No allocation
happens per ray: per-row counters are written into a preallocated ``(H, NCOUNTERS)`` array and
summed by the caller.

References: M. W. Jones, "Direct surface rendering of general and genetically bred implicit
surfaces", section 2 (equations 1–3); J. Amanatides and A. Woo, "A fast voxel traversal
algorithm for ray tracing", Eurographics 1987 (the DDA); S. Parker et al., "Interactive ray
tracing for isosurface rendering", IEEE Visualization 1998, and G. Marmitt et al., "Fast and
accurate ray-voxel intersection techniques for iso-surface ray tracing", VMV 2004 (the cubic
of ``exact``).
"""

from __future__ import annotations

import math

import numpy as np

from ._counters import (  # the counter columns, shared with the wrapper
    C_BLOCKS,
    C_CELLS,
    C_HITS,
    C_NORMALS,
    C_RAYS,
    C_SHADOW,
    C_SPECULAR,
    C_TRANSVERSE,
    COUNTER_NAMES,
    NCOUNTERS,
)
from ._layout import (  # the slots of the kernel's small arrays, shared with the wrapper
    F_BOX,
    F_EXACT,
    F_NBX,
    F_NBXY,
    F_NORMALS,
    F_RGBA,
    F_ROW0,
    F_SHIFT,
    L_KIND,
    L_RGB,
    L_SHADOWS,
    L_VEC,
    LIGHT_DIRECTIONAL,
    LIGHT_HEAD,
    M_AMBIENT,
    M_BACK,
    M_COLOUR,
    M_DIFFUSE,
    M_EXPONENT,
    M_SPECULAR,
    M_SPECULAR_COLOUR,
    P_BACKGROUND,
    P_CAM,
    P_ISO,
    P_ORIGIN,
    P_SHADOW_BIAS,
    P_SPACING,
)
from ._numba_config import njit, prange

_INF = np.inf
_ROOT_STEPS = 60  # Illinois needs ~6-10; the cap only guards against pathological brackets
_ROOT_TOL = 1e-10  # in s in [0, 1]: far below any interpolation error


# ------------------------------------------------------------------------------------------------
# Acceleration structure
# ------------------------------------------------------------------------------------------------
@njit()
def _block_layer(values, block, bmin, bmax, c):
    """Min and max, ignoring NaN, of the voxels of each block of z-layer ``c``.

    Block ``(a, b, c)`` holds the cells ``[a*B, (a+1)*B)`` etc., i.e. the voxels
    ``[a*B, (a+1)*B]`` inclusive (neighbouring blocks share their face voxels).  An all-NaN block
    gets ``(+inf, -inf)`` and so never counts as containing the iso value.
    """
    nx, ny, nz = values.shape
    nbx, nby, _ = bmin.shape
    k0 = c * block
    k1 = min(k0 + block, nz - 1)
    # Separable: first the min / max over the layer's voxel planes for every (i, j) – a
    # contiguous, branch-free pass along x that reads each voxel about once – then each block
    # reduces its (B+1)² columns of that.  Against blocks reading their own (B+1)³ voxels (each
    # voxel about twice, a data-dependent branch per read) it takes about half the time at 40³
    # and 60³ (66 → 33 µs, 0.23 → 0.11 ms).
    cmin = np.empty((ny, nx))
    cmax = np.empty((ny, nx))
    for j in range(ny):
        for i in range(nx):
            cmin[j, i] = _INF
            cmax[j, i] = -_INF
        for k in range(k0, k1 + 1):
            for i in range(nx):
                v = values[i, j, k]
                # NaN fails both comparisons and is ignored.
                lo = cmin[j, i]
                hi = cmax[j, i]
                cmin[j, i] = v if v < lo else lo
                cmax[j, i] = v if v > hi else hi
    for b in range(nby):
        j0 = b * block
        j1 = min(j0 + block, ny - 1)
        for a in range(nbx):
            i0 = a * block
            i1 = min(i0 + block, nx - 1)
            lo = _INF
            hi = -_INF
            for j in range(j0, j1 + 1):
                for i in range(i0, i1 + 1):
                    x = cmin[j, i]
                    y = cmax[j, i]
                    lo = x if x < lo else lo
                    hi = y if y > hi else hi
            bmin[a, b, c] = lo
            bmax[a, b, c] = hi


# Two kernels, not one compiled twice: numba's cache keys on the Python function, so one
# function under two decorators would share (and clobber) cache entries.
@njit()
def block_minmax_serial(values, block, bmin, bmax):
    for c in range(bmin.shape[2]):
        _block_layer(values, block, bmin, bmax, c)


@njit(parallel=True)
def block_minmax_parallel(values, block, bmin, bmax):
    for c in prange(bmin.shape[2]):
        _block_layer(values, block, bmin, bmax, c)


# Small volumes are scanned on one thread: waking the thread pool costs more than the scan
# (and, on a loaded machine, milliseconds).
PARALLEL_MIN_VOXELS = 1 << 21


@njit()
def _mask_layer(values, shift, bmin, bmax, iso, masks, c):
    """Occupancy masks of z-layer ``c`` of blocks: bit ``li | lj << shift | lk << 2 shift`` of
    ``masks[a, b, c]`` is set when the cell at local ``(li, lj, lk)`` of the block is transverse
    (equation 1; a cell with a NaN voxel never is).  Blocks whose voxel range excludes ``iso``
    are 0 without looking at their cells."""
    nx, ny, nz = values.shape
    nbx, nby, _ = masks.shape
    block = 1 << shift
    k0 = c * block
    k1 = min(k0 + block, nz - 1)
    for b in range(nby):
        j0 = b * block
        j1 = min(j0 + block, ny - 1)
        for a in range(nbx):
            if not (bmin[a, b, c] <= iso < bmax[a, b, c]):
                masks[a, b, c] = 0
                continue
            i0 = a * block
            i1 = min(i0 + block, nx - 1)
            m = np.int64(0)
            for k in range(k0, k1):
                for j in range(j0, j1):
                    for i in range(i0, i1):
                        # float64, as numba promotes float32 voxels against the float64 iso (without
                        # it, NUMBA_DISABLE_JIT=1 would compare in float32 under NumPy 2's rules)
                        c000 = np.float64(values[i, j, k])
                        c100 = np.float64(values[i + 1, j, k])
                        c010 = np.float64(values[i, j + 1, k])
                        c110 = np.float64(values[i + 1, j + 1, k])
                        c001 = np.float64(values[i, j, k + 1])
                        c101 = np.float64(values[i + 1, j, k + 1])
                        c011 = np.float64(values[i, j + 1, k + 1])
                        c111 = np.float64(values[i + 1, j + 1, k + 1])
                        nabove = (int(c000 > iso) + int(c100 > iso) + int(c010 > iso)
                                  + int(c110 > iso) + int(c001 > iso) + int(c101 > iso)
                                  + int(c011 > iso) + int(c111 > iso))
                        if 0 < nabove < 8 and not (
                            math.isnan(c000) or math.isnan(c100) or math.isnan(c010)
                            or math.isnan(c110) or math.isnan(c001) or math.isnan(c101)
                            or math.isnan(c011) or math.isnan(c111)
                        ):
                            bit = (i - i0) | ((j - j0) << shift) | ((k - k0) << (2 * shift))
                            m |= np.int64(1) << np.int64(bit)
            masks[a, b, c] = m


@njit()
def block_masks_serial(values, shift, bmin, bmax, iso, masks):
    for c in range(masks.shape[2]):
        _mask_layer(values, shift, bmin, bmax, iso, masks, c)


@njit(parallel=True)
def block_masks_parallel(values, shift, bmin, bmax, iso, masks):
    for c in prange(masks.shape[2]):
        _mask_layer(values, shift, bmin, bmax, iso, masks, c)


@njit()
def _cell_box_kernel(masks, shift, box):
    """Exact box of the transverse cells from the occupancy bits (see :func:`cell_box`)."""
    bmask = (1 << shift) - 1
    nbx, nby, nbz = masks.shape
    lo0 = lo1 = lo2 = np.int64(1) << 62
    hi0 = hi1 = hi2 = -1
    for c in range(nbz):
        for b in range(nby):
            for a in range(nbx):
                m = masks[a, b, c]
                if m == 0:
                    continue
                for bit in range(64):
                    if (m >> np.int64(bit)) & 1:
                        i = (a << shift) + (bit & bmask)
                        j = (b << shift) + ((bit >> shift) & bmask)
                        k = (c << shift) + ((bit >> (2 * shift)) & bmask)
                        lo0 = min(lo0, i)
                        lo1 = min(lo1, j)
                        lo2 = min(lo2, k)
                        hi0 = max(hi0, i)
                        hi1 = max(hi1, j)
                        hi2 = max(hi2, k)
    if hi0 < 0:
        return False
    box[0] = lo0
    box[1] = lo1
    box[2] = lo2
    box[3] = hi0 + 1
    box[4] = hi1 + 1
    box[5] = hi2 + 1
    return True


def cell_box(masks, block):
    """Box of the transverse cells, in voxel coordinates ``(lo0, lo1, lo2, hi0, hi1, hi2)``
    (int64; cell ``i`` spans voxels ``i`` and ``i + 1``), from the occupancy masks of
    :func:`block_masks`; None if no bit is set."""
    box = np.empty(6, dtype=np.int64)
    if not _cell_box_kernel(masks, block.bit_length() - 1, box):
        return None
    return box


@njit()
def _mask_cells_kernel(masks, shift, cell_mask, out):
    """``out = masks`` without the bits of cells flagged in ``cell_mask`` (see
    :func:`mask_cells`); returns ``(looked_up, removed)``."""
    bmask = (1 << shift) - 1
    nbx, nby, nbz = masks.shape
    looked = 0
    removed = 0
    for c in range(nbz):
        for b in range(nby):
            for a in range(nbx):
                m = masks[a, b, c]
                if m != 0:
                    for bit in range(64):
                        if (m >> np.int64(bit)) & 1:
                            i = (a << shift) + (bit & bmask)
                            j = (b << shift) + ((bit >> shift) & bmask)
                            k = (c << shift) + ((bit >> (2 * shift)) & bmask)
                            looked += 1
                            if cell_mask[i, j, k] != 0:
                                m &= ~(np.int64(1) << np.int64(bit))
                                removed += 1
                out[a, b, c] = m
    return looked, removed


def mask_cells(masks, block, cell_mask):
    """Occupancy masks with the cells of ``cell_mask`` (uint8, C-ordered, shape = cells of the
    volume) removed: a flagged cell is then never transverse, so no ray can hit in it, and a
    block left without cells is crossed in one step.  Only the set bits are looked up, so the
    cost is one read per transverse cell.  Returns ``(masks, looked_up, removed)``."""
    out = np.empty(masks.shape, dtype=np.int64, order="F")
    looked, removed = _mask_cells_kernel(masks, block.bit_length() - 1, cell_mask, out)
    return out, int(looked), int(removed)


@njit()
def _clip(x, n):
    return min(max(x, -2.0), n + 2.0)


@njit()
def _block_rect(a, b, c, bs, box, origin, spacing, cam, H, W):
    """Projected pixel rectangle of occupied block ``(a, b, c)`` (clipped to ``box``).

    Returns ``(ok, c0, c1, r0, r1, zmin, zmax)``: columns ``[c0, c1)`` and rows ``[r0, r1)``
    that a ray meeting the block can pass through (one pixel of margin for rounding and
    sub-pixel samples), and the least and greatest eye-space depth of the block's corners (a
    point of the block lies between them: depth is linear); ``ok`` is False when a
    corner is not in front of a perspective eye (the projection is then unbounded).
    """
    ex = cam[0]
    ey = cam[1]
    ez = cam[2]
    rnorm = cam[6] * cam[6] + cam[7] * cam[7] + cam[8] * cam[8]
    unorm = cam[9] * cam[9] + cam[10] * cam[10] + cam[11] * cam[11]
    parallel = cam[12] != 0.0
    lo0 = max(a * bs, box[0])
    lo1 = max(b * bs, box[1])
    lo2 = max(c * bs, box[2])
    hi0 = min((a + 1) * bs, box[3])
    hi1 = min((b + 1) * bs, box[4])
    hi2 = min((c + 1) * bs, box[5])
    xmin = _INF
    xmax = -_INF
    ymin = _INF
    ymax = -_INF
    zmin = _INF
    zmax = -_INF
    relmax = 1.0
    for corner in range(8):
        px = origin[0] + (hi0 if corner & 1 else lo0) * spacing[0] - ex
        py = origin[1] + (hi1 if corner & 2 else lo1) * spacing[1] - ey
        pz = origin[2] + (hi2 if corner & 4 else lo2) * spacing[2] - ez
        relmax = max(relmax, abs(px), abs(py), abs(pz))
        x = (px * cam[6] + py * cam[7] + pz * cam[8]) / rnorm
        y = (px * cam[9] + py * cam[10] + pz * cam[11]) / unorm
        z = px * cam[3] + py * cam[4] + pz * cam[5]
        zmin = min(zmin, z)
        zmax = max(zmax, z)
        if not parallel:
            if not z > 0.0:
                return False, 0, 0, 0, 0, zmin, zmax  # also NaN
            x /= z
            y /= z
        xmin = min(xmin, x)
        xmax = max(xmax, x)
        ymin = min(ymin, y)
        ymax = max(ymax, y)
    # near or behind the eye: no bound (also keeps the division far from zero)
    if not parallel and not zmin > 1e-6 * relmax:
        return False, 0, 0, 0, 0, zmin, zmax
    if not (math.isfinite(xmin) and math.isfinite(xmax) and math.isfinite(ymin)
            and math.isfinite(ymax)):
        return False, 0, 0, 0, 0, zmin, zmax
    # u = (col + ox) * 2/W - 1 and v = 1 - (row + oy) * 2/H, offsets in [0, 1)
    # (clamped as floats first: a far-off corner must not overflow the int cast)
    c0 = min(max(int(math.floor(_clip(0.5 * W * (xmin + 1.0), W))) - 1, 0), W)
    c1 = min(max(int(math.ceil(_clip(0.5 * W * (xmax + 1.0), W))) + 1, 0), W)
    r0 = min(max(int(math.floor(_clip(0.5 * H * (1.0 - ymax), H))) - 1, 0), H)
    r1 = min(max(int(math.ceil(_clip(0.5 * H * (1.0 - ymin), H))) + 1, 0), H)
    return True, c0, c1, r0, r1, zmin, zmax


@njit()
def row_spans(masks, shift, box, origin, spacing, cam, spans):
    """Per image row, the columns ``[spans[r, 0], spans[r, 1])`` whose rays can meet an occupied
    block (clipped to ``box``); ``spans`` (H, 2) int64 is filled, ``W`` is ``spans[0, 1]`` on
    entry.  Returns False, leaving nothing bounded, when a corner of an occupied block is not in
    front of a perspective eye (its projection is then unbounded).

    A ray that hits the surface hits it in a transverse cell, inside an occupied block, so its
    pixel lies in the projection of that block: the union of the blocks' projected bounding
    rectangles (one pixel of margin for rounding and sub-pixel samples) bounds every pixel that
    can see the surface.  The rows are the union per row, so holes between blocks on one row
    are still cast (they cost little: their rays cross empty blocks in single steps).
    """
    H = spans.shape[0]
    W = spans[0, 1]
    for r in range(H):
        spans[r, 0] = W
        spans[r, 1] = 0
    nbx, nby, nbz = masks.shape
    bs = 1 << shift
    for c in range(nbz):
        for b in range(nby):
            for a in range(nbx):
                if masks[a, b, c] == 0:
                    continue
                ok, c0, c1, r0, r1, _z0, _z1 = _block_rect(a, b, c, bs, box, origin, spacing, cam, H, W)
                if not ok:
                    return False
                for r in range(r0, r1):
                    if c0 < spans[r, 0]:
                        spans[r, 0] = c0
                    if c1 > spans[r, 1]:
                        spans[r, 1] = c1
    return True


#: Edge, as a power of two, of the square pixel tiles of :func:`cell_depths` (8×8 pixels), the
#: ray starts of the image kernel.  Smaller tiles start rays closer to their first transverse
#: cell (torus 60³ → 500²: 419k cells at 8×8, 390k at 4×4, 371k at 2×2, 359k per pixel) but
#: rasterise more and were not faster – see docs/performance.md.
TILE_SHIFT = 3


@njit()
def start_depths(masks, shift, box, origin, spacing, cam, H, W, tiles, tile_shift):
    """(The occupied blocks' version of :func:`cell_depths`, which the image kernel uses since
    issue 15 part 1's fourth attempt; kept for ``python -m bench.start_depths``.)  Per tile of
    ``T = 2**tile_shift`` square pixels (``tile_shift = 0`` gives a per-pixel start-depth
    buffer), the least and the greatest eye-space depth of the occupied blocks whose projected
    rectangle overlaps it (``(+inf, -inf)``: none does); ``tiles`` (ceil(H/T), ceil(W/T), 2)
    float64 is filled.  Returns False, leaving ``(-inf, +inf)`` everywhere, when a block's
    projection is unbounded (see :func:`row_spans`).

    Every primary ray's parameter *is* eye-space depth (its direction has unit component along
    the direction of projection), and a ray that meets a block passes through a pixel of the
    block's rectangle: so no ray of a tile meets an occupied block outside the tile's depth
    range, and it may march that range only – the empty blocks in front and behind are never
    stepped through.
    """
    nty, ntx, _ = tiles.shape
    for ty in range(nty):
        for tx in range(ntx):
            tiles[ty, tx, 0] = _INF
            tiles[ty, tx, 1] = -_INF
    nbx, nby, nbz = masks.shape
    bs = 1 << shift
    for c in range(nbz):
        for b in range(nby):
            for a in range(nbx):
                if masks[a, b, c] == 0:
                    continue
                ok, c0, c1, r0, r1, zmin, zmax = _block_rect(a, b, c, bs, box, origin, spacing,
                                                             cam, H, W)
                if not ok:
                    for ty in range(nty):
                        for tx in range(ntx):
                            tiles[ty, tx, 0] = -_INF
                            tiles[ty, tx, 1] = _INF
                    return False
                if c1 <= c0 or r1 <= r0:
                    continue
                for ty in range(r0 >> tile_shift, ((r1 - 1) >> tile_shift) + 1):
                    for tx in range(c0 >> tile_shift, ((c1 - 1) >> tile_shift) + 1):
                        if zmin < tiles[ty, tx, 0]:
                            tiles[ty, tx, 0] = zmin
                        if zmax > tiles[ty, tx, 1]:
                            tiles[ty, tx, 1] = zmax
    return True


@njit(inline=True)
def cell_frame(origin, spacing, cam):
    """The screen-space frame of a grid's cells, shared by everything that projects cells.

    The numerators X = p·right / |right|², Y = p·up / |up|² and the depth Z = p·forward of a
    point p relative to the eye are linear in the cell index: their values at cell (0, 0, 0)'s
    centre, their steps per index and the half-extent of a cell.  One set of expressions, so
    the tiles' depth ranges (:func:`cell_depths`) and object order's rectangles
    (``dsr._splat_kernels``) are computed from the same bits.

    Returns
    -------
    tuple
        ``(parallel, hx, hy, hz, px0, py0, pz0, X0, Y0, Z0, Xi, Xj, Xk, Yi, Yj, Yk, Zi, Zj, Zk,
        rX, rY, rZ)``: whether the projection is parallel, the spacing (world units), cell
        (0, 0, 0)'s centre relative to the eye, X, Y, Z there, their steps along i, j, k, and the
        half-extents of a cell in X, Y, Z.
    """
    ex = cam[0]
    ey = cam[1]
    ez = cam[2]
    hx = spacing[0]
    hy = spacing[1]
    hz = spacing[2]
    parallel = cam[12] != 0.0
    rnorm = cam[6] * cam[6] + cam[7] * cam[7] + cam[8] * cam[8]
    unorm = cam[9] * cam[9] + cam[10] * cam[10] + cam[11] * cam[11]
    px0 = origin[0] + 0.5 * hx - ex
    py0 = origin[1] + 0.5 * hy - ey
    pz0 = origin[2] + 0.5 * hz - ez
    X0 = (px0 * cam[6] + py0 * cam[7] + pz0 * cam[8]) / rnorm
    Y0 = (px0 * cam[9] + py0 * cam[10] + pz0 * cam[11]) / unorm
    Z0 = px0 * cam[3] + py0 * cam[4] + pz0 * cam[5]
    Xi = hx * cam[6] / rnorm
    Xj = hy * cam[7] / rnorm
    Xk = hz * cam[8] / rnorm
    Yi = hx * cam[9] / unorm
    Yj = hy * cam[10] / unorm
    Yk = hz * cam[11] / unorm
    Zi = hx * cam[3]
    Zj = hy * cam[4]
    Zk = hz * cam[5]
    rX = 0.5 * (abs(Xi) + abs(Xj) + abs(Xk))
    rY = 0.5 * (abs(Yi) + abs(Yj) + abs(Yk))
    rZ = 0.5 * (abs(Zi) + abs(Zj) + abs(Zk))
    return (parallel, hx, hy, hz, px0, py0, pz0, X0, Y0, Z0, Xi, Xj, Xk, Yi, Yj, Yk, Zi, Zj, Zk,
            rX, rY, rZ)


@njit(inline=True)
def cell_rect(xlo, xhi, ylo, yhi, zlo, zhi, parallel):
    """A cell's screen rectangle ``(xmin, xmax, ymin, ymax)`` (image-plane units) from the bounds
    of its numerators X, Y and depth Z (:func:`cell_frame`), for a cell wholly in front of the eye
    (``zlo > 0``; the caller checks).  One set of expressions for :func:`cell_depths` and object
    order, so both get the same bits."""
    if parallel:
        return xlo, xhi, ylo, yhi
    # two reciprocals instead of four divisions: an ulp apart, far inside the pixel of margin
    rlo = 1.0 / zlo
    rhi = 1.0 / zhi
    return (min(xlo * rlo, xlo * rhi), max(xhi * rlo, xhi * rhi),
            min(ylo * rlo, ylo * rhi), max(yhi * rlo, yhi * rhi))


@njit()
def cell_depths(masks, shift, origin, spacing, cam, H, W, tiles, tile_shift):
    """Per tile of ``T = 2**tile_shift`` square pixels, the least and the greatest eye-space
    depth of the *transverse cells* (the set bits of ``masks``) whose projected rectangle (one
    pixel of margin) overlaps it; ``(+inf, -inf)``: none does.  ``tiles`` (ceil(H/T),
    ceil(W/T), 2 or 6) float64 is filled; with 6 columns also the bounding box, in pixels, of
    those rectangles – columns ``[tiles[., ., 2], tiles[., ., 3])``, rows ``[tiles[., ., 4],
    tiles[., ., 5])``, not clipped to the tile (``(+inf, -inf)`` when none) – so that the image
    kernel casts no ray from the pixels of a covered tile that no such rectangle reaches.
    Returns False, leaving ``(-inf, +inf)`` everywhere (every pixel of every tile), when a
    cell's projection is unbounded (a corner not in front of a perspective eye).

    A ray's first hit is in a transverse cell it passes through, and a cell the ray passes
    through contains a point of the ray, so its projection contains the ray's pixel (its
    sub-pixel sample, within the margin): no ray of a tile can hit outside the tile's depth
    range, and a tile no transverse cell covers needs no ray.  Each cell's rectangle and depth
    range are interval bounds – the cell is the box ``centre ± spacing / 2``, so its image
    coordinates' numerators ``X`` and depth ``Z`` are the centre's ± a radius that is the same
    for every cell (``|right| · spacing / 2``), and ``X / Z`` lies between the four quotients of
    the intervals' ends – three dot products and two reciprocals a cell instead of eight corner
    projections, and conservative (never smaller than the eight corners' rectangle).
    """
    nty, ntx, ncol = tiles.shape
    for ty in range(nty):
        for tx in range(ntx):
            for q in range(0, ncol, 2):
                tiles[ty, tx, q] = _INF
                tiles[ty, tx, q + 1] = -_INF
    boxes = ncol >= 6
    (parallel, hx, hy, hz, px0, py0, pz0, X0, Y0, Z0, Xi, Xj, Xk, Yi, Yj, Yk, Zi, Zj, Zk,
     rX, rY, rZ) = cell_frame(origin, spacing, cam)
    # the eye-relative extent of the cells, for the guard against dividing by a depth ~ 0
    ext = max(1.0, abs(px0), abs(py0), abs(pz0))
    nbx, nby, nbz = masks.shape
    nx = nbx << shift
    ny = nby << shift
    nz = nbz << shift
    ext = max(ext, abs(px0 + nx * hx), abs(py0 + ny * hy), abs(pz0 + nz * hz))
    bmask = (1 << shift) - 1
    for c in range(nbz):
        for b in range(nby):
            for a in range(nbx):
                m = masks[a, b, c]
                if m == 0:
                    continue
                for bit in range(64):
                    if not (m >> np.int64(bit)) & 1:
                        continue
                    i = (a << shift) + (bit & bmask)
                    j = (b << shift) + ((bit >> shift) & bmask)
                    k = (c << shift) + ((bit >> (2 * shift)) & bmask)
                    Xc = X0 + (i * Xi + j * Xj + k * Xk)
                    Yc = Y0 + (i * Yi + j * Yj + k * Yk)
                    Zc = Z0 + (i * Zi + j * Zj + k * Zk)
                    zlo = Zc - rZ
                    zhi = Zc + rZ
                    xlo = Xc - rX
                    xhi = Xc + rX
                    ylo = Yc - rY
                    yhi = Yc + rY
                    if not parallel:
                        # near or behind the eye: no bound (also keeps the division far from 0)
                        if not zlo > 1e-6 * ext:  # also NaN
                            _unbounded(tiles)
                            return False
                    xmin, xmax, ymin, ymax = cell_rect(xlo, xhi, ylo, yhi, zlo, zhi, parallel)
                    if not (math.isfinite(xmin) and math.isfinite(xmax) and math.isfinite(ymin)
                            and math.isfinite(ymax) and math.isfinite(zhi)):
                        _unbounded(tiles)
                        return False
                    # u = (col + ox) * 2/W - 1 and v = 1 - (row + oy) * 2/H, offsets in [0, 1)
                    c0 = min(max(int(math.floor(_clip(0.5 * W * (xmin + 1.0), W))) - 1, 0), W)
                    c1 = min(max(int(math.ceil(_clip(0.5 * W * (xmax + 1.0), W))) + 1, 0), W)
                    r0 = min(max(int(math.floor(_clip(0.5 * H * (1.0 - ymax), H))) - 1, 0), H)
                    r1 = min(max(int(math.ceil(_clip(0.5 * H * (1.0 - ymin), H))) + 1, 0), H)
                    if c1 <= c0 or r1 <= r0:
                        continue
                    fc0 = float(c0)
                    fc1 = float(c1)
                    fr0 = float(r0)
                    fr1 = float(r1)
                    for ty in range(r0 >> tile_shift, ((r1 - 1) >> tile_shift) + 1):
                        for tx in range(c0 >> tile_shift, ((c1 - 1) >> tile_shift) + 1):
                            if zlo < tiles[ty, tx, 0]:
                                tiles[ty, tx, 0] = zlo
                            if zhi > tiles[ty, tx, 1]:
                                tiles[ty, tx, 1] = zhi
                            if boxes:
                                # min / max, not compare-and-store: a third of the cost
                                tiles[ty, tx, 2] = min(tiles[ty, tx, 2], fc0)
                                tiles[ty, tx, 3] = max(tiles[ty, tx, 3], fc1)
                                tiles[ty, tx, 4] = min(tiles[ty, tx, 4], fr0)
                                tiles[ty, tx, 5] = max(tiles[ty, tx, 5], fr1)
    return True


@njit()
def _unbounded(tiles):
    """Every tile ``(-inf, +inf)`` in each pair of columns: every depth, every pixel."""
    nty, ntx, ncol = tiles.shape
    for ty in range(nty):
        for tx in range(ntx):
            for q in range(0, ncol, 2):
                tiles[ty, tx, q] = -_INF
                tiles[ty, tx, q + 1] = _INF


def block_masks(values, block, bmin, bmax, iso):
    """Per-block occupancy masks (int64, one bit per cell, ``block`` in {1, 2, 4})."""
    if block not in (1, 2, 4):
        raise ValueError(f"block must be 1, 2 or 4 (its cells are the bits of an int64), got {block}")
    masks = np.empty(bmin.shape, dtype=np.int64, order="F")
    shift = block.bit_length() - 1
    if values.size >= PARALLEL_MIN_VOXELS:
        block_masks_parallel(values, shift, bmin, bmax, float(iso), masks)
    else:
        block_masks_serial(values, shift, bmin, bmax, float(iso), masks)
    return masks


def block_minmax(values, block):
    """``(bmin, bmax)``, float64 arrays of shape ``((n - 2) // block + 1, ...)``."""
    nx, ny, nz = values.shape
    shape = ((nx - 2) // block + 1, (ny - 2) // block + 1, (nz - 2) // block + 1)
    bmin = np.empty(shape, dtype=np.float64, order="F")
    bmax = np.empty(shape, dtype=np.float64, order="F")
    if values.size >= PARALLEL_MIN_VOXELS:
        block_minmax_parallel(values, block, bmin, bmax)
    else:
        block_minmax_serial(values, block, bmin, bmax)
    return bmin, bmax


@njit()
def _plane_codes(flat, off, n, iso, out):
    """Per voxel ``flat[off:off + n]``: 1 if ``> iso``, 2 if ``<= iso``, 4 if NaN (uint8)."""
    src = flat[off:off + n]
    for e in range(n):
        v = np.float64(src[e])  # float32 voxels compare as float64, as in _mask_layer
        # Sums of comparisons, not a chain of selects: this form vectorises (half the time).
        out[e] = (v > iso) * np.uint8(1) + (v <= iso) * np.uint8(2) + (v != v) * np.uint8(4)


@njit()
def _occupancy_layer(flat, nx, ny, nz, shift, iso, masks, boxes, c):
    """Occupancy masks (as :func:`_mask_layer`'s) of z-layer ``c`` of blocks straight from the
    voxels, and the box of the layer's transverse cells into ``boxes[c]`` (``lo0, lo1, lo2,
    hi0, hi1, hi2``, inclusive; ``lo > hi`` when there are none).  ``masks`` must be zero.

    A cell is transverse (equation 1, no NaN voxel) exactly when the OR of its eight voxels'
    codes (:func:`_plane_codes`) is 3: some voxel ``> iso``, some ``<= iso``, none NaN.  The OR
    is separable – the two voxel planes of a cell plane, then x, then y neighbours – and each
    step is one loop over a whole plane of bytes, which LLVM vectorises (per row of cells the
    loops were too short: 2 ns a cell); only the transverse cells (a few per cent) are then
    packed into bits, found eight at a time through the plane's 64-bit words.  Byte ``e`` of a
    plane is voxel / cell ``(e % nx, e // nx)``; the bytes of the last column and row mix two
    rows or run past the plane and are skipped.
    """
    nxy = nx * ny
    bmask = (1 << shift) - 1
    k0 = c << shift
    k1 = min(k0 + (1 << shift), nz - 1)
    ncell = nx - 1
    m = nxy - nx  # cells (e % nx, e // nx) for e < m, those with e % nx == nx - 1 excepted
    nw = (m + 7) >> 3
    lower = np.empty(nxy, dtype=np.uint8)  # codes of voxel plane k
    upper = np.empty(nxy, dtype=np.uint8)  # codes of voxel plane k + 1
    xo = np.empty(nxy, dtype=np.uint8)
    t = np.zeros(nw << 3, dtype=np.uint8)  # 1 per transverse cell; the tail past m stays 0
    words = t.view(np.uint64)
    lo0 = lo1 = lo2 = np.int64(1) << 62
    hi0 = hi1 = hi2 = np.int64(-1)
    _plane_codes(flat, k0 * nxy, nxy, iso, lower)
    for k in range(k0, k1):
        _plane_codes(flat, (k + 1) * nxy, nxy, iso, upper)
        for e in range(nxy):
            lower[e] |= upper[e]  # the cell plane's z pairs (lower is not needed any more)
        for e in range(nxy - 1):
            xo[e] = lower[e] | lower[e + 1]
        for e in range(m):
            t[e] = (xo[e] | xo[e + nx]) == 3
        lk = (k - k0) << (2 * shift)
        for q in range(nw):
            if words[q] == 0:
                continue
            for e in range(q << 3, min((q + 1) << 3, m)):
                if t[e] != 0:
                    j = e // nx
                    i = e - j * nx
                    if i < ncell:
                        masks[i >> shift, j >> shift, c] |= np.int64(1) << np.int64(
                            (i & bmask) | ((j & bmask) << shift) | lk)
                        lo0 = min(lo0, i)
                        hi0 = max(hi0, i)
                        lo1 = min(lo1, j)
                        hi1 = max(hi1, j)
                        lo2 = min(lo2, k)
                        hi2 = max(hi2, k)
        lower, upper = upper, lower
    boxes[c, 0] = lo0
    boxes[c, 1] = lo1
    boxes[c, 2] = lo2
    boxes[c, 3] = hi0
    boxes[c, 4] = hi1
    boxes[c, 5] = hi2


@njit()
def occupancy_serial(flat, nx, ny, nz, shift, iso, masks, boxes):
    for c in range(masks.shape[2]):
        _occupancy_layer(flat, nx, ny, nz, shift, iso, masks, boxes, c)


@njit(parallel=True)
def occupancy_parallel(flat, nx, ny, nz, shift, iso, masks, boxes):
    for c in prange(masks.shape[2]):
        _occupancy_layer(flat, nx, ny, nz, shift, iso, masks, boxes, c)


def occupancy(values, block, iso, parallel=None):
    """``(masks, box)`` of the transverse cells of ``values`` at ``iso`` in one pass over the
    voxels: the per-block occupancy masks (int64, F-ordered, shape ``((n - 2) // block + 1,
    ...)``, the bits of :func:`block_masks`) and their box as :func:`cell_box` gives it (None
    when no cell is transverse).

    ``values`` is the volume's F-ordered float32 or float64 array, ``block`` in {1, 2, 4};
    ``parallel`` (default: from ``PARALLEL_MIN_VOXELS``) runs the layers of blocks on numba's
    threads.  The same masks as :func:`block_minmax` then :func:`block_masks`, without the
    block ranges (docs/performance.md, "Issue 15, part 1: serial8").
    """
    if block not in (1, 2, 4):
        raise ValueError(f"block must be 1, 2 or 4 (its cells are the bits of an int64), got {block}")
    values = np.asfortranarray(values)
    nx, ny, nz = values.shape
    if min(nx, ny, nz) < 2:
        raise ValueError(f"values must have at least 2 voxels along each axis, got shape {values.shape}")
    shape = ((nx - 2) // block + 1, (ny - 2) // block + 1, (nz - 2) // block + 1)
    masks = np.zeros(shape, dtype=np.int64, order="F")
    boxes = np.empty((shape[2], 6), dtype=np.int64)
    if parallel is None:
        parallel = values.size >= PARALLEL_MIN_VOXELS
    kernel = occupancy_parallel if parallel else occupancy_serial
    kernel(values.ravel(order="K"), nx, ny, nz, block.bit_length() - 1, float(iso), masks, boxes)
    hi = boxes[:, 3:].max(axis=0)
    if hi[0] < 0:
        return masks, None
    box = boxes[:, :3].min(axis=0)
    return masks, np.concatenate([box, hi + 1])


# ------------------------------------------------------------------------------------------------
# Interpolation
# ------------------------------------------------------------------------------------------------
@njit()
def _trilinear(c000, c100, c010, c110, c001, c101, c011, c111, u, v, w):
    # On a facet (u, v or w in {0, 1}) this *is* the paper's bilinear F of the facet's 4 voxels.
    c00 = c000 + u * (c100 - c000)
    c10 = c010 + u * (c110 - c010)
    c01 = c001 + u * (c101 - c001)
    c11 = c011 + u * (c111 - c011)
    c0 = c00 + v * (c10 - c00)
    c1 = c01 + v * (c11 - c01)
    return c0 + w * (c1 - c0)


@njit()
def _clamp01(x):
    if x < 0.0:
        return 0.0
    if x > 1.0:
        return 1.0
    return x


@njit(inline=True)
def facet_points(ox, oy, oz, dx, dy, dz, tcur, tnext, ent, sx, sy, sz, tx, ty, tz, i, j, k):
    """Entry α and exit β of the ray ``o + t d`` (index space) in cell ``(i, j, k)``, local.

    ``tcur`` is the entry parameter through a plane of axis ``ent`` (0, 1, 2; anything else:
    no entry plane, the ray starts inside), ``tnext`` the exit parameter, ``tx, ty, tz`` the
    axes' exit planes and ``sx, sy, sz`` the steps' signs.  Returns ``(au, av, aw, bu, bv,
    bw)`` in ``[0, 1]``: on the facet the ray crosses, the coordinate is the facet's exactly –
    rounding of ``o + t d`` must not move a point on the surface (F = iso on a grid plane) off
    it, or the span test would see no sign change and leave a pinhole.  The march's
    (:func:`cast`) and object order's scalar loop's (``dsr._splat_kernels``) one copy.
    """
    au = _clamp01(ox + tcur * dx - i)
    av = _clamp01(oy + tcur * dy - j)
    aw = _clamp01(oz + tcur * dz - k)
    if ent == 0:
        au = 0.0 if sx > 0 else 1.0
    elif ent == 1:
        av = 0.0 if sy > 0 else 1.0
    elif ent == 2:
        aw = 0.0 if sz > 0 else 1.0
    bu = _clamp01(ox + tnext * dx - i)
    bv = _clamp01(oy + tnext * dy - j)
    bw = _clamp01(oz + tnext * dz - k)
    if tnext == tx:
        bu = 1.0 if sx > 0 else 0.0
    if tnext == ty:
        bv = 1.0 if sy > 0 else 0.0
    if tnext == tz:
        bw = 1.0 if sz > 0 else 0.0
    return au, av, aw, bu, bv, bw


@njit()
def _cubic_first_root(c000, c100, c010, c110, c001, c101, c011, c111, au, av, aw, eu, ev, ew, iso):
    """First s in [0, 1] where the trilinear interpolant along ``a + s (e - a)`` crosses ``iso``.

    Restricted to a line the trilinear interpolant is a cubic ``g(s) = A s^3 + B s^2 + C s + D``
    (Parker et al. 1998; Marmitt et al. 2004).  Its extrema split [0, 1] into at most three
    monotone pieces; the first piece whose ends lie on different sides of ``iso`` ("above" means
    ``> iso``, as in equation 1) holds the first crossing, refined by Illinois regula falsi.
    Returns -1.0 when there is no crossing, -2.0 when the coefficients are not finite (an
    infinite voxel).

    The end values are the trilinear interpolant at ``a`` and ``e`` – exactly ``linear``'s
    F(α) and F(β) – so wherever the span test sees a crossing this finds one.  Most transverse
    cells a ray meets hold no crossing for it: ``g = chord - s(1-s)(A s + A + B)``, so when both
    ends lie on one side farther from ``iso`` than ``max(|A+B|, |2A+B|) / 4`` there is none,
    and the extrema are never computed.
    """
    bu = eu - au
    bv = ev - av
    bw = ew - aw
    k4 = c110 - c100 - c010 + c000
    k5 = c101 - c100 - c001 + c000
    k6 = c011 - c010 - c001 + c000
    k7 = c111 - c110 - c101 - c011 + c100 + c010 + c001 - c000
    D = _trilinear(c000, c100, c010, c110, c001, c101, c011, c111, au, av, aw) - iso
    G1 = _trilinear(c000, c100, c010, c110, c001, c101, c011, c111, eu, ev, ew) - iso
    B = k4 * bu * bv + k5 * bu * bw + k6 * bv * bw + k7 * (au * bv * bw + bu * av * bw + bu * bv * aw)
    A = k7 * bu * bv * bw
    if not (math.isfinite(A) and math.isfinite(B) and math.isfinite(D) and math.isfinite(G1)):
        return -2.0  # an infinite voxel: no cubic; the caller falls back to the span test
    if (D > 0.0) == (G1 > 0.0):
        bulge = 0.25 * max(abs(A + B), abs(2.0 * A + B))
        if min(abs(D), abs(G1)) > bulge * (1.0 + 1e-9):
            return -1.0
    C = G1 - D - A - B
    # Extrema: roots of g'(s) = 3A s^2 + 2B s + C, by the cancellation-free quadratic formula.
    qa = 3.0 * A
    qb = 2.0 * B
    qc = C
    e1 = 2.0  # sentinels outside (0, 1)
    e2 = 2.0
    if qa == 0.0:
        if qb != 0.0:
            e1 = -qc / qb
    else:
        disc = qb * qb - 4.0 * qa * qc
        if disc >= 0.0:
            q = -0.5 * (qb + math.copysign(math.sqrt(disc), qb))
            e1 = q / qa
            if q != 0.0:
                e2 = qc / q
    if e2 < e1:
        e1, e2 = e2, e1
    lo = 0.0
    glo = D
    for piece in range(3):
        if piece == 0:
            hi = e1
        elif piece == 1:
            hi = e2
        else:
            hi = 1.0
        if not (hi > lo and hi <= 1.0):
            continue
        ghi = G1 if hi == 1.0 else ((A * hi + B) * hi + C) * hi + D
        if (glo > 0.0) != (ghi > 0.0):
            # Illinois regula falsi on the monotone bracket: superlinear, and it keeps the
            # bracket (so it can never leave the piece or miss the first root).
            a = lo
            b = hi
            ga = glo
            gb = ghi
            side = 0
            for _ in range(_ROOT_STEPS):
                m = 0.5 * (a + b)
                if gb != ga:
                    m2 = (a * gb - b * ga) / (gb - ga)
                    if a < m2 < b:
                        m = m2
                gm = ((A * m + B) * m + C) * m + D
                if (gm > 0.0) == (ga > 0.0):
                    a = m
                    ga = gm
                    if side == -1:
                        gb *= 0.5
                    side = -1
                else:
                    b = m
                    gb = gm
                    if side == 1:
                        ga *= 0.5
                    side = 1
                if b - a < _ROOT_TOL:
                    break
            return 0.5 * (a + b)
        lo = hi
        glo = ghi
    return -1.0


# ------------------------------------------------------------------------------------------------
# Traversal
# ------------------------------------------------------------------------------------------------
@njit()
def _slab(o, d, lo, hi):
    """One axis of clipping the ray ``o + t d`` to ``[lo, hi]``.

    Returns ``(inverse, step, t_enter, t_exit, inside)``.  A component so small that ``1/d``
    overflows (or NaN) moves the ray less than 1e-300 cells per unit t: it is treated as zero –
    parallel to the planes, ``inverse = step = 0`` and the slab is ``(-inf, inf)`` if ``o`` lies
    within it (``inside`` False otherwise) – which also keeps ``0 * inf = NaN`` out.
    """
    inverse = 1.0 / d if d != 0.0 else _INF
    if not abs(inverse) < _INF:
        if o < lo or o > hi:
            return 0.0, 0, 0.0, 0.0, False
        return 0.0, 0, -_INF, _INF, True
    ta = (lo - o) * inverse
    tb = (hi - o) * inverse
    if ta > tb:
        ta, tb = tb, ta
    return inverse, 1 if d > 0.0 else -1, ta, tb, True


@njit()
def _cut(n, s, off, o, inv, t, before):
    """Index, on one axis, of the DDA's cell at the *cut* ``(t, e)`` of the ray, from a guess
    ``n`` (``floor`` of the coordinate at ``t``) that rounding may have put one cell off.

    The cell-by-cell march crosses the grid planes in the order of ``(parameter, axis)``: each
    plane's parameter is ``(plane - o) * inv``, computed the same way every time (as ``tx``,
    ``ty``, ``tz`` and the block faces are), each axis' sequence is monotone, and ties go x, y,
    z.  The cut ``(t, e)`` consumes every plane before it in that order – on this axis the
    planes with parameter ``< t``, and those ``== t`` too when this axis comes before ``e``
    (``before``; ``e = -1``, a start inside the box, consumes no tie).  The cell is the one
    whose entry plane is consumed and whose exit plane is not.  ``s`` is the step (±1) and
    ``off`` the exit plane's offset (1 going up, 0 going down) on this axis.

    Two marches of one ray that start at different cuts therefore walk the same cells from the
    later cut on, with the same ``tcur`` and ``ent`` on entering each (both are the parameter and
    axis of the plane crossed into it): that is what lets a ray start at its tile's first
    transverse cell and still draw the full march's picture (docs/performance.md).
    """
    h = (n + off - o) * inv  # the exit plane of cell n
    if h < t or (before and h == t):
        return n + s
    p = (n + off - s - o) * inv  # its entry plane
    if p > t or (not before and p == t):
        return n - s
    return n


@njit()
def cast(flat, cand, grid, ox, oy, oz, dx, dy, dz, tstart, tlimit, iso, exact):
    """March one ray (index space) through the cells; return its first surface hit.

    ``flat`` is the volume's Fortran-order buffer (voxel ``(i, j, k)`` at ``i + nx*j + nxy*k``)
    and ``cand`` the Fortran-order buffer of the per-block occupancy masks (``nbx`` blocks along
    x, ``nbxy`` per z-layer; see :func:`block_masks`): a cell costs one mask bit unless it is
    transverse, and only transverse cells load their eight voxels.

    ``grid`` is the tuple of integers ``(nx, nxy, nbx, nbxy, shift, ilo0, ilo1, ilo2, ihi0,
    ihi1, ihi2)`` (see :func:`grid_tuple`): ``[ilo, ihi]`` is the box, in voxel coordinates, of
    the blocks that may hold the surface (rays that miss it are culled at once).  Blocks
    (``2**shift`` cells a side) without a transverse cell (mask 0) are crossed a whole block at
    a time.  The march starts at ``max(tstart, 0)`` (or where the ray enters the box, if
    later): a caller that knows no transverse cell of the ray lies before ``tstart`` (see
    :func:`cell_depths`) passes it to skip the cells and empty blocks in front – the march from
    that cut walks the cells of the march from 0 (see :func:`_cut`), so the hit is the same to
    the bit.  It ends at ``tlimit`` (or where the ray leaves the box).

    Returns ``(t, i, j, k, cells, transverse, blocks)``: ray parameter of the hit (``inf`` for
    none), the hit cell, and the work done.
    """
    nx, nxy, nbx, nbxy, shift, ilo0, ilo1, ilo2, ihi0, ihi1, ihi2 = grid
    cells = 0
    trans = 0
    blocks = 0
    if not (math.isfinite(dx) and math.isfinite(dy) and math.isfinite(dz)
            and math.isfinite(ox) and math.isfinite(oy) and math.isfinite(oz)):
        return _INF, -1, -1, -1, cells, trans, blocks
    # Slab clipping; a zero (or -0.0) component is tested by position, never divided by.
    # ``ent`` is the axis of the face through which the ray entered the current cell (-1: it
    # started inside): alpha's coordinate on that axis is then exactly the face's.
    ent = -1
    t0 = tstart if tstart > 0.0 else 0.0
    t1 = tlimit
    # Clip to the box axis by axis (see _slab for components too small to invert).  A start
    # on a box face, or faces entered at one parameter, enter through the last such face
    # (>=): the cut (t0, ent) then consumes every face at t0, as the box clamp below does –
    # a start exactly at the box entry is the box entry.
    ix, sx, ta, tb, inside = _slab(ox, dx, ilo0, ihi0)
    if not inside:
        return _INF, -1, -1, -1, cells, trans, blocks
    if ta >= t0:
        t0 = ta
        ent = 0
    t1 = min(t1, tb)
    iy, sy, ta, tb, inside = _slab(oy, dy, ilo1, ihi1)
    if not inside:
        return _INF, -1, -1, -1, cells, trans, blocks
    if ta >= t0:
        t0 = ta
        ent = 1
    t1 = min(t1, tb)
    iz, sz, ta, tb, inside = _slab(oz, dz, ilo2, ihi2)
    if not inside:
        return _INF, -1, -1, -1, cells, trans, blocks
    if ta >= t0:
        t0 = ta
        ent = 2
    t1 = min(t1, tb)
    if not (t0 <= t1):  # also false for NaN
        return _INF, -1, -1, -1, cells, trans, blocks

    # Offsets from a cell index to its exit plane on each axis (1 going up, 0 going down).
    offx = 1 if sx > 0 else 0
    offy = 1 if sy > 0 else 0
    offz = 1 if sz > 0 else 0
    # Entry cell: the DDA's cell at the cut (t0, ent) – see _cut – clamped into the box (the
    # entry point may round to just outside it; on the entry axis the clamp is the face).
    i = int(math.floor(ox + t0 * dx))
    if sx != 0 and ent != 0:
        i = _cut(i, sx, offx, ox, ix, t0, 0 < ent)
    i = min(max(i, ilo0), ihi0 - 1)
    j = int(math.floor(oy + t0 * dy))
    if sy != 0 and ent != 1:
        j = _cut(j, sy, offy, oy, iy, t0, 1 < ent)
    j = min(max(j, ilo1), ihi1 - 1)
    k = int(math.floor(oz + t0 * dz))
    if sz != 0 and ent != 2:
        k = _cut(k, sz, offz, oz, iz, t0, 2 < ent)
    k = min(max(k, ilo2), ihi2 - 1)
    tcur = t0
    bmask = (1 << shift) - 1
    shift2 = 2 * shift
    # Parameters of the next cell boundary on each axis.  Each is recomputed from the index when
    # that axis steps (never accumulated), so long rays do not drift.
    tx = (i + offx - ox) * ix if sx != 0 else _INF
    ty = (j + offy - oy) * iy if sy != 0 else _INF
    tz = (k + offz - oz) * iz if sz != 0 else _INF
    # Every iteration moves at least one index one step in the ray's direction and no index
    # backwards, so this bound can never cut a ray short – and no loop can be endless.
    nsteps = (ihi0 - ilo0) + (ihi1 - ilo1) + (ihi2 - ilo2) + 3
    for _ in range(nsteps):
        a = i >> shift
        b = j >> shift
        c = k >> shift
        m = cand[a + nbx * b + nbxy * c]
        if m == 0:
            # Cross the whole block: find where the ray leaves it.
            bx = _INF
            if sx != 0:
                bx = (((a + offx) << shift) - ox) * ix
            by = _INF
            if sy != 0:
                by = (((b + offy) << shift) - oy) * iy
            bz = _INF
            if sz != 0:
                bz = (((c + offz) << shift) - oz) * iz
            texit = min(bx, by, bz)
            blocks += 1
            if not (texit < t1):
                return _INF, -1, -1, -1, cells, trans, blocks
            if texit < tcur:
                texit = tcur
            # Exit axis (ties: x, then y, then z; the other tied axis steps next iteration).
            if bx <= by and bx <= bz:
                ent = 0
            elif by <= bz:
                ent = 1
            else:
                ent = 2
            # Non-exit axes: the DDA's cell at the cut (texit, ent) (see _cut: the landing is
            # where the cell-by-cell march would be, whatever cell of the block the ray is in),
            # kept inside this block and never behind the current cell – both no-ops for a
            # march that was on the DDA's path, kept as guards for degenerate rays.
            if sx > 0:
                if ent != 0:
                    i = min(max(_cut(int(math.floor(ox + texit * dx)), sx, offx, ox, ix, texit, True), i),
                            min((a + 1) << shift, ihi0) - 1)
                else:
                    i = (a + 1) << shift
            elif sx < 0:
                if ent != 0:
                    i = max(min(_cut(int(math.floor(ox + texit * dx)), sx, offx, ox, ix, texit, True), i),
                            max(a << shift, ilo0))
                else:
                    i = (a << shift) - 1
            if sy > 0:
                if ent != 1:
                    j = min(max(_cut(int(math.floor(oy + texit * dy)), sy, offy, oy, iy, texit, 1 < ent), j),
                            min((b + 1) << shift, ihi1) - 1)
                else:
                    j = (b + 1) << shift
            elif sy < 0:
                if ent != 1:
                    j = max(min(_cut(int(math.floor(oy + texit * dy)), sy, offy, oy, iy, texit, 1 < ent), j),
                            max(b << shift, ilo1))
                else:
                    j = (b << shift) - 1
            if sz > 0:
                if ent != 2:
                    k = min(max(_cut(int(math.floor(oz + texit * dz)), sz, offz, oz, iz, texit, False), k),
                            min((c + 1) << shift, ihi2) - 1)
                else:
                    k = (c + 1) << shift
            elif sz < 0:
                if ent != 2:
                    k = max(min(_cut(int(math.floor(oz + texit * dz)), sz, offz, oz, iz, texit, False), k),
                            max(c << shift, ilo2))
                else:
                    k = (c << shift) - 1
            tcur = texit
            if i < ilo0 or i >= ihi0 or j < ilo1 or j >= ihi1 or k < ilo2 or k >= ihi2:
                return _INF, -1, -1, -1, cells, trans, blocks
            if sx != 0:
                tx = (i + offx - ox) * ix
            if sy != 0:
                ty = (j + offy - oy) * iy
            if sz != 0:
                tz = (k + offz - oz) * iz
            continue

        tnext = min(tx, ty, tz, t1)
        if tnext < tcur:
            tnext = tcur
        cells += 1
        # The cell's bit in its block's occupancy mask: transverse (equation 1, NaN-free)?
        bit = (i & bmask) | ((j & bmask) << shift) | ((k & bmask) << shift2)
        if (m >> bit) & 1:
            base = i + nx * j + nxy * k
            c000 = flat[base]
            c100 = flat[base + 1]
            c010 = flat[base + nx]
            c110 = flat[base + nx + 1]
            c001 = flat[base + nxy]
            c101 = flat[base + nxy + 1]
            c011 = flat[base + nxy + nx]
            c111 = flat[base + nxy + nx + 1]
            trans += 1
            # Entry alpha and exit beta on the cell's facets, in cell-local coordinates.
            au, av, aw, bu, bv, bw = facet_points(ox, oy, oz, dx, dy, dz, tcur, tnext, ent,
                                                  sx, sy, sz, tx, ty, tz, i, j, k)
            s = -2.0
            if exact:
                s = _cubic_first_root(c000, c100, c010, c110, c001, c101, c011, c111,
                                      au, av, aw, bu, bv, bw, iso)
                if s >= 0.0:
                    return tcur + s * (tnext - tcur), i, j, k, cells, trans, blocks
            if s == -2.0:
                fa = _trilinear(c000, c100, c010, c110, c001, c101, c011, c111, au, av, aw)
                fb = _trilinear(c000, c100, c010, c110, c001, c101, c011, c111, bu, bv, bw)
                # Span test; it implies fa != fb, so equation 2 never divides by zero.
                if (fa <= iso < fb) or (fb <= iso < fa):
                    s = (iso - fa) / (fb - fa)
                    return tcur + s * (tnext - tcur), i, j, k, cells, trans, blocks
        if not (tnext < t1):
            return _INF, -1, -1, -1, cells, trans, blocks
        # Step to the neighbour across the nearest boundary (ties: x, then y, then z – the ray
        # then visits the zero-length cell at the edge, so no cell is ever skipped).
        if tx <= ty and tx <= tz:
            i += sx
            ent = 0
            if i < ilo0 or i >= ihi0:
                return _INF, -1, -1, -1, cells, trans, blocks
            tx = (i + offx - ox) * ix
        elif ty <= tz:
            j += sy
            ent = 1
            if j < ilo1 or j >= ihi1:
                return _INF, -1, -1, -1, cells, trans, blocks
            ty = (j + offy - oy) * iy
        else:
            k += sz
            ent = 2
            if k < ilo2 or k >= ihi2:
                return _INF, -1, -1, -1, cells, trans, blocks
            tz = (k + offz - oz) * iz
        tcur = tnext
    return _INF, -1, -1, -1, cells, trans, blocks


# ------------------------------------------------------------------------------------------------
# Normals
# ------------------------------------------------------------------------------------------------
@njit()
def _grad_axis(values, i, j, k, axis, h):
    # Equation 3 as a derivative in world units: central inside, one-sided on the grid's faces.
    n = values.shape[axis]
    if axis == 0:
        lo = i - 1 if i > 0 else i
        hi = i + 1 if i < n - 1 else i
        return (values[hi, j, k] - values[lo, j, k]) / ((hi - lo) * h)
    if axis == 1:
        lo = j - 1 if j > 0 else j
        hi = j + 1 if j < n - 1 else j
        return (values[i, hi, k] - values[i, lo, k]) / ((hi - lo) * h)
    lo = k - 1 if k > 0 else k
    hi = k + 1 if k < n - 1 else k
    return (values[i, j, hi] - values[i, j, lo]) / ((hi - lo) * h)


@njit()
def normal_at(values, flat, i, j, k, u, v, w, hx, hy, hz):
    """Trilinear interpolation, at local ``(u, v, w)`` of cell ``(i, j, k)``, of the voxel
    gradients (world units).  Returns the raw gradient ``(gx, gy, gz)``; may be zero or NaN."""
    nx, ny, nz = values.shape
    if 1 <= i and i + 2 < nx and 1 <= j and j + 2 < ny and 1 <= k and k + 2 < nz:
        # All eight corners are interior: central differences straight from the flat buffer
        # (the common case; the general loop below handles the grid's faces).
        sy = nx
        sz = nx * ny
        p0 = i + sy * j + sz * k
        p1 = p0 + sy
        p2 = p0 + sz
        p3 = p2 + sy
        # The 32 distinct voxels of the eight central differences, each read once, and the
        # sums in the order of the corner loop (di fastest): the same bits as that loop.
        a00 = flat[p0]
        a01 = flat[p0 + 1]
        a10 = flat[p1]
        a11 = flat[p1 + 1]
        a20 = flat[p2]
        a21 = flat[p2 + 1]
        a30 = flat[p3]
        a31 = flat[p3 + 1]
        u0 = 1.0 - u
        v0 = 1.0 - v
        w0 = 1.0 - w
        w000 = u0 * v0 * w0
        w100 = u * v0 * w0
        w010 = u0 * v * w0
        w110 = u * v * w0
        w001 = u0 * v0 * w
        w101 = u * v0 * w
        w011 = u0 * v * w
        w111 = u * v * w
        gx = 0.0
        gx += w000 * (a01 - flat[p0 - 1])
        gx += w100 * (flat[p0 + 2] - a00)
        gx += w010 * (a11 - flat[p1 - 1])
        gx += w110 * (flat[p1 + 2] - a10)
        gx += w001 * (a21 - flat[p2 - 1])
        gx += w101 * (flat[p2 + 2] - a20)
        gx += w011 * (a31 - flat[p3 - 1])
        gx += w111 * (flat[p3 + 2] - a30)
        gy = 0.0
        gy += w000 * (a10 - flat[p0 - sy])
        gy += w100 * (a11 - flat[p0 + 1 - sy])
        gy += w010 * (flat[p1 + sy] - a00)
        gy += w110 * (flat[p1 + 1 + sy] - a01)
        gy += w001 * (a30 - flat[p2 - sy])
        gy += w101 * (a31 - flat[p2 + 1 - sy])
        gy += w011 * (flat[p3 + sy] - a20)
        gy += w111 * (flat[p3 + 1 + sy] - a21)
        gz = 0.0
        gz += w000 * (a20 - flat[p0 - sz])
        gz += w100 * (a21 - flat[p0 + 1 - sz])
        gz += w010 * (a30 - flat[p1 - sz])
        gz += w110 * (a31 - flat[p1 + 1 - sz])
        gz += w001 * (flat[p2 + sz] - a00)
        gz += w101 * (flat[p2 + 1 + sz] - a01)
        gz += w011 * (flat[p3 + sz] - a10)
        gz += w111 * (flat[p3 + 1 + sz] - a11)
        return gx * (0.5 / hx), gy * (0.5 / hy), gz * (0.5 / hz)
    gx = 0.0
    gy = 0.0
    gz = 0.0
    for dk in range(2):
        wk = w if dk == 1 else 1.0 - w
        for dj in range(2):
            wj = v if dj == 1 else 1.0 - v
            for di in range(2):
                wi = u if di == 1 else 1.0 - u
                wgt = wi * wj * wk
                gx += wgt * _grad_axis(values, i + di, j + dj, k + dk, 0, hx)
                gy += wgt * _grad_axis(values, i + di, j + dj, k + dk, 1, hy)
                gz += wgt * _grad_axis(values, i + di, j + dj, k + dk, 2, hz)
    return gx, gy, gz


# ------------------------------------------------------------------------------------------------
# The per-hit normal with a cell's differences reused (issue 15 part 1)
# ------------------------------------------------------------------------------------------------
# Neighbouring hits nearly always share their cell (at 60³ → 500² a cell covers 8–25 pixels),
# and so all 24 central differences of :func:`normal_at`'s interior branch: the object-order
# tail keeps them per cell in a small direct-mapped cache, and per hit only the eight weights
# and the 24 products and sums remain – the same float operations in the same order, hence
# normal_at's bits.  Row ``s`` of the cache ``dc`` (NSLOTS, NDIFF) float64 holds the differences
# of the interior cell whose flat index (``i + nx j + nx ny k``) is ``dkey[s]`` (-1: none):
# gx's eight in normal_at's corner order (di fastest), then gy's, then gz's.
NDIFF = 24
#: Cache slots: a cell's slot is the low two bits of each of its indices, so the up to 4×4×4
#: neighbouring cells a tile's hits fall in never evict one another.
NSLOTS = 64


@njit(inline=True)
def diff_slot(i, j, k):
    """The cache slot of cell ``(i, j, k)`` (see ``NSLOTS``)."""
    return (i & 3) | ((j & 3) << 2) | ((k & 3) << 4)


@njit(inline=True)
def interior_cell(nx, ny, nz, i, j, k):
    """Whether all eight corners of cell ``(i, j, k)`` of an ``nx × ny × nz`` grid have central
    differences on every axis (:func:`normal_at`'s interior branch; else its general loop)."""
    return 1 <= i and i + 2 < nx and 1 <= j and j + 2 < ny and 1 <= k and k + 2 < nz


@njit(inline=True)
def cell_differences(flat, p0, sy, sz, dc, s):
    """Write the 24 central differences of the interior cell at flat index ``p0`` (strides
    ``sy = nx``, ``sz = nx ny``) to ``dc[s]``: :func:`normal_at`'s expressions, so the same
    values (in the volume's dtype, widened exactly to float64)."""
    p1 = p0 + sy
    p2 = p0 + sz
    p3 = p2 + sy
    a00 = flat[p0]
    a01 = flat[p0 + 1]
    a10 = flat[p1]
    a11 = flat[p1 + 1]
    a20 = flat[p2]
    a21 = flat[p2 + 1]
    a30 = flat[p3]
    a31 = flat[p3 + 1]
    dc[s, 0] = a01 - flat[p0 - 1]
    dc[s, 1] = flat[p0 + 2] - a00
    dc[s, 2] = a11 - flat[p1 - 1]
    dc[s, 3] = flat[p1 + 2] - a10
    dc[s, 4] = a21 - flat[p2 - 1]
    dc[s, 5] = flat[p2 + 2] - a20
    dc[s, 6] = a31 - flat[p3 - 1]
    dc[s, 7] = flat[p3 + 2] - a30
    dc[s, 8] = a10 - flat[p0 - sy]
    dc[s, 9] = a11 - flat[p0 + 1 - sy]
    dc[s, 10] = flat[p1 + sy] - a00
    dc[s, 11] = flat[p1 + 1 + sy] - a01
    dc[s, 12] = a30 - flat[p2 - sy]
    dc[s, 13] = a31 - flat[p2 + 1 - sy]
    dc[s, 14] = flat[p3 + sy] - a20
    dc[s, 15] = flat[p3 + 1 + sy] - a21
    dc[s, 16] = a20 - flat[p0 - sz]
    dc[s, 17] = a21 - flat[p0 + 1 - sz]
    dc[s, 18] = a30 - flat[p1 - sz]
    dc[s, 19] = a31 - flat[p1 + 1 - sz]
    dc[s, 20] = flat[p2 + sz] - a00
    dc[s, 21] = flat[p2 + 1 + sz] - a01
    dc[s, 22] = flat[p3 + sz] - a10
    dc[s, 23] = flat[p3 + 1 + sz] - a11


@njit(inline=True)
def normal_from_differences(dc, s, u, v, w, hx, hy, hz):
    """:func:`normal_at`'s interior branch from the cell's differences ``dc[s]`` (written by
    :func:`cell_differences`) at local ``(u, v, w)``: its weights, products and sums in its
    order, so its bits.  Returns the raw gradient ``(gx, gy, gz)`` (world units)."""
    u0 = 1.0 - u
    v0 = 1.0 - v
    w0 = 1.0 - w
    w000 = u0 * v0 * w0
    w100 = u * v0 * w0
    w010 = u0 * v * w0
    w110 = u * v * w0
    w001 = u0 * v0 * w
    w101 = u * v0 * w
    w011 = u0 * v * w
    w111 = u * v * w
    gx = 0.0
    gx += w000 * dc[s, 0]
    gx += w100 * dc[s, 1]
    gx += w010 * dc[s, 2]
    gx += w110 * dc[s, 3]
    gx += w001 * dc[s, 4]
    gx += w101 * dc[s, 5]
    gx += w011 * dc[s, 6]
    gx += w111 * dc[s, 7]
    gy = 0.0
    gy += w000 * dc[s, 8]
    gy += w100 * dc[s, 9]
    gy += w010 * dc[s, 10]
    gy += w110 * dc[s, 11]
    gy += w001 * dc[s, 12]
    gy += w101 * dc[s, 13]
    gy += w011 * dc[s, 14]
    gy += w111 * dc[s, 15]
    gz = 0.0
    gz += w000 * dc[s, 16]
    gz += w100 * dc[s, 17]
    gz += w010 * dc[s, 18]
    gz += w110 * dc[s, 19]
    gz += w001 * dc[s, 20]
    gz += w101 * dc[s, 21]
    gz += w011 * dc[s, 22]
    gz += w111 * dc[s, 23]
    return gx * (0.5 / hx), gy * (0.5 / hy), gz * (0.5 / hz)


# Inlined (numba IR) into its callers, as shade: a call would pay the reference counting of its
# four array arguments per hit.
@njit(inline=True)
def normal_cached(values, flat, dc, dkey, i, j, k, u, v, w, hx, hy, hz):
    """:func:`normal_at` (the same bits), an interior cell's differences taken from the cache
    ``dc`` / ``dkey`` (see ``NDIFF``) and computed into it on a miss.  Cells on the grid's faces
    take :func:`normal_at` itself.  Returns ``(gx, gy, gz, computed)``: ``computed`` is 1 when
    the differences were read from the volume (a miss or a face cell), else 0."""
    nx, ny, nz = values.shape
    if not interior_cell(nx, ny, nz, i, j, k):
        gx, gy, gz = normal_at(values, flat, i, j, k, u, v, w, hx, hy, hz)
        return gx, gy, gz, 1
    p0 = i + nx * j + nx * ny * k
    s = diff_slot(i, j, k)
    miss = 0
    if dkey[s] != p0:
        cell_differences(flat, p0, nx, nx * ny, dc, s)
        dkey[s] = p0
        miss = 1
    gx, gy, gz = normal_from_differences(dc, s, u, v, w, hx, hy, hz)
    return gx, gy, gz, miss


@njit()
def _powi(x, n):
    """``x ** n`` for an integer ``n >= 0`` by binary exponentiation."""
    result = 1.0
    while n > 0:
        if n & 1:
            result *= x
        x *= x
        n >>= 1
    return result


# ------------------------------------------------------------------------------------------------
# Shading
# ------------------------------------------------------------------------------------------------
def grid_tuple(values_shape, occupancy_shape, shift, box):
    """The integers :func:`cast` needs, as one tuple (numba passes it by value, like scalars)."""
    nx, ny = values_shape[0], values_shape[1]
    nbx, nby = occupancy_shape[0], occupancy_shape[1]
    return (np.int64(nx), np.int64(nx * ny), np.int64(nbx), np.int64(nbx * nby), np.int64(shift),
            np.int64(box[0]), np.int64(box[1]), np.int64(box[2]),
            np.int64(box[3]), np.int64(box[4]), np.int64(box[5]))


# Inlined at numba-IR level into its one caller: as a call it costs the reference counting of
# its five array arguments per hit (+12 % on a plain 60³ → 500² render, 19.3 → 21.8 ms CPU).
@njit(inline=True)
def shade(flat, cand, grid, params, lights, material, shin_int, exact, px, py, pz,
          nx_, ny_, nz_, ux, uy, uz):
    """Two-sided Blinn–Phong colour of a hit, with its shadow rays.

    ``(px, py, pz)`` is the hit (world), ``(nx_, ny_, nz_)`` the unit normal (the field's
    gradient direction), ``(ux, uy, uz)`` the unit ray direction; ``shin_int`` the specular
    exponent when it is a small integer (else -1); ``exact`` the method of the shadow rays.  Lights (rows ``L_*`` of ``dsr._layout``)
    that cast shadows send one ray from just off the surface through the same volume (see
    :func:`cast`), but only from hits they illuminate.

    Returns ``(r, g, b, shadow_rays, specular_terms, cells, transverse, blocks)``: each channel
    clipped to at most 1 and the work done.
    """
    fx = params[P_CAM + 3]
    fy = params[P_CAM + 4]
    fz = params[P_CAM + 5]
    ka = material[M_AMBIENT]
    kd = material[M_DIFFUSE]
    ks = material[M_SPECULAR]
    shin = material[M_EXPONENT]
    n_shadow = 0
    n_spec = 0
    n_cells = 0
    n_trans = 0
    n_blocks = 0
    # Light the side facing the viewer; the far side of the surface (ray going from <= iso to
    # > iso) gets the back colour.
    vx = -ux
    vy = -uy
    vz = -uz
    back = nx_ * vx + ny_ * vy + nz_ * vz < 0.0
    if back:
        nx_ = -nx_
        ny_ = -ny_
        nz_ = -nz_
        cr = material[M_BACK]
        cg = material[M_BACK + 1]
        cb = material[M_BACK + 2]
    else:
        cr = material[M_COLOUR]
        cg = material[M_COLOUR + 1]
        cb = material[M_COLOUR + 2]
    out_r = ka * cr
    out_g = ka * cg
    out_b = ka * cb
    for li in range(lights.shape[0]):
        kind = lights[li, L_KIND]
        dist = _INF
        if kind == LIGHT_HEAD:
            lx = -fx
            ly = -fy
            lz = -fz
        elif kind == LIGHT_DIRECTIONAL:
            lx = -lights[li, L_VEC]
            ly = -lights[li, L_VEC + 1]
            lz = -lights[li, L_VEC + 2]
        else:
            lx = lights[li, L_VEC] - px
            ly = lights[li, L_VEC + 1] - py
            lz = lights[li, L_VEC + 2] - pz
            dist = math.sqrt(lx * lx + ly * ly + lz * lz)
            if not dist > 0.0:
                continue
            lx /= dist
            ly /= dist
            lz /= dist
        ndl = nx_ * lx + ny_ * ly + nz_ * lz
        if not ndl > 0.0:
            continue  # unlit side: no diffuse, no specular, no shadow ray
        if lights[li, L_SHADOWS] != 0.0:
            # Shadow ray from just off the surface, through the same volume.
            bias = params[P_SHADOW_BIAS]
            ihx = 1.0 / params[P_SPACING]
            ihy = 1.0 / params[P_SPACING + 1]
            ihz = 1.0 / params[P_SPACING + 2]
            sxw = px + bias * nx_
            syw = py + bias * ny_
            szw = pz + bias * nz_
            n_shadow += 1
            st, _i, _j, _k, nc, nt, nb = cast(
                flat, cand, grid,
                (sxw - params[P_ORIGIN]) * ihx, (syw - params[P_ORIGIN + 1]) * ihy,
                (szw - params[P_ORIGIN + 2]) * ihz,
                lx * ihx, ly * ihy, lz * ihz, 0.0, dist, params[P_ISO], exact)
            n_cells += nc
            n_trans += nt
            n_blocks += nb
            if st < _INF:
                continue
        lr = lights[li, L_RGB]
        lg = lights[li, L_RGB + 1]
        lb = lights[li, L_RGB + 2]
        out_r += kd * ndl * cr * lr
        out_g += kd * ndl * cg * lg
        out_b += kd * ndl * cb * lb
        if ks > 0.0:
            # Blinn-Phong half vector, as VTK's OpenGL shaders.
            hx_ = lx + vx
            hy_ = ly + vy
            hz_ = lz + vz
            hl = math.sqrt(hx_ * hx_ + hy_ * hy_ + hz_ * hz_)
            if hl > 0.0:
                ndh = (nx_ * hx_ + ny_ * hy_ + nz_ * hz_) / hl
                if ndh > 0.0:
                    if shin_int >= 0:
                        sp = ks * _powi(ndh, shin_int)
                    else:
                        sp = ks * ndh ** shin
                    out_r += sp * material[M_SPECULAR_COLOUR] * lr
                    out_g += sp * material[M_SPECULAR_COLOUR + 1] * lg
                    out_b += sp * material[M_SPECULAR_COLOUR + 2] * lb
            n_spec += 1
    return (min(out_r, 1.0), min(out_g, 1.0), min(out_b, 1.0),
            n_shadow, n_spec, n_cells, n_trans, n_blocks)


# ------------------------------------------------------------------------------------------------
# Shading in batches (issue 15 part 1): a tile's hits, structure of arrays
# ------------------------------------------------------------------------------------------------
# Rows of the scratch array ``hb`` (NHB, capacity) float64 of :func:`unit_normals` and
# :func:`shade_hits`: per hit its world point, unit ray direction, gradient (then unit normal)
# and colour, and temporaries.  One array, not twenty: a called function pays a reference count
# per array argument, and the rows are contiguous views, which is what LLVM's loop vectoriser
# needs (checked: ymm, vsqrtpd / vdivpd, no vfmadd).
HB_PX = 0
HB_PY = 1
HB_PZ = 2
HB_UX = 3
HB_UY = 4
HB_UZ = 5
HB_NX = 6
HB_NY = 7
HB_NZ = 8
HB_R = 9
HB_G = 10
HB_B = 11
HB_SX = 12  # the normal facing the viewer
HB_SY = 13
HB_SZ = 14
HB_CR = 15  # front or back colour
HB_CG = 16
HB_CB = 17
HB_X = 18  # the specular term's base, then its power
HB_P = 19
HB_OK = 20  # 1.0 where the specular term applies
NHB = 21


@njit()
def unit_normals(hb, n):
    """Normalise the gradients of hits ``[0, n)`` of ``hb`` (rows ``HB_NX..HB_NZ``) in place;
    a vanishing, infinite or NaN gradient becomes ``-`` the unit ray direction (rows
    ``HB_UX..HB_UZ``) – :func:`dsr._kernels.render_image`'s per-hit expressions, in a loop of
    their own so that it runs four hits at a time (the same IEEE operations: the same bits)."""
    gx = hb[HB_NX]
    gy = hb[HB_NY]
    gz = hb[HB_NZ]
    ux = hb[HB_UX]
    uy = hb[HB_UY]
    uz = hb[HB_UZ]
    for h in range(n):
        a = gx[h]
        b = gy[h]
        c = gz[h]
        gl = math.sqrt(a * a + b * b + c * c)
        ok = (gl > 0.0) & (gl < _INF)
        gx[h] = a / gl if ok else -ux[h]
        gy[h] = b / gl if ok else -uy[h]
        gz[h] = c / gl if ok else -uz[h]


@njit()
def shade_hits(hb, n, flat, cand, grid, params, lights, material, shin_int, exact):
    """:func:`shade` for hits ``[0, n)`` of ``hb`` at once: reads the world points, unit ray
    directions and unit normals, writes the colours to rows ``HB_R..HB_B``.

    Without shadow-casting lights every hit takes the same operations in the same order as in
    :func:`shade` – the branches become selects, each light is a pass over the hits (diffuse,
    then specular, as :func:`shade` adds them per hit), and the integral specular power is
    :func:`_powi`'s multiplications bit by bit of the exponent across the hits – so the loops
    vectorise and the colours are :func:`shade`'s to the bit.  A non-integral exponent calls
    ``pow`` per lit hit, as :func:`shade` does.  With a shadow-casting light each hit calls
    :func:`shade` (its shadow rays are marches).

    Returns ``(shadow_rays, specular_terms, cells, transverse, blocks)``, as :func:`shade`.
    """
    px = hb[HB_PX]
    py = hb[HB_PY]
    pz = hb[HB_PZ]
    ux = hb[HB_UX]
    uy = hb[HB_UY]
    uz = hb[HB_UZ]
    nx = hb[HB_NX]
    ny = hb[HB_NY]
    nz = hb[HB_NZ]
    outr = hb[HB_R]
    outg = hb[HB_G]
    outb = hb[HB_B]
    n_shadow = 0
    n_spec = 0
    n_cells = 0
    n_trans = 0
    n_blocks = 0
    shadows = False
    for li in range(lights.shape[0]):
        if lights[li, L_SHADOWS] != 0.0:
            shadows = True
    if shadows:
        for h in range(n):
            r, g, b, ns, nsp, nc, nt, nb = shade(
                flat, cand, grid, params, lights, material, shin_int, exact,
                px[h], py[h], pz[h], nx[h], ny[h], nz[h], ux[h], uy[h], uz[h])
            outr[h] = r
            outg[h] = g
            outb[h] = b
            n_shadow += ns
            n_spec += nsp
            n_cells += nc
            n_trans += nt
            n_blocks += nb
        return n_shadow, n_spec, n_cells, n_trans, n_blocks
    sx = hb[HB_SX]
    sy = hb[HB_SY]
    sz = hb[HB_SZ]
    colr = hb[HB_CR]
    colg = hb[HB_CG]
    colb = hb[HB_CB]
    xs = hb[HB_X]
    ps = hb[HB_P]
    oks = hb[HB_OK]
    fx = params[P_CAM + 3]
    fy = params[P_CAM + 4]
    fz = params[P_CAM + 5]
    ka = material[M_AMBIENT]
    kd = material[M_DIFFUSE]
    ks = material[M_SPECULAR]
    shin = material[M_EXPONENT]
    fr = material[M_COLOUR]
    fg = material[M_COLOUR + 1]
    fb = material[M_COLOUR + 2]
    br = material[M_BACK]
    bg = material[M_BACK + 1]
    bb = material[M_BACK + 2]
    scr = material[M_SPECULAR_COLOUR]
    scg = material[M_SPECULAR_COLOUR + 1]
    scb = material[M_SPECULAR_COLOUR + 2]
    for h in range(n):
        a = nx[h]
        b = ny[h]
        c = nz[h]
        back = a * -ux[h] + b * -uy[h] + c * -uz[h] < 0.0
        sx[h] = -a if back else a
        sy[h] = -b if back else b
        sz[h] = -c if back else c
        cr = br if back else fr
        cg = bg if back else fg
        cb = bb if back else fb
        colr[h] = cr
        colg[h] = cg
        colb[h] = cb
        outr[h] = ka * cr
        outg[h] = ka * cg
        outb[h] = ka * cb
    for li in range(lights.shape[0]):
        kind = lights[li, L_KIND]
        point = kind != LIGHT_HEAD and kind != LIGHT_DIRECTIONAL
        if kind == LIGHT_HEAD:
            l0x = -fx
            l0y = -fy
            l0z = -fz
        elif kind == LIGHT_DIRECTIONAL:
            l0x = -lights[li, L_VEC]
            l0y = -lights[li, L_VEC + 1]
            l0z = -lights[li, L_VEC + 2]
        else:
            l0x = lights[li, L_VEC]
            l0y = lights[li, L_VEC + 1]
            l0z = lights[li, L_VEC + 2]
        lr = lights[li, L_RGB]
        lg = lights[li, L_RGB + 1]
        lb = lights[li, L_RGB + 2]
        spec = ks > 0.0
        n_lit = 0
        for h in range(n):
            lx = l0x
            ly = l0y
            lz = l0z
            ok = True
            if point:
                lx = l0x - px[h]
                ly = l0y - py[h]
                lz = l0z - pz[h]
                dist = math.sqrt(lx * lx + ly * ly + lz * lz)
                ok = dist > 0.0
                lx /= dist
                ly /= dist
                lz /= dist
            a = sx[h]
            b = sy[h]
            c = sz[h]
            ndl = a * lx + b * ly + c * lz
            lit = ok & (ndl > 0.0)
            n_lit += 1 if lit else 0
            outr[h] = outr[h] + kd * ndl * colr[h] * lr if lit else outr[h]
            outg[h] = outg[h] + kd * ndl * colg[h] * lg if lit else outg[h]
            outb[h] = outb[h] + kd * ndl * colb[h] * lb if lit else outb[h]
            if spec:
                # Blinn-Phong half vector, as VTK's OpenGL shaders.
                hx_ = lx + -ux[h]
                hy_ = ly + -uy[h]
                hz_ = lz + -uz[h]
                hl = math.sqrt(hx_ * hx_ + hy_ * hy_ + hz_ * hz_)
                ndh = (a * hx_ + b * hy_ + c * hz_) / hl
                xs[h] = ndh
                oks[h] = 1.0 if (lit & (hl > 0.0) & (ndh > 0.0)) else 0.0
        if not spec:
            continue
        n_spec += n_lit
        if shin_int >= 0:
            # _powi across the hits: the same multiplications of each hit's base, in its order.
            for h in range(n):
                ps[h] = 1.0
            e = shin_int
            while e > 0:
                if e & 1:
                    for h in range(n):
                        ps[h] *= xs[h]
                for h in range(n):
                    xs[h] *= xs[h]
                e >>= 1
        else:
            for h in range(n):
                ps[h] = xs[h] ** shin if oks[h] != 0.0 else 0.0
        for h in range(n):
            sp = ks * ps[h]
            on = oks[h] != 0.0
            outr[h] = outr[h] + sp * scr * lr if on else outr[h]
            outg[h] = outg[h] + sp * scg * lg if on else outg[h]
            outb[h] = outb[h] + sp * scb * lb if on else outb[h]
    for h in range(n):
        outr[h] = min(outr[h], 1.0)
        outg[h] = min(outg[h], 1.0)
        outb[h] = min(outb[h], 1.0)
    return n_shadow, n_spec, n_cells, n_trans, n_blocks


# ------------------------------------------------------------------------------------------------
# The image kernel
# ------------------------------------------------------------------------------------------------
@njit(parallel=True)
def render_image(field, params, flags, samples, shading, work, out):
    """Render every pixel; rows are handed out in the order ``rows`` (interleaved by the caller
    so that both threads get a share of the surface).

    field : (values, flat, occupancy) – the volume (F-ordered), its flat buffer, and the flat
            F-ordered per-block occupancy masks (see :func:`block_masks`).
    params : (NPARAMS,) float64, slots ``P_*`` of ``dsr._layout`` (origin, spacing, camera,
             iso, shadow bias, background).
    flags : (NFLAGS,) int64, slots ``F_*`` (block grid, box, first row, method, outputs).
    samples : (offsets, weights) – offsets (P, S, 2) sub-pixel positions in [0, 1)², P = 1 (one
              pattern) or band rows * W (per pixel, row ``row0`` first); weights (S,) colour
              weight of each sample; sample 0 gives depth / normal / mask.
    shading : (lights, material) – (L, NLIGHT) table and (NMATERIAL,) array, ``L_*``/``M_*``.
    work : (rows, spans, tiles) – the image rows to render (absolute); per row of the whole
           image the columns ``[col0, col1)`` whose rays can meet an occupied block (see
           :func:`row_spans`; ``dsr.render`` passes whole rows, the tiles cull), the other
           pixels get the background without rays; per tile of
           the whole image the depth range of the transverse cells that project onto it (see
           :func:`cell_depths`, six columns): its rays march that range only (less half a
           cell either side), a tile no transverse cell covers takes the background without
           rays, and so do its pixels outside the box of the cells' rectangles.
    out : (rgba, depth, normals, hit, counters) – band-sized outputs (row 0 is image row
          ``row0``); ``rgba`` / ``normals`` may be (1, 1, ·) dummies when not asked for.
    """
    values, flat, cand = field
    offsets, weights = samples
    lights, material = shading
    rows, spans, tiles = work
    rgba, depth, normals, hit, counters = out
    H = spans.shape[0]  # the whole image; the outputs may hold only rows row0 onwards
    W = depth.shape[1]
    grid = (np.int64(values.shape[0]), np.int64(values.shape[0] * values.shape[1]),
            flags[F_NBX], flags[F_NBXY], flags[F_SHIFT],
            flags[F_BOX], flags[F_BOX + 1], flags[F_BOX + 2],
            flags[F_BOX + 3], flags[F_BOX + 4], flags[F_BOX + 5])
    row0 = flags[F_ROW0]
    exact = flags[F_EXACT] != 0
    want_rgba = flags[F_RGBA] != 0
    want_normals = flags[F_NORMALS] != 0
    iso = params[P_ISO]
    nsamp = weights.shape[0]
    per_pixel = offsets.shape[0] > 1
    ox0 = params[P_ORIGIN]
    oy0 = params[P_ORIGIN + 1]
    oz0 = params[P_ORIGIN + 2]
    hx = params[P_SPACING]
    hy = params[P_SPACING + 1]
    hz = params[P_SPACING + 2]
    ihx = 1.0 / hx
    ihy = 1.0 / hy
    ihz = 1.0 / hz
    # Rays march from this far (t is eye-space depth) before their tile's nearest transverse
    # cell to as far behind its farthest: any margin above the rounding of the depths and the
    # plane parameters keeps both ends out of those cells (the start cell is then never
    # transverse, see _cut).  Those errors are a few ulps of the distances involved (the eye's
    # from the grid plus its extent), so 1e-4 of a cell is far above them for an eye closer
    # than ~10¹⁰ cells; half a cell (until issue 15 part 1's fifth attempt) stepped 5–8 % more
    # cells.  Coded as this constant on purpose: the same margin read from ``params`` or with a
    # term for the scene's scale made the kernel 3–9 % slower (docs/performance.md).
    start_margin = 1e-4 * min(hx, hy, hz)
    tile_mask = (1 << TILE_SHIFT) - 1
    sw = 2.0 / W
    sh = 2.0 / H
    ex = params[P_CAM]
    ey = params[P_CAM + 1]
    ez = params[P_CAM + 2]
    fx = params[P_CAM + 3]
    fy = params[P_CAM + 4]
    fz = params[P_CAM + 5]
    rx_u = params[P_CAM + 6]
    ry_u = params[P_CAM + 7]
    rz_u = params[P_CAM + 8]
    rx_v = params[P_CAM + 9]
    ry_v = params[P_CAM + 10]
    rz_v = params[P_CAM + 11]
    parallel = params[P_CAM + 12] != 0.0
    bg0 = params[P_BACKGROUND]
    bg1 = params[P_BACKGROUND + 1]
    bg2 = params[P_BACKGROUND + 2]
    bg3 = params[P_BACKGROUND + 3]
    shin = material[M_EXPONENT]
    # Integral exponents (the usual case) by repeated squaring: a few multiplies instead of pow.
    shin_int = int(shin) if (shin == math.floor(shin) and shin <= 1024.0) else -1
    # A pixel no ray is cast for: the weighted background of all its samples, in the order a
    # pixel of missed rays sums them, so both give the same bytes.
    sum_r = 0.0
    sum_g = 0.0
    sum_b = 0.0
    sum_a = 0.0
    for s in range(nsamp):
        sum_r += weights[s] * bg0
        sum_g += weights[s] * bg1
        sum_b += weights[s] * bg2
        sum_a += weights[s] * bg3
    bg_r = np.uint8(min(max(sum_r, 0.0), 1.0) * 255.0 + 0.5)
    bg_g = np.uint8(min(max(sum_g, 0.0), 1.0) * 255.0 + 0.5)
    bg_b = np.uint8(min(max(sum_b, 0.0), 1.0) * 255.0 + 0.5)
    bg_a = np.uint8(min(max(sum_a, 0.0), 1.0) * 255.0 + 0.5)
    for r in prange(rows.shape[0]):
        row = rows[r]
        orow = row - row0
        n_rays = 0
        n_cells = 0
        n_trans = 0
        n_hits = 0
        n_shadow = 0
        n_normals = 0
        n_spec = 0
        n_blocks = 0
        c0 = spans[row, 0]
        c1 = spans[row, 1]
        trow = row >> TILE_SHIFT
        lo = 0
        hi = 0
        tnear = 0.0
        tfar = 0.0
        for col in range(W):
            pix = orow * W + col  # per-pixel offsets hold the band's rows only
            acc_r = 0.0
            acc_g = 0.0
            acc_b = 0.0
            acc_a = 0.0
            if (col & tile_mask) == 0:
                # A new tile: its depth range, and the columns of it that cast rays – none when
                # no transverse cell covers it (near > far) or this row is outside the box of
                # the cells' rectangles that reach the tile, else those in the row's span and
                # in that box (a ray that can hit passes through one of those rectangles).
                tcol = col >> TILE_SHIFT
                tnear = tiles[trow, tcol, 0] - start_margin
                tfar = tiles[trow, tcol, 1] + start_margin
                lo = max(c0, col)
                hi = min(c1, col + tile_mask + 1)
                if not (tnear <= tfar and tiles[trow, tcol, 4] <= row < tiles[trow, tcol, 5]):
                    hi = lo
                else:
                    if tiles[trow, tcol, 2] > lo:
                        lo = int(tiles[trow, tcol, 2])
                    if tiles[trow, tcol, 3] < hi:
                        hi = int(tiles[trow, tcol, 3])
            if col < lo or col >= hi:
                # Off the projected occupied blocks, or in a tile no transverse cell covers:
                # every sample misses (the same sums as a missed ray, computed once above).
                n_rays += nsamp
                hit[orow, col] = False
                depth[orow, col] = np.nan
                if want_normals:
                    normals[orow, col, 0] = np.nan
                    normals[orow, col, 1] = np.nan
                    normals[orow, col, 2] = np.nan
                if want_rgba:
                    rgba[orow, col, 0] = bg_r
                    rgba[orow, col, 1] = bg_g
                    rgba[orow, col, 2] = bg_b
                    rgba[orow, col, 3] = bg_a
                continue
            for s in range(nsamp):
                wgt = weights[s]
                po = pix if per_pixel else 0
                uu = (col + offsets[po, s, 0]) * sw - 1.0
                vv = 1.0 - (row + offsets[po, s, 1]) * sh
                rx = uu * rx_u + vv * rx_v
                ry = uu * ry_u + vv * ry_v
                rz = uu * rz_u + vv * rz_v
                if parallel:
                    wox = ex + rx
                    woy = ey + ry
                    woz = ez + rz
                    wdx = fx
                    wdy = fy
                    wdz = fz
                else:
                    wox = ex
                    woy = ey
                    woz = ez
                    # Not normalised: forward + offset has unit component along forward, so the
                    # ray parameter t *is* the eye-space depth, and misses never pay for sqrt.
                    wdx = fx + rx
                    wdy = fy + ry
                    wdz = fz + rz
                n_rays += 1
                # Rays that miss the box leave cast at its slab test (the per-row spans have
                # already culled most of them, so a separate pre-test would cost more); they
                # march only the depths of the transverse cells of their tile.
                t, ci, cj, ck, nc, nt, nb = cast(
                    flat, cand, grid, (wox - ox0) * ihx, (woy - oy0) * ihy, (woz - oz0) * ihz,
                    wdx * ihx, wdy * ihy, wdz * ihz, tnear, tfar, iso, exact)
                n_cells += nc
                n_trans += nt
                n_blocks += nb
                is_hit = t < _INF
                if s == 0:
                    hit[orow, col] = is_hit
                    if is_hit:
                        depth[orow, col] = t * (wdx * fx + wdy * fy + wdz * fz)
                    else:
                        depth[orow, col] = np.nan
                    if want_normals:
                        normals[orow, col, 0] = np.nan
                        normals[orow, col, 1] = np.nan
                        normals[orow, col, 2] = np.nan
                if not is_hit:
                    acc_r += wgt * bg0
                    acc_g += wgt * bg1
                    acc_b += wgt * bg2
                    acc_a += wgt * bg3
                    continue
                if s == 0:
                    n_hits += 1
                need_normal = (want_rgba and wgt > 0.0) or (want_normals and s == 0)
                if not need_normal:
                    continue
                # Hit point, world and cell-local.
                gx_w = wox + t * wdx
                gy_w = woy + t * wdy
                gz_w = woz + t * wdz
                inrm = 1.0 / math.sqrt(wdx * wdx + wdy * wdy + wdz * wdz)
                ux = wdx * inrm  # unit ray direction
                uy = wdy * inrm
                uz = wdz * inrm
                lu = _clamp01((gx_w - ox0) * ihx - ci)
                lv = _clamp01((gy_w - oy0) * ihy - cj)
                lw = _clamp01((gz_w - oz0) * ihz - ck)
                gx, gy, gz = normal_at(values, flat, ci, cj, ck, lu, lv, lw, hx, hy, hz)
                n_normals += 1
                gl = math.sqrt(gx * gx + gy * gy + gz * gz)
                if gl > 0.0 and gl < _INF:
                    nx_ = gx / gl
                    ny_ = gy / gl
                    nz_ = gz / gl
                else:
                    # Vanishing (or NaN) gradient: face the viewer.
                    nx_ = -ux
                    ny_ = -uy
                    nz_ = -uz
                if want_normals and s == 0:
                    normals[orow, col, 0] = nx_
                    normals[orow, col, 1] = ny_
                    normals[orow, col, 2] = nz_
                if not (want_rgba and wgt > 0.0):
                    continue
                out_r, out_g, out_b, ns, nsp, nc, nt, nb = shade(
                    flat, cand, grid, params, lights, material, shin_int, exact,
                    gx_w, gy_w, gz_w, nx_, ny_, nz_, ux, uy, uz)
                n_shadow += ns
                n_spec += nsp
                n_cells += nc
                n_trans += nt
                n_blocks += nb
                acc_r += wgt * out_r
                acc_g += wgt * out_g
                acc_b += wgt * out_b
                acc_a += wgt
            if want_rgba:
                rgba[orow, col, 0] = np.uint8(min(max(acc_r, 0.0), 1.0) * 255.0 + 0.5)
                rgba[orow, col, 1] = np.uint8(min(max(acc_g, 0.0), 1.0) * 255.0 + 0.5)
                rgba[orow, col, 2] = np.uint8(min(max(acc_b, 0.0), 1.0) * 255.0 + 0.5)
                rgba[orow, col, 3] = np.uint8(min(max(acc_a, 0.0), 1.0) * 255.0 + 0.5)
        counters[orow, C_RAYS] = n_rays
        counters[orow, C_CELLS] = n_cells
        counters[orow, C_TRANSVERSE] = n_trans
        counters[orow, C_HITS] = n_hits
        counters[orow, C_SHADOW] = n_shadow
        counters[orow, C_NORMALS] = n_normals
        counters[orow, C_SPECULAR] = n_spec
        counters[orow, C_BLOCKS] = n_blocks
