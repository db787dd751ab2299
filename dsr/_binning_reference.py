"""Slow, obviously correct twin of object order's binning, ``dsr._splat_kernels.splat_cells``
(tests only).

The kernel lists the set bits of the masks in nested loops, computes every cell's rectangle in
one branch-free vectorised pass, keeps the non-empty ones while counting each tile's cells, turns
the counts into offsets and fills the tiles' lists.  This twin states the result with none of
that: the set bits sorted into the kernel's front-to-back order (lexicographically by ``(layer,
row, block, local z, y, x)``, each axis reversed when the eye is on its far side), each cell's
rectangle computed and checked one at a time, and per tile a Python list of the cells that
overlap it, appended in that order.  The per-cell numbers – the cell frame, the rectangle and
its pixel bounds – are the kernel's own helpers and expressions (the pictures they give are held
to the march's by ``tests/dsr/test_dsr_splat.py``), so what this twin checks is which cells are
kept, their order, their numbers after the vectorised pass, and the bins.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["splat_cells_reference"]


def splat_cells_reference(masks: np.ndarray, block: int, origin, spacing, cam, H: int, W: int,
                          row0: int, row1: int, tile_shift: int):
    """``(ok, cells, rects, zlo, tile_start, tile_list)`` as ``splat_cells`` returns them for the
    (3-D) occupancy ``masks``; ``(False, None, …)`` when a cell is not wholly in front of the eye
    or its rectangle is not finite."""
    from ._kernels import cell_frame, cell_rect
    from ._splat_kernels import _clip

    masks = np.asarray(masks)
    origin = np.asarray(origin, np.float64)
    spacing = np.asarray(spacing, np.float64)
    cam = np.asarray(cam, np.float64)
    shift = block.bit_length() - 1
    nb = masks.shape
    (parallel, hx, hy, hz, px0, py0, pz0, X0, Y0, Z0, Xi, Xj, Xk, Yi, Yj, Yk, Zi, Zj, Zk,
     rX, rY, rZ) = cell_frame(origin, spacing, cam)
    n = (nb[0] * block, nb[1] * block, nb[2] * block)
    ext = max(1.0, abs(px0), abs(py0), abs(pz0), abs(px0 + n[0] * hx), abs(py0 + n[1] * hy),
              abs(pz0 + n[2] * hz))
    h = (hx, hy, hz)
    up = [cam[3 + d] >= 0.0 if parallel else cam[d] <= origin[d] + 0.5 * n[d] * h[d] for d in range(3)]
    entries = []
    for blk in zip(*np.nonzero(masks != 0)):
        m = int(masks[blk]) & ((1 << 64) - 1)
        for bit in range(64):
            if (m >> bit) & 1:
                loc = (bit & (block - 1), (bit >> shift) & (block - 1), bit >> (2 * shift))
                key = (tuple(blk[d] if up[d] else nb[d] - 1 - blk[d] for d in (2, 1, 0))
                       + tuple(loc[d] if up[d] else block - 1 - loc[d] for d in (2, 1, 0)))
                entries.append((key, tuple(int(blk[d]) * block + loc[d] for d in range(3))))
    entries.sort()
    T = 1 << tile_shift
    ntx = (W + T - 1) // T
    nty = (H + T - 1) // T
    cells, rects, zlo = [], [], []
    bins = [[] for _ in range(nty * ntx)]
    for _key, (i, j, k) in entries:
        Xc = X0 + (i * Xi + j * Xj + k * Xk)
        Yc = Y0 + (i * Yi + j * Yj + k * Yk)
        Zc = Z0 + (i * Zi + j * Zj + k * Zk)
        zl, zh = Zc - rZ, Zc + rZ
        if not zl > 1e-6 * ext:
            return False, None, None, None, None, None
        xmin, xmax, ymin, ymax = cell_rect(Xc - rX, Xc + rX, Yc - rY, Yc + rY, zl, zh, parallel)
        if not all(math.isfinite(x) for x in (xmin, xmax, ymin, ymax, zh)):
            return False, None, None, None, None, None
        c0 = min(max(int(math.ceil(_clip(0.5 * W * (xmin + 1.0), W) - 0.5 - 1e-3)), 0), W)
        c1 = min(max(int(math.floor(_clip(0.5 * W * (xmax + 1.0), W) - 0.5 + 1e-3)) + 1, 0), W)
        r0 = min(max(int(math.ceil(_clip(0.5 * H * (1.0 - ymax), H) - 0.5 - 1e-3)), row0), row1)
        r1 = min(max(int(math.floor(_clip(0.5 * H * (1.0 - ymin), H) - 0.5 + 1e-3)) + 1, row0), row1)
        if c1 <= c0 or r1 <= r0:
            continue
        for ty in range(r0 // T, (r1 - 1) // T + 1):
            for tx in range(c0 // T, (c1 - 1) // T + 1):
                bins[ty * ntx + tx].append(len(cells))
        cells.append((i, j, k))
        rects.append((c0, c1, r0, r1))
        zlo.append(zl)
    tile_start = np.concatenate([[0], np.cumsum([len(x) for x in bins])]).astype(np.int64)
    tile_list = np.array([q for x in bins for q in x], dtype=np.int64)
    return (True, np.array(cells, np.int64).reshape(-1, 3), np.array(rects, np.int64).reshape(-1, 4),
            np.array(zlo, np.float64), tile_start, tile_list)
