"""`workbench render` fits the sheet to the equations, labels tiles without a surface, and
refuses work too large for memory before rendering anything."""

from __future__ import annotations

import pytest

import dsr
from workbench.cli import main
from workbench.imaging import decode_png
from workbench.render import fitted_layout

PAPER = "examples/data/paper_renderer.txt"


@pytest.mark.parametrize(
    "layout, count, fitted",
    [((10, 10), 1, (1, 1)), ((10, 10), 23, (3, 10)), ((4, 5), 20, (4, 5)), ((2, 2), 9, (2, 2))],
)
def test_layout_is_shrunk_to_the_tiles_used(layout, count, fitted):
    assert fitted_layout(layout, count) == fitted


def test_the_papers_one_equation_file_gives_one_tile(tmp_path):
    out = tmp_path / "sheet.png"
    assert main(["render", PAPER, "-o", str(out), "--size", "64", "--grid", "20", "-q"]) == 0
    assert decode_png(out.read_bytes()).shape[:2] == (64, 64)


def test_a_tile_without_surface_is_labelled(tmp_path):
    # a sphere of radius 5 and one that never reaches zero in the box
    src = tmp_path / "two.txt"
    src.write_text("20 20 20\n1 2\n1\n25\nxx*yy*+zz*+a1-\n1\n25\nxx*yy*+zz*+a2+\n")
    out = tmp_path / "two.png"
    assert main(["render", str(src), "-o", str(out), "--size", "64", "-q", "--no-numbers"]) == 0
    sheet = decode_png(out.read_bytes())
    left, right = sheet[:, :64], sheet[:, -64:]
    background = right[0, 0]
    assert (left != background).any(axis=-1).sum() > 200  # the sphere
    labelled = (right != background).any(axis=-1)
    assert 0 < labelled.sum() < 600  # only the note's glyphs, no surface


def test_samples_are_capped_like_the_scene(capsys):
    with pytest.raises(SystemExit) as exit_:
        main(["render", PAPER, "-o", "unused.png", "--samples", str(dsr.MAX_SAMPLES + 1)])
    assert exit_.value.code == 2
    assert "at most 256" in capsys.readouterr().err
    with pytest.raises(ValueError, match="samples"):
        dsr.Scene(samples=dsr.MAX_SAMPLES + 1)
    dsr.Scene(samples=dsr.MAX_SAMPLES)


def test_a_volume_image_too_large_for_memory_is_refused_before_rendering(tmp_path, capsys):
    import numpy as np

    vol = tmp_path / "v.npy"
    np.save(vol, np.linspace(-1, 1, 8**3).reshape(8, 8, 8))
    out = tmp_path / "v.png"
    code = main(["render", str(vol), "-o", str(out), "--size", "16384", "--samples", "256", "-q"])
    assert code == 2 and not out.exists()
    assert "GiB" in capsys.readouterr().err
    assert main(["render", str(vol), "-o", str(out), "--size", "64", "--samples", "4", "-q"]) == 0
    assert decode_png(out.read_bytes()).shape[:2] == (64, 64)
