"""The paper's *equation renderer*: every equation of a file rendered into one numbered sheet.

This module (and everything it imports) is NumPy + numba + zlib only – no VTK, no PyVista, no
matplotlib, no Pillow – so that rendering an equation file starts fast and works where no OpenGL
exists.  It is the one contact-sheet implementation of the workbench (``workbench render``,
``workbench atlas``, the ``evolve`` window's and the demo's generation sheets).  It provides

* :func:`encode_png` / :func:`decode_png` – a small deterministic PNG codec (8-bit gray, RGB,
  RGBA), the wire format of rendered tiles and the format of sheets on disk; :func:`write_png`
  writes one atomically;
* :func:`composite` – RGBA over an opaque colour, in exact integer arithmetic;
* :func:`contact_sheet` – tiles laid out in a grid, each numbered with the bitmap font of
  :mod:`workbench.imaging.text`, failed tiles marked; optionally rank badges, favourite stars,
  notes ("no surface") and a title line;
* :func:`render_equations_sheet` / :func:`render_equation_file` – voxelise, render and tile a
  whole file through an :class:`~workbench.render.executor.Executor`.

Examples
--------
>>> import numpy as np
>>> from workbench.render.sheet import contact_sheet, encode_png, decode_png
>>> tiles = [np.full((32, 32, 4), 200, np.uint8) for _ in range(3)]
>>> sheet = contact_sheet(tiles, (1, 3))
>>> sheet.shape
(32, 100, 3)
>>> np.array_equal(decode_png(encode_png(sheet)), sheet)
True
"""

from __future__ import annotations

import math
import struct
import zlib
from dataclasses import dataclass, field
from typing import Sequence

import numpy as np

from workbench.imaging.text import draw_text, text_size

__all__ = [
    "encode_png",
    "decode_png",
    "write_png",
    "composite",
    "contact_sheet",
    "tile_label_scale",
    "SheetResult",
    "render_equations_sheet",
    "render_equation_file",
    "load_equation_file",
    "equation_file_tasks",
]

_PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
_COLOR_TYPES = {1: 0, 2: 4, 3: 2, 4: 6}  # channels -> PNG colour type (gray, gray+alpha, RGB, RGBA)
_CHANNELS = {v: k for k, v in _COLOR_TYPES.items()}

#: Sheet background (between and behind tiles), RGB.
SHEET_BACKGROUND = (24, 24, 28)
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


# =============================================================================================
# PNG
# =============================================================================================
def _chunk(kind: bytes, data: bytes) -> bytes:
    return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data) & 0xFFFFFFFF)


def encode_png(image: np.ndarray, *, level: int = 3) -> bytes:
    """Encode an 8-bit image as PNG bytes – the same bytes for the same pixels, always.

    Parameters
    ----------
    image : ndarray, shape (H, W) or (H, W, C), uint8
        C = 1 (gray), 2 (gray + alpha), 3 (RGB) or 4 (RGBA).  Row 0 is the top of the image.
    level : int, default: 3
        zlib compression level (0–9).

    Returns
    -------
    bytes
        A PNG with IHDR, one IDAT and IEND only (no timestamps, no text), every row with the "Up"
        filter – cheap to compute in NumPy and good on rendered images, whose rows change little.
    """
    img = np.asarray(image)
    if img.ndim == 2:
        img = img[:, :, None]
    if img.ndim != 3 or img.shape[2] not in _COLOR_TYPES or img.dtype != np.uint8:
        raise ValueError(f"image must be (H, W[, 1|2|3|4]) uint8, got shape {img.shape} dtype {img.dtype}")
    h, w, c = img.shape
    if h < 1 or w < 1:
        raise ValueError(f"image must be at least 1x1, got {w}x{h}")
    rows = np.ascontiguousarray(img).reshape(h, w * c)
    up = rows.copy()
    up[1:] -= rows[:-1]  # uint8 wraps: the filter is defined modulo 256
    raw = np.empty((h, w * c + 1), np.uint8)
    raw[:, 0] = 2  # filter type "Up"
    raw[:, 1:] = up
    ihdr = struct.pack(">IIBBBBB", w, h, 8, _COLOR_TYPES[c], 0, 0, 0)
    return (
        _PNG_SIGNATURE
        + _chunk(b"IHDR", ihdr)
        + _chunk(b"IDAT", zlib.compress(raw.tobytes(), level))
        + _chunk(b"IEND", b"")
    )


def _unfilter(kind: int, line: np.ndarray, prev: np.ndarray, bpp: int) -> np.ndarray:
    if kind == 0:
        return line
    if kind == 2:
        return line + prev
    if kind == 1:
        out = line.reshape(-1, bpp).astype(np.uint64).cumsum(axis=0)
        return (out % 256).astype(np.uint8).reshape(-1)
    out = np.empty_like(line)
    a = np.int32(0)
    for i in range(line.size):  # Average and Paeth depend on the reconstructed left neighbour
        left = int(out[i - bpp]) if i >= bpp else 0
        above = int(prev[i])
        if kind == 3:
            pred = (left + above) // 2
        elif kind == 4:
            ul = int(prev[i - bpp]) if i >= bpp else 0
            p = left + above - ul
            pa, pb, pc = abs(p - left), abs(p - above), abs(p - ul)
            pred = left if pa <= pb and pa <= pc else (above if pb <= pc else ul)
        else:
            raise ValueError(f"bad PNG filter type {kind}")
        out[i] = (int(line[i]) + pred + a) & 0xFF
    return out


def decode_png(data: bytes) -> np.ndarray:
    """Decode an 8-bit, non-interlaced, non-palette PNG (e.g. one from :func:`encode_png`).

    Returns
    -------
    ndarray, shape (H, W, C), uint8
        C as stored (1, 2, 3 or 4).

    Raises
    ------
    ValueError
        For data that is not such a PNG (palette, 16-bit or interlaced images are not supported:
        use Pillow for those).
    """
    data = bytes(data)
    if not data.startswith(_PNG_SIGNATURE):
        raise ValueError("not a PNG (bad signature)")
    pos = len(_PNG_SIGNATURE)
    header = None
    idat = []
    while pos + 8 <= len(data):
        (length,) = struct.unpack(">I", data[pos : pos + 4])
        kind = data[pos + 4 : pos + 8]
        body = data[pos + 8 : pos + 8 + length]
        (crc,) = struct.unpack(">I", data[pos + 8 + length : pos + 12 + length])
        if zlib.crc32(kind + body) & 0xFFFFFFFF != crc:
            raise ValueError(f"PNG chunk {kind!r} has a bad CRC")
        pos += 12 + length
        if kind == b"IHDR":
            header = struct.unpack(">IIBBBBB", body)
        elif kind == b"IDAT":
            idat.append(body)
        elif kind == b"IEND":
            break
    if header is None:
        raise ValueError("PNG has no IHDR chunk")
    w, h, depth, ctype, _, _, interlace = header
    if depth != 8 or ctype not in _CHANNELS or interlace != 0:
        raise ValueError(f"unsupported PNG (bit depth {depth}, colour type {ctype}, interlace {interlace})")
    c = _CHANNELS[ctype]
    raw = np.frombuffer(zlib.decompress(b"".join(idat)), np.uint8)
    stride = w * c + 1
    if raw.size != h * stride:
        raise ValueError(f"PNG data has {raw.size} bytes, expected {h * stride}")
    raw = raw.reshape(h, stride)
    out = np.empty((h, w * c), np.uint8)
    prev = np.zeros(w * c, np.uint8)
    kinds = raw[:, 0]
    if np.all(kinds == 2):  # our own files: one vectorised pass
        np.cumsum(raw[:, 1:], axis=0, dtype=np.uint8, out=out)
    else:
        for r in range(h):
            prev = out[r] = _unfilter(int(kinds[r]), raw[r, 1:], prev, c)
    return out.reshape(h, w, c)


def write_png(path, image: np.ndarray) -> str:
    """Write an (H, W[, C]) uint8 image as a PNG (:func:`encode_png`), atomically; returns the path."""
    import os

    from ga.atomic import atomic_write_bytes

    atomic_write_bytes(path, encode_png(np.ascontiguousarray(image)))
    return os.fspath(path)


# =============================================================================================
# Contact sheet
# =============================================================================================
def tile_label_scale(tile_height: int) -> int:
    """Font scale for tile numbers: digits about a tenth of the tile high, at least 1."""
    return max(1, int(tile_height) // 70)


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


def _grow(mask: np.ndarray, r: int) -> np.ndarray:
    """``mask`` dilated by a (2r+1)² square."""
    h, w = mask.shape
    padded = np.pad(mask, r)
    out = np.zeros_like(mask)
    for dy in range(-r, r + 1):
        for dx in range(-r, r + 1):
            out |= padded[r + dy : r + dy + h, r + dx : r + dx + w]
    return out


def _paint(cell: np.ndarray, mask: np.ndarray, fill, outline=(0, 0, 0), width: int = 1) -> None:
    """Fill ``mask`` of ``cell`` with ``fill`` and ring it with a ``width``-pixel outline."""
    if outline is not None and width > 0:
        cell[_grow(mask, width) & ~mask] = np.asarray(outline, np.uint8)
    cell[mask] = np.asarray(fill, np.uint8)


def _disc(shape, cy: float, cx: float, r: float) -> np.ndarray:
    yy, xx = np.mgrid[: shape[0], : shape[1]]
    return (yy + 0.5 - cy) ** 2 + (xx + 0.5 - cx) ** 2 <= r * r


def _star(shape, cy: float, cx: float, r: float) -> np.ndarray:
    """Pixels (by their centres) inside a five-pointed star of outer radius ``r``, point up."""
    k = np.arange(10)
    radius = np.where(k % 2 == 0, r, 0.42 * r)
    angle = np.pi / 2 + k * np.pi / 5
    px, py = cx + radius * np.cos(angle), cy - radius * np.sin(angle)
    yy, xx = np.mgrid[: shape[0], : shape[1]] + 0.5
    inside = np.zeros(shape, bool)
    # Even-odd rule: count the polygon's edges crossed by a ray to the right of each pixel centre.
    for i in range(10):
        x0, y0, x1, y1 = px[i], py[i], px[i - 1], py[i - 1]
        if y0 == y1:
            continue
        crosses = (y0 > yy) != (y1 > yy)
        x_at = x0 + (yy - y0) * (x1 - x0) / (y1 - y0)
        inside ^= crosses & (xx < x_at)
    return inside


def _draw_badge(cell: np.ndarray, rank: int, scale: int) -> None:
    """A filled circle with ``rank`` in it, top right of the cell."""
    text = str(rank)
    th, tw = text_size(text, scale)
    r = max(th, tw) / 2 + scale
    th_, tw_ = cell.shape[:2]
    cy, cx = r + scale + 1, tw_ - r - scale - 1
    _paint(cell, _disc((th_, tw_), cy, cx, r), BADGE_FILL, (0, 0, 0), max(1, scale // 2))
    # text_size counts an outline ring of `scale` around the glyphs: centre the glyphs themselves.
    draw_text(cell, text, (int(round(cy - th / 2)), int(round(cx - tw / 2)) + scale // 2), scale=scale,
              color=BADGE_INK, outline=None)


def _draw_star(cell: np.ndarray, scale: int) -> None:
    """A five-pointed star, bottom left of the cell (a favourite)."""
    h = cell.shape[0]
    r = max(5.0 * scale, h / 14) + 1
    _paint(cell, _star(cell.shape[:2], h - r - scale - 1, r + scale + 1, r), STAR_FILL, (0, 0, 0),
           max(1, scale // 2))


def _draw_centred(cell: np.ndarray, text: str, scale: int, color) -> None:
    th, tw = cell.shape[:2]
    while scale > 1 and text_size(text, scale)[1] > tw:
        scale -= 1
    lh, lw = text_size(text, scale)
    draw_text(cell, text, ((th - lh) // 2, (tw - lw) // 2), scale=scale, color=color, outline=(0, 0, 0))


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
        ``{tile index: text}`` written across the middle of the tile (``"no surface"``); on a
        failed (``None``) tile it replaces ``ERR``.
    title : str, optional
        One line of text in a band above the grid.

    Returns
    -------
    ndarray, shape (T + rows*H + (rows-1)*gap, cols*W + (cols-1)*gap, 3), uint8
        T is 0 without a title, else the title band's height (the text's plus ``2*gap``).

    Notes
    -----
    Text is drawn with the bitmap font of :mod:`workbench.imaging.text` (digits, upper-case
    letters – lower case is drawn upper case – and some punctuation), so a sheet is the same
    bytes on every machine.
    """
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
    scale = tile_label_scale(th)
    top = text_size(title, scale)[0] + 2 * gap if title else 0
    H = top + rows * th + (rows - 1) * gap
    W = cols * tw + (cols - 1) * gap
    sheet = np.empty((H, W, 3), np.uint8)
    sheet[...] = np.asarray(background, np.uint8)
    badges, notes, favourites = badges or {}, notes or {}, set(favourites)
    for i, tile in enumerate(tiles):
        r, c = divmod(i, cols)
        y, x = top + r * (th + gap), c * (tw + gap)
        cell = sheet[y : y + th, x : x + tw]
        if tile is None:
            cell[...] = np.asarray(ERROR_FILL, np.uint8)
            if not notes.get(i):
                lh, lw = text_size("ERR", scale)
                draw_text(cell, "ERR", ((th - lh) // 2, (tw - lw) // 2), scale=scale,
                          color=(255, 200, 200), outline=None)
        else:
            tile = np.asarray(tile)
            if tile.shape[:2] != (th, tw):
                raise ValueError(f"tile {i + 1} is {tile.shape[1]}x{tile.shape[0]}, expected {tw}x{th}")
            cell[...] = composite(tile, background)
        if notes.get(i):
            _draw_centred(cell, notes[i], scale, NOTE_INK)
        if numbers:
            draw_text(cell, str(first_number + i), (scale, scale), scale=scale,
                      color=(255, 255, 255), outline=(0, 0, 0))
        if i in badges:
            _draw_badge(cell, badges[i], scale)
        if i in favourites:
            _draw_star(cell, scale)
    if title:
        draw_text(sheet, title, (gap, gap), scale=scale, color=TITLE_INK, outline=None)
    return sheet


# =============================================================================================
# Equation files → sheets
# =============================================================================================
def load_equation_file(path, numbering: str = "file"):
    """Read an equation-renderer file (``ga.files.read_equation_file``).

    Returns
    -------
    ga.files.EquationFile
        ``grid``, ``layout`` (rows, columns), ``equations``, ``domain`` and per-equation
        ``domains``.

    Raises
    ------
    ga.errors.FormatError
        ``path:line:col: message`` for a bad file.
    """
    from ga.files import read_equation_file

    return read_equation_file(path, numbering=numbering)  # ga.files.NUMBERINGS


def equation_file_tasks(eqfile, domain=None) -> list:
    """The file's equations as :class:`~workbench.render.executor.EquationTask` s, numbered ``#1…``.

    Each task carries the domain that applies to it (its own ``domain`` line, else the file's,
    else none – then the batch's settings decide); ``domain`` overrides them all.
    """
    from workbench.render.executor import EquationTask

    tasks = []
    for i, expr in enumerate(eqfile.equations):
        own = domain if domain is not None else eqfile.domain_of(i)
        tasks.append(EquationTask.from_expr(expr, label=f"#{i + 1}", domain=own))
    return tasks


@dataclass(frozen=True, eq=False)
class SheetResult:
    """A rendered sheet and what went into it.

    Attributes
    ----------
    image : ndarray (H, W, 3) uint8
        The contact sheet.
    tiles : list of TileResult or TaskError
        Per equation, in file order.
    layout : (rows, cols)
    """

    image: np.ndarray
    tiles: list = field(default_factory=list)
    layout: tuple[int, int] = (1, 1)

    @property
    def errors(self) -> list:
        from workbench.render.executor import TaskError

        return [t for t in self.tiles if isinstance(t, TaskError)]

    def png(self) -> bytes:
        return encode_png(self.image)


def render_equations_sheet(
    equations: Sequence,
    settings=None,
    layout: tuple[int, int] | None = None,
    *,
    executor=None,
    progress=None,
    numbers: bool = True,
) -> SheetResult:
    """Render equations through ``executor`` and tile them.

    Parameters
    ----------
    equations : sequence
        Anything :func:`workbench.render.executor.as_task` accepts (``ga.Expr``, postfix text, …).
    settings : RenderSettings, optional
        Per-tile settings (size is the size of one tile).
    layout : (rows, cols), optional
        See :func:`contact_sheet`.
    executor : Executor, optional
        Default: a :class:`~workbench.render.executor.LocalExecutor`, closed afterwards.
    progress : tqdm-like or callable, optional
        Advanced once per rendered equation.
    """
    from workbench.render.executor import LocalExecutor, RenderSettings, TileResult

    settings = settings or RenderSettings()
    own = executor is None
    executor = executor or LocalExecutor()
    try:
        results = executor.render_equations(equations, settings, progress=progress)
    finally:
        if own:
            executor.close()
    images = [r.rgba() if isinstance(r, TileResult) else None for r in results]
    notes = {i: "NO SURFACE" for i, r in enumerate(results) if isinstance(r, TileResult) and r.hits == 0}
    layout = fitted_layout(layout, len(images)) if layout else None
    sheet = contact_sheet(images, layout, tile_size=settings.size, numbers=numbers, notes=notes)
    return SheetResult(sheet, results, layout or (0, 0))


def fitted_layout(layout: tuple[int, int], count: int) -> tuple[int, int]:
    """The file's ``(rows, cols)`` layout shrunk to the rows (and columns) ``count`` tiles use.

    The paper's renderer file names a 10×10 display for a file that prints one equation: the
    layout is the most a sheet shows, not a sheet of empty tiles.  A layout too small for
    ``count`` is returned as it is (``contact_sheet`` says so).
    """
    rows, cols = (int(v) for v in layout)
    if count < 1 or count > rows * cols:
        return rows, cols
    cols = min(cols, count)
    return -(-count // cols), cols


def render_equation_file(path, settings=None, *, executor=None, progress=None, grid=None,
                         domain=None, numbers: bool = True) -> SheetResult:
    """Render every equation of an equation-renderer file into one sheet in the file's layout.

    Parameters
    ----------
    path : str or path-like
    settings : RenderSettings, optional
        Per-tile settings; its ``grid`` is replaced by the file's (or by ``grid``).
    grid : int or (nx, ny, nz), optional
        Overrides the file's grid line.
    domain : box, optional
        Overrides the file's domain lines (file-wide and per equation).
    executor, progress, numbers
        As for :func:`render_equations_sheet`.
    """
    from dataclasses import replace

    from workbench.render.executor import RenderSettings

    f = load_equation_file(path)
    settings = replace(settings or RenderSettings(), grid=grid if grid is not None else f.grid)
    return render_equations_sheet(equation_file_tasks(f, domain), settings, f.layout,
                                  executor=executor, progress=progress, numbers=numbers)
