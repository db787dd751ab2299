"""The box a field is sampled in: one validated value type and the one default box.

A domain is three ``(min, max)`` ranges, world units.  :class:`Domain` checks them once (six
finite numbers, ``min < max`` on every axis) and then answers the questions every caller used to
answer by hand: the box's bounds, the spacing and the sample coordinates of a grid spanning it.

A ``Domain`` *is* the tuple ``((xmin, xmax), (ymin, ymax), (zmin, zmax))`` of floats (a ``tuple``
subclass): it unpacks, indexes, pickles, compares and hashes like that tuple, so code and files
that pass plain box tuples keep working, and ``Domain(box) == box`` for any valid box of floats.

Default domain
--------------
The paper's files give a grid size but no domain.  Its figures voxelise the torus (a = 12, b = 5:
±17 in x and y, ±5 in z) on a 60³ grid with a margin, so the default domain is the cube
``[-29.5, 29.5]³`` – unit spacing at the paper's reference grid of 60³ – *whatever the grid size*:
a grid of 20³ or 240³ resamples the same box, so one equation gives one shape at every resolution.
See :data:`DEFAULT_DOMAIN`.  (``ga`` cannot import ``dsr``; it keeps the same numbers in
``ga.random_trees.DEFAULT_DOMAIN``, and a test holds the two equal.)

Examples
--------
>>> from dsr import DEFAULT_DOMAIN, Domain
>>> d = Domain([-1, 1, 0, 2, 0, 4])            # six numbers, as in the files' domain line
>>> d
Domain(((-1.0, 1.0), (0.0, 2.0), (0.0, 4.0)))
>>> d.spacing(5), d.flat
((0.5, 0.5, 1.0), (-1.0, 1.0, 0.0, 2.0, 0.0, 4.0))
>>> d == ((-1.0, 1.0), (0.0, 2.0), (0.0, 4.0)), DEFAULT_DOMAIN.spacing(60)
(True, (1.0, 1.0, 1.0))
"""

from __future__ import annotations

import math
import numbers

import numpy as np

__all__ = ["DEFAULT_DOMAIN", "Domain", "grid_shape"]


def grid_shape(grid) -> tuple[int, int, int]:
    """A grid size as ``(nx, ny, nz)``: an int means a cube; every axis needs at least 2 samples.

    Parameters
    ----------
    grid : int or (nx, ny, nz)
        Samples per axis.

    Returns
    -------
    (3,) tuple of int

    Raises
    ------
    ValueError
        If it is not three integers >= 2.
    """
    if isinstance(grid, numbers.Integral) or np.isscalar(grid):
        grid = (grid,) * 3
    try:
        shape = tuple(int(n) for n in grid)
    except (TypeError, ValueError):
        raise ValueError(f"grid shape must be three integers >= 2, got {grid!r}") from None
    if len(shape) != 3 or min(shape) < 2:
        raise ValueError(f"grid shape must be three integers >= 2, got {shape}")
    return shape  # type: ignore[return-value]


class Domain(tuple):
    """An axis-aligned box ``((xmin, xmax), (ymin, ymax), (zmin, zmax))``, validated once.

    Parameters
    ----------
    box : Domain, ((xmin, xmax), (ymin, ymax), (zmin, zmax)) or (xmin, xmax, ymin, ymax, zmin, zmax)
        World units.  Any real numbers; stored as Python floats.  A ``Domain`` is returned as is.

    Raises
    ------
    ValueError
        If ``box`` is not six numbers, one is not finite, or ``min >= max`` on an axis (the message
        names the axis).

    Notes
    -----
    Immutable: a ``tuple`` of three ``(min, max)`` tuples, with no other state.
    """

    __slots__ = ()

    def __new__(cls, box) -> "Domain":
        if type(box) is cls:
            return box
        if not isinstance(box, (str, bytes, np.ndarray)) and not hasattr(box, "__len__") and hasattr(box, "__iter__"):
            # A generator: what dataclasses.asdict and copy hand a tuple subclass to rebuild it.
            box = [tuple(pair) if hasattr(pair, "__iter__") else pair for pair in box]
        try:
            flat = np.asarray(box, dtype=np.float64).reshape(-1)
        except (TypeError, ValueError):
            flat = None
        if flat is None or flat.shape != (6,):
            raise ValueError(f"domain must be ((xmin, xmax), (ymin, ymax), (zmin, zmax)), got {box!r}")
        values = [float(v) for v in flat]
        if not all(math.isfinite(v) for v in values):
            raise ValueError(f"domain must be finite, got {values}")
        for axis, name in enumerate("xyz"):
            lo, hi = values[2 * axis], values[2 * axis + 1]
            if not lo < hi:
                raise ValueError(f"domain needs min < max on every axis, got {name}min {lo!r} >= {name}max {hi!r}")
        return super().__new__(cls, ((values[0], values[1]), (values[2], values[3]), (values[4], values[5])))

    def __getnewargs__(self):
        # Pickle as the plain box: unpickling validates it again (it is valid, so that is cheap).
        return (tuple(self),)

    def __repr__(self) -> str:
        return f"Domain({tuple(self)!r})"

    @property
    def bounds(self) -> tuple[tuple[float, float], tuple[float, float], tuple[float, float]]:
        """The box as a plain tuple ``((xmin, xmax), (ymin, ymax), (zmin, zmax))``, world units."""
        return tuple(self)  # type: ignore[return-value]

    @property
    def flat(self) -> tuple[float, ...]:
        """``(xmin, xmax, ymin, ymax, zmin, zmax)`` – the order of the files' ``domain`` line."""
        return tuple(v for pair in self for v in pair)

    @property
    def lower(self) -> tuple[float, float, float]:
        """The corner ``(xmin, ymin, zmin)``: the origin of a grid spanning the box."""
        return tuple(lo for lo, _ in self)  # type: ignore[return-value]

    @property
    def upper(self) -> tuple[float, float, float]:
        """The corner ``(xmax, ymax, zmax)``."""
        return tuple(hi for _, hi in self)  # type: ignore[return-value]

    @property
    def size(self) -> tuple[float, float, float]:
        """Edge lengths ``(xmax - xmin, ymax - ymin, zmax - zmin)``, world units."""
        return tuple(hi - lo for lo, hi in self)  # type: ignore[return-value]

    @property
    def center(self) -> tuple[float, float, float]:
        """The box's centre, world units."""
        return tuple(0.5 * (lo + hi) for lo, hi in self)  # type: ignore[return-value]

    def spacing(self, grid) -> tuple[float, float, float]:
        """Distance between neighbouring samples of a grid whose first and last samples are the
        box's corners: ``(max - min) / (n - 1)`` per axis.

        Parameters
        ----------
        grid : int or (nx, ny, nz)
            Samples per axis (see :func:`grid_shape`).

        Returns
        -------
        (3,) tuple of float
        """
        return tuple((hi - lo) / (n - 1) for (lo, hi), n in zip(self, grid_shape(grid)))  # type: ignore[return-value]

    def axes(self, grid) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Sample coordinates along x, y and z of a grid spanning the box.

        Parameters
        ----------
        grid : int or (nx, ny, nz)
            Samples per axis (see :func:`grid_shape`).

        Returns
        -------
        x, y, z : ndarray, shapes (nx,), (ny,), (nz,), float64
            ``numpy.linspace(min, max, n)`` per axis: first and last samples exactly on the faces.
        """
        return tuple(np.linspace(lo, hi, n) for (lo, hi), n in zip(self, grid_shape(grid)))  # type: ignore[return-value]


#: The default sampling box ``[-29.5, 29.5]³``, world units (see the module notes).
DEFAULT_DOMAIN = Domain(((-29.5, 29.5), (-29.5, 29.5), (-29.5, 29.5)))
