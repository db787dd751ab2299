"""``workbench atlas --from SESSION|FILE --count N -o DIR`` – thousands of variants on contact sheets.

Breeds N variants (mutations and crossovers) of the given surfaces, renders them through the
executor (local threads, or a Dask cluster with ``--scheduler``) and tiles them into numbered
contact sheets with an index mapping each tile number to its postfix equation.  Resumable: run
the same command again after an interruption (or with a larger ``--count``) and only the tiles
that are not on disk yet are rendered.  See :mod:`workbench.studies.atlas`.
"""

from __future__ import annotations

import argparse
import os
import sys

from workbench.cli.options import (MAX_COUNT, add_executor_arguments, add_memory_option, add_method_option,
                                    executor_from_args,
                                    non_negative_int, positive_int, samples_per_pixel)

_HELP = "breed N variants of some surfaces and render them into numbered contact sheets (resumable)"

_DESCRIPTION = (
    "Breed N variants (mutations and crossovers) of the given surfaces, render them (local threads, or "
    "a Dask cluster with --scheduler) and tile them into numbered contact sheets with an index of each "
    "tile's postfix equation. Resumable: the same command again renders only the tiles not on disk yet."
)

_EPILOG = """\
sources (--from):
  a session directory (or its session.json)   the current generation (--generation G, --ranked)
  an equation-renderer or genetic-breeder file its equations
  library names, e.g. torus,heart,goursat     surfaces of ga.library

output (DIR):
  sheet-0001.png ...  contact sheets (--sheet RxC tiles each, numbered 1..N through the atlas)
  index.tsv           tile -> sheet, row, col, breeder line, postfix, constants, domain
  sheet-0001.txt ...  each sheet's equations as an equation-renderer file
  tiles/              one PNG per tile (what makes the atlas resumable), .err for failed ones
  atlas.json          seed, settings and parents (a rerun must match them)

examples:
  workbench atlas --from torus,heart --count 500 -o out/atlas
  workbench atlas --from sessions/mine --ranked --count 2000 -o out/atlas2 --size 100
  workbench atlas --from gen3.txt --count 10000 -o out/big --scheduler tcp://scheduler-host:8786
"""


def _probability(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        value = -1.0
    if not 0.0 <= value <= 1.0:
        raise argparse.ArgumentTypeError(f"expected a probability in [0, 1], got {text!r}")
    return value


def _layout(text: str) -> tuple[int, int]:
    parts = text.lower().replace("×", "x").split("x")
    try:
        values = [int(p) for p in parts]
    except ValueError:
        values = []
    if len(values) != 2 or min(values) < 1 or max(values) > 100:
        raise argparse.ArgumentTypeError(f"expected ROWSxCOLS like 10x10, got {text!r}")
    return values[0], values[1]


def register(subparsers) -> None:
    p = subparsers.add_parser("atlas", help=_HELP, description=_DESCRIPTION, epilog=_EPILOG,
                              formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--from", dest="source", required=True, metavar="SESSION|FILE",
                   help="session directory, equation/breeder file, or library names (a,b,c)")
    p.add_argument("--count", type=positive_int, required=True, metavar="N", help="number of variants")
    p.add_argument("-o", "--output", required=True, metavar="DIR", help="output directory (created; resumed if it holds this atlas)")
    p.add_argument("--seed", type=non_negative_int, default=0, metavar="S", help="seed (default 0)")
    p.add_argument("--size", type=positive_int, default=200, metavar="PX", help="tile width and height (default 200)")
    p.add_argument("--grid", type=positive_int, default=40, metavar="G", help="voxels per axis (default 40)")
    p.add_argument("--sheet", type=_layout, default=(10, 10), metavar="RxC", help="tiles per sheet (default 10x10)")
    p.add_argument("--crossover", type=_probability, default=0.5, metavar="P",
                   help="share of crossovers; the rest are mutations (default 0.5)")
    add_method_option(p)
    p.add_argument("--samples", type=samples_per_pixel, default=1, metavar="N", help="samples per pixel, 1 to 256 (default 1)")
    p.add_argument("--shadows", action="store_true", help="the key light casts shadows")
    p.add_argument("--generation", type=non_negative_int, default=None, metavar="G",
                   help="session source: the generation to vary (default: the current one)")
    p.add_argument("--ranked", action="store_true", help="session source: only the ranked individuals")
    p.add_argument("--limit", type=positive_int, default=None, metavar="K",
                   help="render at most K new tiles now (run again to continue)")
    add_executor_arguments(p)
    add_memory_option(p)
    p.add_argument("-q", "--quiet", action="store_true", help="no progress bar")
    from workbench.cli.commands.parse import add_numbering_argument

    add_numbering_argument(p)
    p.set_defaults(func=run)


def load_parents(source: str, generation: int | None = None, ranked: bool = False,
                 numbering: str = "auto"):
    """``(exprs, domains, description)`` of the surfaces named by ``--from``.

    Each expression is the surface as ``f = 0`` (an individual or library surface with iso τ
    becomes ``f - τ``).
    """
    from ga.tree import Expr, Node

    from workbench.errors import WorkbenchError

    def zero_level(expr, iso):
        if iso == 0.0:
            return expr
        # f = tau as f - tau = 0; constants named a1, a2, ... again ("tau" is no postfix name)
        return Expr(expr.nodes + (Node("const", "tau", float(iso)), Node("-"))).renamed_constants()

    if not os.path.exists(source):
        from ga import library

        names = [n.strip() for n in source.split(",") if n.strip()]
        if names and all(n in library.LIBRARY for n in names):
            surfaces = [library.get(n) for n in names]
            return ([zero_level(s.expr, s.iso) for s in surfaces], [s.domain for s in surfaces],
                    "library " + ",".join(names))
        raise FileNotFoundError(f"{source}: no such file, session or library surface "
                                f"(library: {', '.join(library.LIBRARY)})")
    from workbench.evolve.session import SESSION_FILE, Session

    if os.path.isdir(source) or source.endswith(".json"):
        if os.path.isdir(source) and not os.path.exists(os.path.join(source, SESSION_FILE)):
            raise WorkbenchError(f"{source} is a directory without a {SESSION_FILE}")
        session = Session.load(source)
        gen = session.current_id if generation is None else generation
        if not 0 <= gen < len(session.generations):
            raise WorkbenchError(f"--generation {gen}: the session has generations 0..{len(session.generations) - 1}")
        g = session.generations[gen]
        chosen = g.ranking if ranked else range(len(g.individuals))
        if ranked and not chosen:
            raise WorkbenchError(f"--ranked: generation {gen} of {source} has no ranking")
        inds = [g.individuals[i] for i in chosen]
        return ([zero_level(i.expr, i.iso) for i in inds], [i.domain for i in inds],
                f"session {source} generation {gen}" + (" (ranked)" if ranked else ""))
    if generation is not None or ranked:
        raise WorkbenchError("--generation and --ranked apply to a session source only")
    from ga import files

    import dsr

    parsed = files.read_file(source, numbering=numbering)
    exprs = list(parsed.equations)
    return exprs, [parsed.domain_of(k) or dsr.DEFAULT_DOMAIN for k in range(len(exprs))], f"file {source}"


def run(args) -> int:
    from tqdm import tqdm

    from workbench import budget as _budget
    from workbench.cli.options import check_bounds
    from workbench.errors import WorkbenchError
    from workbench.locking import DirectoryLock
    from workbench.render import RenderSettings
    from workbench.studies.atlas import AtlasMismatch, build_atlas

    check_bounds(args, count=(1, MAX_COUNT), size=(1, 4096), grid=(2, 1024))
    rows, cols = args.sheet
    workers = args.workers or 2
    # Per worker a grid and a tile; one sheet composed at a time; a line of index per tile.
    need = (min(workers, args.count) * (_budget.voxel_bytes(args.grid) + _budget.tile_bytes(args.size, args.size,
                                                                                            args.samples))
            + _budget.sheet_bytes(rows, cols, args.size, args.size) + args.count * 400)
    _budget.Budget.from_args(args).check(
        need, f"an atlas of {args.count} tiles of {args.size}x{args.size} at {args.samples} samples from a "
              f"{args.grid}^3 grid on {rows}x{cols} sheets", "ask for a smaller --size, --grid or --sheet")
    parents, domains, described = load_parents(args.source, args.generation, args.ranked,
                                               getattr(args, "numbering", "auto"))
    try:
        settings = RenderSettings(size=args.size, grid=args.grid, method=args.method, samples=args.samples,
                                  shadows=args.shadows)
    except ValueError as exc:
        raise WorkbenchError(str(exc)) from None
    parent_dir = os.path.dirname(os.path.abspath(args.output))
    if not os.path.isdir(parent_dir):
        raise WorkbenchError(f"the parent of {args.output} ({parent_dir}) does not exist")
    with DirectoryLock(args.output, "workbench atlas"), executor_from_args(args) as executor, \
            tqdm(total=args.count, desc="atlas", unit="tile", file=sys.stderr, disable=args.quiet,
                 dynamic_ncols=True) as bar:
        where = repr(executor)  # (a closed DaskExecutor cannot say its address)
        try:
            result = build_atlas(parents, args.count, args.output, seed=args.seed, settings=settings,
                                 layout=args.sheet, domains=domains, crossover=args.crossover,
                                 executor=executor, progress=bar, limit=args.limit, source=described)
        except AtlasMismatch as exc:
            raise WorkbenchError(str(exc)) from None
    for line in result.errors:
        print(f"workbench atlas: warning: {line}", file=sys.stderr)
    rate = result.rendered / result.seconds if result.seconds > 0 else float("nan")
    print(f"atlas: {result.count} tiles of {len(parents)} parent(s) from {described}; rendered {result.rendered} "
          f"now ({rate:.1f} tiles/s on {where}), {result.skipped} already there, "
          f"{len(result.errors)} failed; {result.seconds:.1f} s", file=sys.stderr)
    if result.missing:
        print(f"atlas: {result.missing} tiles still to render: run the same command again", file=sys.stderr)
    print(os.path.join(args.output, "index.tsv"))
    for path in result.sheets:
        print(path)
    return 0
