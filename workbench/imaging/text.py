"""A tiny 5×7 bitmap font for labelling image tiles without matplotlib, VTK or a font file.

Digits, the upper-case alphabet (lower case is drawn as upper case) and a little punctuation:
enough for tile numbers, rank badges, notes such as "no surface" and sheet titles.

Contact sheets number their tiles; drawing those numbers must not pull in matplotlib or VTK
(``workbench render`` of an equation file stays NumPy + numba only, and starts fast).  The glyphs
are the classic 5×7 dot-matrix shapes, scaled by an integer factor, drawn with a one-pixel-per-
scale dark outline so that they read on any background.

Examples
--------
>>> import numpy as np
>>> from workbench.imaging.text import draw_text, text_size
>>> image = np.zeros((20, 40, 4), np.uint8)
>>> text_size("42", scale=2)
(18, 26)
>>> draw_text(image, "42", (1, 1), scale=2)
>>> bool(image[..., 0].any())
True
"""

from __future__ import annotations

import numpy as np

__all__ = ["GLYPHS", "glyph", "text_mask", "text_size", "draw_text"]

GLYPH_WIDTH = 5
GLYPH_HEIGHT = 7

# Each glyph: seven rows of five columns, "#" = ink.
_SOURCE = {
    "0": (" ### ", "#   #", "#  ##", "# # #", "##  #", "#   #", " ### "),
    "1": ("  #  ", " ##  ", "  #  ", "  #  ", "  #  ", "  #  ", " ### "),
    "2": (" ### ", "#   #", "    #", "   # ", "  #  ", " #   ", "#####"),
    "3": ("#####", "   # ", "  #  ", "   # ", "    #", "#   #", " ### "),
    "4": ("   # ", "  ## ", " # # ", "#  # ", "#####", "   # ", "   # "),
    "5": ("#####", "#    ", "#### ", "    #", "    #", "#   #", " ### "),
    "6": ("  ## ", " #   ", "#    ", "#### ", "#   #", "#   #", " ### "),
    "7": ("#####", "    #", "   # ", "  #  ", " #   ", " #   ", " #   "),
    "8": (" ### ", "#   #", "#   #", " ### ", "#   #", "#   #", " ### "),
    "9": (" ### ", "#   #", "#   #", " ####", "    #", "   # ", " ##  "),
    " ": ("     ",) * 7,
    "-": ("     ", "     ", "     ", "#####", "     ", "     ", "     "),
    ".": ("     ", "     ", "     ", "     ", "     ", " ##  ", " ##  "),
    ":": ("     ", " ##  ", " ##  ", "     ", " ##  ", " ##  ", "     "),
    "/": ("     ", "    #", "   # ", "  #  ", " #   ", "#    ", "     "),
    "x": ("     ", "     ", "#   #", " # # ", "  #  ", " # # ", "#   #"),
    "!": ("  #  ", "  #  ", "  #  ", "  #  ", "  #  ", "     ", "  #  "),
    "?": (" ### ", "#   #", "    #", "   # ", "  #  ", "     ", "  #  "),
    "E": ("#####", "#    ", "#    ", "#### ", "#    ", "#    ", "#####"),
    "R": ("#### ", "#   #", "#   #", "#### ", "# #  ", "#  # ", "#   #"),
    "O": (" ### ", "#   #", "#   #", "#   #", "#   #", "#   #", " ### "),
    "N": ("#   #", "##  #", "# # #", "#  ##", "#   #", "#   #", "#   #"),
    "A": (" ### ", "#   #", "#   #", "#####", "#   #", "#   #", "#   #"),
    "I": (" ### ", "  #  ", "  #  ", "  #  ", "  #  ", "  #  ", " ### "),
    "S": (" ####", "#    ", "#    ", " ### ", "    #", "    #", "#### "),
    "U": ("#   #", "#   #", "#   #", "#   #", "#   #", "#   #", " ### "),
    "F": ("#####", "#    ", "#    ", "#### ", "#    ", "#    ", "#    "),
    "T": ("#####", "  #  ", "  #  ", "  #  ", "  #  ", "  #  ", "  #  "),
    "H": ("#   #", "#   #", "#   #", "#####", "#   #", "#   #", "#   #"),
    "C": (" ### ", "#   #", "#    ", "#    ", "#    ", "#   #", " ### "),
    "B": ("#### ", "#   #", "#   #", "#### ", "#   #", "#   #", "#### "),
    "D": ("###  ", "#  # ", "#   #", "#   #", "#   #", "#  # ", "###  "),
    "G": (" ### ", "#   #", "#    ", "# ###", "#   #", "#   #", " ####"),
    "J": ("  ###", "   # ", "   # ", "   # ", "   # ", "#  # ", " ##  "),
    "K": ("#   #", "#  # ", "# #  ", "##   ", "# #  ", "#  # ", "#   #"),
    "L": ("#    ", "#    ", "#    ", "#    ", "#    ", "#    ", "#####"),
    "M": ("#   #", "## ##", "# # #", "# # #", "#   #", "#   #", "#   #"),
    "P": ("#### ", "#   #", "#   #", "#### ", "#    ", "#    ", "#    "),
    "Q": (" ### ", "#   #", "#   #", "#   #", "# # #", "#  # ", " ## #"),
    "V": ("#   #", "#   #", "#   #", "#   #", "#   #", " # # ", "  #  "),
    "W": ("#   #", "#   #", "#   #", "# # #", "# # #", "# # #", " # # "),
    "X": ("#   #", "#   #", " # # ", "  #  ", " # # ", "#   #", "#   #"),
    "Y": ("#   #", "#   #", " # # ", "  #  ", "  #  ", "  #  ", "  #  "),
    "Z": ("#####", "    #", "   # ", "  #  ", " #   ", "#    ", "#####"),
    "(": ("   # ", "  #  ", " #   ", " #   ", " #   ", "  #  ", "   # "),
    ")": (" #   ", "  #  ", "   # ", "   # ", "   # ", "  #  ", " #   "),
    ",": ("     ", "     ", "     ", "     ", " ##  ", "  #  ", " #   "),
    "+": ("     ", "  #  ", "  #  ", "#####", "  #  ", "  #  ", "     "),
    "*": ("     ", "# # #", " ### ", "#####", " ### ", "# # #", "     "),
    "=": ("     ", "     ", "#####", "     ", "#####", "     ", "     "),
    "#": (" # # ", " # # ", "#####", " # # ", "#####", " # # ", " # # "),
    "_": ("     ", "     ", "     ", "     ", "     ", "     ", "#####"),
}

#: Glyph bitmaps, character → bool array of shape (7, 5).
GLYPHS: dict[str, np.ndarray] = {
    ch: np.array([[c == "#" for c in row] for row in rows], dtype=bool)
    for ch, rows in _SOURCE.items()
}


def glyph(char: str) -> np.ndarray:
    """The (7, 5) bool bitmap of one character (lower-case letters map to upper case).

    Raises
    ------
    ValueError
        For a character the font does not have.
    """
    if char in GLYPHS:
        return GLYPHS[char]
    if char.upper() in GLYPHS:
        return GLYPHS[char.upper()]
    raise ValueError(f"the bitmap font has no glyph for {char!r}; it has {''.join(sorted(GLYPHS))!r}")


def text_size(text: str, scale: int = 1) -> tuple[int, int]:
    """``(height, width)`` in pixels of ``text`` drawn by :func:`draw_text`, outline included."""
    scale = _check_scale(scale)
    n = len(text)
    if n == 0:
        return (0, 0)
    # One blank column between glyphs, one outline pixel (×scale) around everything.
    width = (n * GLYPH_WIDTH + (n - 1)) * scale + 2 * scale
    height = GLYPH_HEIGHT * scale + 2 * scale
    return (height, width)


def _check_scale(scale) -> int:
    s = int(scale)
    if s != scale or s < 1:
        raise ValueError(f"scale must be a positive integer, got {scale!r}")
    return s


def text_mask(text: str, scale: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """Ink and outline masks of ``text``, each bool of shape :func:`text_size`.

    Returns
    -------
    ink : ndarray of bool
        The glyph pixels.
    outline : ndarray of bool
        Pixels next to ink (8-neighbourhood, ``scale`` wide) that are not ink themselves.
    """
    scale = _check_scale(scale)
    h, w = text_size(text, scale)
    if h == 0:
        empty = np.zeros((0, 0), bool)
        return empty, empty
    small = np.zeros((GLYPH_HEIGHT + 2, len(text) * (GLYPH_WIDTH + 1) + 1), bool)
    for i, ch in enumerate(text):
        c0 = 1 + i * (GLYPH_WIDTH + 1)
        small[1 : 1 + GLYPH_HEIGHT, c0 : c0 + GLYPH_WIDTH] = glyph(ch)
    ink = np.repeat(np.repeat(small, scale, axis=0), scale, axis=1)
    assert ink.shape == (h, w)
    grown = ink.copy()
    padded = np.pad(ink, scale)
    for dy in range(-scale, scale + 1):
        for dx in range(-scale, scale + 1):
            grown |= padded[scale + dy : scale + dy + h, scale + dx : scale + dx + w]
    return ink, grown & ~ink


def draw_text(
    image: np.ndarray,
    text: str,
    position: tuple[int, int] = (0, 0),
    *,
    scale: int = 1,
    color=(255, 255, 255, 255),
    outline=(0, 0, 0, 255),
) -> None:
    """Draw ``text`` into ``image`` in place, clipped at the image's edges.

    Parameters
    ----------
    image : ndarray, shape (H, W, C), uint8
        Target; C is 1, 3 or 4.
    text : str
        Characters of :data:`GLYPHS` (digits, a few letters and punctuation).
    position : (row, col), default: (0, 0)
        Top-left corner of the text box (outline included), pixels; may be negative.
    scale : int, default: 1
        Integer magnification; each font dot becomes ``scale × scale`` pixels.
    color, outline : sequence of C ints, or None
        Ink and outline colours; ``None`` skips that layer.
    """
    if image.ndim != 3 or image.dtype != np.uint8:
        raise ValueError(f"image must be (H, W, C) uint8, got {image.shape} {image.dtype}")
    ink, ring = text_mask(text, scale)
    if ink.size == 0:
        return
    r0, c0 = int(position[0]), int(position[1])
    H, W = image.shape[:2]
    # Clip the text box to the image.
    rs, cs = max(r0, 0), max(c0, 0)
    re, ce = min(r0 + ink.shape[0], H), min(c0 + ink.shape[1], W)
    if rs >= re or cs >= ce:
        return
    sub = image[rs:re, cs:ce]
    crop = (slice(rs - r0, re - r0), slice(cs - c0, ce - c0))
    nc = image.shape[2]
    for mask, col in ((ring, outline), (ink, color)):
        if col is None:
            continue
        col = np.asarray(col, dtype=np.uint8).reshape(-1)[:nc]
        if col.size != nc:
            raise ValueError(f"colour {col.tolist()} does not have {nc} channels")
        sub[mask[crop]] = col
