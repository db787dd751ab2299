"""The attempts of issue 16, each a test: requests bounded before work (with RSS and time
measured in a child process at the edge of the budget), volume files that used to abort the
process, outputs that used to destroy inputs or devices, faults that used to be tracebacks,
work out of proportion to the answer, concurrent writers and the Dask path.

The slow ones carry the ``slow`` marker (``make test`` runs them).
"""

from __future__ import annotations

import gzip
import json
import os
import socket
import stat
import subprocess
import sys
import threading
import time
import zlib
from pathlib import Path

import numpy as np
import pytest

from ga import library
from workbench import budget
from workbench.cli import main

ROOT = Path(__file__).resolve().parents[2]
DATA = ROOT / "examples" / "data"
SPHERE = "20 20 20\n1 1\n1\n100\nxx*yy*+zz*+a1-\n"


def _one_error(capsys, argv, code=2) -> str:
    assert main(argv) == code
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    assert err[0].startswith(f"workbench {argv[0]}: error: ") and "Traceback" not in err[0]
    return err[0]


# =============================================================================================
# 1. one budget, checked before work: the edge, with RSS and time measured in a child
# =============================================================================================
_CHILD = """
import importlib, json, sys, time
import numpy, tqdm, workbench.render  # imports are not the request's
from workbench.cli import build_parser, main
build_parser()  # imports every command module (compiled anew where bytecode is not cached)
for name in filter(None, sys.argv[2].split(",")):  # the command's heavy imports (VTK, PyVista)
    importlib.import_module(name)
t0, c0 = time.perf_counter(), time.process_time()
code = main(sys.argv[3:])
seconds, cpu = time.perf_counter() - t0, time.process_time() - c0
# The peak of this process's own memory (VmHWM): getrusage's ru_maxrss keeps the peak of the
# process that forked it (pytest's hundreds of MB) across exec, which hides the child's.
with open("/proc/self/status") as fh:
    peak = next(int(line.split()[1]) * 1024 for line in fh if line.startswith("VmHWM:"))
with open(sys.argv[1], "w") as fh:
    json.dump({"code": code, "seconds": seconds, "cpu": cpu, "rss": peak}, fh)
"""


def _child(tmp_path, argv, preload=(), env=None) -> dict:
    report = tmp_path / f"report-{time.monotonic_ns()}.json"
    env = dict(os.environ, PYTHONPATH=str(ROOT), **(env or {}))
    run = subprocess.run([sys.executable, "-c", _CHILD, str(report), ",".join(preload), *argv], env=env,
                         capture_output=True, text=True, timeout=300)
    assert run.returncode in (0, 1, 2), run.stderr
    out = json.loads(report.read_text())
    out["stderr"] = run.stderr.strip().splitlines()
    return out


class _Reached(Exception):
    """The command got past its budget check (raised instead of doing the work)."""


def _needs(monkeypatch, argv, first=False) -> int:
    """The largest estimate the command checks for ``argv`` (recorded, nothing run).

    ``first``: stop at the command's first own check (a volume file's header check comes before
    it), for commands that check their budget once, before any work, so that nothing after the
    check needs patching.
    """
    seen = []
    real = budget.Budget.check

    def spy(self, need, what, advice):
        seen.append(int(need))
        real(self, need, what, advice)
        if first and sys._getframe(1).f_globals["__name__"] != "workbench.vtk.volume_headers":
            raise _Reached()

    def reached(*args, **kwargs):
        raise _Reached()

    import importlib

    # Imported before anything is patched, so that no module binds a patched name for good.
    for module in ("workbench.cli.options", "workbench.cli.commands.render", "workbench.cli.commands.atlas",
                   "ga.files", "ga.breeding", "workbench.studies.analytic", "workbench.studies.atlas",
                   "workbench.evolve.session", "workbench.evolve.demo"):
        importlib.import_module(module)
    with monkeypatch.context() as m:
        m.setattr(budget.Budget, "check", spy)
        for module in ("workbench.cli.options", "workbench.cli.commands.render", "workbench.cli.commands.atlas"):
            m.setattr(f"{module}.executor_from_args", reached)
        m.setattr("ga.files.write_breeder_file", reached)
        m.setattr("ga.breeding.breed", reached)
        m.setattr("workbench.studies.analytic.render_analytic", reached)
        try:
            main(argv + ["--max-memory", "1P"])
        except _Reached:
            pass
    assert seen, argv
    return max(seen)


@pytest.fixture(scope="module")
def inputs(tmp_path_factory):
    d = tmp_path_factory.mktemp("inputs")
    (d / "sphere.txt").write_text(SPHERE)
    g = np.linspace(-1, 1, 64)
    np.save(d / "ball.npy", (g[:, None, None] ** 2 + g[None, :, None] ** 2 + g[None, None, :] ** 2))
    return d


_EDGE = {
    "render": lambda d, o: ["render", str(d / "sphere.txt"), "-o", str(o / "s.png"), "--size", "600",
                            "--samples", "8", "-q"],
    "render-volume": lambda d, o: ["render", str(d / "ball.npy"), "--iso", "0.5", "-o", str(o / "b.png"),
                                   "--size", "500", "--samples", "4", "-q"],
    "atlas": lambda d, o: ["atlas", "--from", "torus", "--count", "4", "-o", str(o / "atlas"), "--size", "200",
                           "--grid", "60", "--sheet", "2x2", "-q"],
    "select": lambda d, o: ["select", "--rank", "1", "--from", str(d / "sphere.txt"), "-o", str(o / "b.txt"),
                            "--population", "40000", "--seed", "1", "-q"],
    "breed": lambda d, o: ["breed", "--init", "random", "--population", "500", "-o", str(o / "g.txt"),
                           "--seed", "1", "-q"],
    "stress": lambda d, o: ["stress", "--count", "8", "--grid", "12", "--size", "24", "--quiet"],
}


@pytest.mark.slow
@pytest.mark.parametrize("command", list(_EDGE))
def test_just_under_the_budget_runs_and_just_over_is_refused_at_once(command, inputs, tmp_path, monkeypatch):
    argv = _EDGE[command](inputs, tmp_path)
    need = _needs(monkeypatch, argv)
    over = _child(tmp_path, argv + ["--max-memory", str(need - 1)])
    assert over["code"] == 2 and len(over["stderr"]) == 1, over
    assert "over the memory limit" in over["stderr"][0]
    assert over["seconds"] < 0.5  # from the request alone: nothing read, voxelised or rendered
    under = _child(tmp_path, argv + ["--max-memory", str(need)])
    assert under["code"] in (0, 1), under  # stress exits 1 when a tree fails a check: it ran
    # The estimate is honest: the peak RSS of the run (the child's own, VmHWM) stays within it
    # plus the interpreter that no estimate counts (numba's LLVM and the kernels it loads).
    assert under["rss"] <= need + budget.BASELINE_BYTES, (under["rss"], over["rss"], need)


@pytest.fixture(scope="module")
def session(tmp_path_factory):
    """A two-generation session of four surfaces (for ``lineage``)."""
    from workbench.evolve.session import Session, SessionParams

    d = tmp_path_factory.mktemp("session") / "session"
    s = Session.from_library(["sphere", "torus", "heart", "ellipsoid"], params=SessionParams(population=4, grid=12),
                             seed=3, directory=d)
    s.set_ranking([0, 1])
    s.breed()
    s.save()
    return d


_OFFSCREEN = {"WORKBENCH_EVOLVE_OFFSCREEN": "1"}  # the window renders one frame and closes
_VTK = ("vtk", "pyvista")

#: The commands that check their budget once, before any work: (argv, heavy imports, environment).
_EDGE_ONCE = {
    "demo": (lambda d, s, o: ["demo", "-o", str(o / "demo"), "--generations", "0", "--population", "4",
                              "--grid", "8", "--no-interactive"],
             _VTK + ("workbench.evolve.demo", "workbench.vtk.validate", "workbench.vtk.export"), {}),
    "validate": (lambda d, s, o: ["validate", "sphere", "-o", str(o / "v"), "--grid", "24", "--size", "64"],
                 _VTK + ("workbench.vtk.validate",), {}),
    "validate-volume": (lambda d, s, o: ["validate", str(d / "ball.npy"), "--iso", "0.5", "-o", str(o / "v"),
                                         "--size", "64"], _VTK + ("workbench.vtk.validate",), {}),
    "inspect": (lambda d, s, o: ["inspect", "torus", "--grid", "24", "--size", "64", "--screenshot",
                                 str(o / "i.png")], _VTK + ("workbench.vtk.inspect",), {}),
    "accuracy": (lambda d, s, o: ["accuracy", "-o", str(o / "acc"), "--surfaces", "sphere", "--grids", "12",
                                  "--size", "32", "--repeats", "1", "--warmup", "0", "--sample-distances", "0.5",
                                  "--levels", "4", "--quiet"], _VTK + ("workbench.studies.accuracy",), {}),
    "lineage": (lambda d, s, o: ["lineage", str(s), "1", "-o", str(o / "l.png"), "--thumb", "32"],
                ("workbench.evolve.lineage",), {}),
    "evolve": (lambda d, s, o: ["evolve", "--population", "4", "--grid", "12", "--tile", "40", "--window",
                                "160x80", "--session", str(o / "s")], _VTK + ("workbench.evolve.gui",), _OFFSCREEN),
    "export": (lambda d, s, o: ["export", "torus", "-o", str(o / "t.stl"), "--grid", "24"],
               _VTK + ("workbench.vtk.export", "workbench.vtk.volume_io", "workbench.vtk.validate"), {}),
}


@pytest.mark.slow
@pytest.mark.parametrize("command", list(_EDGE_ONCE))
def test_every_other_command_runs_just_under_its_budget(command, inputs, session, tmp_path, monkeypatch):
    build, preload, env = _EDGE_ONCE[command]
    argv = build(inputs, session, tmp_path)
    for key, value in env.items():
        monkeypatch.setenv(key, value)
    need = _needs(monkeypatch, argv, first=True)
    over = _child(tmp_path, argv + ["--max-memory", str(need - 1)], preload, env)
    assert over["code"] == 2 and len(over["stderr"]) == 1, over
    assert "over the memory limit" in over["stderr"][0]
    assert over["cpu"] < 0.5  # from the request alone (CPU time: the machine may be shared)
    under = _child(tmp_path, argv + ["--max-memory", str(need)], preload, env)
    assert under["code"] in (0, 1), under  # validate exits 1 when a threshold fails: it ran
    assert under["rss"] <= need + budget.BASELINE_BYTES, (under["rss"], over["rss"], need)


@pytest.mark.parametrize("argv, what", [
    (["render", "{sphere}", "-o", "{o}/s.png", "--size", "2000", "--samples", "256", "-q"], "38.5 GiB"),
    (["render", "{sphere}", "-o", "{o}/s.png", "--size", "16384", "-q"], "GiB"),
    (["render", "{sphere}", "-o", "{o}/s.png", "--grid", "1600", "-q"], "30.6 GiB"),
    (["demo", "-o", "{o}/demo", "--grid", "5000", "--no-interactive"], "TiB"),
    (["atlas", "--from", "torus", "--count", "100", "--grid", "1000", "-o", "{o}/a"], "GiB"),
    (["atlas", "--from", "torus", "--count", "10000", "--size", "4000", "--sheet", "100x100", "-o", "{o}/a"],
     "TiB"),
    (["validate", "torus", "--grid", "1024", "-o", "{o}/v"], "GiB"),
    (["inspect", "torus", "--grid", "1024", "--screenshot", "{o}/i.png"], "GiB"),
    (["accuracy", "-o", "{o}/acc", "--grids", "2000", "--no-vtk"], "GiB"),
    (["breed", "--init", "random", "--population", "999999", "--max-size", "100000", "-o", "{o}/g.txt"], "TiB"),
    (["stress", "--count", "100", "--grid", "2048"], "GiB"),
])
def test_the_issues_requests_are_refused_before_any_work(argv, what, inputs, tmp_path, capsys):
    argv = [a.format(sphere=inputs / "sphere.txt", o=tmp_path) for a in argv]
    _one_error(capsys, argv + ["--max-memory", "8G"])  # the command's imports, once
    t0 = time.perf_counter()
    line = _one_error(capsys, argv + ["--max-memory", "8G"])
    assert time.perf_counter() - t0 < 1.0
    assert "needs" in line and what in line and "8.0 GiB (--max-memory 8G)" in line
    assert not any(p.is_file() for p in tmp_path.rglob("*"))


def test_the_default_limit_is_a_share_of_available_memory_and_sizes_parse():
    b = budget.Budget.from_option(None)
    assert 0 < b.limit <= budget.available_memory() and "available" in b.origin
    assert budget.parse_size("2G") == 2 * 2**30 and budget.parse_size("512M") == 512 * 2**20
    assert budget.parse_size("1.5GiB") == 3 * 2**29 and budget.parse_size("300kb") == 300 * 1024
    for bad in ("", "G", "-1G", "2X", "0", "1e9", "nan"):
        with pytest.raises(ValueError):
            budget.parse_size(bad)


def test_a_bad_max_memory_is_an_argparse_error(capsys):
    with pytest.raises(SystemExit) as exit_:
        main(["render", "x.txt", "-o", "x.png", "--max-memory", "lots"])
    assert exit_.value.code == 2
    assert "--max-memory" in capsys.readouterr().err


def test_counts_are_bounded(capsys, tmp_path):
    assert "--count must be between 1 and 999999" in _one_error(
        capsys, ["atlas", "--from", "torus", "--count", str(10**12), "--limit", "1", "-o", str(tmp_path / "a")])
    assert "--population must be between" in _one_error(
        capsys, ["breed", "--init", "random", "--population", str(10**7), "-o", str(tmp_path / "g.txt")])
    assert "--count must be <= 999999" in _one_error(capsys, ["stress", "--count", str(10**7)])


# =============================================================================================
# 2. volume files read within the budget
# =============================================================================================
def _hostile_volumes(d: Path) -> dict[str, Path]:
    head = b"NRRD0004\ntype: float\ndimension: 3\nsizes: 2000 2000 2000\n"
    files = {
        "ascii.nrrd": head + b"encoding: ascii\n\n1 2 3\n",
        "gzip.nrrd": head + b"encoding: gzip\n\n" + gzip.compress(b"\0" * 100),
        "short-gzip.nrrd": head.replace(b"2000 2000 2000", b"100 100 100") + b"encoding: gzip\n\n"
        + gzip.compress(b"\0" * 100),
        "ascii.vti": (b'<?xml version="1.0"?>\n<VTKFile type="ImageData" version="0.1">\n'
                      b'<ImageData WholeExtent="0 1999 0 1999 0 1999" Origin="0 0 0" Spacing="1 1 1">\n'
                      b'<Piece Extent="0 1999 0 1999 0 1999"><PointData Scalars="s">\n'
                      b'<DataArray type="Float32" Name="s" format="ascii">1 2 3</DataArray>\n'
                      b'</PointData></Piece></ImageData></VTKFile>\n'),
        "short-ascii.vti": (b'<?xml version="1.0"?>\n<VTKFile type="ImageData" version="0.1">\n'
                            b'<ImageData WholeExtent="0 9 0 9 0 9" Origin="0 0 0" Spacing="1 1 1">\n'
                            b'<Piece Extent="0 9 0 9 0 9"><PointData Scalars="s">\n'
                            b'<DataArray type="Float32" Name="s" format="ascii">1 2 3</DataArray>\n'
                            b'</PointData></Piece></ImageData></VTKFile>\n'),
        "empty.vti": b"",
        "hostile.vti": b'<?xml version="1.0"?>\n<VTKFile type="ImageData"><ImageData WholeExtent="0 1 0 1">',
        "not-xml.vti": b'<?xml version="1.0"?>\n<VTKFile type="ImageData"><<<>>>&&&',
    }
    body = zlib.compress(b"\0" * 10)
    files["zlib-2000.mha"] = (b"ObjectType = Image\nNDims = 3\nDimSize = 2000 2000 2000\nElementType = MET_FLOAT\n"
                              b"CompressedData = True\nCompressedDataSize = %d\nElementDataFile = LOCAL\n" % len(body)
                              + body)
    body = zlib.compress(b"\1" * 40)
    files["zlib-1000-72.mha"] = (b"ObjectType = Image\nNDims = 3\nDimSize = 1000 1000 1000\nElementType = MET_UCHAR\n"
                                 b"CompressedData = True\nCompressedDataSize = %d\nElementDataFile = LOCAL\n"
                                 % len(body) + body)
    out = {}
    for name, data in files.items():
        (d / name).write_bytes(data)
        out[name] = d / name
    return out


_LOOP = """
import sys
from workbench.cli import main
codes = [main(["render", path, "--iso", "0.5", "-o", sys.argv[1], "-q", "--max-memory", "12G"]) for path in sys.argv[2:]]
print(" ".join(map(str, codes)))
"""


@pytest.mark.slow
def test_volume_files_that_aborted_the_process_are_refused_in_one_line_each(tmp_path):
    files = _hostile_volumes(tmp_path)
    out = tmp_path / "out.png"
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    env.pop("WORKBENCH_TRACEBACK", None)
    run = subprocess.run([sys.executable, "-c", _LOOP, str(out), *map(str, files.values())], env=env,
                         capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stderr  # the process survived every file (no abort, exit 134)
    assert run.stdout.split() == ["2"] * len(files)
    lines = run.stderr.strip().splitlines()
    assert len(lines) == len(files), lines  # one line per file: no VTK log lines
    for line, (name, path) in zip(lines, files.items()):
        assert line.startswith(f"workbench render: error: {path}"), (name, line)
    by_name = dict(zip(files, lines))
    assert "needs 89.4 GiB" in by_name["ascii.nrrd"] and "needs 89.4 GiB" in by_name["zlib-2000.mha"]
    assert "needs 89.4 GiB" in by_name["gzip.nrrd"] and "needs 89.4 GiB" in by_name["ascii.vti"]
    assert "holds only 40" in by_name["zlib-1000-72.mha"]  # rendered garbage with exit 0 before
    assert "holds only 3" in by_name["short-ascii.vti"]
    assert not out.exists()


def test_header_checks_accept_real_volumes_and_name_the_declared_size(tmp_path):
    from workbench.vtk.volume_headers import check_volume_file

    g = np.arange(30 * 20 * 10, dtype=np.float32).reshape(30, 20, 10)
    np.save(tmp_path / "v.npy", g)
    assert check_volume_file(tmp_path / "v.npy", 2**30) == (6000, 4)
    head = b"NRRD0004\ntype: float\ndimension: 3\nsizes: 10 20 30\nencoding: gzip\n\n"
    (tmp_path / "v.nrrd").write_bytes(head + gzip.compress(g.tobytes()))
    assert check_volume_file(tmp_path / "v.nrrd", 2**30) == (6000, 4)
    (tmp_path / "a.nrrd").write_bytes(head.replace(b"gzip", b"ascii") + " ".join(["1.5"] * 6000).encode())
    assert check_volume_file(tmp_path / "a.nrrd", 2**30) == (6000, 4)
    from workbench.errors import WorkbenchError

    with pytest.raises(WorkbenchError, match="over the memory limit"):
        check_volume_file(tmp_path / "v.nrrd", 6000 * 12 - 1)


def test_one_header_parser_serves_the_format_check_and_the_size_check(tmp_path):
    from ga.errors import FormatError
    from workbench.vtk.volume_headers import check_volume_file, read_metaimage_header, read_nrrd_header
    from workbench.vtk.volume_io import load_volume

    head = b"NRRD0004\n# a comment\ntype: float\ndimension: 3\nkey:=value\nsizes: 10 20 30\nencoding: raw\n\n"
    (tmp_path / "v.nrrd").write_bytes(head + np.zeros(6000, np.float32).tobytes())
    h = read_nrrd_header(tmp_path / "v.nrrd")
    assert h.fields["sizes"] == ("10 20 30", 6) and h.data_offset == len(head) and h.bad_line is None
    assert "key" not in h.fields and "# a comment" not in h.fields
    (tmp_path / "bad.nrrd").write_bytes(head.replace(b"encoding: raw", b"encoding raw") + bytes(24000))
    assert read_nrrd_header(tmp_path / "bad.nrrd").bad_line == (7, "encoding raw")
    assert check_volume_file(tmp_path / "bad.nrrd", 2**30) == (6000, 4)  # the size check is lenient
    with pytest.raises(FormatError, match="expected 'field: value'") as info:
        load_volume(tmp_path / "bad.nrrd")  # the loader's check is strict, with the same line
    assert info.value.line == 7
    meta = b"ObjectType = Image\nNDims = 3\n\nDimSize = 20 20 20\nElementType = MET_UCHAR\nElementDataFile = LOCAL\n"
    (tmp_path / "v.mha").write_bytes(meta + bytes(8000))
    h = read_metaimage_header(tmp_path / "v.mha")
    assert h.fields["DimSize"] == ("20 20 20", 4) and h.data_offset == len(meta) and h.bad_line is None
    (tmp_path / "none.mha").write_bytes(meta.replace(b"ElementDataFile = LOCAL\n", b""))
    assert read_metaimage_header(tmp_path / "none.mha").data_offset is None
    with pytest.raises(FormatError, match="no ElementDataFile"):
        load_volume(tmp_path / "none.mha")


def test_the_loader_keeps_vtk_formats_working(tmp_path):
    import pyvista as pv

    from workbench.vtk.volume_io import load_volume

    grid = pv.ImageData(dimensions=(12, 10, 8))
    grid.point_data["s"] = np.arange(grid.n_points, dtype=np.float32)
    for ext in (".vti", ".vtk", ".nii"):
        grid.save(tmp_path / f"g{ext}")
        vol = load_volume(tmp_path / f"g{ext}")
        assert vol.values.shape == (12, 10, 8), ext
    with pytest.raises(Exception, match="over the memory limit"):
        load_volume(tmp_path / "g.vti", max_bytes=100)


# =============================================================================================
# 3. outputs never destroy inputs or devices
# =============================================================================================
def test_an_output_onto_a_fifo_or_socket_is_refused(tmp_path, capsys, inputs):
    fifo = tmp_path / "fifo"
    os.mkfifo(fifo)
    line = _one_error(capsys, ["render", str(inputs / "sphere.txt"), "-o", str(fifo), "-q"])
    assert "not a regular file" in line and stat.S_ISFIFO(os.stat(fifo).st_mode)
    sock_path = tmp_path / "sock"
    with socket.socket(socket.AF_UNIX) as s:
        s.bind(str(sock_path))
        line = _one_error(capsys, ["breed", "--init", "library", "-o", str(sock_path), "--seed", "1"])
        assert "not a regular file" in line and stat.S_ISSOCK(os.stat(sock_path).st_mode)


def test_an_output_onto_a_volumes_own_data_file_is_refused(tmp_path, capsys):
    raw = tmp_path / "d.raw"
    (np.arange(20**3, dtype=np.float32) / 8000).tofile(raw)
    (tmp_path / "d.mhd").write_text("ObjectType = Image\nNDims = 3\nDimSize = 20 20 20\nElementType = MET_FLOAT\n"
                                    "ElementDataFile = d.raw\n")
    before = raw.read_bytes()
    line = _one_error(capsys, ["render", str(tmp_path / "d.mhd"), "--iso", ".5", "-o", str(raw), "-q"])
    assert "data file of" in line and raw.read_bytes() == before


def test_an_atlas_never_rewrites_its_own_source(tmp_path, capsys):
    d = tmp_path / "atlas"
    assert main(["atlas", "--from", "torus", "--count", "2", "-o", str(d), "--size", "16", "--grid", "8",
                 "--sheet", "1x2", "-q"]) == 0
    capsys.readouterr()
    source = d / "sheet-0001.txt"
    before = source.read_bytes()
    line = _one_error(capsys, ["atlas", "--from", str(source), "--count", "2", "-o", str(d), "-q"])
    assert "holds the input" in line and source.read_bytes() == before


def test_a_hard_link_is_seen_as_the_same_file(tmp_path, capsys, inputs):
    # What a bind mount does to paths (two real paths, one file) without needing to mount.
    a = tmp_path / "a.txt"
    a.write_text(SPHERE)
    os.link(a, tmp_path / "b.txt")
    line = _one_error(capsys, ["render", str(a), "-o", str(tmp_path / "b.txt"), "-q"])
    assert "would overwrite the input" in line and a.read_text() == SPHERE


# =============================================================================================
# 4. every fault one line
# =============================================================================================
def _big_equation_file(path: Path, n: int = 100) -> None:
    rows = -(-n // 100)
    path.write_text(f"20 20 20\n{rows} 100\n" + "".join(f"1\n{k + 1}\nxx*yy*+zz*+a{k + 1}-\n" for k in range(n)))


@pytest.mark.slow
def test_stdout_faults_are_one_line(tmp_path):
    src = tmp_path / "many.txt"
    _big_equation_file(src, 3000)  # more output than a pipe holds
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    cmd = [sys.executable, "-m", "workbench.cli", "parse", str(src)]
    # | head -1: the reader goes away after one line
    p = subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    p.stdout.readline()
    p.stdout.close()
    err = p.stderr.read().decode().strip().splitlines()
    assert p.wait(timeout=60) == 2 and err == ["workbench parse: error: stdout: Broken pipe"], err
    # > /dev/full
    with open("/dev/full", "w") as full:
        run = subprocess.run(cmd, env=env, stdout=full, stderr=subprocess.PIPE, text=True, timeout=60)
    assert run.returncode == 2 and run.stderr.strip().splitlines() == [
        "workbench parse: error: stdout: No space left on device"]
    # >&- : no descriptor 1 at all
    run = subprocess.run(cmd, env=env, stdout=None, stderr=subprocess.PIPE, text=True, timeout=60,
                         preexec_fn=lambda: os.close(1))
    assert run.returncode == 2 and len(run.stderr.strip().splitlines()) == 1 and "stdout" in run.stderr


def test_a_session_nested_100k_deep_is_one_line(tmp_path, capsys):
    d = tmp_path / "s"
    d.mkdir()
    (d / "session.json").write_text("[" * 100_000 + "]" * 100_000)
    line = _one_error(capsys, ["lineage", str(d), "1", "-o", str(tmp_path / "l.png")])
    assert "nested too deeply" in line


def test_replot_of_an_empty_or_header_only_csv_is_one_line(tmp_path, capsys):
    (tmp_path / "accuracy.csv").write_text("")
    assert "empty file" in _one_error(capsys, ["accuracy", "-o", str(tmp_path), "--replot"])
    from workbench.studies.accuracy import COLUMNS

    (tmp_path / "accuracy.csv").write_text(",".join(COLUMNS) + "\n")
    assert "no measurements" in _one_error(capsys, ["accuracy", "-o", str(tmp_path), "--replot"])


@pytest.mark.parametrize("name", sorted(library.LIBRARY))
def test_every_shipped_surface_makes_an_atlas(name, tmp_path, capsys):
    # steiner has tau != 0: "constant name 'tau' cannot be printed" before
    d = tmp_path / "a"
    assert main(["atlas", "--from", name, "--count", "1", "-o", str(d), "--size", "16", "--grid", "8",
                 "--sheet", "1x1", "-q"]) == 0
    meta = json.loads((d / "atlas.json").read_text())
    assert "tau" not in meta["parent_equations"][0]["constants"]
    iso = library.get(name).iso
    values = [float(v) for v in meta["parent_equations"][0]["constants"].values()]
    assert iso == 0.0 or iso in values  # f = tau written as f - tau with tau a numbered constant


def test_a_session_surface_with_tau_makes_an_atlas(tmp_path, capsys):
    from ga.tree import Expr, Node

    from workbench.studies.atlas import build_atlas
    from workbench.render import RenderSettings

    sphere = library.get("sphere").expr
    shifted = Expr(sphere.nodes + (Node("const", "tau", 0.5), Node("-")))
    r = build_atlas([shifted], 2, tmp_path / "a", settings=RenderSettings(size=16, grid=8), layout=(1, 2))
    assert r.complete and r.rendered == 2


# =============================================================================================
# 5. work in proportion to the answer
# =============================================================================================
def test_an_atlas_breeds_lazily_and_resumes_without_breeding_again(tmp_path, monkeypatch, capsys):
    from workbench.studies import atlas

    calls = []
    real = atlas.breed_variant
    monkeypatch.setattr(atlas, "breed_variant", lambda *a, **k: calls.append(a[2]) or real(*a, **k))
    d = tmp_path / "big"
    argv = ["atlas", "--from", "torus,heart", "--count", "100000", "--limit", "1", "-o", str(d), "--size", "16",
            "--grid", "8", "-q"]
    t0 = time.perf_counter()
    assert main(argv) == 0
    assert time.perf_counter() - t0 < 10  # 87.5 s before (every variant bred first)
    assert len(calls) <= 16 and sorted(os.listdir(d / "tiles")) == ["000001.png"]
    calls.clear()
    assert main(argv) == 0  # resume: tile 1 is not bred again
    assert 1 <= len(calls) <= 16 and 0 not in calls
    index = (d / "index.tsv").read_text().splitlines()
    assert [line.split("\t")[0] for line in index[1:]] == ["1", "2"]
    # A complete atlas run again breeds nothing: its index is read back.
    small = tmp_path / "small"
    small_argv = ["atlas", "--from", "torus", "--count", "6", "-o", str(small), "--size", "16", "--grid", "8",
                  "--sheet", "2x2", "-q"]
    assert main(small_argv) == 0
    snapshot = {p.name: p.read_bytes() for p in small.iterdir() if p.is_file()}
    calls.clear()
    assert main(small_argv) == 0
    assert calls == [] and snapshot == {p.name: p.read_bytes() for p in small.iterdir() if p.is_file()}


def test_select_of_40000_is_quick(tmp_path, capsys):
    src = tmp_path / "g.txt"
    _big_equation_file(src)
    # CPU time, not wall clock: a regression guard against the quadratic repair (22 s of CPU
    # before), not a performance target (python -m bench.ranking measures 160,000).
    t0 = time.process_time()
    assert main(["select", "--rank", "7,3,12", "--from", str(src), "-o", str(tmp_path / "b.txt"),
                 "--population", "40000", "--seed", "1", "-q"]) == 0
    assert time.process_time() - t0 < 10


# =============================================================================================
# 6. one writer per session directory
# =============================================================================================
def test_a_second_writer_is_refused_naming_the_holder(tmp_path, capsys):
    from workbench.locking import DirectoryLock

    d = tmp_path / "demo"
    with DirectoryLock(d, "workbench demo"):
        line = _one_error(capsys, ["demo", "-o", str(d), "--no-interactive", "--generations", "0"])
        assert f"pid {os.getpid()}" in line and "in use by workbench demo" in line
        line = _one_error(capsys, ["atlas", "--from", "torus", "--count", "1", "-o", str(d), "-q"])
        assert "in use by" in line
    assert not (d / ".workbench.lock").exists()


def test_a_stale_lock_is_taken_over(tmp_path):
    from workbench.locking import LOCK_FILE, DirectoryLock

    d = tmp_path / "d"
    d.mkdir()
    (d / LOCK_FILE).write_text("workbench demo (pid 999999 on elsewhere, since yesterday)\n")  # nobody holds it
    with DirectoryLock(d, "workbench atlas"):
        assert f"pid {os.getpid()}" in (d / LOCK_FILE).read_text()


@pytest.mark.slow
def test_an_interrupted_demo_can_be_rerun_into_its_directory(tmp_path, monkeypatch, capsys):
    import workbench.evolve.demo as demo

    d = tmp_path / "demo"
    argv = ["demo", "-o", str(d), "--generations", "1", "--population", "4", "--grid", "8", "--no-interactive"]

    def interrupt(*args, **kwargs):
        raise KeyboardInterrupt

    with monkeypatch.context() as m:
        m.setattr(demo, "render_lineage", interrupt)
        assert main(argv) == 130  # interrupted after the session was saved, before the end
    assert (d / "session" / "session.json").exists()
    capsys.readouterr()
    assert main(argv) == 0


# =============================================================================================
# 7. the Dask path fails fast and clearly
# =============================================================================================
class _Server:
    """A TCP server that accepts and then either says nothing (an HTTP server) or sends bytes."""

    def __init__(self, greeting: bytes | None):
        self.sock = socket.socket()
        self.sock.bind(("127.0.0.1", 0))
        self.sock.listen(8)
        self.port = self.sock.getsockname()[1]
        self.greeting = greeting
        self.held = []
        threading.Thread(target=self._serve, daemon=True).start()

    def _serve(self):
        while True:
            try:
                conn, _ = self.sock.accept()
            except OSError:
                return
            if self.greeting is not None:
                conn.sendall(self.greeting)
            self.held.append(conn)

    def close(self):
        self.sock.close()
        for c in self.held:
            c.close()


@pytest.mark.parametrize("kind", ["silent", "bytes", "not a url", "closed port"])
def test_a_bad_scheduler_is_one_line_within_the_timeout(kind, tmp_path, capsys, inputs):
    server = None
    if kind in ("silent", "bytes"):
        server = _Server(None if kind == "silent" else b"HTTP/1.0 400 Bad Request\r\n\r\n" + b"\xff" * 64)
        address = f"tcp://127.0.0.1:{server.port}"
    elif kind == "closed port":
        with socket.socket() as s:
            s.bind(("127.0.0.1", 0))
            address = f"tcp://127.0.0.1:{s.getsockname()[1]}"
    else:
        address = "not a url"
    try:
        t0 = time.perf_counter()
        line = _one_error(capsys, ["render", str(inputs / "sphere.txt"), "-o", str(tmp_path / "s.png"), "-q",
                                   "--scheduler", address, "--scheduler-timeout", "1"])
        assert time.perf_counter() - t0 < 2.5
    finally:
        if server is not None:
            server.close()
    assert {"silent": "sent nothing within 1 s", "bytes": "not a Dask handshake",
            "not a url": "not a Dask scheduler address", "closed port": "Connection refused"}[kind] in line
    assert not (tmp_path / "s.png").exists()


def test_the_pickle_trust_is_stated(capsys):
    with pytest.raises(SystemExit):
        main(["render", "--help"])
    assert "trusted" in " ".join(capsys.readouterr().out.split())
    assert "trusted with code" in " ".join((ROOT / "README.md").read_text().split())


@pytest.mark.parametrize("compressor", [None, "zlib"])
@pytest.mark.parametrize("mode", ["binary", "appended", "raw"])
def test_every_vti_encoding_is_checked_against_its_body(compressor, mode, tmp_path):
    import pyvista as pv
    import vtk

    from ga.errors import FormatError
    from workbench.vtk.volume_headers import check_volume_file
    from workbench.vtk.volume_io import load_volume

    grid = pv.ImageData(dimensions=(40, 30, 20))
    grid.point_data["s"] = np.random.default_rng(0).random(grid.n_points).astype(np.float32)
    writer = vtk.vtkXMLImageDataWriter()
    writer.SetInputData(grid)
    path = tmp_path / "g.vti"
    writer.SetFileName(str(path))
    writer.SetDataModeToBinary() if mode == "binary" else writer.SetDataModeToAppended()
    if mode == "raw":
        writer.EncodeAppendedDataOff()
    writer.SetCompressorTypeToZLib() if compressor else writer.SetCompressorTypeToNone()
    writer.Write()
    assert check_volume_file(path, 2**30) == (24000, 4)
    assert load_volume(path).values.shape == (40, 30, 20)
    cut = tmp_path / "cut.vti"
    data = path.read_bytes()
    cut.write_bytes(data[:len(data) // 2])
    with pytest.raises(FormatError, match="holds"):
        check_volume_file(cut, 2**30)
