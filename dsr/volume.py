"""Scalar volumes on regular grids, and voxelisation of implicit functions.

Array order
-----------
``Volume.values`` has shape ``(nx, ny, nz)`` and is indexed ``values[i, j, k]`` = the sample at
``origin + (i, j, k) * spacing``.  It is stored **Fortran-contiguous** (x varies fastest), which is
exactly VTK's point order for ``vtkImageData``: handing the buffer to VTK is
``values.ravel(order="F")``, a view, no copy.

Default domain
--------------
The paper's files give a grid size but no domain.  Its figures voxelise the torus (a = 12, b = 5:
±17 in x and y, ±5 in z) on a 60³ grid with a margin, so the default domain is the cube
``[-29.5, 29.5]³`` – unit spacing at the paper's reference grid of 60³ – *whatever the grid size*:
a grid of 20³ or 240³ resamples the same box, so one equation gives one shape at every resolution.
See :data:`DEFAULT_DOMAIN`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from .tape import Tape, voxelise_tape

__all__ = ["Volume", "DEFAULT_DOMAIN", "voxelise"]

#: The default sampling box ``((xmin, xmax), (ymin, ymax), (zmin, zmax))``, world units.
DEFAULT_DOMAIN = ((-29.5, 29.5), (-29.5, 29.5), (-29.5, 29.5))

_DTYPES = (np.dtype(np.float32), np.dtype(np.float64))


@dataclass(frozen=True, eq=False)
class Volume:
    """A scalar field sampled on a regular grid.

    Parameters
    ----------
    values : ndarray, shape (nx, ny, nz)
        Samples, float32 or float64 (other real dtypes are converted to float64).  Stored
        Fortran-contiguous (a copy is made only if the input is not already) as a read-only view.
        When no copy is made the volume shares the caller's array: do not modify that array
        afterwards (``dsr.render`` caches per-volume acceleration data).
    origin : (3,) float, default: (0, 0, 0)
        World position of sample ``[0, 0, 0]``.
    spacing : (3,) float, default: (1, 1, 1)
        Distance between neighbouring samples along x, y, z; each > 0 and finite.

    Attributes
    ----------
    shape : (3,) tuple of int
        ``(nx, ny, nz)``; every dimension is at least 2.
    bounds : ((xmin, xmax), (ymin, ymax), (zmin, zmax))
        World extent of the sample points.
    """

    values: np.ndarray
    origin: tuple[float, float, float] = (0.0, 0.0, 0.0)
    spacing: tuple[float, float, float] = (1.0, 1.0, 1.0)

    def __post_init__(self):
        values = np.asarray(self.values)
        if values.ndim != 3:
            raise ValueError(f"volume values must be 3-D, got shape {values.shape}")
        if min(values.shape) < 2:
            raise ValueError(f"every grid dimension must be at least 2, got shape {values.shape}")
        if values.dtype not in _DTYPES:
            if not (np.issubdtype(values.dtype, np.number) and not np.iscomplexobj(values)):
                raise TypeError(f"volume values must be real numbers, got dtype {values.dtype}")
            values = values.astype(np.float64)
        values = np.asfortranarray(values).view()
        # A Volume is a value: renders cache per-volume data (block min/max) on it, so its
        # samples must not change.  The view is read-only; the caller's own array is not touched.
        values.flags.writeable = False
        origin = tuple(float(v) for v in np.broadcast_to(np.asarray(self.origin, float), (3,)))
        spacing = tuple(float(v) for v in np.broadcast_to(np.asarray(self.spacing, float), (3,)))
        if not all(np.isfinite(origin)):
            raise ValueError(f"origin must be finite, got {origin}")
        if not all(np.isfinite(s) and s > 0 for s in spacing):
            raise ValueError(f"spacing must be finite and > 0, got {spacing}")
        object.__setattr__(self, "values", values)
        object.__setattr__(self, "origin", origin)
        object.__setattr__(self, "spacing", spacing)

    @property
    def shape(self) -> tuple[int, int, int]:
        return tuple(int(n) for n in self.values.shape)  # type: ignore[return-value]

    @property
    def dtype(self) -> np.dtype:
        return self.values.dtype

    @property
    def bounds(self) -> tuple[tuple[float, float], ...]:
        return tuple(
            (o, o + (n - 1) * s) for o, n, s in zip(self.origin, self.shape, self.spacing)
        )

    @property
    def min_spacing(self) -> float:
        """The smallest grid spacing h, the unit in which depth errors are quoted."""
        return min(self.spacing)

    def axes(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """World coordinates of the sample points along x, y and z (1-D arrays)."""
        return tuple(
            o + s * np.arange(n, dtype=np.float64)
            for o, s, n in zip(self.origin, self.spacing, self.shape)
        )  # type: ignore[return-value]

    def astype(self, dtype) -> "Volume":
        """The same volume with values converted to ``dtype`` (float32 or float64)."""
        return Volume(self.values.astype(dtype, order="F"), self.origin, self.spacing)

    @classmethod
    def from_function(
        cls,
        function: Callable[[np.ndarray, np.ndarray, np.ndarray], np.ndarray],
        shape: int | tuple[int, int, int] = 60,
        domain=DEFAULT_DOMAIN,
        dtype=np.float32,
    ) -> "Volume":
        """Voxelise ``function`` over a grid (see :func:`voxelise`)."""
        return voxelise(function, shape, domain, dtype)

    def __repr__(self) -> str:
        return (
            f"Volume(shape={self.shape}, dtype={self.dtype}, origin={self.origin}, "
            f"spacing={self.spacing})"
        )


def _domain_tuple(domain) -> tuple[tuple[float, float], ...]:
    arr = np.asarray(domain, dtype=float)
    if arr.shape == (6,):
        arr = arr.reshape(3, 2)
    if arr.shape != (3, 2):
        raise ValueError(f"domain must be ((xmin, xmax), (ymin, ymax), (zmin, zmax)), got {domain!r}")
    if not np.all(np.isfinite(arr)) or not np.all(arr[:, 1] > arr[:, 0]):
        raise ValueError(f"domain must be finite with min < max on every axis, got {arr.tolist()}")
    return tuple((float(a), float(b)) for a, b in arr)


def voxelise(
    function: Callable[[np.ndarray, np.ndarray, np.ndarray], np.ndarray],
    shape: int | tuple[int, int, int] = 60,
    domain=DEFAULT_DOMAIN,
    dtype=np.float32,
) -> Volume:
    """Sample a vectorised f(x, y, z) on a regular grid spanning ``domain``.

    Parameters
    ----------
    function : callable
        ``function(x, y, z) -> values``, each argument a float64 array of one shape, returning an
        array of that shape (anything broadcastable).  Called once per z-slab so that peak memory
        stays at a few slabs however large the grid.  A function with an ``instructions``
        attribute (its postfix program, e.g. ``ga.compile_expr(e)``) is not called: the program
        runs in compiled code on all cores (:mod:`dsr.tape`), with the same values bit for bit.
    shape : int or (nx, ny, nz), default: 60
        Number of samples per axis, each at least 2.
    domain : ((xmin, xmax), (ymin, ymax), (zmin, zmax)), default: DEFAULT_DOMAIN
        The box whose corners are the first and last samples, world units.
    dtype : {float32, float64}, default: float32
        Storage type of the samples.

    Returns
    -------
    Volume
        ``values[i, j, k] = function(x_i, y_j, z_k)``.
    """
    if np.isscalar(shape):
        shape = (int(shape),) * 3  # type: ignore[assignment]
    shape = tuple(int(n) for n in shape)  # type: ignore[arg-type]
    if len(shape) != 3 or min(shape) < 2:
        raise ValueError(f"grid shape must be three integers >= 2, got {shape}")
    dtype = np.dtype(dtype)
    if dtype not in _DTYPES:
        raise TypeError(f"dtype must be float32 or float64, got {dtype}")
    box = _domain_tuple(domain)
    axes = [np.linspace(lo, hi, n) for (lo, hi), n in zip(box, shape)]
    spacing = tuple((hi - lo) / (n - 1) for (lo, hi), n in zip(box, shape))
    origin = tuple(lo for lo, _ in box)
    instructions = getattr(function, "instructions", None)
    if instructions is not None:
        # A function that carries its postfix program is evaluated in compiled code, with the
        # same values bit for bit (dsr.tape).
        return Volume(voxelise_tape(Tape(instructions), axes, dtype), origin=origin, spacing=spacing)
    values = np.empty(shape, dtype=dtype, order="F")
    gx, gy = np.meshgrid(axes[0], axes[1], indexing="ij")
    for k, zk in enumerate(axes[2]):
        gz = np.full_like(gx, zk)
        with np.errstate(all="ignore"):
            values[:, :, k] = np.broadcast_to(np.asarray(function(gx, gy, gz)), gx.shape)
    return Volume(values, origin=origin, spacing=spacing)
