"""Image making: PNG encoding, contact sheets, text and badges, image metrics (NumPy, Pillow).

Modules
-------
png
    :func:`encode_png`, :func:`decode_png`, :func:`write_png` – Pillow, fixed parameters.
text
    One TrueType typeface (:func:`font_path`) for sheets and windows; :func:`draw_text`.
sheets
    :func:`contact_sheet`, :func:`composite`, :func:`grid_shape`.
metrics
    :func:`compare`: agreement of two renderings (IoU, depth, normals, SSIM, PSNR).

The package imports Pillow only when an image is encoded or drawn, scikit-image only when SSIM
or PSNR is computed, and never VTK or matplotlib.

See Also
--------
workbench.render : the tiles these images are made of.
"""

from workbench.imaging.metrics import METRIC_KEYS, compare, difference_maps, shaded_rgb
from workbench.imaging.png import decode_png, encode_png, write_png
from workbench.imaging.sheets import (
    ERROR_FILL,
    SHEET_BACKGROUND,
    TILE_BACKGROUND,
    composite,
    contact_sheet,
    grid_shape,
    label_size,
)
from workbench.imaging.text import draw_text, font_path, text_mask, text_size, wrap_text

__all__ = [
    "encode_png",
    "decode_png",
    "write_png",
    "composite",
    "contact_sheet",
    "grid_shape",
    "label_size",
    "SHEET_BACKGROUND",
    "TILE_BACKGROUND",
    "ERROR_FILL",
    "draw_text",
    "font_path",
    "text_mask",
    "text_size",
    "wrap_text",
    "compare",
    "difference_maps",
    "shaded_rgb",
    "METRIC_KEYS",
]
