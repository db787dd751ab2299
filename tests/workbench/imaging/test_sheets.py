"""workbench.imaging.sheets: layout, numbers, failures, transparency of contact sheets."""

from __future__ import annotations

import numpy as np
import pytest

from workbench.imaging.sheets import ERROR_FILL, SHEET_BACKGROUND, composite, contact_sheet, grid_shape, label_size
from workbench.imaging.text import text_mask


def _tile(value, h=40, w=50):
    t = np.zeros((h, w, 4), np.uint8)
    t[..., :3] = value
    t[..., 3] = 255
    return t


def _find_label(cell, ink, ring, reach=6):
    """The offset in ``cell``'s top-left corner where ``ink`` is white and ``ring`` black, or None."""
    for dy in range(reach):
        for dx in range(reach):
            label = cell[dy:dy + ink.shape[0], dx:dx + ink.shape[1]]
            if label.shape[:2] == ink.shape and (label[ink] == 255).all() and (label[ring] == 0).all():
                return dy, dx
    return None


def test_contact_sheet_places_tiles_row_by_row_and_numbers_them():
    tiles = [_tile(30 * (i + 1)) for i in range(5)]
    sheet = contact_sheet(tiles, (2, 3), gap=2)
    assert sheet.shape == (2 * 40 + 2, 3 * 50 + 4, 3)
    ink, ring = text_mask("5", label_size(40))
    cell5 = sheet[42:82, 52:102]  # tile 5: row 1, column 1
    assert _find_label(cell5, ink, ring) is not None
    # Away from the label, the tile's own pixels.
    assert (cell5[-10:, -10:] == 150).all()
    # The sixth cell is empty: background.
    assert (sheet[42:, 104:] == SHEET_BACKGROUND).all()
    # Numbers differ from tile to tile.
    corner = lambda r, c: sheet[r * 42 : r * 42 + 12, c * 52 : c * 52 + 12]  # noqa: E731
    assert not np.array_equal(corner(0, 0) == 255, corner(0, 1) == 255)


def test_contact_sheet_marks_failures_grows_rows_and_composites_alpha():
    half = _tile(200)
    half[..., 3] = 0  # fully transparent: shows the sheet background
    sheet = contact_sheet([_tile(100), None, half], (1, 2), gap=0, numbers=False)
    assert sheet.shape == (80, 100, 3)  # a second row was added for the third tile
    assert (sheet[20, 60] == ERROR_FILL).all()
    assert (sheet[60, 10] == SHEET_BACKGROUND).all()
    with pytest.raises(ValueError, match="expected 50x40"):
        contact_sheet([_tile(1), _tile(1, h=41)])
    assert contact_sheet([None, None], tile_size=(8, 6)).shape == (6, 18, 3)


def test_a_note_stays_inside_its_tile_and_wraps():
    tiles = [_tile(60, 40, 40) for _ in range(3)]
    plain = contact_sheet(tiles, (1, 3), numbers=False)
    noted = contact_sheet(tiles, (1, 3), numbers=False, notes={1: "no surface"})
    changed = np.any(noted != plain, axis=-1)
    assert changed[:, 42:82].any()
    assert not changed[:, :42].any() and not changed[:, 82:].any()
    # Two lines on a small tile: ink in rows above and below the middle.
    rows = np.flatnonzero(changed[:, 42:82].any(axis=1))
    assert rows.min() < 18 and rows.max() > 22


def test_the_same_tiles_give_the_same_sheet():
    tiles = [_tile(30 * (i + 1)) for i in range(4)]
    kwargs = dict(badges={0: 1, 3: 2}, favourites=[1], notes={2: "no surface"}, title="generation 2")
    assert np.array_equal(contact_sheet(tiles, **kwargs), contact_sheet([t.copy() for t in tiles], **kwargs))


def test_composite_is_exact_integer_alpha_blending():
    tile = np.zeros((1, 3, 4), np.uint8)
    tile[0, :, :3] = 255
    tile[0, :, 3] = (0, 128, 255)
    out = composite(tile, (0, 0, 0))
    assert out[0, :, 0].tolist() == [0, 128, 255]
    assert composite(tile[..., :3]) is not None and composite(tile[..., :3]).shape == (1, 3, 3)
    with pytest.raises(ValueError):
        composite(np.zeros((2, 2), np.uint8))


@pytest.mark.parametrize("n, shape", [(1, (1, 1)), (5, (2, 3)), (20, (4, 5)), (100, (10, 10))])
def test_grid_shape(n, shape):
    assert grid_shape(n) == shape
