"""PNG encoding and decoding by Pillow, with fixed parameters so that the bytes are reproducible.

PNG is the wire format of rendered tiles (:class:`workbench.render.TileResult` travels as PNG
between processes) and the format of every sheet the workbench writes.  Pillow writes only the
chunks the image needs (IHDR, IDAT, IEND: no timestamp, no text), and with a fixed compression
level and filter strategy the same pixels give the same bytes on one installation (same Pillow,
same zlib).  Across machines compare pixels (:func:`decode_png`), not bytes.

References
----------
.. [1] W3C, *Portable Network Graphics (PNG) Specification*, 3rd ed., 2025.
   https://www.w3.org/TR/png-3/
.. [2] Pillow, *Image file formats: PNG*. https://pillow.readthedocs.io/en/stable/handbook/image-file-formats.html#png

Examples
--------
>>> import numpy as np
>>> from workbench.imaging.png import decode_png, encode_png
>>> image = np.arange(2 * 3 * 4, dtype=np.uint8).reshape(2, 3, 4)
>>> np.array_equal(decode_png(encode_png(image)), image)
True
>>> encode_png(image) == encode_png(image.copy())
True
"""

from __future__ import annotations

import io
import os

import numpy as np

__all__ = ["encode_png", "decode_png", "write_png", "PNG_COMPRESS_LEVEL"]

#: zlib level of every PNG written (0-9).  3 is within a few per cent of 9 in size on rendered
#: tiles at a fraction of the time; fixed, so that bytes are reproducible.
PNG_COMPRESS_LEVEL = 3

_MODES = {1: "L", 2: "LA", 3: "RGB", 4: "RGBA"}
_CHANNELS = {mode: c for c, mode in _MODES.items()}
_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def _as_image(image) -> np.ndarray:
    img = np.asarray(image)
    if img.ndim == 2:
        img = img[:, :, None]
    if img.ndim != 3 or img.shape[2] not in _MODES or img.dtype != np.uint8:
        raise ValueError(f"image must be (H, W[, 1|2|3|4]) uint8, got shape {img.shape} dtype {img.dtype}")
    if img.shape[0] < 1 or img.shape[1] < 1:
        raise ValueError(f"image must be at least 1x1, got {img.shape[1]}x{img.shape[0]}")
    return np.ascontiguousarray(img)


def encode_png(image) -> bytes:
    """Encode an 8-bit image as PNG bytes – the same bytes for the same pixels on one installation.

    Parameters
    ----------
    image : ndarray, shape (H, W) or (H, W, C), uint8
        C = 1 (gray), 2 (gray + alpha), 3 (RGB) or 4 (RGBA).  Row 0 is the top of the image.

    Returns
    -------
    bytes
        A PNG of IHDR, IDAT and IEND chunks only, zlib level :data:`PNG_COMPRESS_LEVEL`.

    Raises
    ------
    ValueError
        For an array that is not such an image.
    """
    from PIL import Image

    img = _as_image(image)
    c = img.shape[2]
    pil = Image.fromarray(img[:, :, 0] if c == 1 else img, _MODES[c])
    buf = io.BytesIO()
    # optimize=False: Pillow's optimiser tries levels and filters, slower and no more reproducible.
    pil.save(buf, format="PNG", compress_level=PNG_COMPRESS_LEVEL, optimize=False)
    return buf.getvalue()


def decode_png(data: bytes) -> np.ndarray:
    """Decode a PNG into an 8-bit array.

    Parameters
    ----------
    data : bytes
        The file's contents.

    Returns
    -------
    ndarray, shape (H, W, C), uint8
        C as stored: 1 (gray), 2 (gray + alpha), 3 (RGB) or 4 (RGBA).  Palette images are
        expanded to RGB(A); 16-bit and 1-bit images are converted to 8-bit RGBA.

    Raises
    ------
    ValueError
        For data that is not a readable PNG (bad signature, a chunk with a bad CRC, truncated).
    """
    from PIL import PngImagePlugin

    data = bytes(data)
    if not data.startswith(_SIGNATURE):
        raise ValueError("not a PNG (bad signature)")
    try:
        # The PNG reader itself rather than Image.open, which hides why a file was refused.
        with PngImagePlugin.PngImageFile(io.BytesIO(data)) as pil:
            pil.load()
            if pil.mode == "P":
                pil = pil.convert("RGBA" if "transparency" in pil.info else "RGB")
            elif pil.mode not in _CHANNELS:
                pil = pil.convert("RGBA")
            out = np.asarray(pil)
    except SyntaxError as exc:  # Pillow reports chunk checksum failures as SyntaxError
        text = str(exc)
        what = "has a bad CRC" if "checksum" in text else "is malformed"
        raise ValueError(f"PNG data {what}: {text}") from None
    except (OSError, EOFError) as exc:
        raise ValueError(f"unreadable PNG: {exc}") from None
    if out.ndim == 2:
        out = out[:, :, None]
    return np.ascontiguousarray(out, dtype=np.uint8)


def write_png(path, image) -> str:
    """Write an (H, W[, C]) uint8 image as a PNG (:func:`encode_png`), atomically.

    Parameters
    ----------
    path : str or path-like
    image : ndarray, shape (H, W) or (H, W, C), uint8

    Returns
    -------
    str
        The path.
    """
    from ga.atomic import atomic_write_bytes

    atomic_write_bytes(path, encode_png(image))
    return os.fspath(path)
