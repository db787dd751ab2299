"""Text on images: one TrueType typeface for every sheet and window of the workbench.

The typeface is DejaVu Sans, the file matplotlib ships (``mpl-data/fonts/ttf/DejaVuSans.ttf``;
matplotlib is a dependency of the project).  :func:`font_path` finds it without importing
matplotlib, so labelling a sheet stays light (``workbench render`` of an equation file imports
neither VTK nor matplotlib); the VTK windows set the same file on their text properties
(``vtkTextProperty.SetFontFamily(VTK_FONT_FILE)`` and ``SetFontFile``, or PyVista's
``add_text(font_file=...)``), so sheets and windows read alike.

Text is rasterised by Pillow's FreeType binding – lower case and any character the face has –
in monochrome (no anti-aliasing: every pixel is the ink or the outline colour, crisp at the ten
to twenty pixels of a tile label) with a dark stroke around the glyphs so that it reads on any
background.  The same text gives the same pixels on one installation (same Pillow, same
FreeType).

See Also
--------
workbench.imaging.sheets : contact sheets numbered, badged and annotated with this text.

References
----------
.. [1] Pillow, ``ImageFont.truetype`` and ``ImageDraw.text``.
   https://pillow.readthedocs.io/en/stable/reference/ImageFont.html
.. [2] DejaVu fonts. https://dejavu-fonts.github.io/

Examples
--------
>>> import numpy as np
>>> from workbench.imaging.text import draw_text, text_size
>>> image = np.zeros((24, 40, 3), np.uint8)
>>> h, w = text_size("42", 12)
>>> 0 < h <= 24 and 0 < w <= 40
True
>>> draw_text(image, "42", (1, 1), size=12)
>>> bool(image[..., 0].any())
True
"""

from __future__ import annotations

import functools
import importlib.util
import os
import textwrap

import numpy as np

__all__ = ["font_path", "font", "stroke_width", "text_size", "text_mask", "draw_text", "wrap_text"]

_FONT_DIR = ("mpl-data", "fonts", "ttf")
_FONT_FILES = {False: "DejaVuSans.ttf", True: "DejaVuSans-Bold.ttf"}


@functools.lru_cache(maxsize=2)
def font_path(bold: bool = False) -> str:
    """Path of the workbench's one typeface, DejaVu Sans (TrueType files matplotlib installs).

    Parameters
    ----------
    bold : bool, default: False
        The bold weight of the same face (VTK draws a font file's weight as it is).

    Returns
    -------
    str
        An existing ``.ttf`` file.

    Raises
    ------
    FileNotFoundError
        If matplotlib (a dependency) is not installed or lacks the file.
    """
    name = _FONT_FILES[bool(bold)]
    spec = importlib.util.find_spec("matplotlib")  # locates the package without importing it
    for root in (spec.submodule_search_locations or []) if spec is not None else []:
        path = os.path.join(root, *_FONT_DIR, name)
        if os.path.isfile(path):
            return path
    raise FileNotFoundError(f"{name} not found: matplotlib (a dependency of the workbench) is missing")


@functools.lru_cache(maxsize=64)
def font(size: int):
    """The typeface at ``size`` pixels (em height) as a Pillow ``FreeTypeFont`` (cached)."""
    from PIL import ImageFont

    size = int(size)
    if size < 1:
        raise ValueError(f"font size must be a positive number of pixels, got {size}")
    return ImageFont.truetype(font_path(), size)


def stroke_width(size: int) -> int:
    """Width in pixels of the dark outline drawn around text of ``size`` pixels."""
    return max(1, int(size) // 10)


def _draw(image):
    from PIL import ImageDraw

    draw = ImageDraw.Draw(image)
    # Monochrome glyphs: every pixel is exactly the ink or the outline colour, so labels stay
    # crisp on small tiles and read the same on every FreeType build's anti-aliasing.
    draw.fontmode = "1"
    return draw


@functools.lru_cache(maxsize=1)
def _measure():
    from PIL import Image

    return _draw(Image.new("L", (1, 1)))


def _box(text: str, size: int, stroke: int) -> tuple[int, int, int, int]:
    # Pillow's box of the text drawn at (0, 0), stroke included: (left, top, right, bottom);
    # ImageDraw's measure, not the font's, so that several lines are measured as drawn.
    return tuple(int(v) for v in _measure().textbbox((0, 0), text, font=font(size), stroke_width=stroke))


def text_size(text: str, size: int, *, outline: bool = True) -> tuple[int, int]:
    """``(height, width)`` in pixels of the box :func:`draw_text` fills, outline included.

    Parameters
    ----------
    text : str
    size : int
        Font size (em height), pixels.
    outline : bool, default: True
        Count the outline ring (``stroke_width(size)`` pixels).
    """
    if not text:
        return (0, 0)
    left, top, right, bottom = _box(text, size, stroke_width(size) if outline else 0)
    return (bottom - top, right - left)


def text_mask(text: str, size: int) -> tuple[np.ndarray, np.ndarray]:
    """Where :func:`draw_text` puts fully covered ink and fully covered outline pixels.

    Both masks have the shape :func:`text_size` and line up with the ``position`` given to
    :func:`draw_text`.

    Returns
    -------
    ink : ndarray of bool
        Pixels the glyphs cover entirely (drawn in the ink colour exactly).
    outline : ndarray of bool
        Pixels the outline covers entirely and the glyphs not at all (the outline colour).
    """
    from PIL import Image

    h, w = text_size(text, size)
    if h == 0:
        empty = np.zeros((0, 0), bool)
        return empty, empty
    stroke = stroke_width(size)
    left, top, _, _ = _box(text, size, stroke)
    fill, ring = Image.new("L", (w, h)), Image.new("L", (w, h))
    _draw(fill).text((-left, -top), text, font=font(size), fill=255)
    _draw(ring).text((-left, -top), text, font=font(size), fill=255, stroke_width=stroke)
    fill_a, ring_a = np.asarray(fill), np.asarray(ring)
    return fill_a == 255, (ring_a == 255) & (fill_a == 0)


def draw_text(image, text: str, position: tuple[int, int] = (0, 0), *, size: int = 12,
              color=(255, 255, 255), outline=(0, 0, 0)) -> None:
    """Draw ``text`` into an image in place, clipped at its edges.

    Parameters
    ----------
    image : ndarray (H, W, 3|4) uint8, or PIL.Image.Image
        Target (an array is modified in place).
    text : str
        Any characters of the typeface; ``\\n`` starts a new line.
    position : (row, col), default: (0, 0)
        Top-left corner of the text box (outline included), pixels; may be negative.
    size : int, default: 12
        Font size (em height), pixels.
    color, outline : RGB(A) ints, or None
        Ink and outline colours; ``outline=None`` draws no outline (and ``color=None`` only the
        outline).
    """
    from PIL import Image

    if not text:
        return
    array = None
    if not isinstance(image, Image.Image):
        array = image
        if array.ndim != 3 or array.dtype != np.uint8 or array.shape[2] not in (3, 4):
            raise ValueError(f"image must be (H, W, 3|4) uint8, got {array.shape} {array.dtype}")
        image = Image.fromarray(np.ascontiguousarray(array))
    stroke = stroke_width(size) if outline is not None else 0
    left, top, _, _ = _box(text, size, stroke)
    xy = (int(position[1]) - left, int(position[0]) - top)
    draw = _draw(image)
    nc = len(image.getbands())
    if color is None:  # the outline alone: the glyphs drawn in the outline's colour
        draw.text(xy, text, font=font(size), fill=_colour(outline, nc), stroke_width=stroke)
    elif outline is None:
        draw.text(xy, text, font=font(size), fill=_colour(color, nc))
    else:  # Pillow draws the stroke first, then the glyphs over it in the ink colour
        draw.text(xy, text, font=font(size), fill=_colour(color, nc), stroke_width=stroke,
                  stroke_fill=_colour(outline, nc))
    if array is not None:
        array[...] = np.asarray(image)


def _colour(value, channels: int) -> tuple[int, ...]:
    c = tuple(int(v) for v in np.asarray(value).reshape(-1))
    if len(c) == 3 and channels == 4:
        c = c + (255,)
    if len(c) != channels:
        raise ValueError(f"colour {list(c)} does not have {channels} channels")
    return c


def wrap_text(text: str, width: int, size: int) -> str:
    """``text`` broken into lines (at spaces, by :func:`textwrap.wrap`) that fit ``width`` pixels.

    A single word wider than ``width`` stays on its line (the caller shrinks the font or lets
    the image clip it).

    Returns
    -------
    str
        The lines joined by ``\\n``.
    """
    if text_size(text, size)[1] <= width:
        return text
    words = text.split()
    # The most characters any line may hold, from the widest character's advance, then fewer
    # until every line fits: textwrap breaks at spaces, the font measures.
    for columns in range(len(text), 0, -1):
        lines = textwrap.wrap(text, columns) or [text]
        if all(text_size(line, size)[1] <= width for line in lines) or columns <= max(map(len, words)):
            return "\n".join(lines)
    return text
