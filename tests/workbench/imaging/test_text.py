"""workbench.imaging.text: one TrueType face by Pillow, for sheets and windows alike."""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest

from workbench.imaging.text import draw_text, font_path, text_mask, text_size, wrap_text


def test_the_font_is_a_truetype_file_found_without_importing_matplotlib():
    path = font_path()
    assert os.path.basename(path) == "DejaVuSans.ttf"
    assert os.path.basename(font_path(bold=True)) == "DejaVuSans-Bold.ttf"  # the same face, bold
    with open(path, "rb") as fh:
        assert fh.read(4) == b"\x00\x01\x00\x00"  # the TrueType signature
    code = ("import sys; from workbench.imaging.text import font_path; font_path(); "
            "print('matplotlib' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def test_every_digit_has_a_distinct_glyph():
    masks = [text_mask(str(d), 14)[0] for d in range(10)]
    assert all(m.any() for m in masks)
    assert len({(m.shape, m.tobytes()) for m in masks}) == 10


def test_lower_case_is_its_own_glyph():
    lower, upper = text_mask("no surface", 14)[0], text_mask("NO SURFACE", 14)[0]
    assert lower.any() and (lower.shape != upper.shape or not np.array_equal(lower, upper))


def test_text_mask_scales_and_outlines():
    ink1, ring1 = text_mask("10", 10)
    ink3, ring3 = text_mask("10", 30)
    assert ink1.shape == text_size("10", 10)
    assert ink3.shape == text_size("10", 30)
    # Three times the size: about nine times the ink.
    assert 6 < ink3.sum() / ink1.sum() < 12
    assert not (ink1 & ring1).any() and ring1.any()
    assert not (ink3 & ring3).any() and ring3.any()
    assert text_size("10", 10, outline=False)[1] < text_size("10", 10)[1]


def test_draw_text_puts_ink_and_outline_where_text_mask_says():
    img = np.full((30, 40, 3), 90, np.uint8)
    draw_text(img, "42", (3, 5), size=14, color=(255, 255, 255), outline=(0, 0, 0))
    ink, ring = text_mask("42", 14)
    box = img[3:3 + ink.shape[0], 5:5 + ink.shape[1]]
    assert (box[ink] == 255).all() and (box[ring] == 0).all()
    outside = np.ones(img.shape[:2], bool)
    outside[3:3 + ink.shape[0], 5:5 + ink.shape[1]] = False
    assert (img[outside] == 90).all()


def test_draw_text_clips_at_the_edges_and_keeps_other_pixels():
    img = np.full((10, 10, 3), 7, np.uint8)
    draw_text(img, "88", (-3, 6), size=10, color=(255, 0, 0), outline=None)
    assert (img[..., 0] == 255).any()
    assert (img[:, :6] == 7).all()  # left of the text: untouched
    draw_text(img, "1", (100, 100))  # entirely outside: a no-op, not an error
    rgba = np.zeros((12, 30, 4), np.uint8)
    draw_text(rgba, "ok", (0, 0), size=10)
    assert (rgba[..., 3] == 255).any()
    with pytest.raises(ValueError):
        draw_text(np.zeros((4, 4), np.uint8), "1")


def test_the_same_text_gives_the_same_pixels():
    a, b = (np.zeros((20, 60, 3), np.uint8) for _ in range(2))
    draw_text(a, "gen 7", (1, 1), size=12)
    draw_text(b, "gen 7", (1, 1), size=12)
    assert np.array_equal(a, b) and a.any()


def test_wrap_text_breaks_at_spaces_to_fit():
    assert wrap_text("no surface", 1000, 12) == "no surface"
    wrapped = wrap_text("no surface", text_size("surface", 12)[1] + 2, 12)
    assert wrapped.split("\n") == ["no", "surface"]
    assert text_size(wrapped, 12)[1] <= text_size("surface", 12)[1] + 2
    assert text_size(wrapped, 12)[0] > text_size("surface", 12)[0]  # two lines are taller
