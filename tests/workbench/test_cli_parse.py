"""``workbench parse FILE``: both paper files, format selection, malformed files → one line, exit 2."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from ga import library
from ga.files import write_equation_file
from workbench.cli import main

DATA = Path(__file__).resolve().parents[2] / "examples" / "data"


def test_parse_renderer_example(capsys):
    assert main(["parse", str(DATA / "paper_renderer.txt")]) == 0
    out = capsys.readouterr().out
    assert "equation-renderer file, grid 60x60x60, layout 10x10, 1 equation" in out
    assert "equation 1: size 53, height 7" in out
    assert "postfix:   xx*yy*+zz*+a1a1*a2a2*+-xx*yy*+zz*+a1a1*a2a2*+-*a3a1*a1*a2a2*zz*-*-" in out
    assert "infix:     (x*x + y*y + z*z - (12*12 + 5*5))*(x*x + y*y + z*z - (12*12 + 5*5)) - 4*12*12*(5*5 - z*z)" in out
    assert "constants: a1 = 12.0, a2 = 5.0, a3 = 4.0" in out


def test_parse_breeder_example(capsys):
    assert main(["parse", str(DATA / "paper_breeder.txt")]) == 0
    out = capsys.readouterr().out
    assert "genetic-breeder file, 2 equations, next generation 2: m2, c1,2" in out
    assert "equation 1: size 19, height 6" in out
    assert "infix:     x*x*3 + y*y*2 - z*z*0.9 + 1" in out
    assert "equation 2: size 54, height 8" in out
    assert "infix:     -((x*x" in out  # the paper's extra '-' is a negation


def test_parse_shows_domains(tmp_path, capsys):
    s = library.get("genus2")
    path = tmp_path / "g.txt"
    write_equation_file(path, [s.expr], grid=30, domain=((-2, 2),) * 3, domains=[s.domain])
    assert main(["parse", str(path)]) == 0
    out = capsys.readouterr().out
    assert "domain [-2, 2] [-2, 2] [-2, 2]" in out
    assert "domain:    [-1.3, 1.3] [-1.3, 1.3] [-1.3, 1.3]" in out


def test_wrong_format_forced(capsys):
    assert main(["parse", "--format", "breeder", str(DATA / "paper_renderer.txt")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "paper_renderer.txt:1:4:" in err[0]


@pytest.mark.parametrize(
    "content, where",
    [
        ("60 60 60\n10 10\n1\n2\nxx*a1*q\n", ":5:7:"),
        ("60 60 60\n10 10\n1\n2\nxx*a2*\n", ":5:4:"),
        ("2\n0\nx\n", ":3:2:"),
        ("", ":1:1:"),
    ],
)
def test_malformed_file_is_one_line_exit_2(tmp_path, capsys, content, where):
    path = tmp_path / "bad.txt"
    path.write_text(content)
    assert main(["parse", str(path)]) == 2
    captured = capsys.readouterr()
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1, captured.err
    assert lines[0].startswith("workbench parse: error: ") and f"bad.txt{where}" in lines[0]
    assert "Traceback" not in captured.err


def test_missing_file_and_directory(tmp_path, capsys):
    assert main(["parse", str(tmp_path / "nope.txt")]) == 2
    assert main(["parse", str(tmp_path)]) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 2 and all(line.startswith("workbench parse: error:") for line in lines)


def test_subprocess_malformed_binary_file(tmp_path):
    path = tmp_path / "garbage.bin"
    path.write_bytes(b"60 60 60\n10 10\n\xff\xfe\x00junk\n")
    result = subprocess.run(
        [sys.executable, "-m", "workbench.cli", "parse", str(path)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert result.returncode == 2
    assert result.stdout == ""
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, result.stderr
    assert f"{path}:3:1: invalid UTF-8 byte 0xff" in lines[0]
