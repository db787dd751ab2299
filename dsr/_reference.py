"""Slow, obviously correct NumPy twin of the render kernel (tests only; never used by ``render``).

Same algorithm as ``dsr/_kernels.py``, written for clarity rather than speed and built
differently wherever an independent route exists, so that agreement means something:

* traversal: all parameters where the ray crosses a grid plane are computed, sorted, and each
  segment between two of them is one cell (found from its midpoint) – no DDA, no block skipping,
  no culling;
* ``exact``: the first sign change of the trilinear interpolant along the segment is bracketed
  by dense sampling and refined by bisection of the interpolant itself – no cubic coefficients;
* normals: ``numpy.gradient`` (central differences inside, one-sided on the faces – equation 3
  in world units) interpolated trilinearly;
* rays: ``Camera.rays``-style vector arithmetic per pixel.
"""

from __future__ import annotations

import math

import numpy as np

from .camera import Camera
from .scene import Scene
from .volume import Volume

__all__ = ["cast_reference", "cell_depths_reference", "normals_reference", "render_reference",
           "shade_hits_reference", "start_depths_reference"]

_DENSE = 4001


def _lerp3(corners, u, v, w):
    # Nested linear interpolation along x, then y, then z: on a facet (u, v or w in {0, 1}) it is
    # exactly the paper's bilinear F of the facet's four voxels, and F = iso on a grid plane comes
    # out as iso exactly (a weighted sum of eight products would not).
    c = corners
    c00 = c[0, 0, 0] + u * (c[1, 0, 0] - c[0, 0, 0])
    c10 = c[0, 1, 0] + u * (c[1, 1, 0] - c[0, 1, 0])
    c01 = c[0, 0, 1] + u * (c[1, 0, 1] - c[0, 0, 1])
    c11 = c[0, 1, 1] + u * (c[1, 1, 1] - c[0, 1, 1])
    c0 = c00 + v * (c10 - c00)
    c1 = c01 + v * (c11 - c01)
    return c0 + w * (c1 - c0)


def _trilinear(corners: np.ndarray, p: np.ndarray) -> float:
    """corners (2, 2, 2) indexed [di, dj, dk]; p = (u, v, w) in [0, 1]³."""
    with np.errstate(invalid="ignore", over="ignore"):  # infinite voxels give inf or NaN
        return float(_lerp3(corners, p[0], p[1], p[2]))


def _trilinear_many(corners: np.ndarray, p: np.ndarray) -> np.ndarray:
    """``_trilinear`` at many points p (N, 3)."""
    with np.errstate(invalid="ignore", over="ignore"):
        return _lerp3(corners, p[:, 0], p[:, 1], p[:, 2])


def _segments(shape, o: np.ndarray, d: np.ndarray, tlimit: float):
    """Consecutive ``(t_a, t_b, cell)`` of the ray inside the grid box ``[0, n-1]³``."""
    with np.errstate(over="ignore"):  # subnormal components: the planes are just far away
        return _segments_unchecked(shape, o, d, tlimit)


def _segments_unchecked(shape, o, d, tlimit):
    # Every parameter where the ray meets a grid plane, with the planes it meets there: a point
    # on a plane has that coordinate exactly (o + t d would round it off the plane).
    t0, t1 = 0.0, tlimit
    on = {}  # t -> {axis: plane coordinate}
    entry, exit_ = {}, {}
    # A component whose reciprocal overflows is parallel to its planes (the kernel's rule).
    d = np.where(np.isfinite(1.0 / np.where(d == 0.0, 1.0, d)), d, 0.0)
    for a in range(3):
        hi = shape[a] - 1
        if d[a] == 0.0:
            if not (0.0 <= o[a] <= hi):
                return []
        else:
            inv = 1.0 / d[a]  # t = (plane - o) * (1/d): the kernel's arithmetic, to the ulp
            (ta, pa), (tb, pb) = sorted((((0.0 - o[a]) * inv, 0.0), ((hi - o[a]) * inv, float(hi))))
            if ta > t0:
                t0, entry = ta, {a: pa}
            if tb < t1:
                t1, exit_ = tb, {a: pb}
    if not t0 <= t1:
        return []
    on.setdefault(t0, {}).update(entry)
    on.setdefault(t1, {}).update(exit_)
    for a in range(3):
        if d[a] != 0.0:
            inv = 1.0 / d[a]
            for plane in range(shape[a]):
                t = (plane - o[a]) * inv
                if t0 <= t <= t1:
                    on.setdefault(t, {})[a] = float(plane)
    ts = np.unique([t for t in on if t0 <= t <= t1])
    out = []
    for ta, tb in zip(ts[:-1], ts[1:]):
        mid = o + 0.5 * (ta + tb) * d
        cell = tuple(int(min(max(math.floor(mid[a]), 0), shape[a] - 2)) for a in range(3))
        out.append((float(ta), float(tb), cell, on[ta], on[tb]))
    if len(ts) == 1:  # a ray that only touches the box
        p = o + ts[0] * d
        cell = tuple(int(min(max(math.floor(p[a]), 0), shape[a] - 2)) for a in range(3))
        out.append((float(ts[0]), float(ts[0]), cell, on[ts[0]], on[ts[0]]))
    return out


def _on_facets(point: np.ndarray, planes: dict, cell) -> np.ndarray:
    """Cell-local coordinates of a point, exact on the planes it is known to lie on."""
    local = np.clip(point - np.asarray(cell, dtype=np.float64), 0.0, 1.0)
    for a, plane in planes.items():
        local[a] = min(max(plane - cell[a], 0.0), 1.0)
    return local


def cast_reference(values: np.ndarray, o, d, iso: float, exact: bool, tlimit: float = np.inf,
                   cell_mask=None):
    """First hit of the index-space ray ``o + t d``: ``(t, cell)`` or ``(inf, None)``.

    Cells flagged in ``cell_mask`` (shape of the cells, ``values.shape - 1``) are passed
    through as if they held no crossing."""
    o = np.asarray(o, dtype=np.float64)
    d = np.asarray(d, dtype=np.float64)
    for ta, tb, (i, j, k), planes_a, planes_b in _segments(values.shape, o, d, tlimit):
        if cell_mask is not None and cell_mask[i, j, k]:
            continue
        corners = np.asarray(values[i : i + 2, j : j + 2, k : k + 2], dtype=np.float64)
        if np.isnan(corners).any():
            continue
        above = corners > iso
        if above.all() or not above.any():
            continue
        alpha = _on_facets(o + ta * d, planes_a, (i, j, k))
        beta = _on_facets(o + tb * d, planes_b, (i, j, k))
        if exact and np.isfinite(corners).all():  # infinite voxels: the span test below
            def g(s):
                return _trilinear(corners, alpha + s * (beta - alpha)) - iso

            s = np.linspace(0.0, 1.0, _DENSE)
            vals = _trilinear_many(corners, alpha + s[:, None] * (beta - alpha)) - iso
            side = vals > 0
            change = np.flatnonzero(side[1:] != side[:-1])
            if len(change) == 0:
                continue
            lo, hi = s[change[0]], s[change[0] + 1]
            glo = vals[change[0]]
            for _ in range(60):
                mid = 0.5 * (lo + hi)
                if (g(mid) > 0) == (glo > 0):
                    lo = mid
                else:
                    hi = mid
            return ta + 0.5 * (lo + hi) * (tb - ta), (i, j, k)
        fa = _trilinear(corners, alpha)
        fb = _trilinear(corners, beta)
        if fa <= iso < fb or fb <= iso < fa:
            return ta + (iso - fa) / (fb - fa) * (tb - ta), (i, j, k)
    return np.inf, None


def _shade(normal, view, point, scene: Scene, forward, shadow, bias):
    """Two-sided Blinn–Phong; ``shadow(point_offset, L, dist)`` says whether a light is blocked."""
    m = scene.material
    back = float(normal @ view) < 0.0
    n = -normal if back else normal
    colour = np.asarray(m.back_colour if back else m.colour)
    out = m.ambient * colour
    for light in scene.lights:
        dist = np.inf
        if light.kind == "headlight":
            L = -forward
        elif light.kind == "directional":
            L = -np.asarray(light.direction)
        else:
            L = np.asarray(light.position) - point
            dist = float(np.linalg.norm(L))
            L = L / dist
        ndl = float(n @ L)
        if ndl <= 0:
            continue
        if light.casts_shadows and shadow(point + bias * n, L, dist):
            continue
        lc = np.asarray(light.colour) * light.intensity
        out = out + m.diffuse * ndl * colour * lc
        if m.specular > 0:
            h = L + view
            h = h / np.linalg.norm(h)
            ndh = float(n @ h)
            if ndh > 0:
                out = out + m.specular * ndh**m.exponent * np.asarray(m.specular_colour) * lc
    return np.minimum(out, 1.0)


def shade_hits_reference(points, directions, gradients, scene: Scene, forward):
    """The NumPy twin of ``dsr._kernels.unit_normals`` and ``shade_hits`` (no shadows).

    Parameters
    ----------
    points, directions, gradients : ndarray, shape (n, 3)
        Per hit its world point, unit ray direction and the field's gradient (world units).
    scene : Scene
        Lights (none casting shadows) and material.
    forward : (3,) array
        The camera's direction of projection (the headlight's direction).

    Returns
    -------
    normals, colours : ndarray, shape (n, 3)
        The unit normals (``-direction`` where the gradient vanishes or is not finite) and the
        two-sided Blinn–Phong colours, each channel at most 1.
    """
    normals = np.empty((len(points), 3))
    colours = np.empty((len(points), 3))
    for h, (p, u, g) in enumerate(zip(np.asarray(points, float), np.asarray(directions, float),
                                      np.asarray(gradients, float))):
        gl = float(np.sqrt(g @ g))
        normals[h] = g / gl if 0.0 < gl < np.inf else -u
        colours[h] = _shade(normals[h], -u, p, scene, np.asarray(forward, float),
                            lambda *_: False, 0.0)
    return normals, colours


def normals_reference(values: np.ndarray, spacing, cells: np.ndarray, local: np.ndarray) -> np.ndarray:
    """The NumPy twin of ``dsr._kernels.normal_at`` and ``normal_cached`` (the raw gradient at
    each hit): ``numpy.gradient`` of the whole volume in float64 (central differences inside,
    one-sided on the faces), interpolated trilinearly – no per-cell differences, no cache.

    Parameters
    ----------
    values : ndarray, shape (nx, ny, nz)
        The volume (any real dtype; differenced in float64, so a float32 volume's kernel
        differences, rounded to float32, agree to ~1e-7 relative).
    spacing : sequence of 3 float
        Voxel spacing (world units).
    cells : ndarray, shape (n, 3), int
        Each hit's cell ``(i, j, k)``.
    local : ndarray, shape (n, 3)
        Each hit's cell-local point in [0, 1]³.

    Returns
    -------
    ndarray, shape (n, 3)
        The gradients (world units); NaN or inf where the voxels they read are.
    """
    vals = np.asarray(values, dtype=np.float64)
    with np.errstate(invalid="ignore", over="ignore"):
        grads = np.stack(np.gradient(vals, *np.asarray(spacing, dtype=np.float64), edge_order=1), axis=-1)
        out = np.empty((len(cells), 3))
        for h, ((i, j, k), p) in enumerate(zip(np.asarray(cells), np.asarray(local, dtype=np.float64))):
            out[h] = [_trilinear(grads[i : i + 2, j : j + 2, k : k + 2, a], p) for a in range(3)]
    return out


def render_reference(volume: Volume, camera: Camera, scene: Scene | None = None, *,
                     iso: float = 0.0, method: str = "linear", cell_mask=None):
    """Reference render with all outputs: ``dict(rgba, depth, normals, hit_mask)``.

    Uses the same sample positions as :func:`dsr.render` (``Scene.sample_offsets``, plus a
    weightless pixel-centre ray in front when there are several samples).  Cells flagged in
    ``cell_mask`` are never hit, by primary or shadow rays.
    """
    if cell_mask is not None:
        cell_mask = np.asarray(cell_mask).astype(bool)
    scene = scene or Scene()
    exact = method == "exact"
    values = np.asarray(volume.values, dtype=np.float64)
    origin = np.asarray(volume.origin)
    spacing = np.asarray(volume.spacing)
    grads = np.stack(np.gradient(values, *spacing, edge_order=1), axis=-1)
    bias = scene.shadow_bias * volume.min_spacing
    H, W = camera.height, camera.width
    eye, forward, half_right, half_up = camera.image_plane()
    offsets = scene.sample_offsets(H, W)
    weights = np.full(scene.samples, 1.0 / scene.samples)
    if scene.samples > 1:
        offsets = np.concatenate([np.full((offsets.shape[0], 1, 2), 0.5), offsets], axis=1)
        weights = np.concatenate([[0.0], weights])
    bg = np.asarray(scene.background)

    def to_index(p):
        return (p - origin) / spacing

    def shadow(p, L, dist):
        t, _ = cast_reference(values, to_index(p), L / spacing, iso, exact, dist, cell_mask)
        return t < np.inf

    rgba = np.zeros((H, W, 4))
    depth = np.full((H, W), np.nan)
    normals = np.full((H, W, 3), np.nan)
    hit = np.zeros((H, W), dtype=bool)
    for row in range(H):
        for col in range(W):
            pattern = offsets[row * W + col] if offsets.shape[0] > 1 else offsets[0]
            acc = np.zeros(4)
            for s, (wgt, (sx, sy)) in enumerate(zip(weights, pattern)):
                u = (col + sx) * (2.0 / W) - 1.0  # Camera.pixel_coordinates, to the ulp
                v = 1.0 - (row + sy) * (2.0 / H)
                if camera.parallel_projection:
                    o, d = eye + (u * half_right + v * half_up), forward
                else:
                    o = eye
                    d = forward + u * half_right + v * half_up
                    d = d / np.linalg.norm(d)
                t, cell = cast_reference(values, to_index(o), d / spacing, iso, exact,
                                         cell_mask=cell_mask)
                if cell is None:
                    acc += wgt * bg
                    continue
                point = o + t * d
                local = np.clip(to_index(point) - np.asarray(cell), 0.0, 1.0)
                i, j, k = cell
                g = np.array([_trilinear(grads[i : i + 2, j : j + 2, k : k + 2, a], local)
                              for a in range(3)])
                norm = np.linalg.norm(g)
                n = g / norm if (norm > 0 and np.isfinite(norm)) else -d
                if s == 0:
                    hit[row, col] = True
                    depth[row, col] = t * float(d @ forward)
                    normals[row, col] = n
                if wgt > 0:
                    acc[:3] += wgt * _shade(n, -d, point, scene, forward, shadow, bias)
                    acc[3] += wgt
            rgba[row, col] = acc
    rgba8 = (np.clip(rgba, 0, 1) * 255 + 0.5).astype(np.uint8)
    return dict(rgba=rgba8, depth=depth, normals=normals, hit_mask=hit)


def occupancy_reference(values: np.ndarray, iso: float, block: int):
    """NumPy twin of ``dsr._kernels.occupancy``: ``(masks, box)`` of the transverse cells.

    Built differently: equation 1 on all cells at once (eight shifted views of the voxels, as
    ``dsr.transverse_cells``; a NaN voxel makes a cell non-transverse), the cells' bits summed
    into their blocks by index arithmetic, and the box from ``np.nonzero``.  ``masks``: int64,
    shape ``((n - 2) // block + 1, ...)``; ``box``: int64 ``(lo0, lo1, lo2, hi0, hi1, hi2)``
    (cell ``i`` spans voxels ``i`` and ``i + 1``), None without a transverse cell.
    """
    v = np.asarray(values, dtype=np.float64)  # float32 voxels compared as float64, exactly
    n = [s - 1 for s in v.shape]
    above = np.zeros(n, dtype=bool)
    below = np.zeros(n, dtype=bool)
    nan = np.zeros(n, dtype=bool)
    for di in (0, 1):
        for dj in (0, 1):
            for dk in (0, 1):
                c = v[di:di + n[0], dj:dj + n[1], dk:dk + n[2]]
                above |= c > iso
                below |= c <= iso
                nan |= np.isnan(c)
    i, j, k = np.nonzero(above & below & ~nan)
    shape = tuple((s - 1) // block + 1 for s in n)
    masks = np.zeros(shape, dtype=np.int64)
    bits = (i % block) + block * (j % block) + block * block * (k % block)
    np.bitwise_or.at(masks, (i // block, j // block, k // block), np.left_shift(np.int64(1), bits.astype(np.int64)))
    if i.size == 0:
        return masks, None
    return masks, np.array([i.min(), j.min(), k.min(), i.max() + 1, j.max() + 1, k.max() + 1], dtype=np.int64)


def start_depths_reference(masks: np.ndarray, block: int, box, origin, spacing, cam, H: int, W: int,
                           tile_shift: int) -> tuple[bool, np.ndarray]:
    """NumPy twin of ``dsr._kernels.start_depths``: per tile of ``2**tile_shift`` square pixels
    (``tile_shift = 0``: per pixel), the least and greatest eye-space depth of the occupied
    blocks whose projected rectangle (one pixel of margin) covers it.

    Built differently: all occupied blocks' corners are projected at once as arrays, and the
    buffer is the element-wise min / max of one full-image layer per block (no rasterising loop
    over rectangles).  Returns ``(bounded, tiles)``, tiles ``(ceil(H/T), ceil(W/T), 2)``;
    ``(+inf, -inf)`` where no block covers, everything ``(-inf, +inf)`` when not bounded.
    """
    t = 1 << tile_shift
    nty, ntx = -(-H // t), -(-W // t)
    near = np.full((nty, ntx), np.inf)
    far = np.full((nty, ntx), -np.inf)
    cam = np.asarray(cam, np.float64)
    eye, fwd, right, up = cam[0:3], cam[3:6], cam[6:9], cam[9:12]
    parallel = cam[12] != 0.0
    a, b, c = (np.asarray(x, np.int64) for x in np.nonzero(np.asarray(masks) != 0))
    if a.size == 0:
        return True, np.stack([near, far], axis=-1)
    lo = np.stack([np.maximum(a * block, box[0]), np.maximum(b * block, box[1]),
                   np.maximum(c * block, box[2])], axis=1).astype(np.float64)
    hi = np.stack([np.minimum((a + 1) * block, box[3]), np.minimum((b + 1) * block, box[4]),
                   np.minimum((c + 1) * block, box[5])], axis=1).astype(np.float64)
    bits = np.arange(8)
    pick = np.stack([(bits & 1) != 0, (bits & 2) != 0, (bits & 4) != 0], axis=1)  # (8, 3)
    corner = np.where(pick[None], hi[:, None, :], lo[:, None, :])  # (blocks, 8, 3) index space
    p = (np.asarray(origin, np.float64) + corner * np.asarray(spacing, np.float64)) - eye
    px, py, pz = p[..., 0], p[..., 1], p[..., 2]
    rnorm = right[0] * right[0] + right[1] * right[1] + right[2] * right[2]
    unorm = up[0] * up[0] + up[1] * up[1] + up[2] * up[2]
    x = (px * right[0] + py * right[1] + pz * right[2]) / rnorm
    y = (px * up[0] + py * up[1] + pz * up[2]) / unorm
    z = px * fwd[0] + py * fwd[1] + pz * fwd[2]
    zmin, zmax = z.min(axis=1), z.max(axis=1)
    with np.errstate(divide="ignore", invalid="ignore"):
        if not parallel:
            relmax = np.maximum(1.0, np.abs(p).max(axis=(1, 2)))
            if not (np.all(z > 0.0) and np.all(zmin > 1e-6 * relmax)):
                return False, np.stack([np.full((nty, ntx), -np.inf),
                                        np.full((nty, ntx), np.inf)], axis=-1)
            x = x / z
            y = y / z
    xmin, xmax, ymin, ymax = x.min(axis=1), x.max(axis=1), y.min(axis=1), y.max(axis=1)
    if not np.all(np.isfinite([xmin, xmax, ymin, ymax])):
        return False, np.stack([np.full((nty, ntx), -np.inf), np.full((nty, ntx), np.inf)], axis=-1)

    def edge(v, n, rnd, pad):
        return np.clip(rnd(np.clip(v, -2.0, n + 2.0)).astype(np.int64) + pad, 0, n)

    c0 = edge(0.5 * W * (xmin + 1.0), W, np.floor, -1)
    c1 = edge(0.5 * W * (xmax + 1.0), W, np.ceil, 1)
    r0 = edge(0.5 * H * (1.0 - ymax), H, np.floor, -1)
    r1 = edge(0.5 * H * (1.0 - ymin), H, np.ceil, 1)
    rows = np.arange(H)[:, None]
    cols = np.arange(W)[None, :]
    for n in range(a.size):
        cover = (rows >= r0[n]) & (rows < r1[n]) & (cols >= c0[n]) & (cols < c1[n])
        # a tile is covered when any of its pixels is
        tile_cover = np.zeros((nty * t, ntx * t), dtype=bool)
        tile_cover[:H, :W] = cover
        tile_cover = tile_cover.reshape(nty, t, ntx, t).any(axis=(1, 3))
        near = np.where(tile_cover, np.minimum(near, zmin[n]), near)
        far = np.where(tile_cover, np.maximum(far, zmax[n]), far)
    return True, np.stack([near, far], axis=-1)


def cell_depths_reference(masks: np.ndarray, block: int, origin, spacing, cam, H: int, W: int,
                          tile_shift: int, boxes: bool = False) -> tuple[bool, np.ndarray]:
    """NumPy twin of ``dsr._kernels.cell_depths``: per tile of ``2**tile_shift`` square pixels,
    the least and greatest eye-space depth of the transverse cells (set bits of ``masks``) whose
    interval-bounded projected rectangle (one pixel of margin) covers it.

    Built differently: the cells are unpacked from the bits with array operations, their bounds
    computed all at once, and the buffer is the element-wise min / max of one full-image layer
    per cell (no rasterising loop over tiles).  The bounds are the kernel's formulas, operation
    for operation, so the two agree to the bit.  Returns ``(bounded, tiles)``, tiles
    ``(ceil(H/T), ceil(W/T), 2)`` – ``6`` with ``boxes``: then also the bounding box of the
    covering cells' pixel rectangles, columns ``[lo, hi)`` then rows ``[lo, hi)``; ``(+inf,
    -inf)`` in each pair where no cell covers, everything ``(-inf, +inf)`` when not bounded.
    """
    t = 1 << tile_shift
    nty, ntx = -(-H // t), -(-W // t)
    near = np.full((nty, ntx), np.inf)
    far = np.full((nty, ntx), -np.inf)
    unbounded = np.stack([np.full((nty, ntx), -np.inf), np.full((nty, ntx), np.inf)] * (3 if boxes else 1),
                         axis=-1)
    masks = np.asarray(masks)
    a, b, c = np.nonzero(masks != 0)
    words = masks[a, b, c].astype(np.int64)
    bits = np.arange(block ** 3, dtype=np.int64)
    on = ((words[:, None] >> bits[None, :]) & 1) != 0  # (blocks, bits)
    blk, bit = np.nonzero(on)
    shift = block.bit_length() - 1
    i = (a[blk] << shift) + (bit & (block - 1))
    j = (b[blk] << shift) + ((bit >> shift) & (block - 1))
    k = (c[blk] << shift) + ((bit >> (2 * shift)) & (block - 1))
    if i.size == 0:
        return True, np.stack([near, far] * (3 if boxes else 1), axis=-1)
    cam = np.asarray(cam, np.float64)
    origin = np.asarray(origin, np.float64)
    h = np.asarray(spacing, np.float64)
    eye, fwd, right, up = cam[0:3], cam[3:6], cam[6:9], cam[9:12]
    rnorm = right[0] * right[0] + right[1] * right[1] + right[2] * right[2]
    unorm = up[0] * up[0] + up[1] * up[1] + up[2] * up[2]
    p0 = [origin[a_] + 0.5 * h[a_] - eye[a_] for a_ in range(3)]
    X0 = (p0[0] * right[0] + p0[1] * right[1] + p0[2] * right[2]) / rnorm
    Y0 = (p0[0] * up[0] + p0[1] * up[1] + p0[2] * up[2]) / unorm
    Z0 = p0[0] * fwd[0] + p0[1] * fwd[1] + p0[2] * fwd[2]
    Xs = [h[a_] * right[a_] / rnorm for a_ in range(3)]
    Ys = [h[a_] * up[a_] / unorm for a_ in range(3)]
    Zs = [h[a_] * fwd[a_] for a_ in range(3)]
    rX = 0.5 * (abs(Xs[0]) + abs(Xs[1]) + abs(Xs[2]))
    rY = 0.5 * (abs(Ys[0]) + abs(Ys[1]) + abs(Ys[2]))
    rZ = 0.5 * (abs(Zs[0]) + abs(Zs[1]) + abs(Zs[2]))
    n = np.asarray(masks.shape, np.int64) << shift
    ext = max(1.0, abs(p0[0]), abs(p0[1]), abs(p0[2]), abs(p0[0] + n[0] * h[0]), abs(p0[1] + n[1] * h[1]),
              abs(p0[2] + n[2] * h[2]))
    fi, fj, fk = (x.astype(np.float64) for x in (i, j, k))
    Xc = X0 + (fi * Xs[0] + fj * Xs[1] + fk * Xs[2])
    Yc = Y0 + (fi * Ys[0] + fj * Ys[1] + fk * Ys[2])
    Zc = Z0 + (fi * Zs[0] + fj * Zs[1] + fk * Zs[2])
    zlo, zhi = Zc - rZ, Zc + rZ
    xlo, xhi, ylo, yhi = Xc - rX, Xc + rX, Yc - rY, Yc + rY
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        if cam[12] == 0.0:
            if not np.all(zlo > 1e-6 * ext):
                return False, unbounded
            rlo, rhi = 1.0 / zlo, 1.0 / zhi
            xmin, xmax = np.minimum(xlo * rlo, xlo * rhi), np.maximum(xhi * rlo, xhi * rhi)
            ymin, ymax = np.minimum(ylo * rlo, ylo * rhi), np.maximum(yhi * rlo, yhi * rhi)
        else:
            xmin, xmax, ymin, ymax = xlo, xhi, ylo, yhi
    if not np.all(np.isfinite([xmin, xmax, ymin, ymax, zhi])):
        return False, unbounded

    def edge(v, size, rnd, pad):
        return np.clip(rnd(np.clip(v, -2.0, size + 2.0)).astype(np.int64) + pad, 0, size)

    c0 = edge(0.5 * W * (xmin + 1.0), W, np.floor, -1)
    c1 = edge(0.5 * W * (xmax + 1.0), W, np.ceil, 1)
    r0 = edge(0.5 * H * (1.0 - ymax), H, np.floor, -1)
    r1 = edge(0.5 * H * (1.0 - ymin), H, np.ceil, 1)
    rows = np.arange(H)[:, None]
    cols = np.arange(W)[None, :]
    box = [np.full((nty, ntx), v) for v in (np.inf, -np.inf, np.inf, -np.inf)]
    for m in range(i.size):
        cover = (rows >= r0[m]) & (rows < r1[m]) & (cols >= c0[m]) & (cols < c1[m])
        tile_cover = np.zeros((nty * t, ntx * t), dtype=bool)
        tile_cover[:H, :W] = cover
        tile_cover = tile_cover.reshape(nty, t, ntx, t).any(axis=(1, 3))
        near = np.where(tile_cover, np.minimum(near, zlo[m]), near)
        far = np.where(tile_cover, np.maximum(far, zhi[m]), far)
        for q, (v, pick) in enumerate(((c0[m], np.minimum), (c1[m], np.maximum), (r0[m], np.minimum),
                                       (r1[m], np.maximum))):
            box[q] = np.where(tile_cover, pick(box[q], v), box[q])
    return True, np.stack([near, far, *box] if boxes else [near, far], axis=-1)
