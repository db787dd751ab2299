"""The paper's breeding figures, re-made: mutations of a torus (Jones, figure 6), crossovers of a
torus and a heart (figure 7), and the blend the paper leaves for future work.

Run::

    python examples/breeding_figures.py --out figures/          # three PNGs and their equations

Each figure is an equation-renderer file written by the breeder (``ga.breed``) and drawn by
``workbench render`` (DSR), so every picture can be re-rendered or bred further::

    workbench render figures/fig6_mutations.txt -o fig6.png --size 300
"""

from __future__ import annotations

import argparse
import os

import numpy as np

from ga import files, library
from ga.breed import (
    DEFAULT_DOMAIN,
    blend,
    crossover,
    field_orientation,
    field_scale,
    mutate,
    rescaled,
)
from workbench.cli import main as workbench


def classic(name: str):
    """A library surface moved into the default box, as ``f = 0``."""
    s = library.get(name)
    return rescaled(s.expr, s.domain, DEFAULT_DOMAIN)


def figures(out: str, seed: int = 6, size: int = 120, grid: int = 40) -> list[str]:
    os.makedirs(out, exist_ok=True)
    rng = np.random.default_rng(seed)
    torus, heart = classic("torus"), classic("heart")

    # figure 6: the torus and 15 first-generation mutations of it
    mutations = [torus] + [mutate(torus, rng) for _ in range(15)]
    # figure 7: the parents, then 14 first offspring of crossovers torus x heart / heart x torus
    crossings = [torus, heart]
    for k in range(14):
        a, b = (torus, heart) if k % 2 == 0 else (heart, torus)
        crossings.append(crossover(a, b, rng)[0])
    # future work: blends from the torus (w = 1) to the heart (w = 0), fields normalised and
    # oriented (the paper's heart is inside-out)
    scales = tuple(field_orientation(e, DEFAULT_DOMAIN) * field_scale(e, DEFAULT_DOMAIN)
                   for e in (torus, heart))
    blends = [blend(torus, heart, w, scales=scales) for w in np.linspace(1.0, 0.0, 8)]

    written = []
    for name, exprs, layout in (("fig6_mutations", mutations, (4, 4)),
                                ("fig7_crossovers", crossings, (4, 4)),
                                ("blend_torus_heart", blends, (1, 8))):
        text = os.path.join(out, name + ".txt")
        png = os.path.join(out, name + ".png")
        files.write_equation_file(text, exprs, grid=grid, layout=layout)
        if workbench(["render", text, "-o", png, "--size", str(size), "-q"]) != 0:
            raise SystemExit(f"rendering {text} failed")
        written.append(png)
    return written


def _main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="figures", help="output directory (default: figures)")
    parser.add_argument("--seed", type=int, default=6)
    parser.add_argument("--size", type=int, default=120, help="tile size in pixels (default 120)")
    parser.add_argument("--grid", type=int, default=40, help="voxel grid (default 40)")
    args = parser.parse_args(argv)
    for path in figures(args.out, args.seed, args.size, args.grid):
        print("wrote", path)
    return 0


if __name__ == "__main__":
    raise SystemExit(_main())
