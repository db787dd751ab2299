"""``workbench demo`` – the whole workflow: library, breeding, contact sheets, lineage, validation."""

from __future__ import annotations

import argparse
import sys

_HELP = "run the whole workflow (headless) and then, with a display, open the evolve window"

_EPILOG = """\
Writes into OUTPUT (default demo-output/):
  session/session.json                   the session (resume it: workbench evolve --session ...)
  session/generations/gen-NNNN.png       one contact sheet per generation, ranking as badges
  favourite-lineage.png                  ancestry of the favourite surface
  favourite-validation/validate.png      DSR vs VTK side by side (report.json, report.md beside it)
  favourite/gen-NNNN-III.{ply,vti,txt}   the favourite's mesh, volume and equation

Run again with the same OUTPUT, the demo replaces its own files; a session bred on since
(workbench evolve --session OUTPUT/session) is never replaced – choose another -o.

examples:
  workbench demo
  workbench demo -o /tmp/demo --generations 6 --seed 7 --no-interactive
"""


def register(subparsers) -> None:
    p = subparsers.add_parser("demo", help=_HELP, description=_HELP + ".", epilog=_EPILOG,
                              formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("-o", "--output", default="demo-output", metavar="DIR", help="output directory (default: demo-output)")
    p.add_argument("--generations", type=int, default=4, metavar="N", help="generations bred (default: 4)")
    p.add_argument("--population", type=int, default=20, metavar="N", help="surfaces per generation (default: 20)")
    p.add_argument("--seed", type=int, default=2026, metavar="S", help="seed (default: 2026)")
    p.add_argument("--grid", type=int, default=40, metavar="G", help="voxels per axis (default: 40)")
    from workbench.cli.options import add_memory_option

    add_memory_option(p)
    mode = p.add_mutually_exclusive_group()
    mode.add_argument("--interactive", dest="interactive", action="store_true", default=None,
                      help="open the evolve window at the end (default: when a display is available)")
    mode.add_argument("--no-interactive", dest="interactive", action="store_false",
                      help="never open a window")
    p.set_defaults(func=run)


def run(args) -> int:
    from workbench import budget as _budget
    from workbench.cli.options import check_bounds
    from workbench.errors import WorkbenchError
    from workbench.evolve.demo import has_display, run_demo
    from workbench.locking import DirectoryLock

    check_bounds(args, generations=(0, 10_000), population=(1, 100), seed=(0, None), grid=(8, None))
    # Two tiles of 200² from the grid at a time, a 4x5 sheet, the favourite's 60³ validation
    # (DSR and VTK at 320²) and its 80³ export; trees of at most 512 nodes; VTK itself.
    need = (2 * (_budget.voxel_bytes(args.grid) + _budget.tile_bytes(200, 200))
            + _budget.sheet_bytes(5, 5, 200, 200) + _budget.mesh_bytes(80) + _budget.tile_bytes(320, 320)
            + _budget.population_bytes(args.population * (args.generations + 1), 512) + _budget.VTK_BYTES)
    _budget.Budget.from_args(args).check(need, f"a demo of {args.population} surfaces from a {args.grid}^3 grid",
                                         "ask for a smaller --grid")
    interactive = has_display() if args.interactive is None else args.interactive
    if interactive and not has_display():
        raise WorkbenchError("--interactive: no display (DISPLAY is not set or cannot be opened)")
    with DirectoryLock(args.output, "workbench demo"):
        result = run_demo(args.output, generations=args.generations, population=args.population, seed=args.seed,
                          grid=args.grid, progress=sys.stderr.isatty())
    print(f"\ndemo finished in {result.seconds:.1f} s; files written:")
    for path in result.files():
        print(f"  {path}")
    print(f"resume the session: workbench evolve --session {result.session}")
    if interactive:
        from workbench.evolve.gui import EvolveApp
        from workbench.evolve.session import Session

        EvolveApp(Session.load(result.session)).show()
    return 0
