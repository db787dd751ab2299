"""``workbench breed FILE -o NEXT`` – the paper's genetic breeder.

Reads a genetic-breeder file (paper, section 4: the equations with their constants, then the
number of equations in the next generation and one description line per child) and writes the
next generation as an equation-renderer file, which ``workbench render`` draws and
``workbench breed`` reads again (with ``--rank`` or ``--describe``, since an equation file has
no description).

By default the children are screened (issue 12): a child with no surface, a plane, or a look-alike
of a sibling or a parent is drawn again by its line (``workbench.render.viability``); newcomers
are closed shapes.  ``--paper`` is the paper's breeder exactly (no screen; with ``--rank``
mutation and crossover lines only).

The output is a pure function of the input, the options and the seed: the same seed gives the
same file, byte for byte.  Without ``--seed`` a fresh seed is drawn and printed, so that any
run can be repeated.
"""

from __future__ import annotations

import argparse
import sys

from workbench.cli.options import (add_ranking_options, finite_float, positive_int, random_seed, ranking_list,
                                   ranking_params)

_HELP = "breed the next generation from a genetic-breeder file (mutation, crossover, blend, ...)"

_EPILOG = """\
description lines (one line = one child; equations numbered from 1):
  m<i>          mutation of equation i           c<i>,<j>      crossover of i and j
  k<i>          keep equation i unchanged        n             a new random equation
  b<i>,<j>[,w]  blend of i and j (weight w of i, default 0.5)

examples:
  workbench breed examples/data/paper_breeder.txt -o gen1.txt --seed 1
  workbench breed --init library --population 30 -o gen0.txt --seed 1
  workbench breed gen1.txt --rank 7,3,12 --population 30 -o gen2.txt --seed 2
  workbench breed gen1.txt --describe "m1 c1,2 b1,2,0.3" -o gen2.txt --lineage gen2.json
  workbench breed gen1.txt --rank 1,2,3 --paper -o paper2.txt --seed 2      # the paper's rules
  workbench breed gen1.txt --rank 1,2,3 --diversity 2 --prefer-closed -o gen2.txt
"""


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "breed",
        help=_HELP,
        description=_HELP + ".",
        epilog=_EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("file", metavar="FILE", nargs="?",
                   help="genetic-breeder file (or an equation file with --rank / --describe)")
    p.add_argument("--init", choices=("library", "random"), default=None,
                   help="instead of FILE: an initial population of --population equations from the "
                        "classic library (classics, then their mutations, crossovers and blends) or "
                        "random trees that cross tau in the domain")
    envelope = p.add_mutually_exclusive_group()
    envelope.add_argument("--envelope", dest="envelope", action="store_true", default=True,
                          help="random trees (--init random, and newcomers 'n') are closed shapes: a "
                               "random tree deforming an ellipsoid, drawn until closed (the default)")
    envelope.add_argument("--no-envelope", dest="envelope", action="store_false",
                          help="free random trees instead (the old behaviour: mostly planes and sheets)")
    p.add_argument("--paper", action="store_true",
                   help="the paper's breeder exactly: no viability screen; with --rank mutation and "
                        "crossover lines only (no elites, blends or newcomers)")
    p.add_argument("--diversity", type=int, default=0, metavar="D",
                   help="more different (1..3) or more similar (-1..-3) children: mutation spread, "
                        "shares of crossovers and newcomers, repeat threshold (default 0)")
    p.add_argument("--prefer-closed", action="store_true",
                   help="re-draw children cut by the box (kept if every re-draw is cut too)")
    p.add_argument("--screen", choices=("on", "off"), default="on",
                   help="the viability screen: re-draw empty, planar and look-alike children (default on)")
    p.add_argument("--similarity", type=finite_float, default=None, metavar="S",
                   help="fingerprints at least this similar (0..1) are repeats (default 0.9)")
    p.add_argument("--retries", type=int, default=None, metavar="R",
                   help="re-draws per description line (default 6)")
    p.add_argument("--allow-power", action="store_true",
                   help="the paper's future work: + - * / may mutate into ^")
    p.add_argument("--mutate-exponents", action="store_true",
                   help="the paper's future work: nodes inside exponents may mutate")
    p.add_argument("--cross-exponents", action="store_true",
                   help="the paper's future work: crossover may put subtrees into exponents")
    from workbench.cli.commands.parse import add_numbering_argument

    add_numbering_argument(p)
    p.add_argument("-o", "--output", required=True, metavar="NEXT",
                   help="equation-renderer file to write (atomically)")
    p.add_argument("--seed", type=random_seed, default=None, help="random seed (default: fresh, printed)")
    p.add_argument("--describe", default=None, metavar="LINES",
                   help="description lines separated by spaces, replacing the file's")
    p.add_argument("--rank", type=ranking_list, default=None, metavar="I,J,...",
                   help="build the description from this ranking (best first) instead")
    p.add_argument("--population", type=positive_int, default=None, metavar="N",
                   help="children to breed with --rank (default: as many as equations in FILE)")
    p.add_argument("--spread", type=finite_float, default=0.5,
                   help="numbers mutate by up to ±100·SPREAD %% (default 0.5)")
    p.add_argument("--constants", choices=("leaf", "name"), default="leaf",
                   help="a mutated constant changes at the chosen leaf only, or at every use of its "
                        "name (default leaf)")
    p.add_argument("--max-height", type=positive_int, default=17, help="bloat limit on tree height (default 17)")
    p.add_argument("--max-size", type=positive_int, default=512, help="bloat limit on tree size (default 512)")
    p.add_argument("--grid", type=positive_int, default=None, metavar="N",
                   help="grid line of the output (default: the input's, else 40)")
    p.add_argument("--domain", type=finite_float, nargs=6, default=None,
                   metavar=("XMIN", "XMAX", "YMIN", "YMAX", "ZMIN", "ZMAX"),
                   help="box for newcomers and blends (default: the input's, else ±29.5)")
    p.add_argument("--iso", type=finite_float, default=0.0, help="iso-value tau (default 0)")
    p.add_argument("--simplify", action="store_true", help="fold constants and drop identities in the output")
    p.add_argument("--lineage", default=None, metavar="OUT.json", help="write every child's lineage as JSON")
    from workbench.cli.options import add_memory_option

    add_memory_option(p)
    p.add_argument("-q", "--quiet", action="store_true", help="print nothing on success")
    add_ranking_options(p)
    p.set_defaults(func=run)


def read_generation(path: str, numbering: str = "auto"):
    """``(equations, description or None, grid or None, domain or None)`` of either file format.

    The format is told from the first line (:func:`ga.files.sniff_format`); ``numbering`` is
    :data:`ga.files.NUMBERINGS`' reading of the constant names.  Per-equation ``domain`` lines:
    :func:`equation_domains`.
    """
    from ga import files

    data = files.read_file(path, numbering=numbering)
    if isinstance(data, files.BreederFile):
        return list(data.equations), list(data.description), None, data.domain
    return list(data.equations), None, data.grid, data.domain


def equation_domains(path: str, numbering: str = "auto") -> list:
    """Each equation's own ``domain`` line (None where it has none) of either file format."""
    from ga import files

    data = files.read_file(path, numbering=numbering)
    return [data.domains[k] if k < len(data.domains) else None for k in range(len(data.equations))]


#: Grid line of a bred file when the input has none (the paper's figure 1 torus: 40³).
DEFAULT_GRID = 40


def _domain(d):
    from dsr import Domain
    from workbench.errors import WorkbenchError

    try:
        return Domain(d)
    except ValueError as exc:
        raise WorkbenchError(f"--domain: {exc}") from None


def write_equations(path, exprs, **options) -> None:
    """:func:`ga.files.write_equation_file`, a bad grid or domain reported as a one-line error."""
    from ga import files
    from workbench.errors import WorkbenchError

    try:
        files.write_equation_file(path, exprs, **options)
    except ValueError as exc:
        raise WorkbenchError(str(exc)) from None


def _initial(args, rng, seed) -> int:
    from ga import files
    from ga.operators import Limits
    from dsr import DEFAULT_DOMAIN
    from ga.random_trees import library_members, random_population

    domain = _domain(args.domain) if args.domain is not None else DEFAULT_DOMAIN
    n = args.population or 16
    from workbench.errors import WorkbenchError

    try:
        limits = Limits(max_height=args.max_height, max_size=args.max_size)
        domains = None
        if args.init == "library":
            # The classics verbatim, each in its own library box (issue 12): per-equation
            # domain lines; --domain is the file's box for newcomers bred later.
            members = library_members(n, rng, spread=args.spread, limits=limits,
                                      accept=_library_screen(args))
            exprs, domains = [e for e, _ in members], [d for _, d in members]
        else:
            plain = args.paper or not args.envelope
            exprs = random_population(n, rng, domain=domain, iso=args.iso, limits=limits,
                                      envelope=not plain, closed=not plain)
    except ValueError as exc:
        raise WorkbenchError(f"--init {args.init}: {exc}") from None
    write_equations(args.output, exprs, grid=args.grid or DEFAULT_GRID,
                    domain=None if args.domain is None else domain, domains=domains)
    if not args.quiet:
        print(f"wrote {n} {args.init} equations to {args.output} (seed {seed})")
    return 0


def run(args) -> int:
    import json

    import numpy as np

    from ga import files
    from ga.breeding import breed
    from ga.description import parse_breed_op
    from ga.operators import Limits
    from ga.ranking import describe_ranking
    from ga.simplification import simplify
    from ga.atomic import atomic_write_text
    from workbench.errors import WorkbenchError
    from workbench.cli.options import check_bounds

    if (args.file is None) == (args.init is None):
        raise WorkbenchError("give either FILE or --init library|random")
    # Checked here, not by argparse, so that the message names the option (not the input file).
    check_bounds(args, spread=(0, None))
    if args.grid is not None:
        check_bounds(args, grid=(2, 4096))
    from workbench import budget as _budget
    from workbench.cli.options import MAX_COUNT

    if args.population is not None:
        check_bounds(args, population=(1, MAX_COUNT))
    # The children (at most --max-size nodes each) and, with --grid, one voxel grid to test them.
    children = args.population or 1000
    need = 2 * _budget.population_bytes(children, args.max_size) + (
        _budget.voxel_bytes(args.grid) if args.grid else 0)
    _budget.Budget.from_args(args).check(
        need, f"{children} children of up to {args.max_size} nodes" + (f" tested on a {args.grid}^3 grid"
                                                                       if args.grid else ""),
        "ask for a smaller --population, --max-size or --grid")
    seed = args.seed
    if seed is None:
        seed = int(np.random.SeedSequence().entropy % (2**63))
        print(f"workbench breed: seed {seed}", file=sys.stderr)
    rng = np.random.default_rng(seed)
    if args.init is not None:
        return _initial(args, rng, seed)

    equations, description, grid, domain = read_generation(args.file, args.numbering)
    own_domains = equation_domains(args.file, args.numbering)
    if not equations:
        raise WorkbenchError(f"{args.file}: the file has no equations")

    if args.describe is not None and args.rank is not None:
        raise WorkbenchError("give either --describe or --rank, not both")
    if args.population is not None and args.rank is None:
        raise WorkbenchError("--population sets the number of children bred from --rank (or made by --init)")
    if args.describe is not None:
        import re

        # Each operation's column in the --describe string, so that errors point at it.
        description = [parse_breed_op(m.group(), n_equations=len(equations), path="--describe", line=1,
                                      column=m.start() + 1)
                       for m in re.finditer(r"\S+", args.describe)]
        if not description:
            raise WorkbenchError("--describe is empty; give description lines such as 'm1 c1,2'")
    elif args.rank is not None:
        bad = [r for r in args.rank if not 1 <= r <= len(equations)]
        if bad:
            raise WorkbenchError(f"--rank: no equation {bad[0]} in {args.file} (it has {len(equations)})")
        try:
            description = describe_ranking(args.rank, args.population or len(equations),
                                           tuned_ranking_params(args), rng)
        except ValueError as exc:
            raise WorkbenchError(f"--rank: {exc}") from None
    if description is None:
        raise WorkbenchError(f"{args.file} is an equation file without a breeder description: "
                       "give --rank I,J,... or --describe 'm1 c1,2'")
    if not description:
        raise WorkbenchError(f"{args.file}: the breeder description is empty")
    for k, op in enumerate(description, 1):
        # The file format allows any finite weight; the breeder only [0, 1].  Say which line.
        if op.weight is not None and not 0.0 <= op.weight <= 1.0:
            where = "--describe" if args.describe is not None else f"{args.file}: description line {k}"
            raise WorkbenchError(f"{where} ({op}): blend weight must lie in [0, 1], got {op.weight:g}")

    if args.domain is not None:
        domain = _domain(args.domain)
    from ga.random_trees import DEFAULT_DOMAIN

    box = domain if domain is not None else DEFAULT_DOMAIN
    # A child lives in its first parent's box (its own domain line, else the file's).
    parent_boxes = [own if own is not None else box for own in own_domains]
    try:
        limits = Limits(max_height=args.max_height, max_size=args.max_size)
        plain = args.paper or not args.envelope
        kwargs = dict(spread=_tuned(args)["spread"], constants=args.constants, limits=limits,
                      iso=args.iso, domain=box,
                      random_options={"envelope": False, "closed": False} if plain else None,
                      to_power=args.allow_power, in_exponents=args.mutate_exponents,
                      into_exponents=args.cross_exponents)
        screen, retries = make_screen(args, equations, parent_boxes, box, description)
        children = breed(equations, description, rng, screen=screen, retries=retries, **kwargs)
    except ValueError as exc:
        raise WorkbenchError(f"{args.file}: {exc}") from None
    child_boxes = [parent_boxes[c.lineage.parents[0] - 1] if c.lineage.parents else box
                   for c in children]

    exprs = [c.expr for c in children]
    if args.simplify:
        exprs = [simplify(e) for e in exprs]
    n = len(exprs)
    grid = grid if args.grid is None else args.grid
    write_equations(args.output, exprs, grid=grid or DEFAULT_GRID, domain=domain,
                    domains=None if all(b == box for b in child_boxes) else child_boxes)
    if args.lineage:
        record = {"seed": seed, "input": args.file,
                  "children": [dict(c.lineage.to_dict(), index=k) for k, c in enumerate(children, 1)]}
        atomic_write_text(args.lineage, json.dumps(record, indent=1, sort_keys=True) + "\n")
    if not args.quiet:
        for k, c in enumerate(children, 1):
            print(f"{k:4d}  {c.lineage}")
        redrawn = sum(c.lineage.retries for c in children)
        if screen is not None:
            print(f"screen: {redrawn} draw{'s' if redrawn != 1 else ''} refused "
                  f"({', '.join(f'{k} {v}' for k, v in screen.counters.items() if k in _RULES and v) or 'none'})")
        print(f"wrote {n} equations to {args.output}")
    return 0


_RULES = ("empty", "poles", "plane", "plane_render", "repeat", "debris", "fringes", "cut")


def _tuned(args) -> dict:
    """``workbench.evolve.session.diversity_settings`` of ``--diversity`` (paper mode: none)."""
    from workbench.errors import WorkbenchError
    from workbench.evolve.session import diversity_settings

    base = ranking_params(args)
    if args.paper:
        return {"ranking": {}, "spread": args.spread, "similarity": 0.9}
    try:
        return diversity_settings(args.diversity, base, args.spread,
                                  0.9 if getattr(args, "similarity", None) is None else args.similarity)
    except ValueError as exc:
        raise WorkbenchError(f"--diversity: {exc}") from None


def tuned_ranking_params(args):
    """:func:`ranking_params` with ``--paper`` (mutation and crossover only) or ``--diversity``."""
    from dataclasses import replace

    from workbench.errors import WorkbenchError
    from workbench.evolve.session import PAPER_RANKING

    base = ranking_params(args)
    try:
        if getattr(args, "paper", False):
            return replace(base, **PAPER_RANKING)
        return replace(base, **_tuned(args)["ranking"])
    except ValueError as exc:
        raise WorkbenchError(str(exc)) from None


def _library_screen(args):
    """``accept`` of :func:`ga.random_trees.library_members` for ``--init library``: the bred
    generations' viability screen, the classics as its known surfaces (None with --paper or
    --screen off: the variations as drawn)."""
    from ga import const, library
    from workbench.render.viability import Screen, ViabilityParams

    if args.paper or args.screen == "off":
        return None
    known = []
    for name in library.names():
        s = library.get(name)
        expr = s.expr if float(s.iso) == 0.0 else s.expr - const("tau", float(s.iso))
        known.append((f"library {name}", expr, s.domain))
    box = [None]
    screen = Screen(ViabilityParams(prefer_closed=args.prefer_closed, similarity=_tuned(args)["similarity"]),
                    lambda line: box[0], 0.0, known)

    def accept(expr, domain, line) -> bool:
        box[0] = domain
        if screen.check(expr, line) is not None:
            return False
        screen.take(expr, line)
        return True

    return accept


def make_screen(args, equations, boxes, box, description):
    """The viability screen of ``workbench breed`` and its retries (None, 0 with --paper)."""
    from workbench.errors import WorkbenchError
    from workbench.render.viability import Screen, ViabilityParams

    if args.paper or args.screen == "off":
        return None, 0
    options = {"prefer_closed": args.prefer_closed, "similarity": _tuned(args)["similarity"]}
    if args.retries is not None:
        options["retries"] = args.retries
    try:
        params = ViabilityParams(**options)
    except ValueError as exc:
        raise WorkbenchError(f"screen: {exc}") from None
    used = sorted({p for op in description for p in op.parents}) if args.rank is None else list(args.rank)
    known = [(f"parent {k}", equations[k - 1], boxes[k - 1]) for k in used if 1 <= k <= len(equations)]

    def domain_of(line: str):
        digits = "".join(ch for ch in line[1:].split(",")[0] if ch.isdigit())
        return boxes[int(digits) - 1] if digits else box

    return Screen(params, domain_of, float(args.iso), known), params.retries
