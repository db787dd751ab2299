"""``workbench lineage SESSION INDEX -o FILE`` – the ancestry of a surface as a picture."""

from __future__ import annotations

import argparse

_HELP = "draw the ancestry of a surface of a session (thumbnails linked by operations) to PNG"

_EPILOG = """\
INDEX is the surface's number as shown in the window and on the contact sheets (1-based).

examples:
  workbench lineage demo-output/session 3 -o lineage.png          surface 3 of the current generation
  workbench lineage my-session 7 --generation 2 -o l.png --depth 4
"""


def register(subparsers) -> None:
    p = subparsers.add_parser("lineage", help=_HELP, description=_HELP + ".", epilog=_EPILOG,
                              formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("session", metavar="SESSION", help="session directory or its session.json")
    p.add_argument("index", type=int, metavar="INDEX", help="surface number (1-based)")
    p.add_argument("-o", "--output", required=True, metavar="FILE", help="PNG to write")
    p.add_argument("--generation", type=int, metavar="G", help="generation id (default: the current one)")
    p.add_argument("--depth", type=int, default=8, metavar="D", help="generations of ancestors (default: 8)")
    p.add_argument("--thumb", type=int, default=110, metavar="PX", help="thumbnail size (default: 110)")
    from workbench.cli.options import add_memory_option

    add_memory_option(p)
    p.set_defaults(func=run)


def run(args) -> int:
    from workbench.errors import WorkbenchError
    from workbench.cli.options import check_bounds
    from workbench.evolve.lineage import render_lineage
    from workbench.evolve.session import Session

    session = Session.load(args.session)
    gen = session.current_id if args.generation is None else args.generation
    if not 0 <= gen < len(session.generations):
        raise WorkbenchError(f"--generation {gen}: the session has generations 0 to {len(session.generations) - 1}")
    n = len(session.generations[gen])
    if not 1 <= args.index <= n:
        raise WorkbenchError(f"INDEX {args.index}: generation {gen} has surfaces 1 to {n}")
    check_bounds(args, depth=(0, None), thumb=(16, 1024))
    from workbench import budget as _budget

    # A thumbnail per ancestor (at most the session's individuals), one grid voxelised at a time.
    ancestors = min(sum(len(g) for g in session.generations), 2 ** min(args.depth + 1, 40))
    need = (ancestors * _budget.tile_bytes(args.thumb, args.thumb) + _budget.voxel_bytes(session.params.grid)
            + _budget.sheet_bytes(1, ancestors, args.thumb, args.thumb))
    _budget.Budget.from_args(args).check(need, f"a lineage of up to {ancestors} thumbnails of {args.thumb}x{args.thumb}",
                                         "ask for a smaller --depth or --thumb")
    path = render_lineage(session, gen, args.index - 1, args.output, max_depth=args.depth, thumb=args.thumb)
    print(path)
    return 0
