"""``workbench parse FILE`` – show every equation of a file in infix and postfix.

Reads an equation-renderer or a genetic-breeder file (told apart by its first line, see
:func:`ga.files.sniff_format`), prints a header line for the file, then for each equation its
size and height, the infix form (constants by value), the postfix form and its constants.  A
malformed file is one line on stderr naming file, line and column, and exit status 2.
"""

from __future__ import annotations

import os

from workbench.cli.sources import library_or_file

_HELP = "show each equation of an equation-renderer or genetic-breeder file (infix, postfix, size, height)"

_DESCRIPTION = """\
Read an equation-renderer or genetic-breeder file (the formats of Jones' paper, section 4; the
format is told from the first line unless --format says) and print, for each equation, its size
and height, its infix form (constants by value), its postfix form and its constants.  A malformed
file gives one line on stderr naming file, line and column, and exit status 2."""

_EPILOG = """\
examples:
  workbench parse examples/data/paper_renderer.txt
  workbench parse examples/data/paper_breeder.txt --format breeder
  workbench parse torus                  a library surface (`workbench library` lists them)
"""


def register(subparsers) -> None:
    import argparse

    parser = subparsers.add_parser(
        "parse",
        help=_HELP,
        description=_DESCRIPTION,
        epilog=_EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("file", metavar="FILE",
                        help="equation-renderer or genetic-breeder file, or a library name (torus)")
    parser.add_argument(
        "--format",
        choices=("auto", "renderer", "breeder"),
        default="auto",
        help="file format (default: auto, from the first line)",
    )
    add_numbering_argument(parser)
    parser.set_defaults(func=run)


#: What ``workbench parse`` says about each reading of the constant names.
_NUMBERING_TEXT = {
    "file": "constants numbered through the file (the paper's reading)",
    "equation": "constants numbered per equation from a1",
}


def add_numbering_argument(parser) -> None:
    """``--numbering file|equation|auto`` (``ga.files.NUMBERINGS``), for every command that
    reads equation-renderer or genetic-breeder files."""
    parser.add_argument(
        "--numbering", choices=("file", "equation", "auto"), default="auto",
        help="how constant names are read: numbered through the whole file as in the paper "
             "(breeder files from a0, renderer files from a1), per equation from a1, or auto "
             "(the reading under which every equation's constants are defined; the paper's "
             "when both are) (default: auto)")


def _domain_text(domain) -> str:
    return " ".join(f"[{lo:g}, {hi:g}]" for lo, hi in domain)


def run(args) -> int:

    from ga import files
    from ga.postfix import to_infix, to_postfix

    path = args.file
    if os.path.isdir(path):
        raise IsADirectoryError(f"{path} is a directory, expected an equation file")
    reader = {
        "auto": files.read_file,
        "renderer": files.read_equation_file,
        "breeder": files.read_breeder_file,
    }[args.format]
    if os.path.exists(path):
        f = reader(path, numbering=args.numbering)
    else:
        f = library_or_file(path)
    n = len(f.equations)
    if isinstance(f, files.EquationFile):
        print(
            f"{path}: equation-renderer file, grid {f.grid[0]}x{f.grid[1]}x{f.grid[2]}, "
            f"layout {f.layout[0]}x{f.layout[1]}, {n} equation{'s' if n != 1 else ''}"
        )
    else:
        ops = ", ".join(str(op) for op in f.description) or "none"
        print(
            f"{path}: genetic-breeder file, {n} equation{'s' if n != 1 else ''}, "
            f"next generation {len(f.description)}: {ops}"
        )
    print(f"numbering: {f.numbering} – {_NUMBERING_TEXT[f.numbering]}")
    if f.domain is not None:
        print(f"domain {_domain_text(f.domain)}")
    for k, expr in enumerate(f.equations, 1):
        print(f"equation {k}: size {expr.size}, height {expr.height}")
        own = f.domains[k - 1] if k - 1 < len(f.domains) else None
        if own is not None:
            print(f"  domain:    {_domain_text(own)}")
        print(f"  infix:     {to_infix(expr, values=True)}")
        print(f"  postfix:   {to_postfix(expr)}")
        constants = expr.constants
        if constants:
            print("  constants: " + ", ".join(f"{name} = {value!r}" for name, value in constants.items()))
    return 0
