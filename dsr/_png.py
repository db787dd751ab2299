"""A minimal PNG encoder (zlib + struct), so that ``dsr`` shows images without Pillow.

``dsr`` depends on NumPy and numba only; a notebook's display protocol (``_repr_png_``) needs
PNG bytes, and an 8-bit RGBA or RGB PNG is a few chunks of zlib-compressed rows.
"""

from __future__ import annotations

import struct
import zlib

import numpy as np

__all__ = ["encode_png"]


def _chunk(kind: bytes, data: bytes) -> bytes:
    return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))


def encode_png(image: np.ndarray, *, level: int = 6) -> bytes:
    """PNG bytes of an 8-bit image.

    Parameters
    ----------
    image : ndarray of uint8, shape (H, W, 4), (H, W, 3) or (H, W)
        RGBA, RGB or grey; row 0 at the top.
    level : int, default: 6
        zlib compression level, 0–9.

    Returns
    -------
    bytes
        A complete PNG file (filter type 0 on every row: the image is small and this is for
        display, not archiving).
    """
    img = np.asarray(image)
    if img.dtype != np.uint8:
        raise TypeError(f"PNG needs uint8 samples, got {img.dtype}")
    if img.ndim == 2:
        img = img[:, :, None]
    if img.ndim != 3 or img.shape[2] not in (1, 3, 4) or 0 in img.shape[:2]:
        raise ValueError(f"expected an (H, W), (H, W, 3) or (H, W, 4) image, got shape {img.shape}")
    h, w, channels = img.shape
    colour_type = {1: 0, 3: 2, 4: 6}[channels]
    rows = np.empty((h, 1 + w * channels), dtype=np.uint8)
    rows[:, 0] = 0  # filter "None"
    rows[:, 1:] = np.ascontiguousarray(img).reshape(h, w * channels)
    header = struct.pack(">IIBBBBB", w, h, 8, colour_type, 0, 0, 0)
    return (b"\x89PNG\r\n\x1a\n" + _chunk(b"IHDR", header)
            + _chunk(b"IDAT", zlib.compress(rows.tobytes(), level)) + _chunk(b"IEND", b""))
