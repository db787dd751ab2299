"""Scalar volumes on regular grids, and voxelisation of implicit functions.

Array order
-----------
``Volume.values`` has shape ``(nx, ny, nz)`` and is indexed ``values[i, j, k]`` = the sample at
``origin + (i, j, k) * spacing``.  It is stored **Fortran-contiguous** (x varies fastest), which is
exactly VTK's point order for ``vtkImageData``: handing the buffer to VTK is
``values.ravel(order="F")``, a view, no copy.

Domains
-------
:func:`voxelise` samples a box given as a :class:`dsr.Domain` (or anything ``Domain`` accepts);
the default is :data:`dsr.DEFAULT_DOMAIN`, ``[-29.5, 29.5]³`` at every grid size (see
:mod:`dsr.domain`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

import numpy as np

from .domain import DEFAULT_DOMAIN, Domain, grid_shape
from .tape import Tape, voxelise_tape

__all__ = ["Volume", "DEFAULT_DOMAIN", "WHOLE_GRID_POINTS", "storage_values", "voxelise"]

#: Grids up to this many points are evaluated by :func:`voxelise` in one call on broadcast axes
#: (no Python loop over slabs: 3× faster at 40³); larger grids go slab by slab to bound memory.
WHOLE_GRID_POINTS = 128**3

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
        # unrolled (the pole mask asks once per tree; the generator over zips cost ~4 µs)
        (ox, oy, oz), (sx, sy, sz), (nx, ny, nz) = self.origin, self.spacing, self.values.shape
        return (ox, ox + (nx - 1) * sx), (oy, oy + (ny - 1) * sy), (oz, oz + (nz - 1) * sz)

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


def storage_values(values, dtype) -> np.ndarray:
    """Samples as a volume of ``dtype`` stores them: Fortran order, and for float32 every value
    beyond ``±finfo(float32).max`` (±inf included) stored as **±float32 max** – finite, sign kept.

    float32 cannot hold the evaluator's range (``ga.evaluate`` clamps at 1e300): a cell between
    an overflowing sample and a real root must stay a transverse cell with its crossing next to
    the finite sample, where a ±inf sample would make it a no-surface cell.  NaN stays NaN.
    No warning is printed.
    """
    dtype = np.dtype(dtype)
    values = np.asarray(values)
    if dtype == np.float32:
        big = float(np.finfo(np.float32).max)
        values = np.clip(values, -big, big)  # NaN passes through clip
    return np.asarray(values, dtype=dtype, order="F")


def voxelise(
    function: Callable[[np.ndarray, np.ndarray, np.ndarray], np.ndarray],
    shape: int | tuple[int, int, int] = 60,
    domain=DEFAULT_DOMAIN,
    dtype=np.float32,
    *,
    sites=None,
):
    """Sample a vectorised f(x, y, z) on a regular grid spanning ``domain``.

    Parameters
    ----------
    function : callable
        ``function(x, y, z) -> values``, elementwise: each argument is a float64 array, the three
        broadcast against each other to the points asked for, and the result (anything that
        broadcasts to their common shape) holds one value per point.  Grids of up to
        :data:`WHOLE_GRID_POINTS` points are evaluated in one call on the axes themselves,
        shapes ``(nx, 1, 1)``, ``(1, ny, 1)``, ``(1, 1, nz)``; larger ones once per z-slab on
        full ``(nx, ny)`` arrays, so that peak memory stays at a few slabs however large the
        grid.  Both give the same samples, bit for bit.  A function with an ``instructions``
        attribute (its postfix program, e.g. ``ga.compile_expr(e)``) is not called: the program
        runs in compiled code on all cores (:mod:`dsr.tape`), with the same values bit for bit;
        so does a :class:`dsr.Tape` given instead of a function.
    shape : int or (nx, ny, nz), default: 60
        Number of samples per axis, each at least 2.
    domain : Domain or ((xmin, xmax), (ymin, ymax), (zmin, zmax)), default: DEFAULT_DOMAIN
        The box whose corners are the first and last samples, world units.
    dtype : {float32, float64}, default: float32
        Storage type of the samples.
    sites : sequence of int, optional
        Only for a function with a program, or a :class:`dsr.Tape` itself: the denominators whose class per sample to record
        (:func:`dsr.tape.voxelise_tape`), for :func:`dsr.pole_cells` ``(classes=...)``.

    Returns
    -------
    Volume
        ``values[i, j, k] = function(x_i, y_j, z_k)`` with ``x_i = Domain(domain).axes(shape)[0][i]``
        (likewise y, z); origin ``domain.lower``, spacing ``domain.spacing(shape)``.
    classes : ndarray of uint8, shape (nz, ny, nx, nw)
        Only with ``sites`` (then the result is ``(volume, classes)``): the denominators' classes
        (:func:`dsr.tape.voxelise_tape`).

    Raises
    ------
    ValueError
        On a bad grid shape or domain (see :class:`Domain`), bad ``sites``, or ``sites`` for a
        function without a program.
    TypeError
        If ``dtype`` is neither float32 nor float64.
    """
    shape = grid_shape(shape)
    dtype = np.dtype(dtype)
    if dtype not in _DTYPES:
        raise TypeError(f"dtype must be float32 or float64, got {dtype}")
    box = Domain(domain)
    ax, ay, az = box.axes(shape)
    instructions = getattr(function, "instructions", None)
    if sites is not None:
        if not isinstance(function, Tape) and instructions is None:
            raise ValueError("sites need a dsr.Tape or a function with a postfix program (an 'instructions' attribute)")
        # A Tape the caller has already packed is used as it is (no second Tape of the program).
        tape = function if isinstance(function, Tape) else Tape(instructions)
        values, classes = voxelise_tape(tape, (ax, ay, az), dtype, sites=sites)
        return Volume(values, origin=box.lower, spacing=box.spacing(shape)), classes
    if instructions is not None or isinstance(function, Tape):
        # A function that carries its postfix program is evaluated in compiled code, with the
        # same values bit for bit (dsr.tape).
        tape = function if isinstance(function, Tape) else Tape(instructions)
        values = voxelise_tape(tape, (ax, ay, az), dtype)
        return Volume(values, origin=box.lower, spacing=box.spacing(shape))
    # 0/0 and huge values are part of a field's meaning here, not something to warn about.
    with np.errstate(all="ignore"):
        if math.prod(shape) <= WHOLE_GRID_POINTS:
            field = function(ax[:, None, None], ay[None, :, None], az[None, None, :])
            values = storage_values(np.broadcast_to(np.asarray(field), shape), dtype)
        else:
            values = np.empty(shape, dtype=dtype, order="F")
            gx, gy = np.meshgrid(ax, ay, indexing="ij")
            for k, zk in enumerate(az):
                gz = np.full_like(gx, zk)
                values[:, :, k] = storage_values(np.broadcast_to(np.asarray(function(gx, gy, gz)), gx.shape), dtype)
    return Volume(values, origin=box.lower, spacing=box.spacing(shape))
