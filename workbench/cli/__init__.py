"""The ``workbench`` command line.

Subcommands are discovered from :mod:`workbench.cli.commands` (one module each).  Every expected
failure – bad input files, bad arguments, a path that cannot be read or written, running out of
memory – is reported as one line on stderr with exit status 2, never a traceback
(``WORKBENCH_TRACEBACK=1`` shows it anyway).  Anything else is a bug and keeps its traceback.
"""

from __future__ import annotations

import argparse
import errno
import importlib
import os
import pkgutil
import re
import sys

from workbench import __version__
from workbench.errors import WorkbenchError
from workbench.cli import commands as _commands

__all__ = ["main", "build_parser"]


_DESCRIPTION = """\
Breed implicit surfaces f(x,y,z) = tau and render them by Direct Surface Rendering (DSR).

Surfaces are written in the postfix notation of M. W. Jones, "Direct Surface Rendering of
General and Genetically Bred Implicit Surfaces": e.g. the unit sphere is
    xx*yy*+zz*+a1-     with constant a1 = 1.
"""

_EPILOG = """\
examples:
  workbench demo -o /tmp/demo --no-interactive       the whole workflow, headless (start here)
  workbench parse examples/data/paper_renderer.txt   show each equation in infix and postfix
  workbench render FILE -o sheet.png                 render every equation of a file (DSR)
  workbench validate torus -o out/torus              DSR against VTK, with a report

the breeding loop of the paper (section 4), by hand:
  workbench breed --init library --population 20 -o gen0.txt --seed 1
  workbench render gen0.txt -o gen0.png              look, then rank the ones you like
  workbench select --rank 7,3,12 --from gen0.txt -o breed0.txt --seed 1
  workbench breed breed0.txt -o gen1.txt --seed 1    ... and again (or: workbench evolve)

Run `workbench COMMAND --help` for the options of one command.
Exit status: 0 success, 1 a check failed (validate, stress), 2 bad input (one line on stderr;
WORKBENCH_TRACEBACK=1 prints the traceback too), 130 interrupted.
"""


class _Parser(argparse.ArgumentParser):
    """argparse, with every float spelling accepted as a negative number.

    argparse takes ``-1e3``, ``-inf`` or ``-.5e-2`` after ``--iso`` or ``--domain`` for an
    option (its pattern knows only ``-12`` and ``-1.5``) and fails with "expected one argument".
    Subparsers inherit the class, so every command gets this.
    """

    def error(self, message):
        """One line, as for every other bad input (argparse prints the whole usage first,
        nine lines for ``breed``, which buries the message); ``--help`` has the usage."""
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self._negative_number_matcher = re.compile(
            r"^-(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?$|^-(inf|infinity|nan)$", re.IGNORECASE)


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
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


#: Argument names (``dest``) that are read, and files that are written, by some command.
_INPUT_ARGS = ("file", "source", "session")
_OUTPUT_ARGS = (("output", "-o"), ("screenshot", "--screenshot"), ("lineage", "--lineage"),
                ("failures", "--failures"))


def _check_overwrites(args) -> None:
    """Refuse an output that would replace an input (or another output of the same run).

    ``workbench render gen.txt -o gen.txt`` would otherwise replace the equations by a PNG, and
    ``workbench lineage s 1 -o s/session.json`` a session by a picture: atomically, but for good.
    """
    inputs = {}
    for name in _INPUT_ARGS:
        value = getattr(args, name, None)
        if isinstance(value, (str, os.PathLike)) and os.path.exists(value):
            inputs[os.path.realpath(value)] = os.fspath(value)
            if os.path.isdir(value):  # a session directory: its session.json is the input
                inputs[os.path.realpath(os.path.join(value, "session.json"))] = os.fspath(value)
    seen = {}
    for name, option in _OUTPUT_ARGS:
        value = getattr(args, name, None)
        if not isinstance(value, (str, os.PathLike)) or os.path.isdir(value):
            continue  # unset, or an output directory (validate, atlas, demo, accuracy)
        real = os.path.realpath(value)
        if real in inputs:
            raise WorkbenchError(f"{option} {os.fspath(value)} would overwrite the input {inputs[real]}; "
                           "choose another output file")
        if real in seen:
            raise WorkbenchError(f"{seen[real]} and {option} name the same file {os.fspath(value)}")
        seen[real] = option


def _one_line(exc: BaseException) -> str:
    if isinstance(exc, OSError) and exc.filename is not None and exc.strerror:
        # "[Errno 2] No such file or directory: 'x'" -> "x: No such file or directory"
        text = f"{os.fsdecode(exc.filename)}: {exc.strerror}"
        if exc.filename2 is not None:
            text += f" (and {os.fsdecode(exc.filename2)})"
    elif isinstance(exc, MemoryError):
        text = f"out of memory ({exc}); ask for a smaller image, grid or sample count" if str(exc) \
            else "out of memory; ask for a smaller image, grid or sample count"
    else:
        text = str(exc)
    return " ".join(text.split()) or type(exc).__name__


#: OSErrors that are the user's or the machine's, not the program's: a path that is missing, a
#: directory, unwritable, on a full or read-only disk.  Reported only when they name a file;
#: an OSError about no file is a bug and keeps its traceback.
_USER_ERRNOS = frozenset(
    getattr(errno, name) for name in (
        "ENOENT", "EEXIST", "EISDIR", "ENOTDIR", "EACCES", "EPERM", "EROFS", "ENOSPC", "EDQUOT",
        "ENAMETOOLONG", "ELOOP", "EFBIG", "EMFILE", "ENFILE", "EBUSY", "ETXTBSY", "EIO",
        "ENXIO", "ENODEV",
    ) if hasattr(errno, name)
)


def _is_user_error(exc: BaseException) -> bool:
    from ga.errors import FormatError  # light: ga is NumPy only

    if isinstance(exc, (WorkbenchError, FormatError, MemoryError)):
        return True
    if isinstance(exc, (FileNotFoundError, IsADirectoryError, NotADirectoryError, PermissionError)):
        return True  # kept wholesale (the CLI has always reported them), filename or not
    return isinstance(exc, OSError) and exc.filename is not None and exc.errno in _USER_ERRNOS


def main(argv: list[str] | None = None) -> int:
    """Run the CLI; returns the exit status (0 ok, 1 check failed, 2 bad input)."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 0
    try:
        _check_overwrites(args)
        return int(args.func(args) or 0)
    except Exception as exc:
        # WORKBENCH_TRACEBACK=1 shows the traceback of an expected failure too (debugging).
        if not _is_user_error(exc) or os.environ.get("WORKBENCH_TRACEBACK"):
            raise
        print(f"workbench {args.command}: error: {_one_line(exc)}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"workbench {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
