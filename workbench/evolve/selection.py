"""What the user has chosen, and where a click landed – plain classes, no window needed.

:class:`Selection` is the ranking of one generation in click order (the first click is the
favourite); :func:`subplot_at` maps a pixel to the subplot of a grid under it.  The GUI feeds
mouse events into them and draws what they say; the tests drive them directly.

PyVista's own subplot picking goes through the renderer that VTK thinks is active, which in a
large grid is unreliable (borders, the last renderer hovered).  The subplot under a pixel is
plain arithmetic on the window size and the grid shape, so we compute it.

Examples
--------
>>> s = Selection(20)
>>> s.toggle(4); s.toggle(11); s.toggle(2)
1
2
3
>>> s.ranking
[4, 11, 2]
>>> s.toggle(11)          # a second click unchooses
>>> s.ranking, s.badge(2)
([4, 2], 2)
>>> subplot_at(10, 790, (1000, 800), (4, 5))   # VTK display coords: y grows upwards
(0, 0)
"""

from __future__ import annotations

import math
from typing import Iterable, Sequence

# The grid layout is the contact sheets' too: it lives in the imaging layer, below render.
from workbench.imaging.sheets import grid_shape

__all__ = ["Selection", "subplot_at", "subplot_index", "subplot_rect", "grid_shape"]


class Selection:
    """The ranking of a generation of ``n`` individuals, in click order.

    Parameters
    ----------
    n : int
        Number of individuals (indices ``0 … n-1``).
    ranking : iterable of int, optional
        An initial ranking, best first.
    """

    def __init__(self, n: int, ranking: Iterable[int] = ()):
        if int(n) != n or n < 0:
            raise ValueError(f"n must be a non-negative integer, got {n!r}")
        self.n = int(n)
        self._ranking: list[int] = []
        for i in ranking:
            self.choose(i)

    @property
    def ranking(self) -> list[int]:
        """Chosen indices, best (first clicked) first; a copy."""
        return list(self._ranking)

    def __len__(self) -> int:
        return len(self._ranking)

    def __contains__(self, index: int) -> bool:
        return index in self._ranking

    def _check(self, index: int) -> int:
        if isinstance(index, bool) or int(index) != index or not 0 <= index < self.n:
            raise IndexError(f"index {index!r} out of range for {self.n} individuals")
        return int(index)

    def choose(self, index: int) -> int:
        """Choose ``index`` (no-op if already chosen); returns its badge number (1-based rank)."""
        index = self._check(index)
        if index not in self._ranking:
            self._ranking.append(index)
        return self._ranking.index(index) + 1

    def unchoose(self, index: int) -> None:
        """Unchoose ``index``; those ranked after it move up one place."""
        index = self._check(index)
        if index in self._ranking:
            self._ranking.remove(index)

    def toggle(self, index: int) -> int | None:
        """A click: choose ``index`` if it is not chosen (returns its badge), else unchoose it."""
        index = self._check(index)
        if index in self._ranking:
            self._ranking.remove(index)
            return None
        return self.choose(index)

    def badge(self, index: int) -> int | None:
        """The badge shown on ``index``: its 1-based rank, or None if not chosen."""
        index = self._check(index)
        return self._ranking.index(index) + 1 if index in self._ranking else None

    def badges(self) -> dict[int, int]:
        """``{index: badge}`` for every chosen index."""
        return {index: rank + 1 for rank, index in enumerate(self._ranking)}

    def clear(self) -> None:
        """Unchoose everything."""
        self._ranking.clear()

    def __repr__(self) -> str:
        return f"Selection(n={self.n}, ranking={self._ranking})"


def subplot_rect(row: int, col: int, window_size: Sequence[int], shape: Sequence[int]) -> tuple[float, float, float, float]:
    """Pixel rectangle ``(x0, y0, x1, y1)`` of subplot ``(row, col)`` in VTK display coordinates.

    Row 0 is the top row (as in ``pyvista.Plotter(shape=...)``); display y grows upwards.  The
    rectangle is half-open: ``x0 <= x < x1``.
    """
    width, height = (float(v) for v in window_size)
    rows, cols = (int(v) for v in shape)
    x0, x1 = col * width / cols, (col + 1) * width / cols
    y0, y1 = (rows - 1 - row) * height / rows, (rows - row) * height / rows
    return x0, y0, x1, y1


def subplot_at(x: float, y: float, window_size: Sequence[int], shape: Sequence[int]) -> tuple[int, int] | None:
    """The subplot ``(row, col)`` under display position ``(x, y)``, or None outside the window.

    Parameters
    ----------
    x, y : float
        VTK display coordinates, pixels: origin at the **bottom-left** corner, y up (what
        ``vtkRenderWindowInteractor.GetEventPosition`` returns).
    window_size : (width, height)
        Render window size in pixels.
    shape : (rows, cols)
        Grid shape; row 0 is the top row, matching PyVista's subplot indices.

    Notes
    -----
    PyVista lays subplots out on exact fractions of the window (viewport ``col/cols …
    (col+1)/cols``), so integer arithmetic on the same fractions agrees with it on every pixel.
    """
    width, height = (int(v) for v in window_size)
    rows, cols = (int(v) for v in shape)
    if rows < 1 or cols < 1:
        raise ValueError(f"grid shape must be positive, got {shape}")
    if not (0 <= x < width and 0 <= y < height):
        return None
    col = min(cols - 1, int(x * cols // width))
    row_from_bottom = min(rows - 1, int(y * rows // height))
    return rows - 1 - row_from_bottom, col


def subplot_index(x: float, y: float, window_size: Sequence[int], shape: Sequence[int]) -> int | None:
    """Like :func:`subplot_at` but the row-major tile number ``row * cols + col`` (0-based)."""
    hit = subplot_at(x, y, window_size, shape)
    if hit is None:
        return None
    return hit[0] * int(shape[1]) + hit[1]
