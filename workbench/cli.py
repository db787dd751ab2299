"""The ``workbench`` command line.

Subcommands are discovered from :mod:`workbench.commands` (one module each).  Every expected
failure – bad input files, bad arguments – is reported as one line on stderr with exit status 2,
never a traceback.
"""

from __future__ import annotations

import argparse
import importlib
import pkgutil
import sys

from . import __version__
from . import commands as _commands

__all__ = ["main", "build_parser", "CliError"]


class CliError(Exception):
    """An expected failure: printed as one line, exit status 2."""


_DESCRIPTION = """\
Breed implicit surfaces f(x,y,z) = tau and render them by Direct Surface Rendering (DSR).

Surfaces are written in the postfix notation of M. W. Jones, "Direct Surface Rendering of
General and Genetically Bred Implicit Surfaces": e.g. the unit sphere is
    xx*yy*+zz*+a1-     with constant a1 = 1.
"""

_EPILOG = """\
examples:
  workbench parse examples/data/paper_renderer.txt   show each equation in infix and postfix
  workbench render FILE -o sheet.png                 render every equation of a file (DSR)
  workbench demo                                     the whole workflow, headless

Run `workbench COMMAND --help` for the options of one command.
"""


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="workbench",
        description=_DESCRIPTION,
        epilog=_EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--version", action="version", version=f"workbench {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for info in sorted(pkgutil.iter_modules(_commands.__path__), key=lambda m: m.name):
        if info.name.startswith("_"):
            continue
        module = importlib.import_module(f"{_commands.__name__}.{info.name}")
        module.register(sub)
    return parser


def _one_line(exc: BaseException) -> str:
    return " ".join(str(exc).split()) or type(exc).__name__


def main(argv: list[str] | None = None) -> int:
    """Run the CLI; returns the exit status (0 ok, 1 check failed, 2 bad input)."""
    from ga.errors import FormatError  # light: ga is NumPy only

    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 0
    try:
        return int(args.func(args) or 0)
    except (CliError, FormatError, FileNotFoundError, IsADirectoryError, PermissionError) as exc:
        print(f"workbench {args.command}: error: {_one_line(exc)}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"workbench {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
