"""Slow, obviously correct NumPy twin of the object-order kernel's geometry (tests only).

``dsr/_splat_kernels.py`` finds each pixel's hit by testing the transverse cells whose screen
rectangle holds the pixel, in an order of its own, stopping pixels early.  This twin states the
same rule with none of that: **every** transverse cell (equation 1 on the voxels, NaN-free,
minus ``cell_mask``) against **every** pixel, the cell's visit by the march decided from the
definition – in the order of (parameter, axis) in which the march crosses the grid planes,
each of the cell's entry planes comes before each exit plane on another axis – and the hit
kept is that of the passing cell the march enters first (least entry parameter, then axis).
The per-cell numbers (plane parameters, α, β, ``F``, the span test and equation 2) are the
march's expressions in NumPy's float64 (float32 voxel differences for float32 volumes, as
numba computes them), so agreement is to the bit.  No rectangles, no bins, no early stop: a
pixel the kernel's rectangles lose shows up here.
"""

from __future__ import annotations

import numpy as np

from .camera import Camera
from .volume import Volume

__all__ = ["splat_reference"]


def _trilinear(c, u, v, w):
    """The march's trilinear interpolant, operation for operation; ``c[a, b, g]`` voxel c_abg."""
    c00 = c[0, 0, 0] + u * (c[1, 0, 0] - c[0, 0, 0])
    c10 = c[0, 1, 0] + u * (c[1, 1, 0] - c[0, 1, 0])
    c01 = c[0, 0, 1] + u * (c[1, 0, 1] - c[0, 0, 1])
    c11 = c[0, 1, 1] + u * (c[1, 1, 1] - c[0, 1, 1])
    c0 = c00 + v * (c10 - c00)
    c1 = c01 + v * (c11 - c01)
    return c0 + w * (c1 - c0)


def _transverse_cells(values: np.ndarray, iso: float, cell_mask) -> np.ndarray:
    """(N, 3) indices of the transverse cells (some voxel > iso, some <= iso, none NaN)."""
    corners = [values[a : a + values.shape[0] - 1, b : b + values.shape[1] - 1, g : g + values.shape[2] - 1]
               for a in (0, 1) for b in (0, 1) for g in (0, 1)]
    above = sum((c > iso).astype(int) for c in corners)
    nan = np.any([np.isnan(c) for c in corners], axis=0)
    transverse = (above > 0) & (above < 8) & ~nan
    if cell_mask is not None:
        transverse &= ~np.asarray(cell_mask, dtype=bool)
    return np.argwhere(transverse)


def splat_reference(volume: Volume, camera: Camera, *, iso: float = 0.0, cell_mask=None):
    """Hit mask (H, W) bool and depth (H, W) float32 (NaN: no hit) of the pixel-centre rays, by
    the object-order rule; None when a transverse cell is not wholly in front of the eye (the
    kernel leaves such views to the march)."""
    values = np.asarray(volume.values)
    cells = _transverse_cells(values, iso, cell_mask)
    H, W = camera.height, camera.width
    hit = np.zeros((H, W), dtype=bool)
    depth = np.full((H, W), np.nan, dtype=np.float32)
    if len(cells) == 0:
        return hit, depth
    origin = np.asarray(volume.origin, dtype=np.float64)
    spacing = np.asarray(volume.spacing, dtype=np.float64)
    eye, forward, half_right, half_up = camera.image_plane()
    # Every transverse cell in front of the eye: depths of all corners positive.
    corners = (cells[:, None, :] + np.array([[a, b, g] for a in (0, 1) for b in (0, 1) for g in (0, 1)]))
    corner_depth = ((origin + corners * spacing) - eye) @ forward
    if not np.all(corner_depth > 0):
        return None
    lo = cells.min(axis=0)  # the transverse cells' box, voxel coordinates
    hi = cells.max(axis=0) + 1

    # The pixel-centre rays, render_image's expressions elementwise.
    col = np.arange(W, dtype=np.float64)[None, :]
    row = np.arange(H, dtype=np.float64)[:, None]
    uu = (col + 0.5) * (2.0 / W) - 1.0
    vv = 1.0 - (row + 0.5) * (2.0 / H)
    r = [uu * half_right[a] + vv * half_up[a] for a in range(3)]
    if camera.parallel_projection:
        wo = [eye[a] + r[a] for a in range(3)]
        wd = [np.full((H, W), forward[a]) for a in range(3)]
    else:
        wo = [np.full((H, W), eye[a]) for a in range(3)]
        wd = [forward[a] + r[a] for a in range(3)]
    inv_h = 1.0 / spacing
    o = [(wo[a] - origin[a]) * inv_h[a] for a in range(3)]
    d = [wd[a] * inv_h[a] for a in range(3)]
    with np.errstate(divide="ignore", over="ignore"):
        inv = [np.where(d[a] != 0.0, 1.0 / np.where(d[a] != 0.0, d[a], 1.0), np.inf) for a in range(3)]
    step = []
    column = []
    alive = np.ones((H, W), dtype=bool)
    for a in range(3):
        par = ~(np.abs(inv[a]) < np.inf)
        if np.any(par & (d[a] != 0.0)):
            raise NotImplementedError("a direction component too small to invert")
        step.append(np.where(par, 0, np.sign(d[a])).astype(int))
        # Parallel to the planes: the march keeps the cell column floor(o), clamped to the box;
        # outside the box's slab the ray misses.
        alive &= ~par | ((o[a] >= lo[a]) & (o[a] <= hi[a]))
        column.append(np.clip(np.floor(o[a]), lo[a], hi[a] - 1).astype(int))

    best_tcur = np.full((H, W), np.inf)
    best_ent = np.full((H, W), 3)
    best_t = np.full((H, W), np.inf)
    for cell in cells:
        entry = []
        exit_ = []
        ok = alive.copy()
        for a in range(3):
            n = int(cell[a])
            up = (n - o[a]) * inv[a]  # plane n
            up1 = (n + 1 - o[a]) * inv[a]  # plane n + 1
            entry.append(np.where(step[a] > 0, up, np.where(step[a] < 0, up1, -np.inf)))
            exit_.append(np.where(step[a] > 0, up1, np.where(step[a] < 0, up, np.inf)))
            ok &= (step[a] != 0) | (column[a] == n)
        for a in range(3):
            for b in range(3):
                if a != b:  # entry of a before exit of b in (parameter, axis) order
                    ok &= (entry[a] < exit_[b]) | ((entry[a] == exit_[b]) & (a < b))
        if not ok.any():
            continue
        # The last entry plane (ties: the later axis) and the first exit plane.
        tcur = entry[0]
        ent = np.zeros((H, W), dtype=int)
        for a in (1, 2):
            later = entry[a] >= tcur
            tcur = np.where(later, entry[a], tcur)
            ent = np.where(later, a, ent)
        tnext = np.minimum(np.minimum(exit_[0], exit_[1]), exit_[2])
        i, j, k = (int(x) for x in cell)
        c = values[i : i + 2, j : j + 2, k : k + 2]
        with np.errstate(invalid="ignore"):
            alpha = [np.clip(o[a] + tcur * d[a] - cell[a], 0.0, 1.0) for a in range(3)]
            beta = [np.clip(o[a] + tnext * d[a] - cell[a], 0.0, 1.0) for a in range(3)]
        for a in range(3):
            # On the facet the ray crosses, the facet's coordinate exactly.
            alpha[a] = np.where(ent == a, np.where(step[a] > 0, 0.0, 1.0), alpha[a])
            beta[a] = np.where(tnext == exit_[a], np.where(step[a] > 0, 1.0, 0.0), beta[a])
        with np.errstate(invalid="ignore", over="ignore"):
            fa = _trilinear(c, *alpha)
            fb = _trilinear(c, *beta)
            passes = ((fa <= iso) & (iso < fb)) | ((fb <= iso) & (iso < fa))
        first = (tcur < best_tcur) | ((tcur == best_tcur) & (ent < best_ent))
        take = ok & passes & first
        if not take.any():
            continue
        with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
            s = (iso - fa) / (fb - fa)
            t = tcur + s * (tnext - tcur)
        best_tcur = np.where(take, tcur, best_tcur)
        best_ent = np.where(take, ent, best_ent)
        best_t = np.where(take, t, best_t)
    hit = best_t < np.inf
    with np.errstate(invalid="ignore"):
        dist = best_t * (wd[0] * forward[0] + wd[1] * forward[1] + wd[2] * forward[2])
    depth = np.where(hit, dist, np.nan).astype(np.float32)
    return hit, depth
