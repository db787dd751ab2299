"""Contact sheets: tiles laid out in a numbered grid, with rank badges, favourite stars and notes.

The one contact-sheet implementation of the workbench: ``workbench render`` and ``workbench
atlas`` sheets of equation files, the ``evolve`` window's and the demo's generation sheets.  A
sheet is built with Pillow: each tile is composited over the sheet's colour
(:func:`composite`, exact integer arithmetic), labelled in its own cell image – so that a label
never spills into a neighbour – and pasted into the sheet.  Text is
:mod:`workbench.imaging.text`'s (one TrueType face, lower case allowed); badges and stars are
Pillow shapes.

See Also
--------
workbench.imaging.png : writing a sheet (``write_png``).
workbench.render.sheet : an equation file rendered into a sheet.
workbench.render.generation : a generation's tiles and their sheet.

Notes
-----
Considered and not used: ``skimage.util.montage`` pads every tile on all four sides (our
sheets have gaps between tiles only) and needs every tile stacked in one array first, and
it draws no labels; pasting into a Pillow image does the layout in a few lines.

Examples
--------
>>> import numpy as np
>>> from workbench.imaging.sheets import contact_sheet, grid_shape
>>> tiles = [np.full((32, 32, 4), 200, np.uint8) for _ in range(3)]
>>> contact_sheet(tiles, (1, 3)).shape
(32, 100, 3)
>>> grid_shape(20)
(4, 5)
"""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np

from workbench.imaging.text import draw_text, text_size, wrap_text

__all__ = [
    "composite",
    "contact_sheet",
    "grid_shape",
    "label_size",
    "SHEET_BACKGROUND",
    "TILE_BACKGROUND",
    "ERROR_FILL",
    "BADGE_FILL",
    "BADGE_INK",
    "STAR_FILL",
    "NOTE_INK",
    "TITLE_INK",
]

#: Sheet background (between and behind tiles), RGB.
SHEET_BACKGROUND = (24, 24, 28)
#: Colour behind a generation's surfaces (where a ray hits nothing), RGB: the ``evolve``
#: window's background, which its tiles are rendered on.
TILE_BACKGROUND = (38, 40, 48)
#: Fill of a tile whose surface failed to render, RGB.
ERROR_FILL = (90, 20, 24)
#: Fill of a rank badge, and the colour of its number, RGB.
BADGE_FILL = (230, 160, 20)
BADGE_INK = (0, 0, 0)
#: Fill of a favourite's star, RGB.
STAR_FILL = (255, 215, 0)
#: Colour of a tile's note ("no surface") and of the title, RGB.
NOTE_INK = (170, 170, 182)
TITLE_INK = (230, 230, 230)
_NUMBER_INK = (255, 255, 255)
_ERROR_INK = (255, 200, 200)


def grid_shape(n: int, max_cols: int = 10) -> tuple[int, int]:
    """A near-square ``(rows, cols)`` grid for ``n`` tiles: 20 → (4, 5), 100 → (10, 10).

    Columns are at least rows (screens are wider than tall) and at most ``max_cols``.
    """
    if n < 1:
        raise ValueError(f"need at least one tile, got {n}")
    cols = min(max_cols, max(1, math.ceil(math.sqrt(n))))
    rows = math.ceil(n / cols)
    # Prefer a grid with no empty row: 20 tiles → 4×5, not 5×4 or 4×6.
    while cols > 1 and math.ceil(n / (cols - 1)) == rows:
        cols -= 1
    return rows, cols


def label_size(tile_height: int) -> int:
    """Font size (pixels) of tile numbers: a tenth of the tile's height, at least 8."""
    return max(8, int(round(int(tile_height) / 10)))


def composite(image: np.ndarray, background=SHEET_BACKGROUND) -> np.ndarray:
    """An (H, W, 4) uint8 image over an opaque ``background`` colour → (H, W, 3) uint8.

    Exact integer arithmetic (``round(c·α + b·(255 − α)) / 255``), so the same on every
    machine; an (H, W, 3) image is returned as it is.
    """
    tile = np.asarray(image)
    if tile.ndim != 3 or tile.shape[2] not in (3, 4) or tile.dtype != np.uint8:
        raise ValueError(f"a tile must be (H, W, 3|4) uint8, got shape {tile.shape} dtype {tile.dtype}")
    if tile.shape[2] == 3:
        return tile
    rgb = tile[..., :3].astype(np.uint32)
    alpha = tile[..., 3:4].astype(np.uint32)
    bg = np.asarray(background, np.uint32)
    return ((rgb * alpha + bg * (255 - alpha) + 127) // 255).astype(np.uint8)


def _badge(cell, rank: int, size: int) -> None:
    """A filled circle with ``rank`` in it, top right of the cell (a PIL image)."""
    from PIL import ImageDraw

    cell_width = cell.size[0]
    text = str(rank)
    th, tw = text_size(text, size, outline=False)
    pad = max(1, size // 8)
    r = max(th, tw) / 2 + 2 * pad
    cy, cx = r + pad + 1, cell_width - r - pad - 1
    ImageDraw.Draw(cell).ellipse((cx - r, cy - r, cx + r, cy + r), fill=BADGE_FILL, outline=(0, 0, 0),
                                 width=max(1, size // 12))
    draw_text(cell, text, (int(round(cy - th / 2)), int(round(cx - tw / 2))), size=size,
              color=BADGE_INK, outline=None)


def _star(cell, size: int) -> None:
    """A five-pointed star, point up, bottom left of the cell (a PIL image; a favourite)."""
    from PIL import ImageDraw

    cell_height = cell.size[1]
    r = max(0.6 * size, cell_height / 14) + 1
    pad = max(1, size // 8)
    cy, cx = cell_height - r - pad - 1, r + pad + 1
    k = np.arange(10)
    radius = np.where(k % 2 == 0, r, 0.42 * r)
    angle = np.pi / 2 + k * np.pi / 5
    points = [(float(cx + q * math.cos(a)), float(cy - q * math.sin(a))) for q, a in zip(radius, angle)]
    ImageDraw.Draw(cell).polygon(points, fill=STAR_FILL, outline=(0, 0, 0), width=max(1, size // 12))


def _centred(image, text: str, size: int, color, outline=(0, 0, 0)) -> None:
    """``text`` across the middle of ``image``: wrapped at spaces, shrunk until it fits."""
    w, h = image.size
    lines = wrap_text(text, w - 2, size)
    while size > 6 and text_size(lines, size)[1] > w - 2:
        size -= 1
        lines = wrap_text(text, w - 2, size)
    lh, lw = text_size(lines, size)
    draw_text(image, lines, ((h - lh) // 2, (w - lw) // 2), size=size, color=color, outline=outline)


def contact_sheet(
    tiles: Sequence[np.ndarray | None],
    layout: tuple[int, int] | None = None,
    *,
    tile_size: tuple[int, int] | None = None,
    gap: int = 2,
    numbers: bool = True,
    first_number: int = 1,
    background=SHEET_BACKGROUND,
    badges: dict[int, int] | None = None,
    favourites=(),
    notes: dict[int, str] | None = None,
    title: str | None = None,
) -> np.ndarray:
    """Lay tiles out row by row in a grid, numbered from ``first_number``.

    Parameters
    ----------
    tiles : sequence of ndarray (H, W, 3|4) uint8, or None
        The images, in reading order (left to right, then top to bottom).  ``None`` marks a tile
        that failed: it is filled with :data:`ERROR_FILL` and labelled ``ERR``.
    layout : (rows, cols), optional
        Grid shape; default the squarest grid that holds every tile.  If there are more tiles
        than cells, rows are added (the column count is kept).
    tile_size : (width, height), optional
        Required when every tile is ``None``; otherwise taken from the first image.
    gap : int, default: 2
        Pixels of background between tiles.
    numbers : bool, default: True
        Draw each tile's number in its top-left corner.
    first_number : int, default: 1
        Number of the first tile (the paper numbers equations from 1).
    background : (3,) int
        RGB of the gaps and of transparent pixels.
    badges : dict of int to int, optional
        ``{tile index (0-based): rank}``: a numbered badge in the tile's top-right corner (the
        ranking of a generation).
    favourites : collection of int, optional
        Tile indices marked with a star, bottom left.
    notes : dict of int to str, optional
        ``{tile index: text}`` written across the middle of the tile (``"no surface"``), wrapped
        to the tile's width; on a failed (``None``) tile it replaces ``ERR``.
    title : str, optional
        One line of text in a band above the grid.

    Returns
    -------
    ndarray, shape (T + rows*H + (rows-1)*gap, cols*W + (cols-1)*gap, 3), uint8
        T is 0 without a title, else the title band's height (the text's plus ``2*gap``).

    Notes
    -----
    Numbers are :func:`label_size` pixels high (a tenth of a tile); everything drawn on a tile
    stays inside it.  The same tiles give the same sheet, byte for byte, on one installation.
    """
    from PIL import Image

    n = len(tiles)
    first = next((t for t in tiles if t is not None), None)
    if first is not None:
        th, tw = np.asarray(first).shape[:2]
    elif tile_size is not None:
        tw, th = int(tile_size[0]), int(tile_size[1])
    else:
        raise ValueError("tile_size is required when no tile has an image")
    if layout is None:
        cols = max(1, math.ceil(math.sqrt(n)))
        rows = max(1, math.ceil(n / cols))
    else:
        rows, cols = int(layout[0]), int(layout[1])
        if rows < 1 or cols < 1:
            raise ValueError(f"layout must be at least 1x1, got {layout}")
        rows = max(rows, math.ceil(n / cols))
    gap = int(gap)
    if gap < 0:
        raise ValueError(f"gap must be >= 0, got {gap}")
    size = label_size(th)
    pad = max(1, size // 8)  # labels sit this far from the tile's edges
    top = text_size(title, size)[0] + 2 * gap if title else 0
    H = top + rows * th + (rows - 1) * gap
    W = cols * tw + (cols - 1) * gap
    bg = tuple(int(v) for v in background)
    sheet = Image.new("RGB", (W, H), bg)
    badges, notes, favourites = badges or {}, notes or {}, set(favourites)
    for i, tile in enumerate(tiles):
        if tile is None:
            cell = Image.new("RGB", (tw, th), ERROR_FILL)
            if not notes.get(i):
                _centred(cell, "ERR", size, _ERROR_INK, outline=None)
        else:
            tile = np.asarray(tile)
            if tile.shape[:2] != (th, tw):
                raise ValueError(f"tile {i + 1} is {tile.shape[1]}x{tile.shape[0]}, expected {tw}x{th}")
            cell = Image.fromarray(np.ascontiguousarray(composite(tile, bg)), "RGB")
        if notes.get(i):
            _centred(cell, notes[i], size, NOTE_INK)
        if numbers:
            draw_text(cell, str(first_number + i), (pad, pad), size=size, color=_NUMBER_INK, outline=(0, 0, 0))
        if i in badges:
            _badge(cell, badges[i], size)
        if i in favourites:
            _star(cell, size)
        r, c = divmod(i, cols)
        sheet.paste(cell, (c * (tw + gap), top + r * (th + gap)))
    if title:
        draw_text(sheet, title, (gap, gap), size=size, color=TITLE_INK, outline=None)
    return np.array(sheet)
