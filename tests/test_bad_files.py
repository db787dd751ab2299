"""Bad files never lose data (issue 7, part 5).

For each file format the project reads – the paper's equation-renderer and genetic-breeder files
(:mod:`ga.files`), ``.npy`` volumes (:func:`workbench.vtk.volume_io.load_volume`) and session files
(:class:`workbench.evolve.session.Session`) – a valid file is

* truncated at **every** byte offset, and
* corrupted by random byte flips (Hypothesis, bounded),

and read.  The reader must either return a result or raise the documented
:class:`ga.errors.FormatError` (one line, naming the file) – nothing else – and must leave every
file in the directory exactly as it was, create none and delete none.  The commands that read
these files and write others (``workbench breed``, ``workbench render``, ``workbench lineage``)
must, when they fail on bad input, exit with status 2 and leave their existing output untouched.
"""

from __future__ import annotations

import hashlib
import io
import os
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from ga.errors import FormatError
from ga.files import read_breeder_file, read_equation_file
from workbench.cli import main
from workbench.evolve.session import Session
from workbench.vtk.volume_io import load_volume

ROOT = Path(__file__).resolve().parents[1]
EQUATION = (ROOT / "examples" / "data" / "paper_renderer.txt").read_bytes()
BREEDER = (ROOT / "examples" / "data" / "paper_breeder.txt").read_bytes()


def _npy_bytes() -> bytes:
    buf = io.BytesIO()
    values = np.arange(27, dtype=np.float32).reshape(3, 3, 3) - 13.0
    np.save(buf, values)
    return buf.getvalue()


NPY = _npy_bytes()


def _session_bytes() -> bytes:
    s = Session.from_library(["sphere", "torus", "heart"], population=4, seed=3)
    s.set_ranking([1, 0])
    s.breed()
    return s.to_json().encode("utf-8")


SESSION = _session_bytes()


def _load_session(path):
    return Session.load(path)


FORMATS = {
    "equation": ("eq.txt", EQUATION, read_equation_file),
    "breeder": ("breed.txt", BREEDER, read_breeder_file),
    "npy": ("vol.npy", NPY, load_volume),
    "session": ("session.json", SESSION, _load_session),
}


def snapshot(directory: Path) -> dict:
    return {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted(directory.iterdir())}


def _sandbox(tmp_path: Path, name: str, data: bytes) -> Path:
    d = tmp_path / name.replace(".", "_")
    d.mkdir(exist_ok=True)
    (d / "keep.txt").write_bytes(b"precious data\n")  # a bystander that must survive
    (d / name).write_bytes(data)
    return d


def read_expecting_format_error(reader, path: Path):
    """Read ``path``: a result or FormatError naming it, nothing else."""
    try:
        return reader(path)
    except FormatError as exc:
        text = str(exc)
        assert "\n" not in text, text
        assert exc.path and os.path.basename(exc.path) == path.name, (exc.path, path)
        assert text.startswith(exc.path)
        return exc


@pytest.mark.parametrize("fmt", sorted(FORMATS))
def test_the_valid_file_reads(fmt, tmp_path):
    name, data, reader = FORMATS[fmt]
    d = _sandbox(tmp_path, name, data)
    assert not isinstance(reader(d / name), FormatError)


@pytest.mark.parametrize("fmt", sorted(FORMATS))
def test_truncation_at_every_byte(fmt, tmp_path):
    name, data, reader = FORMATS[fmt]
    d = _sandbox(tmp_path, name, data)
    target = d / name
    errors = 0
    for cut in range(len(data)):
        target.write_bytes(data[:cut])
        before = snapshot(d)
        result = read_expecting_format_error(reader, target)
        errors += isinstance(result, FormatError)
        assert snapshot(d) == before, f"reading a file truncated at {cut} changed the directory"
    # The empty file and most prefixes are errors; a few cuts may leave a complete file (e.g. one
    # that drops only the last comment), which is fine.
    assert errors >= len(data) // 2


@pytest.mark.parametrize("fmt", sorted(FORMATS))
@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=st.data())
def test_random_byte_flips(fmt, tmp_path, data):
    name, original, reader = FORMATS[fmt]
    d = _sandbox(tmp_path, name, original)
    corrupt = bytearray(original)
    n = data.draw(st.integers(1, 8), label="flips")
    for _ in range(n):
        pos = data.draw(st.integers(0, len(corrupt) - 1), label="position")
        corrupt[pos] = data.draw(st.integers(0, 255), label="byte")
    target = d / name
    target.write_bytes(bytes(corrupt))
    before = snapshot(d)
    read_expecting_format_error(reader, target)
    assert snapshot(d) == before


# -- commands that read a bad file must not touch what they would write ------------------------
def _failing_cuts(data: bytes, reader, tmp_path: Path, name: str, step: int):
    d = tmp_path / "probe"
    d.mkdir(exist_ok=True)
    probe = d / name
    cuts = []
    for cut in range(0, len(data), step):
        probe.write_bytes(data[:cut])
        if isinstance(read_expecting_format_error(reader, probe), FormatError):
            cuts.append(cut)
    return cuts


def _run_failing(argv, out: Path, capsys) -> None:
    before = out.read_bytes()
    listing = sorted(os.listdir(out.parent))
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    assert out.read_bytes() == before
    assert sorted(os.listdir(out.parent)) == listing  # no temporary file left behind


def test_breed_on_a_truncated_file_keeps_the_existing_output(tmp_path, capsys):
    cuts = _failing_cuts(BREEDER, read_breeder_file, tmp_path, "breed.txt", step=1)
    assert len(cuts) > 100
    d = tmp_path / "work"
    d.mkdir()
    out = d / "next.txt"
    out.write_bytes(EQUATION)  # a previous generation the user wants to keep
    src = d / "breed.txt"
    for cut in cuts:
        src.write_bytes(BREEDER[:cut])
        _run_failing(["breed", str(src), "-o", str(out), "--seed", "1"], out, capsys)


def test_render_on_a_truncated_file_keeps_the_existing_output(tmp_path, capsys):
    cuts = _failing_cuts(EQUATION, read_equation_file, tmp_path, "eq.txt", step=5)
    d = tmp_path / "work"
    d.mkdir()
    out = d / "sheet.png"
    out.write_bytes(b"\x89PNG previous sheet")
    src = d / "eq.txt"
    for cut in cuts:
        src.write_bytes(EQUATION[:cut])
        _run_failing(["render", str(src), "-o", str(out), "--size", "16", "--grid", "8"], out, capsys)
    npy = d / "vol.npy"
    for cut in range(0, len(NPY), 9):
        npy.write_bytes(NPY[:cut])
        _run_failing(["render", str(npy), "-o", str(out), "--size", "16"], out, capsys)


def test_lineage_on_a_corrupt_session_keeps_the_existing_output(tmp_path, capsys):
    d = tmp_path / "session"
    d.mkdir()
    session = d / "session.json"
    out = tmp_path / "lineage.png"
    out.write_bytes(b"\x89PNG previous lineage")
    for cut in list(range(0, len(SESSION), max(1, len(SESSION) // 40))) + [len(SESSION) - 2]:
        session.write_bytes(SESSION[:cut])
        before = snapshot(d)
        _run_failing(["lineage", str(d), "1", "-o", str(out)], out, capsys)
        assert snapshot(d) == before  # the session directory itself is untouched
