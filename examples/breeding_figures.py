"""The paper's breeding figures, re-made: mutations of a torus (Jones, figure 6), crossovers of a
torus and a heart (figure 7), and the blend the paper leaves for future work.

Run::

    python examples/breeding_figures.py --out figures/          # three PNGs and their equations

The torus and the heart are bred **as printed** (issue 12): their trees are the library's,
verbatim – no variable is rescaled, so a mutation can only touch the paper's own nodes – and each
child lives in its first parent's box (the torus's ±20, the heart's ±1.5), written as a per-equation
``domain`` line; the renderer fits every box into its tile.  Figure 8 (one pair bred many times,
and a session's favourites) is :mod:`examples.breeding_figure8`.

Each figure is an equation-renderer file written by the breeder (``ga.breed``) and drawn by
``workbench render`` (DSR), so every picture can be re-rendered or bred further::

    workbench render figures/fig6_mutations.txt -o fig6.png --size 300
"""

from __future__ import annotations

import argparse
import os

import numpy as np

from ga import files, library
from ga.breed import blend, crossover, field_orientation, field_scale, mutate
from workbench.cli import main as workbench


def classic(name: str):
    """A library surface as printed, and its own box (both classics here have iso 0)."""
    s = library.get(name)
    return s.expr, s.domain


def figures(out: str, seed: int = 6, size: int = 120, grid: int = 40) -> list[str]:
    os.makedirs(out, exist_ok=True)
    rng = np.random.default_rng(seed)
    (torus, torus_box), (heart, heart_box) = classic("torus"), classic("heart")

    # figure 6: the torus and 15 first-generation mutations of it (all in the torus's box)
    mutations = [torus] + [mutate(torus, rng) for _ in range(15)]
    mutation_boxes = [torus_box] * 16
    # figure 7: the parents, then 14 first offspring of crossovers torus x heart / heart x torus;
    # each child in its first parent's box
    crossings, crossing_boxes = [torus, heart], [torus_box, heart_box]
    for k in range(14):
        (a, box_a), b = ((torus, torus_box), heart) if k % 2 == 0 else ((heart, heart_box), torus)
        crossings.append(crossover(a, b, rng)[0])
        crossing_boxes.append(box_a)
    # future work: blends from the torus (w = 1) to the heart (w = 0) in the torus's box, fields
    # normalised and oriented there (the paper's heart is inside-out)
    scales = tuple(field_orientation(e, torus_box) * field_scale(e, torus_box) for e in (torus, heart))
    blends = [blend(torus, heart, w, scales=scales) for w in np.linspace(1.0, 0.0, 8)]

    written = []
    for name, exprs, boxes, layout in (("fig6_mutations", mutations, mutation_boxes, (4, 4)),
                                       ("fig7_crossovers", crossings, crossing_boxes, (4, 4)),
                                       ("blend_torus_heart", blends, [torus_box] * 8, (1, 8))):
        written.append(write_figure(out, name, exprs, boxes, layout, grid=grid, size=size))
    return written


def write_figure(out: str, name: str, exprs, boxes, layout, *, grid: int, size: int) -> str:
    """``OUT/NAME.txt`` (an equation-renderer file, each equation in its own box) and its sheet
    ``OUT/NAME.png`` rendered by ``workbench render``; returns the PNG's path."""
    text = os.path.join(out, name + ".txt")
    png = os.path.join(out, name + ".png")
    files.write_equation_file(text, exprs, grid=grid, layout=layout, domains=boxes)
    if workbench(["render", text, "-o", png, "--size", str(size), "-q"]) != 0:
        raise SystemExit(f"rendering {text} failed")
    return png


def run(figures_fn, seed: int, description: str, argv=None) -> int:
    """The command line shared by the figure scripts: ``--out --seed --size --grid``."""
    parser = argparse.ArgumentParser(description=description)
    parser.add_argument("--out", default="figures", help="output directory (default: figures)")
    parser.add_argument("--seed", type=int, default=seed)
    parser.add_argument("--size", type=int, default=120, help="tile size in pixels (default 120)")
    parser.add_argument("--grid", type=int, default=40, help="voxel grid (default 40)")
    args = parser.parse_args(argv)
    for path in figures_fn(args.out, args.seed, args.size, args.grid):
        print("wrote", path)
    return 0


def _main(argv=None) -> int:
    return run(figures, 6, __doc__.splitlines()[0], argv)


if __name__ == "__main__":
    raise SystemExit(_main())
