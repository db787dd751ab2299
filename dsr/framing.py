"""Where the surface is: the box of the transverse cells, and cameras framed on it.

Bred surfaces are often small or run into the grid's walls, so a camera fitted to the whole grid
wastes most of the image; :func:`auto_camera` frames the cells that actually hold the surface.
"""

from __future__ import annotations

import math

import numpy as np

from .camera import Camera
from .volume import Volume

__all__ = ["transverse_cells", "transverse_bounds", "auto_camera"]


def transverse_cells(volume: Volume, iso: float = 0.0) -> np.ndarray:
    """Boolean mask of the transverse cells (equation 1 of the paper).

    A cell is transverse when among its eight voxels at least one is ``> iso`` and at least one
    ``<= iso``; a cell with a NaN voxel is never transverse.

    Parameters
    ----------
    volume : Volume
    iso : float, default: 0.0

    Returns
    -------
    ndarray of bool, shape (nx - 1, ny - 1, nz - 1)

    References
    ----------
    .. [1] M. W. Jones, "Direct surface rendering of general and genetically bred implicit
       surfaces", section 2, equation 1.
    """
    v = volume.values
    iso = float(iso)
    any_above = np.zeros(tuple(n - 1 for n in v.shape), dtype=bool)
    any_below = np.zeros_like(any_above)
    any_nan = np.zeros_like(any_above)
    for di in (0, 1):
        for dj in (0, 1):
            for dk in (0, 1):
                c = v[di : v.shape[0] - 1 + di, dj : v.shape[1] - 1 + dj, dk : v.shape[2] - 1 + dk]
                any_above |= c > iso
                any_below |= c <= iso
                any_nan |= np.isnan(c)
    return any_above & any_below & ~any_nan


def transverse_bounds(volume: Volume, iso: float = 0.0):
    """World bounding box of the transverse cells, or ``None`` when there is no surface.

    Computed from the renderer's per-block occupancy masks (a few bytes per 64 cells, cached
    with the volume, so the render that follows reuses them) rather than from a full-size mask:
    framing a 512³ volume costs no extra volume-sized memory.

    Parameters
    ----------
    volume : Volume
    iso : float, default: 0.0

    Returns
    -------
    ((xmin, xmax), (ymin, ymax), (zmin, zmax)) or None
        The union of the transverse cells' boxes (cell ``i`` spans samples ``i`` and ``i + 1``).
    """
    from .rendering import transverse_box  # numba kernels: only when asked

    iso = float(iso)
    if not math.isfinite(iso):
        raise ValueError(f"iso must be finite, got {iso}")
    box = transverse_box(volume, iso)
    if box is None:
        return None
    return tuple(
        (float(volume.origin[a] + box[a] * volume.spacing[a]),
         float(volume.origin[a] + box[3 + a] * volume.spacing[a]))
        for a in range(3)
    )


def auto_camera(volume: Volume, iso: float = 0.0, width: int = 500, height: int = 500, **fit_kwargs):
    """A camera framed on the surface (:meth:`Camera.fit` of :func:`transverse_bounds`).

    Falls back to the whole grid when the volume holds no surface at ``iso``.

    Parameters
    ----------
    volume : Volume
    iso : float, default: 0.0
    width, height : int, default: 500
    **fit_kwargs
        Passed to :meth:`Camera.fit` (``direction``, ``view_up``, ``view_angle``,
        ``parallel_projection``, ``margin``).

    Returns
    -------
    Camera
    """
    bounds = transverse_bounds(volume, iso)
    if bounds is None:
        bounds = volume.bounds
    return Camera.fit(bounds, width, height, **fit_kwargs)
