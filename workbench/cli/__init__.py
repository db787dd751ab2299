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
#: Files a command writes into its output directory (-o DIR), by command.
_DIRECTORY_OUTPUTS = {
    "validate": ("validate.png", "report.json", "report.md"),
    "accuracy": ("accuracy.csv", "accuracy.md", "accuracy.png"),
}
#: Commands whose -o DIR is theirs alone: no input may live inside it.
_OWNED_DIRECTORIES = ("atlas", "demo")


def _stat(path):
    try:
        return os.stat(path)
    except (OSError, ValueError):
        return None


def _inputs(args) -> list[tuple[str, os.stat_result]]:
    """``(shown name, stat)`` of every file the command reads, data files behind headers included."""
    found = []
    for name in _INPUT_ARGS:
        value = getattr(args, name, None)
        if not isinstance(value, (str, os.PathLike)):
            continue
        value = os.fspath(value)
        st = _stat(value)
        if st is None:
            continue
        found.append((value, st))
        if os.path.isdir(value):  # a session directory: its session.json is the input
            inner = os.path.join(value, "session.json")
            if _stat(inner) is not None:
                found.append((inner, _stat(inner)))
        else:
            from workbench.vtk.volume_headers import data_files  # light: no VTK

            for data in data_files(value):
                if _stat(data) is not None:
                    found.append((f"{data} (the data file of {value})", _stat(data)))
    return found


def _check_overwrites(args) -> None:
    """Refuse an output that is the same file as an input (or another output), or not a file.

    ``workbench render gen.txt -o gen.txt`` would otherwise replace the equations by a PNG,
    ``render d.mhd -o d.raw`` the volume's own data file, ``atlas --from D/sheet-0001.txt -o D``
    its own source, and ``-o /dev/null`` (as root) the system's device by a regular file.  Files
    are compared by :func:`os.path.samestat` (device and inode), which also sees through bind
    mounts and hard links, where comparing real paths does not.
    """
    import stat

    inputs = _inputs(args)
    seen = []
    for name, option in _OUTPUT_ARGS:
        value = getattr(args, name, None)
        if not isinstance(value, (str, os.PathLike)):
            continue
        value = os.fspath(value)
        st = _stat(value)
        if st is not None and stat.S_ISDIR(st.st_mode):
            _check_directory_output(args, option, value, inputs)
            continue  # an output directory (validate, atlas, demo, accuracy)
        if st is not None and not stat.S_ISREG(st.st_mode):
            raise WorkbenchError(f"{option} {value} exists and is not a regular file (a device, FIFO or "
                                 "socket); it would be replaced: choose a file name")
        if st is not None:
            for shown, ist in inputs:
                if os.path.samestat(st, ist):
                    raise WorkbenchError(f"{option} {value} would overwrite the input {shown}; "
                                         "choose another output file")
        key = (os.path.realpath(os.path.dirname(os.path.abspath(value))), os.path.basename(value))
        for other, other_key, other_st in seen:
            if key == other_key or (st is not None and other_st is not None and os.path.samestat(st, other_st)):
                raise WorkbenchError(f"{other} and {option} name the same file {value}")
        seen.append((option, key, st))


def _check_directory_output(args, option: str, directory: str, inputs) -> None:
    command = getattr(args, "command", None)
    dst = _stat(directory)
    for shown, ist in inputs:
        path = shown.split(" (the data file of ")[0]
        if command in _OWNED_DIRECTORIES:
            parent = os.path.dirname(os.path.abspath(path))
            while True:  # is the input inside the output directory (by inode, not by name)?
                pst = _stat(parent)
                if pst is not None and os.path.samestat(pst, dst):
                    raise WorkbenchError(f"{option} {directory} holds the input {shown}, which the {command} "
                                         "would rewrite; copy the input out or choose another directory")
                up = os.path.dirname(parent)
                if up == parent:
                    break
                parent = up
        for written in _DIRECTORY_OUTPUTS.get(command, ()):
            wst = _stat(os.path.join(directory, written))
            if wst is not None and os.path.samestat(wst, ist):
                raise WorkbenchError(f"{option} {directory}: its {written} is the input {shown}; "
                                     "choose another output directory")


def _one_line(exc: BaseException, args=None) -> str:
    if isinstance(exc, OSError) and exc.filename is None and exc.errno in _MACHINE_ERRNOS:
        # Raised through an open handle (write, fsync): the command's outputs are what it writes.
        outputs = [os.fspath(getattr(args, n)) for n, _ in _OUTPUT_ARGS
                   if isinstance(getattr(args, n, None), (str, os.PathLike))]
        text = (exc.strerror or os.strerror(exc.errno)) + (f" (writing {', '.join(outputs)})" if outputs else "")
    elif isinstance(exc, OSError) and exc.filename is not None and exc.strerror:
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
        "ENXIO", "ENODEV", "EPIPE", "EBADF",
    ) if hasattr(errno, name)
)

#: Faults of the machine rather than of the program, reported in one line even when the OSError
#: names no file (a full disk while writing through an open handle, an I/O error at fsync).
_MACHINE_ERRNOS = frozenset(
    getattr(errno, name) for name in ("ENOSPC", "EDQUOT", "EIO", "EROFS", "EFBIG", "EPIPE", "EACCES", "EPERM")
    if hasattr(errno, name)
)


class _GuardedStream:
    """stdout whose write errors name it: "stdout: Broken pipe", not a traceback about nothing.

    ``workbench parse F | head -1`` closes the pipe, ``> /dev/full`` fills no disk, and a closed
    descriptor 1 (``>&-``) leaves Python no stdout at all; each is then one line on stderr.
    """

    def __init__(self, stream):
        self._stream = stream

    def _fault(self, exc: OSError):
        kind = BrokenPipeError if exc.errno == errno.EPIPE else OSError
        return kind(exc.errno, exc.strerror or os.strerror(exc.errno or 0), "stdout")

    def write(self, text):
        if self._stream is None:
            raise OSError(errno.EBADF, "closed (file descriptor 1 is not open)", "stdout")
        try:
            return self._stream.write(text)
        except OSError as exc:
            raise self._fault(exc) from None

    def flush(self):
        if self._stream is None:
            return
        try:
            self._stream.flush()
        except OSError as exc:
            raise self._fault(exc) from None

    def isatty(self):
        return self._stream is not None and self._stream.isatty()

    def __getattr__(self, name):
        if self._stream is None:
            raise AttributeError(name)
        return getattr(self._stream, name)


def _silence_stdout() -> None:
    # After a broken pipe, the interpreter's own flush at exit would print "Exception ignored".
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, 1)
        os.close(devnull)
    except OSError:
        pass


def _is_user_error(exc: BaseException) -> bool:
    from ga.errors import FormatError  # light: ga is NumPy only

    if isinstance(exc, (WorkbenchError, FormatError, MemoryError)):
        return True
    if isinstance(exc, (FileNotFoundError, IsADirectoryError, NotADirectoryError, PermissionError)):
        return True  # kept wholesale (the CLI has always reported them), filename or not
    if isinstance(exc, OSError) and exc.filename is None and exc.errno in _MACHINE_ERRNOS:
        return True
    return isinstance(exc, OSError) and exc.filename is not None and exc.errno in _USER_ERRNOS


def main(argv: list[str] | None = None) -> int:
    """Run the CLI; returns the exit status (0 ok, 1 check failed, 2 bad input)."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 0
    guarded = not isinstance(sys.stdout, _GuardedStream)
    if guarded:
        original, sys.stdout = sys.stdout, _GuardedStream(sys.stdout)
    try:
        _check_overwrites(args)
        status = int(args.func(args) or 0)
        sys.stdout.flush()  # inside the try: a full or closed stdout is reported, not lost
        return status
    except Exception as exc:
        # WORKBENCH_TRACEBACK=1 shows the traceback of an expected failure too (debugging).
        if not _is_user_error(exc) or os.environ.get("WORKBENCH_TRACEBACK"):
            raise
        if isinstance(exc, OSError) and exc.errno == errno.EPIPE and exc.filename == "stdout":
            _silence_stdout()
        print(f"workbench {args.command}: error: {_one_line(exc, args)}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"workbench {args.command}: interrupted", file=sys.stderr)
        return 130
    finally:
        if guarded:
            sys.stdout = original


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
