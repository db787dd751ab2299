"""Lineage pictures: the right thumbnails in the right places, and the `lineage` command."""

from __future__ import annotations

import numpy as np
import pytest

from ga import X, Y, Z, const
from workbench.cli import main
from workbench.render.generation import composite, render_individual
from workbench.evolve.lineage import describe_op, lineage_image, render_lineage
from workbench.evolve.session import Session, SessionParams, ancestry


@pytest.fixture(scope="module")
def bred():
    eqs = [X * X + Y * Y + Z * Z - const("a1", 300.0),
           X * X + const("a2", 3.0) * Y * Y + Z * Z - const("a1", 250.0),
           X * Y * Z - const("a1", 100.0),
           X * X + Y * Y - const("a1", 10.0) * Z - const("a2", 100.0)]
    s = Session.from_equations(eqs, seed=4, params=SessionParams(population=6, grid=20))
    for ranking in ([2, 0, 1], [3, 1, 0], [4, 2], [1, 0, 5]):
        s.set_ranking(ranking)
        s.breed()
    return s


def test_describe_op():
    assert describe_op("c1,4") == "crossover c1,4"
    assert describe_op("b2,3,0.25") == "blend b2,3,0.25"
    assert describe_op("m7") == "mutation m7" and describe_op("k2") == "kept k2"
    assert describe_op("n") == "new random" and describe_op("") == "first generation"


def test_thumbnails_are_the_ancestors(bred):
    gen = bred.current_id
    index = next(i for i, ind in enumerate(bred.current.individuals) if ind.op[0] in "cbm")
    image, layout = lineage_image(bred, gen, index, thumb=80, return_layout=True)
    nodes, links = ancestry(bred, gen, index, max_depth=8)
    assert set(layout) == set(nodes) and len(links) >= 1
    assert image.ndim == 3 and image.shape[2] == 4 and image.dtype == np.uint8
    # Each thumbnail shows its own surface: the crop at its place matches its own rendering
    # better than any other node's.
    renders = {n: composite(render_individual(bred.individual(*n), size=80, grid=20).rgba) for n in nodes}
    for node, (x, y) in layout.items():
        crop = image[int(y) - 30 : int(y) + 30, int(x) - 30 : int(x) + 30, :3].astype(float)
        errors = {m: np.abs(crop - r[10:70, 10:70].astype(float)).mean() for m, r in renders.items()}
        best = min(errors.values())
        assert errors[node] <= best + 1e-9 and errors[node] < 12, (node, errors[node])
    # Ancestors sit above their children.
    for link in links:
        for parent in link.parents:
            assert layout[parent][1] < layout[link.child][1]


def test_first_generation_has_a_one_node_lineage(bred):
    image, layout = lineage_image(bred, 0, 2, thumb=64, return_layout=True)
    assert list(layout) == [(0, 2)]


def test_lineage_command(bred, tmp_path, capsys):
    bred.save(tmp_path / "s")
    out = tmp_path / "lineage.png"
    assert main(["lineage", str(tmp_path / "s"), "3", "-o", str(out)]) == 0
    from PIL import Image

    picture = np.asarray(Image.open(out))
    assert picture.shape[0] > 200 and picture.shape[1] > 200
    assert str(out) in capsys.readouterr().out
    assert main(["lineage", str(tmp_path / "s"), "99", "-o", str(out)]) == 2
    err = capsys.readouterr().err
    assert "INDEX 99" in err and len(err.strip().splitlines()) == 1
    assert main(["lineage", str(tmp_path / "missing"), "1", "-o", str(out)]) == 2


def test_render_lineage_writes_png(bred, tmp_path):
    path = render_lineage(bred, 2, 0, tmp_path / "deep" / "l.png", thumb=48)
    assert open(path, "rb").read(8) == b"\x89PNG\r\n\x1a\n"
