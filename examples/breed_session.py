"""A breeding session without a window: what ``workbench evolve`` does, in a script.

Run::

    python examples/breed_session.py --out session-example/

Starts from the classic library, ranks each generation by a rule (here: the torus if it is there,
then the first surfaces that show something), breeds, writes one contact sheet per generation and
the lineage of the favourite.  Open the result in the window with::

    workbench evolve --session session-example/
"""

from __future__ import annotations

import argparse
import os

from workbench.render import render_generation, write_contact_sheet
from workbench.evolve.lineage import render_lineage
from workbench.evolve.session import Session, SessionParams


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--out", default="session-example")
    parser.add_argument("--generations", type=int, default=3)
    parser.add_argument("--seed", type=int, default=7)
    args = parser.parse_args(argv)

    session = Session.from_library(seed=args.seed, params=SessionParams(population=12, grid=40),
                                   directory=args.out)
    for _ in range(args.generations + 1):
        gen = session.current
        tiles = render_generation(gen.individuals, size=160, progress=False)
        # A person clicks; a script needs a rule: the torus (or a kept copy of it) first.
        drawn = [t.index for t in tiles if not t.error and t.hit_mask.any()]
        torus = [i for i in drawn if "torus" in gen.individuals[i].name]
        ranking = (torus + [i for i in drawn if i not in torus])[:3]
        session.set_ranking(ranking)
        session.save()  # what the window does after every click
        sheet = os.path.join(args.out, "generations", f"gen-{gen.id:04d}.png")
        os.makedirs(os.path.dirname(sheet), exist_ok=True)
        write_contact_sheet(sheet, tiles, badges={i: r + 1 for r, i in enumerate(ranking)},
                            title=f"generation {gen.id}")
        print(f"generation {gen.id}: ranked {[i + 1 for i in ranking]} -> {sheet}")
        if gen.id < args.generations:
            session.breed()
    best = session.current.ranking[0]
    session.toggle_favourite(best)
    session.save()
    print("lineage:", render_lineage(session, session.current_id, best, os.path.join(args.out, "lineage.png")))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
