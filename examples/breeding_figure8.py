"""The paper's figure 8, re-made: one pair bred many times (the figure's top line) and a
session's favourites.

Run::

    python examples/breeding_figure8.py --out figures/        # two PNGs and their equations

Top line (Jones: "by breeding two surfaces together many times a set of similar shapes can be
produced (eg. the top line of figure 8)"): the paper's torus and heart, as printed, and the first
offspring of the crossover ``c1,2`` drawn again and again – the breeder's own screen
(``workbench.render.viability``) skips the draws with no surface, the planes and the repeats, so
that every tile of the line is a shape of its own.

Favourites ("many of the interesting surfaces in figure 8 have been produced by playing around
by selecting the most exciting surfaces in each generation"): a session bred from the library by
a scripted user, who ranks first the new surfaces (not the kept elite) that are closed and fill
most of their tile; the first choice of every generation is marked as a favourite, and the favourites make the second
sheet.  Both are equation-renderer files drawn by ``workbench render``::

    workbench render figures/fig8_pair.txt -o fig8_pair.png --size 300
"""

from __future__ import annotations

import os

import numpy as np

from breeding_figures import run, write_figure  # examples/: the figure scripts' shared steps
from ga import library
from ga.breeding import breed
from workbench.evolve.session import Session, SessionParams
from workbench.render.generation import render_generation
from workbench.render.viability import Screen, ViabilityParams, tile_badge


def pair_line(rng, n: int = 10):
    """The torus, the heart and ``n - 2`` distinct first offspring of ``c1,2``."""
    torus, heart = library.get("torus"), library.get("heart")
    boxes = [torus.domain, heart.domain]
    screen = Screen(ViabilityParams(), lambda line: torus.domain, 0.0,
                    [("parent 1", torus.expr, torus.domain), ("parent 2", heart.expr, heart.domain)])
    children = breed([torus.expr, heart.expr], ["c1,2"] * (n - 2), rng, domain=torus.domain,
                     screen=screen, retries=12)
    exprs = [torus.expr, heart.expr] + [c.expr for c in children]
    return exprs, boxes + [torus.domain] * len(children), children


def favourites(seed: int, generations: int = 6, population: int = 20, grid: int = 40, size: int = 120):
    """A scripted session's favourites: the first choice of every generation."""
    session = Session.from_library(seed=seed, params=SessionParams(population=population, grid=grid))
    for _ in range(generations):
        gen = session.current
        tiles = render_generation(gen.individuals, grid=grid, size=size, progress=False)

        def score(k):
            hit = tiles[k].hit_mask
            if hit is None or not hit.any():
                return -1.0
            # an elite (k line) is last generation's favourite again: a person picks a new one
            fresh = 0.0 if gen.individuals[k].op.startswith("k") else 2.0
            return fresh + float(hit.mean()) + (1.0 if tile_badge(tiles[k]) == "closed" else 0.0)

        ranking = sorted(range(len(gen)), key=score, reverse=True)[:3]
        session.set_ranking(ranking)
        session.toggle_favourite(ranking[0])
        session.breed()
    chosen = [session.individual(g, i) for g, i in session.favourites]
    return [ind.expr for ind in chosen], [ind.domain for ind in chosen]


def figures(out: str, seed: int = 8, size: int = 120, grid: int = 40) -> list[str]:
    os.makedirs(out, exist_ok=True)
    rng = np.random.default_rng(seed)
    pair, pair_boxes, _ = pair_line(rng)
    fav, fav_boxes = favourites(seed, grid=grid, size=size)
    written = []
    for name, exprs, boxes in (("fig8_pair", pair, pair_boxes), ("fig8_favourites", fav, fav_boxes)):
        written.append(write_figure(out, name, exprs, boxes, (1, len(exprs)), grid=grid, size=size))
    return written


def _main(argv=None) -> int:
    return run(figures, 8, __doc__.splitlines()[0], argv)


if __name__ == "__main__":
    raise SystemExit(_main())
