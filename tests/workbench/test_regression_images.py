"""Off-screen regression images of the paper's figures.

DSR images are NumPy output and deterministic: they are compared with the committed PNGs in
``dsr_cache/`` at a tight tolerance (at most 1 grey level on at most 0.1 % of the channels – room
for a last-bit difference of a transcendental function on another CPU, nothing more).  VTK
images go through pytest-pyvista's ``verify_image_cache`` against ``image_cache/``.

A missing reference image fails its test.  To refresh both caches on purpose::

    make refresh-images
    # = pytest tests/workbench/test_regression_images.py --reset_image_cache --update-dsr-cache

then look at every changed PNG before committing it.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

import dsr
from ga import compile_expr

CACHE = Path(__file__).parent / "dsr_cache"
TILE = 128


def _read_png(path: Path) -> np.ndarray:
    from PIL import Image

    with Image.open(path) as im:
        return np.asarray(im.convert("RGBA"))


def _write_png(path: Path, rgba: np.ndarray) -> None:
    import io

    from PIL import Image

    from ga.atomic import atomic_write_bytes

    buf = io.BytesIO()
    Image.fromarray(rgba).save(buf, format="PNG")
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_bytes(path, buf.getvalue())


def check_dsr_image(name: str, rgba: np.ndarray, update: bool) -> None:
    """Compare ``rgba`` with ``dsr_cache/<name>.png`` (or rewrite it when ``update``)."""
    assert rgba.dtype == np.uint8 and rgba.ndim == 3 and rgba.shape[2] == 4
    path = CACHE / f"{name}.png"
    if update:
        _write_png(path, rgba)
        return
    if not path.is_file():
        pytest.fail(f"{path} is missing from the DSR image cache; run `make refresh-images` "
                    "on purpose and look at the image before committing it")
    ref = _read_png(path)
    assert ref.shape == rgba.shape, f"{name}: shape {rgba.shape} != cached {ref.shape}"
    diff = np.abs(ref.astype(np.int16) - rgba.astype(np.int16))
    changed = np.count_nonzero(diff)
    assert diff.max() <= 1 and changed <= 0.001 * diff.size, (
        f"{name}: {changed} channels differ from the cache, by up to {diff.max()} grey levels"
    )


def _sheet(tiles: list[np.ndarray], columns: int) -> np.ndarray:
    rows = -(-len(tiles) // columns)
    h, w = tiles[0].shape[:2]
    out = np.zeros((rows * h, columns * w, 4), np.uint8)
    out[..., 3] = 255
    for i, tile in enumerate(tiles):
        r, c = divmod(i, columns)
        out[r * h:(r + 1) * h, c * w:(c + 1) * w] = tile
    return out


def _render(expr, domain, grid, size=TILE, scene=None, iso=0.0):
    vol = dsr.voxelise(compile_expr(expr), grid, domain)
    cam = dsr.auto_camera(vol, iso, size, size)
    res = dsr.render(vol, cam, scene, iso=iso)
    assert res.hit_mask.sum() > 0.02 * size * size, "the surface must be in the picture"
    return res.rgba


@pytest.fixture(scope="module")
def paper(validation_surfaces):
    return validation_surfaces


# -- DSR: the paper's figures --------------------------------------------------------------------
def test_dsr_figure1_torus_40(paper, update_dsr_cache):
    """Figure 1: the torus voxelised on 40³, rendered by DSR."""
    rgba = _render(*paper["torus"], 40, size=200)
    check_dsr_image("figure1_torus_40", rgba, update_dsr_cache)


def test_dsr_figure6_mutations_of_the_torus(paper, update_dsr_cache):
    """Figure 6: first-generation mutations of the torus (seeds 0–5), 40³."""
    from ga.breed import mutate

    expr, domain = paper["torus"]
    tiles = [_render(mutate(expr, np.random.default_rng(seed)), domain, 40) for seed in range(6)]
    check_dsr_image("figure6_torus_mutations", _sheet(tiles, 3), update_dsr_cache)


def test_dsr_figure7_crossovers_of_torus_and_heart(paper, update_dsr_cache):
    """Figure 7: parents (torus, heart) and four crossover offspring, 40³."""
    from ga.breed import crossover

    torus, heart = paper["torus"], paper["heart"]
    tiles = [_render(*torus, 40), _render(*heart, 40)]
    for seed in (1, 3, 6, 8):
        child = crossover(torus[0], heart[0], np.random.default_rng(seed))[0]
        tiles.append(_render(child, torus[1], 40))
    check_dsr_image("figure7_torus_heart_crossovers", _sheet(tiles, 3), update_dsr_cache)


def test_dsr_figure8_generation_grid(paper, update_dsr_cache):
    """Figure 8 style: a 3×3 generation bred from the torus and heart by ``ga.breed.breed``."""
    from ga.breed import breed
    from ga.description import parse_breed_op

    torus, heart = paper["torus"], paper["heart"]
    lines = ["k1", "m1", "c1,2", "c2,1", "m2", "c1,2", "m1", "c1,2", "k2"]
    ops = [parse_breed_op(line) for line in lines]
    children = breed([torus[0], heart[0]], ops, np.random.default_rng(2024))
    assert len(children) == 9
    tiles = []
    for op, child in zip(lines, children):
        domain = heart[1] if op in ("k2", "m2", "c2,1") else torus[1]
        vol = dsr.voxelise(compile_expr(child.expr), 32, domain)
        cam = dsr.auto_camera(vol, 0.0, 96, 96)
        tiles.append(dsr.render(vol, cam).rgba)
    check_dsr_image("figure8_generation", _sheet(tiles, 3), update_dsr_cache)


def test_dsr_figure2_scanned_mri(update_dsr_cache):
    """Figure 2 style: a scanned volume (nibabel's anatomical MRI) at τ = 8000."""
    from nibabel.testing import data_path

    from workbench.vtk.volume_io import load_volume

    vol = load_volume(os.path.join(data_path, "anatomical.nii"), orientation="voxel").astype(np.float32)
    cam = dsr.auto_camera(vol, 8000.0, 200, 200)
    res = dsr.render(vol, cam, iso=8000.0, method="exact")
    check_dsr_image("figure2_mri", res.rgba, update_dsr_cache)


def test_dsr_scene_with_shadows(paper, update_dsr_cache):
    """Shadows: the twisted torus (mutation seed 6) shadowing itself under a directional light."""
    scene = dsr.Scene(
        lights=(dsr.Light.directional((0.3, 0.5, -1.0), casts_shadows=True, intensity=0.9),
                dsr.Light.headlight(intensity=0.2)),
    )
    plain = _render(*paper["mut6"], 60, size=200)
    shadowed = _render(*paper["mut6"], 60, size=200, scene=scene)
    assert np.count_nonzero(np.any(plain != shadowed, axis=-1)) > 500  # the light does something
    check_dsr_image("scene_shadows", shadowed, update_dsr_cache)


# -- VTK: pytest-pyvista's image cache -----------------------------------------------------------
@pytest.fixture
def vtk_cache(verify_image_cache):
    verify_image_cache.error_value = 50.0  # default 500 is for cross-platform docs; ours is one renderer
    verify_image_cache.warning_value = 10.0
    return verify_image_cache


def test_vtk_contour_torus_40(paper, vtk_cache):
    from workbench.vtk.renderers import contour_plotter

    vol = dsr.voxelise(compile_expr(paper["torus"][0]), 40, paper["torus"][1])
    plotter, mesh = contour_plotter(vol, dsr.auto_camera(vol, 0.0, 200, 200), 0.0)
    assert mesh.n_cells > 1000
    plotter.show()


def test_vtk_volume_mapper_heart_40(paper, vtk_cache):
    from workbench.vtk.renderers import volume_mapper_plotter

    vol = dsr.voxelise(compile_expr(paper["heart"][0]), 40, paper["heart"][1])
    plotter, mapper = volume_mapper_plotter(vol, dsr.auto_camera(vol, 0.0, 200, 200), 0.0)
    assert mapper.GetBlendMode() == mapper.ISOSURFACE_BLEND
    plotter.show()


def test_vtk_contour_mri(vtk_cache):
    from nibabel.testing import data_path

    from workbench.vtk.volume_io import load_volume
    from workbench.vtk.renderers import contour_plotter

    vol = load_volume(os.path.join(data_path, "anatomical.nii"), orientation="voxel").astype(np.float32)
    plotter, _ = contour_plotter(vol, dsr.auto_camera(vol, 8000.0, 200, 200), 8000.0)
    plotter.show()
