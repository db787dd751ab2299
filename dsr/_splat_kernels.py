"""Object-order DSR: the transverse cells splatted onto the image (private; issue 15 part 1).

The ray caster of ``dsr/_kernels.py`` works in image order: each pixel's ray marches cell by cell
until its span test passes, reloading the eight voxels of every transverse cell it meets.  Here
the loop is turned round.  Per view, every transverse cell (a set bit of the occupancy masks)
gets its conservative screen rectangle (the interval bound of :func:`dsr._kernels.cell_depths`)
and is binned into the 8×8 pixel tiles it overlaps; then each tile loads each of its cells'
voxels *once* and, for every pixel of the cell's rectangle, runs the march's per-cell test on
the pixel's ray.  The first hit by the march's order wins.

Why the picture is the march's, bit for bit (tests: ``tests/dsr/test_dsr_splat.py``):

* The march crosses the grid planes in the order of ``(parameter, axis)`` – each plane's
  parameter ``(plane - o) * inv`` computed by one formula, each axis' sequence monotone, ties
  x, y, z (see ``_kernels._cut``).  So it visits cell ``(i, j, k)`` exactly when, in that order,
  each of the cell's three entry planes comes before each of its exit planes on another axis:
  ``ex <= ty, ex <= tz, ey < tx, ey <= tz, ez < tx, ez < ty`` (``<=`` where the entry's axis
  comes first).  It then enters at ``tcur`` = the last entry plane's parameter, through that
  plane's axis (``ent``), and leaves at ``tnext = min(tx, ty, tz)``: the very numbers the march
  feeds its test, computed here by the same expressions – hence the same α, β, ``F(α)``,
  ``F(β)`` and hit.
* Cells entered later in that order have a later ``(tcur, ent)``; the march returns its first
  passing cell, so the hit kept per pixel is the passing cell of least ``(tcur, ent)``,
  whatever order the cells are splatted in (front to back only lets pixels stop early).
* A march starts at its tile's nearest transverse cell less half a cell, at the eye or where
  the ray enters the transverse cells' box; the first two are never inside a transverse cell
  when every transverse cell lies in front of the eye (checked here, else the caller marches),
  and the box entry is a plane of the same formula.  Its end is behind every cell.
* A ray with a component the march treats as parallel stays in the cell column of
  ``floor(o)`` on that axis (``d == 0``), as the march's; a component so small that ``1 / d``
  overflows but is not zero, and any non-finite ray, is left to the march itself
  (:func:`dsr._kernels.cast` from ``t = 0``, which finds the same hit as from the tile's start).

The (cell, pixel) test is vectorised (docs/performance.md, "object order, vectorised"): in a
tile whose 64 rays are all *regular* (finite, no component the march treats as parallel) a cell
is tested against a tile row's pixels four at a time, branch-free, by :func:`_splat_visits` (the
visit test alone) and, where a lane is left to test, :func:`_splat_lanes` (the span test) –
loops of selects over a structure-of-arrays buffer that LLVM turns into ``<4 x double>`` code,
with the march's expressions, so the same bits (no FMA: compiled without fastmath); a cell's
groups are listed branch-free pass by pass (docs/performance.md, "seventh attempt"), and a tile's
rays are set up four at a time by :func:`_tile_rays`.  Other tiles keep the scalar set-up and
loop, which also handle parallel components.

Normals, shading and shadow rays are the image kernel's code (``normal_at``, ``shade``), fed the
same hit.  Only one sample per pixel, methods ``linear``; the caller dispatches the rest to the
march.  NumPy twin of the geometry: ``dsr/_splat_reference.py``.
"""

from __future__ import annotations

import math

import numpy as np

from ._counters import (
    C_BLOCKS,
    C_CELLS,
    C_HITS,
    C_NORMALS,
    C_RAYS,
    C_SHADOW,
    C_SPECULAR,
    C_TRANSVERSE,
    NCOUNTERS,
)
from ._kernels import (
    HB_NX,
    HB_NY,
    HB_NZ,
    HB_PX,
    HB_PY,
    HB_PZ,
    HB_R,
    HB_G,
    HB_B,
    HB_UX,
    HB_UY,
    HB_UZ,
    NDIFF,
    NHB,
    NSLOTS,
    cast,
    cell_frame,
    cell_rect,
    normal_cached,
    shade_hits,
    unit_normals,
)
from ._layout import (
    F_BOX,
    F_NBX,
    F_NBXY,
    F_NORMALS,
    F_RGBA,
    F_ROW0,
    F_SHIFT,
    M_EXPONENT,
    P_BACKGROUND,
    P_CAM,
    P_ISO,
    P_ORIGIN,
    P_SPACING,
)
from ._numba_config import njit, prange

__all__ = ["SPLAT_TILE_SHIFT", "splat_cells", "splat_image", "splat_inputs"]

_INF = np.inf

#: Edge, as a power of two, of the square pixel tiles the cells are binned into (8×8): a tile is
#: the unit of parallel work and of the per-pixel ray set-up.
SPLAT_TILE_SHIFT = 3


@njit()
def _clamp01(x):
    # As dsr._kernels._clamp01 (a private name of another module: copied, not imported).
    if x < 0.0:
        return 0.0
    if x > 1.0:
        return 1.0
    return x


@njit()
def _trilinear(c000, c100, c010, c110, c001, c101, c011, c111, u, v, w):
    # As dsr._kernels._trilinear, operation for operation (the span test must see its bits).
    c00 = c000 + u * (c100 - c000)
    c10 = c010 + u * (c110 - c010)
    c01 = c001 + u * (c101 - c001)
    c11 = c011 + u * (c111 - c011)
    c0 = c00 + v * (c10 - c00)
    c1 = c01 + v * (c11 - c01)
    return c0 + w * (c1 - c0)


@njit()
def _trilinear_d(c000, c010, c001, c011, d00, d10, d01, d11, u, v, w):
    # _trilinear with its first four differences (c100 - c000, …) computed once per cell: the
    # same operations on the same operands, so the same bits.
    c00 = c000 + u * d00
    c10 = c010 + u * d10
    c01 = c001 + u * d01
    c11 = c011 + u * d11
    c0 = c00 + v * (c10 - c00)
    c1 = c01 + v * (c11 - c01)
    return c0 + w * (c1 - c0)


@njit()
def _clip(x, n):
    return min(max(x, -2.0), n + 2.0)


#: Per tile (``_TT`` pixels), the layout of the structure-of-arrays ray buffer ``rd``: the
#: index-space origin, direction and inverse direction, each a run of ``_TT`` float64.
_TT = 1 << (2 * SPLAT_TILE_SHIFT)
_R_OX = 0
_R_OY = _TT
_R_OZ = 2 * _TT
_R_DX = 3 * _TT
_R_DY = 4 * _TT
_R_DZ = 5 * _TT
_R_IX = 6 * _TT
_R_IY = 7 * _TT
_R_IZ = 8 * _TT
_R_TC = 9 * _TT  # the best hit so far: entry parameter,
_R_T = 10 * _TT  # hit parameter,
_R_ENT = 11 * _TT  # entry axis (0, 1, 2; 3: none) and
_R_Q = 12 * _TT  # cell (an index into splat_cells' cells), as float64 (exact below 2**53)
# What the visit pass found for the span pass (the current cell): entry parameter and axis,
# the three exit parameters, and whether the lane's span test is to run (1.0) or not (0.0).
_R_VT = 13 * _TT
_R_VE = 14 * _TT
_R_VX = 15 * _TT
_R_VY = 16 * _TT
_R_VZ = 17 * _TT
_R_VM = 18 * _TT
_R_N = 19 * _TT
# The same offsets unsigned: numba wraps a negative signed index around (a select per access,
# which leaves LLVM no stride to vectorise with); an unsigned index it takes as it is.
_U_OY = np.uint64(_R_OY)
_U_OZ = np.uint64(_R_OZ)
_U_DX = np.uint64(_R_DX)
_U_DY = np.uint64(_R_DY)
_U_DZ = np.uint64(_R_DZ)
_U_IX = np.uint64(_R_IX)
_U_IY = np.uint64(_R_IY)
_U_IZ = np.uint64(_R_IZ)
_U_TC = np.uint64(_R_TC)
_U_T = np.uint64(_R_T)
_U_ENT = np.uint64(_R_ENT)
_U_Q = np.uint64(_R_Q)
_U_VT = np.uint64(_R_VT)
_U_VE = np.uint64(_R_VE)
_U_VX = np.uint64(_R_VX)
_U_VY = np.uint64(_R_VY)
_U_VZ = np.uint64(_R_VZ)
_U_VM = np.uint64(_R_VM)
#: Lanes of one pass of :func:`_splat_lanes`: a tile row's pixels in aligned groups of four,
#: one AVX2 vector of doubles (the loop's constant trip count lets LLVM vectorise it without
#: a remainder or a runtime check).
_LANES = 4


@njit(inline=True)
def _lane_planes(ox, oy, oz, ix, iy, iz, i, j, k):
    """One lane's entry into cell ``(i, j, k)``: the march's plane parameters and visit test.

    Each axis' entry and exit planes are the two products ``(plane - o) * inv`` (the march's
    expressions: exit of cell i going up ``(i + 1 - o) * inv``, its entry the exit of cell
    i - 1), the pair chosen by the sign of ``inv`` – by sign, not by min / max, so that even
    two products comparing equal as ±0 are taken as the march takes them.  Returns the steps'
    signs, the exit parameters, the entry ``(tcur, ent)`` (the last entry plane, ties to the
    later axis) and whether the march visits the cell (every entry plane before every exit
    plane of another axis in (parameter, axis) order).
    """
    upx = ix > 0.0
    upy = iy > 0.0
    upz = iz > 0.0
    ax = (i - ox) * ix
    bx = (i + 1 - ox) * ix
    ay = (j - oy) * iy
    by = (j + 1 - oy) * iy
    az = (k - oz) * iz
    bz = (k + 1 - oz) * iz
    enx = ax if upx else bx
    tx = bx if upx else ax
    eny = ay if upy else by
    ty = by if upy else ay
    enz = az if upz else bz
    tz = bz if upz else az
    vis = (enx <= ty) & (enx <= tz) & (eny < tx) & (eny <= tz) & (enz < tx) & (enz < ty)
    later_y = eny >= enx
    tcur = eny if later_y else enx
    ent = 1 if later_y else 0
    later_z = enz >= tcur
    tcur = enz if later_z else tcur
    ent = 2 if later_z else ent
    return upx, upy, upz, tx, ty, tz, tcur, ent, vis


@njit(inline=True)
def _splat_visits(rd, p0, lo, hi, i, j, k, zstop, lanes):
    """Of ``_LANES`` pixels ``p0 ..`` of a tile, how many ``[lo, hi)`` examine cell ``(i, j,
    k)`` (not hit before ``zstop``) and how many of those the march enters before their best
    hit (the span tests :func:`_splat_lanes` would run): the cheap first half of its test,
    so that the 40 % of passes with no span test stop here.  Each lane's entry, exit
    parameters and "span test to run" go to ``rd``'s ``_R_VT`` … runs for ``_splat_lanes``.
    Branch-free, vectorised; ``lanes`` (= ``_LANES``) is an argument so that LLVM does not
    unroll the loop into scalar code before its loop vectoriser sees it."""
    n_cells = 0
    n_trans = 0
    pu = np.uint64(p0)
    for l in range(lanes):
        p = pu + np.uint64(l)
        b_tc = rd[_U_TC + p]
        b_ent = rd[_U_ENT + p]
        _upx, _upy, _upz, tx, ty, tz, tcur, ent, vis = _lane_planes(
            rd[p], rd[_U_OY + p], rd[_U_OZ + p], rd[_U_IX + p], rd[_U_IY + p], rd[_U_IZ + p],
            i, j, k)
        before = not ((tcur > b_tc) | ((tcur == b_tc) & (ent > b_ent)))
        active = (l >= lo) & (l < hi) & (not (b_tc < zstop))
        tested = active & vis & before
        n_cells += 1 if active else 0
        n_trans += 1 if tested else 0
        rd[_U_VT + p] = tcur
        rd[_U_VE + p] = ent
        rd[_U_VX + p] = tx
        rd[_U_VY + p] = ty
        rd[_U_VZ + p] = tz
        rd[_U_VM + p] = 1.0 if tested else 0.0
    return n_cells, n_trans


@njit(inline=True)
def _splat_lanes(rd, p0, i, j, k, q, c000, c010, c001, c011, d00, d10, d01, d11, iso):
    """The span tests of cell ``(i, j, k)`` against ``_LANES`` pixels ``p0 ..`` of a tile
    (aligned, one tile row) that :func:`_splat_visits` has just examined, branch-free.

    The second half of the (cell, pixel) test of ``splat_image``'s scalar loop, lane by lane
    with selects instead of branches so that LLVM vectorises the loop of constant trip count
    (``<4 x double>`` on AVX2): the entry, the exit parameters and which lanes to test are the
    visit pass's (``_R_VT`` …: the same numbers, stored and reloaded, not recomputed), the
    other lanes are computed and discarded.  Only for *regular* tiles – every pixel's ray
    finite with three non-zero components whose inverses are finite (:func:`_lane_planes`).
    No FMA: the kernels are compiled without fastmath, so LLVM keeps every multiply and add
    rounded on its own (the march's bits; checked in the tests on the compiled code).

    ``rd`` (``_R_N``,) float64 is the tile's ray buffer and best hits (see ``_R_OX`` …),
    ``q`` the cell's index into :func:`splat_cells`' cells, ``c000 …`` its voxels and first
    differences (``_trilinear_d``).  Returns the hits taken.
    """
    n_take = 0
    pu = np.uint64(p0)
    for l in range(_LANES):
        p = pu + np.uint64(l)
        ox = rd[p]
        oy = rd[_U_OY + p]
        oz = rd[_U_OZ + p]
        upx = rd[_U_IX + p] > 0.0
        upy = rd[_U_IY + p] > 0.0
        upz = rd[_U_IZ + p] > 0.0
        tcur = rd[_U_VT + p]
        ent = rd[_U_VE + p]
        tx = rd[_U_VX + p]
        ty = rd[_U_VY + p]
        tz = rd[_U_VZ + p]
        tested = rd[_U_VM + p] != 0.0
        tnext = min(tx, ty, tz)
        dx = rd[_U_DX + p]
        dy = rd[_U_DY + p]
        dz = rd[_U_DZ + p]
        au = _clamp01(ox + tcur * dx - i)
        av = _clamp01(oy + tcur * dy - j)
        aw = _clamp01(oz + tcur * dz - k)
        au = (0.0 if upx else 1.0) if ent == 0 else au
        av = (0.0 if upy else 1.0) if ent == 1 else av
        aw = (0.0 if upz else 1.0) if ent == 2 else aw
        bu = _clamp01(ox + tnext * dx - i)
        bv = _clamp01(oy + tnext * dy - j)
        bw = _clamp01(oz + tnext * dz - k)
        bu = (1.0 if upx else 0.0) if tnext == tx else bu
        bv = (1.0 if upy else 0.0) if tnext == ty else bv
        bw = (1.0 if upz else 0.0) if tnext == tz else bw
        fa = _trilinear_d(c000, c010, c001, c011, d00, d10, d01, d11, au, av, aw)
        fb = _trilinear_d(c000, c010, c001, c011, d00, d10, d01, d11, bu, bv, bw)
        passes = ((fa <= iso) & (iso < fb)) | ((fb <= iso) & (iso < fa))
        # The span test implies fa != fb; other lanes divide by 1 (no 0 / 0 computed at all).
        s = (iso - fa) / ((fb - fa) if passes else 1.0)
        t = tcur + s * (tnext - tcur)
        take = tested & passes
        n_take += 1 if take else 0
        rd[_U_TC + p] = tcur if take else rd[_U_TC + p]
        rd[_U_ENT + p] = ent if take else rd[_U_ENT + p]
        rd[_U_T + p] = t if take else rd[_U_T + p]
        rd[_U_Q + p] = q if take else rd[_U_Q + p]
    return n_take


@njit(inline=True)
def _tile_rays(rd, ntt, ra, nrow, ca, ncol, sw, sh, ex, ey, ez, fx, fy, fz, rx_u, ry_u, rz_u,
               rx_v, ry_v, rz_v, parallel, ox0, oy0, oz0, ihx, ihy, ihz):
    """A tile's pixel-centre rays into the ray buffer, branch-free: ``splat_image``'s scalar
    set-up for a tile of regular rays, vectorised (the same expressions, so the same bits).

    Pixel ``p`` of the ``2**SPLAT_TILE_SHIFT``-square tile is row ``ra + (p >> SHIFT)``, column
    ``ca + (p & (T - 1))``; all ``ntt`` (= ``_TT``, a run-time number so that LLVM vectorises
    rather than unrolls) are computed, the ``nrow × ncol`` that exist in the band are checked.
    Writes origins, directions and inverses (index space) and resets the best hits; returns how
    many existing pixels' rays are not regular (a component not finite, or one whose inverse
    is not: zero, or so small that ``1 / d`` overflows) – the caller then redoes the tile with
    the scalar set-up, which models those.
    """
    nbad = 0
    for pi in range(ntt):
        p = np.uint64(pi)
        r = pi >> SPLAT_TILE_SHIFT
        c = pi & ((1 << SPLAT_TILE_SHIFT) - 1)
        row = ra + r
        col = ca + c
        # The ray of render_image, expression for expression.
        uu = (col + 0.5) * sw - 1.0
        vv = 1.0 - (row + 0.5) * sh
        rx = uu * rx_u + vv * rx_v
        ry = uu * ry_u + vv * ry_v
        rz = uu * rz_u + vv * rz_v
        wox = (ex + rx) if parallel else ex
        woy = (ey + ry) if parallel else ey
        woz = (ez + rz) if parallel else ez
        wdx = fx if parallel else (fx + rx)
        wdy = fy if parallel else (fy + ry)
        wdz = fz if parallel else (fz + rz)
        ox = (wox - ox0) * ihx
        oy = (woy - oy0) * ihy
        oz = (woz - oz0) * ihz
        dx = wdx * ihx
        dy = wdy * ihy
        dz = wdz * ihz
        ix = 1.0 / dx
        iy = 1.0 / dy
        iz = 1.0 / dz
        ok = ((abs(ox) < _INF) & (abs(oy) < _INF) & (abs(oz) < _INF)
              & (abs(dx) < _INF) & (abs(dy) < _INF) & (abs(dz) < _INF)
              & (abs(ix) < _INF) & (abs(iy) < _INF) & (abs(iz) < _INF))
        exists = (r < nrow) & (c < ncol)
        nbad += 1 if exists & (not ok) else 0
        rd[p] = ox
        rd[_U_OY + p] = oy
        rd[_U_OZ + p] = oz
        rd[_U_DX + p] = dx
        rd[_U_DY + p] = dy
        rd[_U_DZ + p] = dz
        rd[_U_IX + p] = ix
        rd[_U_IY + p] = iy
        rd[_U_IZ + p] = iz
        rd[_U_TC + p] = _INF
        rd[_U_ENT + p] = 3.0
    return nbad


@njit()
def splat_cells(masks, nbx, nby, nbz, shift, origin, spacing, cam, H, W, row0, row1, tile_shift):
    """Bin the transverse cells of ``masks`` into the pixel tiles of rows ``[row0, row1)``.

    ``masks`` is the occupancy masks' F-ordered flat buffer (``nbx × nby × nbz`` blocks: one
    layout whatever the shape, so one compiled signature).  Returns ``(ok, cells, rects, zlo,
    tile_start, tile_list)``: the cells' indices ``(N, 3)``
    int64, their pixel rectangles ``(N, 4)`` ``(c0, c1, r0, r1)`` (columns ``[c0, c1)``, rows
    ``[r0, r1)`` clipped to the band; a pixel whose centre ray passes through the cell lies in
    it, with a pixel of margin), the least eye-space depth of each cell ``(N,)`` float64 (world
    units), and per tile ``ty * ntx + tx`` of the whole image (``T = 2**tile_shift``) the cells
    overlapping it, ``tile_list[tile_start[t]:tile_start[t + 1]]``, in front-to-back order per
    axis (the eye's side of the grid first).  ``ok`` is False when a cell is not wholly in
    front of the eye (``zlo <= 1e-6`` of the scene's extent), for a parallel projection too:
    the march may then start inside a transverse cell, which this path does not reproduce.

    The rectangles are the interval bounds of :func:`dsr._kernels.cell_depths` (centre ± a
    radius common to all cells).
    """
    bs = 1 << shift
    bmask = bs - 1
    n = 0
    for e in range(masks.shape[0]):
        m = masks[e]
        while m != 0:
            m &= m - 1
            n += 1
    T = 1 << tile_shift
    nty = (H + T - 1) >> tile_shift
    ntx = (W + T - 1) >> tile_shift
    cells = np.empty((n, 3), dtype=np.int64)
    rects = np.empty((n, 4), dtype=np.int64)
    zlo = np.empty(n, dtype=np.float64)
    counts = np.zeros(nty * ntx + 1, dtype=np.int64)
    ex = cam[0]
    ey = cam[1]
    ez = cam[2]
    (parallel, hx, hy, hz, px0, py0, pz0, X0, Y0, Z0, Xi, Xj, Xk, Yi, Yj, Yk, Zi, Zj, Zk,
     rX, rY, rZ) = cell_frame(origin, spacing, cam)
    nx = nbx << shift
    ny = nby << shift
    nz = nbz << shift
    ext = max(1.0, abs(px0), abs(py0), abs(pz0))
    ext = max(ext, abs(px0 + nx * hx), abs(py0 + ny * hy), abs(pz0 + nz * hz))
    # Front to back per axis: from the eye's side of the grid (parallel: along forward).  Only
    # the early stop of pixels already hit depends on it, never the picture.
    if parallel:
        upx = cam[3] >= 0.0
        upy = cam[4] >= 0.0
        upz = cam[5] >= 0.0
    else:
        upx = ex <= origin[0] + 0.5 * nx * hx
        upy = ey <= origin[1] + 0.5 * ny * hy
        upz = ez <= origin[2] + 0.5 * nz * hz
    q = 0
    for cc in range(nbz):
        c = cc if upz else nbz - 1 - cc
        for bb in range(nby):
            b = bb if upy else nby - 1 - bb
            for aa in range(nbx):
                a = aa if upx else nbx - 1 - aa
                m = masks[a + nbx * (b + nby * c)]
                if m == 0:
                    continue
                for lkk in range(bs):
                    lk = lkk if upz else bmask - lkk
                    for ljj in range(bs):
                        lj = ljj if upy else bmask - ljj
                        for lii in range(bs):
                            li = lii if upx else bmask - lii
                            bit = li | (lj << shift) | (lk << (2 * shift))
                            if not (m >> np.int64(bit)) & 1:
                                continue
                            i = (a << shift) + li
                            j = (b << shift) + lj
                            k = (c << shift) + lk
                            Xc = X0 + (i * Xi + j * Xj + k * Xk)
                            Yc = Y0 + (i * Yi + j * Yj + k * Yk)
                            Zc = Z0 + (i * Zi + j * Zj + k * Zk)
                            zl = Zc - rZ
                            zh = Zc + rZ
                            xlo = Xc - rX
                            xhi = Xc + rX
                            ylo = Yc - rY
                            yhi = Yc + rY
                            if not zl > 1e-6 * ext:  # also NaN
                                return (False, cells[:0], rects[:0], zlo[:0], counts[:1],
                                        np.empty(0, dtype=np.int64))
                            xmin, xmax, ymin, ymax = cell_rect(xlo, xhi, ylo, yhi, zl, zh, parallel)
                            if not (math.isfinite(xmin) and math.isfinite(xmax)
                                    and math.isfinite(ymin) and math.isfinite(ymax)
                                    and math.isfinite(zh)):
                                return (False, cells[:0], rects[:0], zlo[:0], counts[:1],
                                        np.empty(0, dtype=np.int64))
                            # The pixels whose *centre* lies in the rectangle (one sample per
                            # pixel: no margin for sub-pixel samples), less a thousandth of a
                            # pixel for rounding: u = (col + 0.5) * 2/W - 1, v = 1 - (row + 0.5) * 2/H.
                            c0 = min(max(int(math.ceil(_clip(0.5 * W * (xmin + 1.0), W) - 0.5 - 1e-3)), 0), W)
                            c1 = min(max(int(math.floor(_clip(0.5 * W * (xmax + 1.0), W) - 0.5 + 1e-3)) + 1, 0), W)
                            r0 = min(max(int(math.ceil(_clip(0.5 * H * (1.0 - ymax), H) - 0.5 - 1e-3)), row0), row1)
                            r1 = min(max(int(math.floor(_clip(0.5 * H * (1.0 - ymin), H) - 0.5 + 1e-3)) + 1, row0), row1)
                            if c1 <= c0 or r1 <= r0:
                                continue
                            cells[q, 0] = i
                            cells[q, 1] = j
                            cells[q, 2] = k
                            rects[q, 0] = c0
                            rects[q, 1] = c1
                            rects[q, 2] = r0
                            rects[q, 3] = r1
                            zlo[q] = zl
                            for ty in range(r0 >> tile_shift, ((r1 - 1) >> tile_shift) + 1):
                                for tx in range(c0 >> tile_shift, ((c1 - 1) >> tile_shift) + 1):
                                    counts[ty * ntx + tx + 1] += 1
                            q += 1
    for t in range(nty * ntx):
        counts[t + 1] += counts[t]
    tile_list = np.empty(counts[nty * ntx], dtype=np.int64)
    fill = counts[:-1].copy()
    for e in range(q):
        for ty in range(rects[e, 2] >> tile_shift, ((rects[e, 3] - 1) >> tile_shift) + 1):
            for tx in range(rects[e, 0] >> tile_shift, ((rects[e, 1] - 1) >> tile_shift) + 1):
                t = ty * ntx + tx
                tile_list[fill[t]] = e
                fill[t] += 1
    return True, cells[:q], rects[:q], zlo[:q], counts, tile_list


@njit(parallel=True)
def splat_image(field, params, flags, shading, work, out):
    """Render the band's pixels from the binned transverse cells (see the module docstring).

    field : (values, flat, occupancy) – as :func:`dsr._kernels.render_image`'s.
    params, flags, shading : as :func:`dsr._kernels.render_image`'s (one sample per pixel).
    work : (tile_rows, tile_start, tile_list, cells, rects, zlo, H) – the tile rows to render
           (absolute, any order: each is one unit of parallel work, its pixels written by it
           alone), :func:`splat_cells`' bins, and the whole image's height.
    out : (rgba, depth, normals, hit, counters) – band-sized outputs as ``render_image``'s,
          ``counters`` (len(tile_rows), NCOUNTERS): ``cells_visited`` counts the (cell, pixel)
          pairs examined, ``transverse_cells`` those whose ray passes through the cell (the
          span tests), ``blocks_skipped`` the shadow rays' empty blocks.
    """
    values, flat, cand = field
    lights, material = shading
    tile_rows, tile_start, tile_list, cells, rects, zlo, H = work
    rgba, depth, normals, hit, counters = out
    W = depth.shape[1]
    grid = (np.int64(values.shape[0]), np.int64(values.shape[0] * values.shape[1]),
            flags[F_NBX], flags[F_NBXY], flags[F_SHIFT],
            flags[F_BOX], flags[F_BOX + 1], flags[F_BOX + 2],
            flags[F_BOX + 3], flags[F_BOX + 4], flags[F_BOX + 5])
    ilo0 = flags[F_BOX]
    ilo1 = flags[F_BOX + 1]
    ilo2 = flags[F_BOX + 2]
    ihi0 = flags[F_BOX + 3]
    ihi1 = flags[F_BOX + 4]
    ihi2 = flags[F_BOX + 5]
    row0 = flags[F_ROW0]
    row1 = row0 + depth.shape[0]
    want_rgba = flags[F_RGBA] != 0
    want_normals = flags[F_NORMALS] != 0
    iso = params[P_ISO]
    nx = values.shape[0]
    nxy = values.shape[0] * values.shape[1]
    ox0 = params[P_ORIGIN]
    oy0 = params[P_ORIGIN + 1]
    oz0 = params[P_ORIGIN + 2]
    hx = params[P_SPACING]
    hy = params[P_SPACING + 1]
    hz = params[P_SPACING + 2]
    ihx = 1.0 / hx
    ihy = 1.0 / hy
    ihz = 1.0 / hz
    # A pixel whose best hit entered its cell this far (eye-space depth) before a cell's least
    # depth keeps it: that cell is entered later.  The margin only has to exceed the rounding of
    # the depths and of the plane parameters (a few ulps of the eye's distance from the grid
    # plus its extent): 1e-4 of a cell is ample for an eye closer than ~1e10 cells, as the
    # march's start margin (dsr._kernels.render_image); half a cell examined ~10 % more pairs.
    margin = 1e-4 * min(hx, hy, hz)
    T = 1 << SPLAT_TILE_SHIFT
    ntx = (W + T - 1) >> SPLAT_TILE_SHIFT
    # _LANES, as a number LLVM cannot fold (W >= 1): with a constant trip count it unrolls
    # _splat_visits' small loop into scalar code before the loop vectoriser sees it.
    lanes = _LANES if W > 0 else 1
    ntt = _TT if W > 0 else 1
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
    # The eye in index space (a perspective ray's origin; render_image's expressions).
    eox = (ex - ox0) * ihx
    eoy = (ey - oy0) * ihy
    eoz = (ez - oz0) * ihz
    shin = material[M_EXPONENT]
    shin_int = int(shin) if (shin == math.floor(shin) and shin <= 1024.0) else -1
    # The background of a missed ray, as render_image writes it (weight 1).
    bg_r = np.uint8(min(max(1.0 * bg0, 0.0), 1.0) * 255.0 + 0.5)
    bg_g = np.uint8(min(max(1.0 * bg1, 0.0), 1.0) * 255.0 + 0.5)
    bg_b = np.uint8(min(max(1.0 * bg2, 0.0), 1.0) * 255.0 + 0.5)
    bg_a = np.uint8(min(max(1.0 * bg3, 0.0), 1.0) * 255.0 + 0.5)
    for r in prange(tile_rows.shape[0]):
        ty = tile_rows[r]
        ra = max(ty << SPLAT_TILE_SHIFT, row0)
        rb = min((ty + 1) << SPLAT_TILE_SHIFT, row1)
        n_cells = 0
        n_trans = 0
        n_hits = 0
        n_shadow = 0
        n_normals = 0
        n_spec = 0
        n_blocks = 0
        # Per pixel of a tile: the index-space ray (origin, direction, inverse, step), the cell
        # column of an axis the ray runs parallel to, a state (0 splat, 1 miss, 2 march it),
        # and the best hit so far: entry parameter and axis, hit parameter, cell.
        # The rays' numbers are views of one structure-of-arrays buffer (one base pointer for
        # the vectorised row pass; lanes past the image's edge hold extrapolated rays, possibly
        # inf or NaN, which the passes' selects discard).
        rd = np.zeros(_R_N)
        pox = rd[_R_OX:_R_OX + _TT]
        poy = rd[_R_OY:_R_OY + _TT]
        poz = rd[_R_OZ:_R_OZ + _TT]
        pdx = rd[_R_DX:_R_DX + _TT]
        pdy = rd[_R_DY:_R_DY + _TT]
        pdz = rd[_R_DZ:_R_DZ + _TT]
        pix = rd[_R_IX:_R_IX + _TT]
        piy = rd[_R_IY:_R_IY + _TT]
        piz = rd[_R_IZ:_R_IZ + _TT]
        psx = np.empty(T * T, dtype=np.int64)
        psy = np.empty(T * T, dtype=np.int64)
        psz = np.empty(T * T, dtype=np.int64)
        pfi = np.empty(T * T, dtype=np.int64)
        pfj = np.empty(T * T, dtype=np.int64)
        pfk = np.empty(T * T, dtype=np.int64)
        pstate = np.empty(T * T, dtype=np.int64)
        btc = rd[_R_TC:_R_TC + _TT]
        bt = rd[_R_T:_R_T + _TT]
        bent = rd[_R_ENT:_R_ENT + _TT]
        bq = rd[_R_Q:_R_Q + _TT]
        # Per group of _LANES pixels of a tile row, the latest best entry of its pixels.
        gmax = np.empty(_TT // _LANES)
        glist = np.empty(_TT // _LANES, dtype=np.int64)  # a cell's groups left to test
        bi = np.empty(T * T, dtype=np.int64)
        bj = np.empty(T * T, dtype=np.int64)
        bk = np.empty(T * T, dtype=np.int64)
        hb = np.empty((NHB, T * T))  # the tile's hits for the batched normals and shading
        hpix = np.empty(T * T, dtype=np.int64)
        # The interior cells' central differences, kept across the tile row's hits (neighbouring
        # hits share their cell: dsr._kernels.normal_cached).
        dc = np.empty((NSLOTS, NDIFF))
        dkey = np.full(NSLOTS, -1, dtype=np.int64)
        for tx in range(ntx):
            ca = tx << SPLAT_TILE_SHIFT
            cb = min(ca + T, W)
            tile = ty * ntx + tx
            e0 = tile_start[tile]
            e1 = tile_start[tile + 1]
            if e0 < e1:
                # The tile's rays four at a time; only a tile with a ray the vectorised test
                # does not model (an axis-aligned view's centre rows, say) is set up again,
                # pixel by pixel (a tile's set-up was ~8 % of a render's CPU time).
                regular = _tile_rays(rd, ntt, ra, rb - ra, ca, cb - ca, sw, sh, ex, ey, ez,
                                     fx, fy, fz, rx_u, ry_u, rz_u, rx_v, ry_v, rz_v, parallel,
                                     ox0, oy0, oz0, ihx, ihy, ihz) == 0
                if regular:
                    pstate[:] = 0
                for row in range(ra, rb if not regular else ra):
                    for col in range(ca, cb):
                        p = ((row - ra) << SPLAT_TILE_SHIFT) | (col - ca)
                        btc[p] = _INF
                        bent[p] = 3
                        # The ray of render_image, expression for expression.
                        uu = (col + 0.5) * sw - 1.0
                        vv = 1.0 - (row + 0.5) * sh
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
                            wdx = fx + rx
                            wdy = fy + ry
                            wdz = fz + rz
                        ox = (wox - ox0) * ihx
                        oy = (woy - oy0) * ihy
                        oz = (woz - oz0) * ihz
                        dx = wdx * ihx
                        dy = wdy * ihy
                        dz = wdz * ihz
                        pox[p] = ox
                        poy[p] = oy
                        poz[p] = oz
                        pdx[p] = dx
                        pdy[p] = dy
                        pdz[p] = dz
                        state = 0
                        if not (math.isfinite(dx) and math.isfinite(dy) and math.isfinite(dz)
                                and math.isfinite(ox) and math.isfinite(oy) and math.isfinite(oz)):
                            state = 2
                        # Per axis as _kernels._slab: a component whose inverse overflows runs
                        # parallel to the planes, in the cell column the march clamps it to.
                        inv = 1.0 / dx if dx != 0.0 else _INF
                        if abs(inv) < _INF:
                            pix[p] = inv
                            psx[p] = 1 if dx > 0.0 else -1
                        else:
                            pix[p] = 0.0
                            psx[p] = 0
                            if dx != 0.0:
                                state = 2
                            elif ox < ilo0 or ox > ihi0:
                                state = max(state, 1)
                            else:
                                pfi[p] = min(max(int(math.floor(ox)), ilo0), ihi0 - 1)
                        inv = 1.0 / dy if dy != 0.0 else _INF
                        if abs(inv) < _INF:
                            piy[p] = inv
                            psy[p] = 1 if dy > 0.0 else -1
                        else:
                            piy[p] = 0.0
                            psy[p] = 0
                            if dy != 0.0:
                                state = 2
                            elif oy < ilo1 or oy > ihi1:
                                state = max(state, 1)
                            else:
                                pfj[p] = min(max(int(math.floor(oy)), ilo1), ihi1 - 1)
                        inv = 1.0 / dz if dz != 0.0 else _INF
                        if abs(inv) < _INF:
                            piz[p] = inv
                            psz[p] = 1 if dz > 0.0 else -1
                        else:
                            piz[p] = 0.0
                            psz[p] = 0
                            if dz != 0.0:
                                state = 2
                            elif oz < ilo2 or oz > ihi2:
                                state = max(state, 1)
                            else:
                                pfk[p] = min(max(int(math.floor(oz)), ilo2), ihi2 - 1)
                        if psx[p] == 0 and psy[p] == 0 and psz[p] == 0:
                            state = 2  # no direction at all: whatever the march makes of it
                        pstate[p] = state
                        regular = regular and state == 0 and psx[p] != 0 and psy[p] != 0 and psz[p] != 0
                if regular:
                    # Every ray of the tile regular: the vectorised row pass (same bits).
                    for g in range(_TT // _LANES):
                        gmax[g] = _INF
                    for e in range(e0, e1):
                        q = tile_list[e]
                        i = cells[q, 0]
                        j = cells[q, 1]
                        k = cells[q, 2]
                        lo = max(rects[q, 0], ca) - ca
                        hi = min(rects[q, 1], cb) - ca
                        r0 = max(rects[q, 2], ra)
                        r1 = min(rects[q, 3], rb)
                        zstop = zlo[q] - margin
                        base = i + nx * j + nxy * k
                        c000 = flat[base]
                        c100 = flat[base + 1]
                        c010 = flat[base + nx]
                        c110 = flat[base + nx + 1]
                        c001 = flat[base + nxy]
                        c101 = flat[base + nxy + 1]
                        c011 = flat[base + nxy + nx]
                        c111 = flat[base + nxy + nx + 1]
                        d00 = c100 - c000
                        d10 = c110 - c010
                        d01 = c101 - c001
                        d11 = c111 - c011
                        g0 = lo // _LANES
                        g1 = (hi + _LANES - 1) // _LANES
                        # The cell's groups in three branch-free passes, each listing the groups
                        # the next one needs (a group's test depends on its own pixels alone, so
                        # the order within a cell is free): the groups with a pixel not hit
                        # before the cell's least depth, those with a span test left, the span
                        # tests.  A data-dependent branch per group and pass cost more than the
                        # passes it skipped (docs/performance.md, "seventh attempt").
                        ng = 0
                        for row in range(r0, r1):
                            gr = ((row - ra) << SPLAT_TILE_SHIFT) // _LANES
                            for g in range(gr + g0, gr + g1):
                                glist[ng] = g
                                ng += 0 if gmax[g] < zstop else 1
                        nv = 0
                        for e2 in range(ng):
                            g = glist[e2]
                            gl = (g * _LANES) & (T - 1)
                            nc, nt = _splat_visits(rd, g * _LANES, lo - gl, hi - gl, i, j, k, zstop, lanes)
                            n_cells += nc
                            n_trans += nt
                            glist[nv] = g
                            nv += 1 if nt > 0 else 0
                        for e2 in range(nv):
                            g = glist[e2]
                            _splat_lanes(rd, g * _LANES, i, j, k, q,
                                         c000, c010, c001, c011, d00, d10, d01, d11, iso)
                            # The group's latest best entry (unchanged where nothing was taken).
                            m = -_INF
                            for l in range(_LANES):
                                m = max(m, btc[g * _LANES + l])
                            gmax[g] = m
                    for row in range(ra, rb):
                        for col in range(ca, cb):
                            p = ((row - ra) << SPLAT_TILE_SHIFT) | (col - ca)
                            if btc[p] < _INF:
                                q = int(bq[p])
                                bi[p] = cells[q, 0]
                                bj[p] = cells[q, 1]
                                bk[p] = cells[q, 2]
                else:
                    for e in range(e0, e1):
                        q = tile_list[e]
                        i = cells[q, 0]
                        j = cells[q, 1]
                        k = cells[q, 2]
                        c0 = max(rects[q, 0], ca)
                        c1 = min(rects[q, 1], cb)
                        r0 = max(rects[q, 2], ra)
                        r1 = min(rects[q, 3], rb)
                        zstop = zlo[q] - margin
                        base = i + nx * j + nxy * k
                        c000 = flat[base]
                        c100 = flat[base + 1]
                        c010 = flat[base + nx]
                        c110 = flat[base + nx + 1]
                        c001 = flat[base + nxy]
                        c101 = flat[base + nxy + 1]
                        c011 = flat[base + nxy + nx]
                        c111 = flat[base + nxy + nx + 1]
                        # A perspective ray starts at the eye, the same for every pixel: the
                        # planes' offsets (plane - o) are the cell's, computed once (same bits).
                        ox = eox
                        oy = eoy
                        oz = eoz
                        gx0 = i - ox
                        gx1 = i + 1 - ox
                        gy0 = j - oy
                        gy1 = j + 1 - oy
                        gz0 = k - oz
                        gz1 = k + 1 - oz
                        d00 = c100 - c000
                        d10 = c110 - c010
                        d01 = c101 - c001
                        d11 = c111 - c011
                        for row in range(r0, r1):
                            for col in range(c0, c1):
                                p = ((row - ra) << SPLAT_TILE_SHIFT) | (col - ca)
                                if btc[p] < zstop or pstate[p] != 0:
                                    continue
                                n_cells += 1
                                sx = psx[p]
                                sy = psy[p]
                                sz = psz[p]
                                if parallel:
                                    ox = pox[p]
                                    oy = poy[p]
                                    oz = poz[p]
                                    gx0 = i - ox
                                    gx1 = i + 1 - ox
                                    gy0 = j - oy
                                    gy1 = j + 1 - oy
                                    gz0 = k - oz
                                    gz1 = k + 1 - oz
                                # Entry and exit planes: the march's expressions (exit of cell i
                                # going up: (i + 1 - o) * inv; its entry, the exit of cell i - 1).
                                if sx > 0:
                                    ix = pix[p]
                                    enx = gx0 * ix
                                    tx = gx1 * ix
                                elif sx < 0:
                                    ix = pix[p]
                                    enx = gx1 * ix
                                    tx = gx0 * ix
                                else:
                                    if i != pfi[p]:
                                        continue
                                    enx = -_INF
                                    tx = _INF
                                if sy > 0:
                                    iy = piy[p]
                                    eny = gy0 * iy
                                    ty_ = gy1 * iy
                                elif sy < 0:
                                    iy = piy[p]
                                    eny = gy1 * iy
                                    ty_ = gy0 * iy
                                else:
                                    if j != pfj[p]:
                                        continue
                                    eny = -_INF
                                    ty_ = _INF
                                if sz > 0:
                                    iz = piz[p]
                                    enz = gz0 * iz
                                    tz = gz1 * iz
                                elif sz < 0:
                                    iz = piz[p]
                                    enz = gz1 * iz
                                    tz = gz0 * iz
                                else:
                                    if k != pfk[p]:
                                        continue
                                    enz = -_INF
                                    tz = _INF
                                # Visited by the march: every entry plane before every exit plane
                                # of another axis in (parameter, axis) order.
                                # (& rather than `and`: one branch, not six unpredictable ones)
                                if not ((enx <= ty_) & (enx <= tz) & (eny < tx) & (eny <= tz)
                                        & (enz < tx) & (enz < ty_)):
                                    continue
                                tcur = enx
                                ent = 0
                                if eny >= tcur:
                                    tcur = eny
                                    ent = 1
                                if enz >= tcur:
                                    tcur = enz
                                    ent = 2
                                if tcur > btc[p] or (tcur == btc[p] and ent > bent[p]):
                                    continue  # entered after the pixel's best hit
                                tnext = min(tx, ty_, tz)
                                n_trans += 1
                                dx = pdx[p]
                                dy = pdy[p]
                                dz = pdz[p]
                                au = _clamp01(ox + tcur * dx - i)
                                av = _clamp01(oy + tcur * dy - j)
                                aw = _clamp01(oz + tcur * dz - k)
                                if ent == 0:
                                    au = 0.0 if sx > 0 else 1.0
                                elif ent == 1:
                                    av = 0.0 if sy > 0 else 1.0
                                else:
                                    aw = 0.0 if sz > 0 else 1.0
                                bu = _clamp01(ox + tnext * dx - i)
                                bv = _clamp01(oy + tnext * dy - j)
                                bw = _clamp01(oz + tnext * dz - k)
                                if tnext == tx:
                                    bu = 1.0 if sx > 0 else 0.0
                                if tnext == ty_:
                                    bv = 1.0 if sy > 0 else 0.0
                                if tnext == tz:
                                    bw = 1.0 if sz > 0 else 0.0
                                fa = _trilinear_d(c000, c010, c001, c011, d00, d10, d01, d11, au, av, aw)
                                fb = _trilinear_d(c000, c010, c001, c011, d00, d10, d01, d11, bu, bv, bw)
                                if (fa <= iso < fb) or (fb <= iso < fa):
                                    s = (iso - fa) / (fb - fa)
                                    btc[p] = tcur
                                    bent[p] = ent
                                    bt[p] = tcur + s * (tnext - tcur)
                                    bi[p] = i
                                    bj[p] = j
                                    bk[p] = k
            # The tile's pixels: misses written at once, hits gathered (their normals from the
            # tile row's cache of cells' differences, dsr._kernels.normal_cached: a cell's voxels
            # are read once for all its hits), then normalised and shaded in loops over the
            # tile's hits that run four at a time (dsr._kernels.unit_normals / shade_hits: the
            # same bits).
            nh = 0
            for row in range(ra, rb):
                orow = row - row0
                for col in range(ca, cb):
                    p = ((row - ra) << SPLAT_TILE_SHIFT) | (col - ca)
                    t = _INF
                    ci = -1
                    cj = -1
                    ck = -1
                    if e0 < e1:
                        if pstate[p] == 2:
                            # A ray this path does not model: the march itself.
                            t, ci, cj, ck, nc, nt, nb = cast(
                                flat, cand, grid, pox[p], poy[p], poz[p], pdx[p], pdy[p], pdz[p],
                                0.0, _INF, iso, False)
                            n_cells += nc
                            n_trans += nt
                            n_blocks += nb
                        elif btc[p] < _INF:
                            t = bt[p]
                            ci = bi[p]
                            cj = bj[p]
                            ck = bk[p]
                    if not t < _INF:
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
                    n_hits += 1
                    # The world ray again (render_image's expressions), for depth and shading.
                    uu = (col + 0.5) * sw - 1.0
                    vv = 1.0 - (row + 0.5) * sh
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
                        wdx = fx + rx
                        wdy = fy + ry
                        wdz = fz + rz
                    hit[orow, col] = True
                    depth[orow, col] = t * (wdx * fx + wdy * fy + wdz * fz)
                    if not (want_rgba or want_normals):
                        continue
                    gx_w = wox + t * wdx
                    gy_w = woy + t * wdy
                    gz_w = woz + t * wdz
                    inrm = 1.0 / math.sqrt(wdx * wdx + wdy * wdy + wdz * wdz)
                    lu = _clamp01((gx_w - ox0) * ihx - ci)
                    lv = _clamp01((gy_w - oy0) * ihy - cj)
                    lw = _clamp01((gz_w - oz0) * ihz - ck)
                    gx, gy, gz, _miss = normal_cached(values, flat, dc, dkey, ci, cj, ck,
                                                      lu, lv, lw, hx, hy, hz)
                    n_normals += 1
                    hb[HB_PX, nh] = gx_w
                    hb[HB_PY, nh] = gy_w
                    hb[HB_PZ, nh] = gz_w
                    hb[HB_UX, nh] = wdx * inrm
                    hb[HB_UY, nh] = wdy * inrm
                    hb[HB_UZ, nh] = wdz * inrm
                    hb[HB_NX, nh] = gx
                    hb[HB_NY, nh] = gy
                    hb[HB_NZ, nh] = gz
                    hpix[nh] = orow * W + col
                    nh += 1
            if nh == 0:
                continue
            unit_normals(hb, nh)
            if want_normals:
                for h in range(nh):
                    orow = hpix[h] // W
                    col = hpix[h] - orow * W
                    normals[orow, col, 0] = hb[HB_NX, h]
                    normals[orow, col, 1] = hb[HB_NY, h]
                    normals[orow, col, 2] = hb[HB_NZ, h]
            if want_rgba:
                ns, nsp, nc, nt, nb = shade_hits(hb, nh, flat, cand, grid, params, lights,
                                                 material, shin_int, False)
                n_shadow += ns
                n_spec += nsp
                n_cells += nc
                n_trans += nt
                n_blocks += nb
                for h in range(nh):
                    orow = hpix[h] // W
                    col = hpix[h] - orow * W
                    # render_image accumulates wgt * colour from 0 with wgt = 1: the same bits.
                    acc_r = 0.0 + 1.0 * hb[HB_R, h]
                    acc_g = 0.0 + 1.0 * hb[HB_G, h]
                    acc_b = 0.0 + 1.0 * hb[HB_B, h]
                    acc_a = 0.0 + 1.0
                    rgba[orow, col, 0] = np.uint8(min(max(acc_r, 0.0), 1.0) * 255.0 + 0.5)
                    rgba[orow, col, 1] = np.uint8(min(max(acc_g, 0.0), 1.0) * 255.0 + 0.5)
                    rgba[orow, col, 2] = np.uint8(min(max(acc_b, 0.0), 1.0) * 255.0 + 0.5)
                    rgba[orow, col, 3] = np.uint8(min(max(acc_a, 0.0), 1.0) * 255.0 + 0.5)
        counters[r, C_RAYS] = (rb - ra) * W
        counters[r, C_CELLS] = n_cells
        counters[r, C_TRANSVERSE] = n_trans
        counters[r, C_HITS] = n_hits
        counters[r, C_SHADOW] = n_shadow
        counters[r, C_NORMALS] = n_normals
        counters[r, C_SPECULAR] = n_spec
        counters[r, C_BLOCKS] = n_blocks


def splat_inputs(cand, block, origin, spacing, cam, H, W, first, stop, nthreads):
    """The ``work`` tuple of :func:`splat_image` for rows ``[first, stop)`` of an ``H × W``
    image, or None when a transverse cell is not wholly in front of the eye (the march must
    render that view).  ``cand`` is the (F-ordered) occupancy masks, ``cam`` the 13 camera
    numbers of ``render_image``'s parameters."""
    ok, cells, rects, zlo, tile_start, tile_list = splat_cells(
        cand.ravel(order="F"), cand.shape[0], cand.shape[1], cand.shape[2], block.bit_length() - 1, np.asarray(origin, np.float64), np.asarray(spacing, np.float64),
        cam, H, W, first, stop, SPLAT_TILE_SHIFT)
    if not ok:
        return None
    t0 = first >> SPLAT_TILE_SHIFT
    t1 = ((stop - 1) >> SPLAT_TILE_SHIFT) + 1
    # Tile rows interleaved between the threads (prange gives each a contiguous chunk), so that
    # each gets a share of the surface wherever it is in the image.
    rows = np.concatenate([np.arange(t0 + p, t1, nthreads) for p in range(nthreads)]).astype(np.int64)
    return rows, tile_start, tile_list, cells, rects, zlo, np.int64(H)
