"""``workbench evolve`` – breed surfaces in a window: click to rank, a key to breed."""

from __future__ import annotations

import argparse
import os
import sys
import time

from ga import library
from workbench.cli.options import (add_executor_arguments, add_memory_option, add_method_option, executor_from_args,
                                   non_negative_int, positive_int)

_HELP = "breed surfaces interactively in a grid of DSR images (click to rank, n to breed)"

_EPILOG = """\
keys (also shown in the window with h):
  click choose / unchoose (the click order is the ranking: badges 1, 2, 3 and a border)
  drag  turn all views (the DSR images follow at reduced resolution, full on release)
  n  breed the next generation      b  back        f  forward      s  save
  x  export the chosen (mesh + volume)   v  view in the inspector   t  DSR / mesh
  l  lineage   m  mark favourite   u  unchoose all   r  reset cameras   p  screenshot
  +  more different children   -  more similar children   o  prefer closed surfaces
  d  next render method (linear, exact, refine, analytic)   h  help   q  quit

Children are screened (no empty frames, planes or look-alikes; re-drawn by their line) and
newcomers are closed shapes; --paper is the paper's breeder exactly (mutations and crossovers
only, nothing screened).

The session directory holds session.json (autosaved after every click and every generation),
one contact sheet per generation (generations/gen-NNNN.png), exports and lineage pictures.
`--session DIR` on an existing session resumes it exactly.

examples:
  workbench evolve --session my-session               start (from the library) or resume
  workbench evolve --from examples/data/paper_renderer.txt --session s2
  workbench evolve --random --population 100 --seed 3 --session s3
  workbench evolve --paper --session s4                the paper's rules, for comparison
"""


def register(subparsers) -> None:
    p = subparsers.add_parser("evolve", help=_HELP, description=_HELP + ".", epilog=_EPILOG,
                              formatter_class=argparse.RawDescriptionHelpFormatter)
    add_session_arguments(p)
    p.add_argument("--window", metavar="WxH", help="window size in pixels (default: from the grid and tile)")
    add_executor_arguments(p)
    p.set_defaults(func=run)


def add_session_arguments(p) -> None:
    """The options that open or create a session: ``evolve`` and ``serve`` take the same."""
    p.add_argument("--population", type=positive_int, default=20, metavar="N",
                   help="surfaces per generation, up to 100 (default: 20, a 4x5 grid)")
    p.add_argument("--seed", type=non_negative_int, default=0, metavar="S", help="seed of all random choices (default: 0)")
    p.add_argument("--session", metavar="DIR",
                   help="session directory: resumed if it holds a session, else created "
                        "(default: a new directory under ./sessions)")
    source = p.add_mutually_exclusive_group()
    source.add_argument("--from", dest="source", metavar="FILE",
                        help="first generation from an equation-renderer or genetic-breeder file, "
                             "a session.json, or library names (torus,heart)")
    source.add_argument("--random", action="store_true", help="first generation of random equations")
    p.add_argument("--grid", type=positive_int, default=40, metavar="G", help="voxels per axis (default: 40)")
    p.add_argument("--tile", type=positive_int, default=200, metavar="PX", help="tile size in pixels (default: 200)")
    add_method_option(p, "how the tiles are rendered: DSR's linear (the paper's), exact (trilinear root) or refine "
                         "(linear's hit finished on the equation, normals from its gradient); key d cycles; a "
                         "resumed session keeps its own unless given", analytic=True)
    p.set_defaults(method=None)  # None: not given (a new session renders linear, a resumed one keeps its own)
    add_breeding_arguments(p)
    add_memory_option(p)


def add_breeding_arguments(p) -> None:
    """The breeder's mode flags of a new session (issue 12); a resumed session keeps its own."""
    from workbench.cli.commands.parse import add_numbering_argument

    p.add_argument("--paper", action="store_true",
                   help="the paper's breeder exactly: mutation and crossover lines only, no elites, "
                        "blends, newcomers or viability screen")
    p.add_argument("--diversity", type=int, default=0, metavar="D",
                   help="more different (1..3) or more similar (-1..-3) children (keys + and -; default 0)")
    p.add_argument("--prefer-closed", action="store_true",
                   help="re-draw children cut by the box (key o)")
    p.add_argument("--no-envelope", dest="envelope", action="store_false",
                   help="newcomers and --random are free random trees (the old behaviour), not closed shapes")
    add_numbering_argument(p)


def breeding_options(args) -> dict:
    """``SessionParams.breed`` of the mode flags (see :func:`add_breeding_arguments`)."""
    from workbench.errors import WorkbenchError
    from workbench.evolve.session import DIVERSITY_RANGE

    lo, hi = DIVERSITY_RANGE
    # Callers that build their own namespace (scripts, tests) may leave the flags out.
    paper, diversity = getattr(args, "paper", False), int(getattr(args, "diversity", 0))
    prefer_closed, envelope = getattr(args, "prefer_closed", False), getattr(args, "envelope", True)
    if not lo <= diversity <= hi:
        raise WorkbenchError(f"--diversity {diversity}: expected an integer in [{lo}, {hi}]")
    options: dict = {}
    if paper:
        options["paper"] = True
    if diversity:
        options["diversity"] = diversity
    if prefer_closed:
        options["viability"] = {"prefer_closed": True}
    if not envelope:
        options["envelope"] = False
    return options


def open_session(args):
    """The session ``args`` ask for: resumed, read from a file, random or from the library."""
    from workbench.errors import WorkbenchError
    from workbench.evolve.session import SESSION_FILE, Session, SessionParams

    directory = args.session
    if directory and os.path.exists(os.path.join(directory, SESSION_FILE)):
        if args.source or args.random:
            raise WorkbenchError(f"{directory} already holds a session; --from/--random start a new one "
                           "(choose another --session DIR)")
        session = Session.load(directory)
        if getattr(args, "method", None):  # an explicit --method wins over the saved one
            from dataclasses import replace

            session.params = replace(session.params, method=args.method)
        return session, True
    if directory is None:
        directory = os.path.join("sessions", time.strftime("%Y%m%d-%H%M%S", time.gmtime()))
    if args.population > 100:
        raise WorkbenchError(f"--population {args.population}: at most 100 surfaces fit on screen (10x10)")
    params = SessionParams(population=args.population, grid=args.grid, tile=args.tile,
                           breed=breeding_options(args), method=getattr(args, "method", None) or "linear")
    names = args.source.split(",") if args.source and not os.path.exists(args.source) else []
    if names and all(n in library.LIBRARY for n in names):
        # Library names: those surfaces, filled up to the population with their variations.
        session = Session.from_library(names, seed=args.seed, params=params, directory=directory)
    elif args.source:
        session = Session.from_file(args.source, seed=args.seed, directory=directory,
                                    numbering=getattr(args, "numbering", "auto"))
        if len(session.current) > 100:
            raise WorkbenchError(f"{args.source} holds {len(session.current)} equations; at most 100 fit on screen")
        session.params = params  # the file's equations are the first generation; children: --population
    elif args.random:
        session = Session.from_random(seed=args.seed, params=params, directory=directory)
    else:
        session = Session.from_library(seed=args.seed, params=params, directory=directory)
    session.save()
    return session, False


def run(args) -> int:
    from workbench.errors import WorkbenchError
    from workbench.evolve.demo import has_display

    from workbench.evolve.session import SESSION_FILE

    def need_display():
        if not has_display() and not os.environ.get("WORKBENCH_EVOLVE_OFFSCREEN"):
            where = os.environ.get("DISPLAY")
            why = f"cannot open display {where}" if where else "DISPLAY is not set"
            raise WorkbenchError(f"no display ({why}): `workbench demo` runs the workflow headless")

    resuming = bool(args.session) and os.path.exists(os.path.join(args.session, SESSION_FILE))
    if not resuming:
        need_display()  # before creating a session directory that could not be shown
    window = None
    if args.window:
        try:
            w, h = (int(v) for v in args.window.lower().split("x"))
            window = (w, h)
        except ValueError:
            raise WorkbenchError(f"--window {args.window!r}: expected WIDTHxHEIGHT, e.g. 1000x800") from None
    if args.workers is not None and args.workers < 1:
        raise WorkbenchError(f"--workers must be >= 1, got {args.workers}")
    from workbench import budget as _budget
    from workbench.locking import DirectoryLock

    # A tile per individual on the sheet, two being rendered from the grid, the window (VTK's).
    pixels = (window[0] * window[1]) if window else 0
    need = (args.population * _budget.tile_bytes(args.tile, args.tile) + 2 * _budget.voxel_bytes(args.grid)
            + _budget.mesh_bytes(args.grid) + pixels * _budget.PIXEL_BYTES
            + _budget.population_bytes(args.population, 512) + _budget.VTK_BYTES)
    _budget.Budget.from_args(args).check(
        need, f"a population of {args.population} tiles of {args.tile}x{args.tile} from a {args.grid}^3 grid",
        "ask for a smaller --population, --tile or --grid")
    lock = DirectoryLock(args.session, "workbench evolve") if args.session else None
    if lock is not None:
        lock.acquire()  # released when the process ends (the window runs to the end of it)
    session, resumed = open_session(args)  # a bad session file is reported even without a display
    if lock is None and session.directory:
        DirectoryLock(session.directory, "workbench evolve").acquire()
    need_display()

    # Local threads, or a Dask cluster (--scheduler / $WORKBENCH_SCHEDULER): the workers then
    # send the tiles back as PNG and the mesh view voxelises a surface here when it is shown.
    executor = executor_from_args(args)
    where = executor.where
    print(f"evolve: {'resumed' if resumed else 'new'} session {session.directory} "
          f"(generation {session.current_id} of {len(session.generations)}); rendering on {where}",
          file=sys.stderr)
    from workbench.evolve.gui import EvolveApp

    with executor:
        app = EvolveApp(session, window_size=window,
                        off_screen=bool(os.environ.get("WORKBENCH_EVOLVE_OFFSCREEN")), executor=executor)
        app.show()
    print(f"evolve: session saved in {session.directory}", file=sys.stderr)
    return 0
