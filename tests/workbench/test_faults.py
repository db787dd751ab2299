"""Every fault one line (issue 16, parts 3, 4 and 8): each command through a list of injected
faults – ENOSPC, EPIPE, EACCES, EIO at open, write, rename and fsync – exits 2 with one line on
stderr, leaves no temporary file and its previous output byte for byte as it was.

Each command first runs once for real (its previous output); then, for every injection, the
same command runs again in-process with the fault raised by the first matching system call
after it starts.  The figures of the suite (attempts, refused, survived, bytes lost) are in
``docs/faults.md``.
"""

from __future__ import annotations

import builtins
import errno
import io
import os
from pathlib import Path

import numpy as np
import pytest

from workbench.cli import main

pytestmark = [pytest.mark.slow, pytest.mark.xdist_group("faults")]

DATA = Path(__file__).resolve().parents[2] / "examples" / "data"
ERRNOS = ("ENOSPC", "EPIPE", "EACCES", "EIO")
POINTS = ("open", "write", "rename", "fsync")
_WRITE_FLAGS = os.O_WRONLY | os.O_RDWR | os.O_CREAT


class _FailingFile:
    """A file object whose writes fail (what a full disk does to an open handle)."""

    def __init__(self, real, exc):
        self._real, self._exc = real, exc

    def write(self, *_):
        raise self._exc

    writelines = write

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self._real.close()

    def __getattr__(self, name):
        return getattr(self._real, name)


def _inject(monkeypatch, point: str, name: str) -> None:
    code = getattr(errno, name)

    def fault(filename=None):
        exc_type = {errno.EPIPE: BrokenPipeError, errno.EACCES: PermissionError}.get(code, OSError)
        return exc_type(code, os.strerror(code), *([filename] if filename is not None else []))

    if point == "open":
        real_open, real_os_open = builtins.open, os.open

        def fake_open(file, mode="r", *args, **kwargs):
            if any(c in mode for c in "wax+") and not isinstance(file, int):
                raise fault(os.fspath(file))
            return real_open(file, mode, *args, **kwargs)

        def fake_os_open(path, flags, *args, **kwargs):
            if flags & _WRITE_FLAGS:
                raise fault(os.fspath(path))
            return real_os_open(path, flags, *args, **kwargs)

        monkeypatch.setattr(builtins, "open", fake_open)
        monkeypatch.setattr(io, "open", fake_open)
        monkeypatch.setattr(os, "open", fake_os_open)
    elif point == "write":
        real_open, real_fdopen = builtins.open, os.fdopen

        def fake_open(file, mode="r", *args, **kwargs):
            handle = real_open(file, mode, *args, **kwargs)
            return _FailingFile(handle, fault()) if any(c in mode for c in "wax+") else handle

        def fake_fdopen(fd, mode="r", *args, **kwargs):
            handle = real_fdopen(fd, mode, *args, **kwargs)
            return _FailingFile(handle, fault()) if any(c in mode for c in "wax+") else handle

        def fake_write(fd, data):
            raise fault()

        monkeypatch.setattr(builtins, "open", fake_open)
        monkeypatch.setattr(io, "open", fake_open)
        monkeypatch.setattr(os, "fdopen", fake_fdopen)
        monkeypatch.setattr(os, "write", fake_write)
    elif point == "rename":
        def fake_replace(src, dst, *args, **kwargs):
            raise fault(os.fspath(src))

        monkeypatch.setattr(os, "replace", fake_replace)
        monkeypatch.setattr(os, "rename", fake_replace)
    else:
        def fake_fsync(fd):
            raise fault()

        monkeypatch.setattr(os, "fsync", fake_fsync)


def _snapshot(root: Path) -> dict[str, bytes]:
    out = {}
    for path in sorted(root.rglob("*")):
        if path.is_file():
            out[str(path.relative_to(root))] = path.read_bytes()
    return out


def _temporaries(root: Path) -> list[str]:
    return [str(p) for p in root.rglob("*") if p.is_file() and (p.name.endswith(".tmp") or ".part-" in p.name
                                                                 or p.name == ".workbench.lock")]


# -- the commands: (argv builder, what it reads) -------------------------------------------------
def _setup(tmp: Path) -> dict:
    eq = tmp / "in" / "two.txt"
    eq.parent.mkdir()
    eq.write_text("20 20 20\n1 2\n1\n25\nxx*yy*+zz*+a1-\n1\n16\nxx*yy*+zz*+a2-\n")
    vol = tmp / "in" / "ball.npy"
    g = np.linspace(-1, 1, 16)
    np.save(vol, (g[:, None, None] ** 2 + g[None, :, None] ** 2 + g[None, None, :] ** 2).astype(np.float32))
    out = tmp / "out"
    out.mkdir()
    return {"eq": str(eq), "vol": str(vol), "out": out}


def _commands(files) -> dict:
    o = files["out"]
    breeder = str(DATA / "paper_breeder.txt")
    return {
        "render": ["render", files["eq"], "-o", str(o / "sheet.png"), "--size", "24", "-q"],
        "render-volume": ["render", files["vol"], "--iso", "0.5", "-o", str(o / "ball.png"), "--size", "24", "-q"],
        "breed": ["breed", breeder, "-o", str(o / "next.txt"), "--seed", "1", "-q"],
        "select": ["select", "--rank", "1", "--from", files["eq"], "-o", str(o / "sel.txt"), "--seed", "1", "-q"],
        "atlas": ["atlas", "--from", "torus", "--count", "{count}", "-o", str(o / "atlas"), "--size", "16",
                  "--grid", "8", "--sheet", "2x2", "-q"],
        "demo": ["demo", "-o", str(o / "demo"), "--generations", "0", "--population", "4", "--grid", "8",
                 "--no-interactive"],
        "lineage": ["lineage", str(o / "demo" / "session"), "1", "-o", str(o / "lineage.png"), "--thumb", "16"],
        "validate": ["validate", "sphere", "-o", str(o / "validate"), "--grid", "12", "--size", "32"],
        "accuracy": ["accuracy", "-o", str(o / "accuracy"), "--surfaces", "sphere", "--grids", "8", "--size", "16",
                     "--repeats", "1", "--warmup", "0", "--sample-distances", "0.5", "--levels", "4", "--no-vtk",
                     "--quiet"],
    }


@pytest.fixture(scope="module")
def figures():
    """``validate``'s side-by-side figure drawn once per result, not once per injection.

    Matplotlib draws it into memory (no file is opened, renamed or synced: no injection point)
    before the first write, and it took most of each of the 16 ``validate`` cases (about 1 s of
    CPU each); every case still runs the command and all of its writes.
    """
    import json

    from workbench.vtk import validate

    real = validate.side_by_side_figure
    drawn = {}

    def once(result):
        # What the figure shows: the report without its timings, which differ run to run.
        report = dict(validate.report_dict(result), timings_s=None)
        key = json.dumps(report, sort_keys=True, default=str)
        if key not in drawn:
            drawn[key] = real(result)
        return drawn[key]

    patch = pytest.MonkeyPatch()
    patch.setattr(validate, "side_by_side_figure", once)
    yield drawn
    patch.undo()


@pytest.fixture(scope="module")
def prepared(tmp_path_factory, figures):
    tmp = tmp_path_factory.mktemp("faults")
    files = _setup(tmp)
    commands = _commands(files)
    for name in ("render", "render-volume", "breed", "select", "demo", "lineage", "validate", "accuracy"):
        assert main(commands[name]) in (0, 1), name  # validate may fail a threshold: still its output
    assert main([a.replace("{count}", "4") for a in commands["atlas"]]) == 0
    return files, commands


@pytest.mark.parametrize("point", POINTS)
@pytest.mark.parametrize("name", ERRNOS)
@pytest.mark.parametrize("command", ["render", "render-volume", "breed", "select", "atlas", "demo", "lineage",
                                     "validate", "accuracy"])
def test_every_command_survives_every_fault(prepared, command, name, point, monkeypatch, capsys):
    files, commands = prepared
    out = files["out"]
    argv = [a.replace("{count}", "6") for a in commands[command]]
    if command == "accuracy":
        argv = ["accuracy", "-o", str(out / "accuracy"), "--replot"]
    before = _snapshot(out)
    capsys.readouterr()
    with monkeypatch.context() as m:
        _inject(m, point, name)
        code = main(argv)
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2, (argv, err)
    assert len(err) == 1 and err[0].startswith(f"workbench {argv[0]}: error: "), err
    assert "Traceback" not in err[0] and "Errno" not in err[0]
    assert _temporaries(out) == []
    after = _snapshot(out)
    lost = {k for k in before if after.get(k) != before[k]}
    # New files may have appeared (an atlas's new tiles before the fault); none may change.
    assert lost == set(), lost
