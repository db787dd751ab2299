"""``--numbering file|equation|auto`` (issue 12, part 7): files numbered both ways, the API and
every command that reads them."""

from __future__ import annotations

import pytest

from ga import files
from ga.errors import FormatError
from workbench.cli import main

PAPER_BREEDER = "examples/data/paper_breeder.txt"
PAPER_RENDERER = "examples/data/paper_renderer.txt"

# Hand-written: every equation's constants counted from a1 ("Constants in first equation ... # a1").
BY_EQUATION = """\
40 40 40
1 2
1     # Constants in first equation
400   # a1
xx*yy*+zz*+a1-
2     # Constants in second equation
2     # a1
300   # a2
xx*a1*yy*+zz*+a2-
"""

# The breeder example read the way its comments count (each equation from a1).
BREEDER_BY_EQUATION = """\
2
4
3     # a1
2     # a2
0.9   # a3
1     # a4
xx*a1*yy*a2*+zz*a3*-a4+
1
100   # a1
xx*yy*+zz*+a1-
1
m2
"""


@pytest.fixture
def hand(tmp_path):
    path = tmp_path / "hand.txt"
    path.write_text(BY_EQUATION)
    other = tmp_path / "breeder.txt"
    other.write_text(BREEDER_BY_EQUATION)
    return str(path), str(other)


def test_api_readings(hand):
    renderer, breeder = hand
    with pytest.raises(FormatError, match="undefined constant a1"):
        files.read_file(renderer)  # the paper's reading is the default of the API
    got = files.read_file(renderer, numbering="equation")
    assert got.numbering == "equation"
    assert [dict(e.constants) for e in got.equations] == [{"a1": 400.0}, {"a1": 2.0, "a2": 300.0}]
    assert files.read_file(renderer, numbering="auto").equations == got.equations
    b = files.read_file(breeder, numbering="auto")
    assert b.numbering == "equation" and len(b.description) == 1
    # the paper's own files: auto keeps the paper's reading
    paper = files.read_file(PAPER_BREEDER, numbering="auto")
    assert paper.numbering == "file" and paper.equations == files.read_file(PAPER_BREEDER).equations
    assert files.read_file(PAPER_RENDERER, numbering="auto").numbering == "file"  # both fit: the paper's
    with pytest.raises(FormatError, match="undefined constant a0"):
        files.read_file(PAPER_BREEDER, numbering="equation")
    with pytest.raises(ValueError, match="numbering"):
        files.read_file(PAPER_BREEDER, numbering="per-line")


def test_writing_stays_in_the_file_wide_numbering(hand, tmp_path):
    renderer, _ = hand
    got = files.read_file(renderer, numbering="equation")
    out = tmp_path / "out.txt"
    files.write_equation_file(out, got.equations)
    again = files.read_file(out)  # the paper's reading
    assert [e.constants for e in again.equations] == [{"a1": 400.0}, {"a2": 2.0, "a3": 300.0}]


def test_parse_says_which_reading_it_used(hand, capsys):
    renderer, breeder = hand
    assert main(["parse", renderer, "--numbering", "auto"]) == 0
    assert "numbering: equation" in capsys.readouterr().out
    assert main(["parse", PAPER_BREEDER, "--numbering", "auto"]) == 0
    assert "numbering: file" in capsys.readouterr().out
    assert main(["parse", breeder]) == 0  # auto is the CLI's default
    assert "numbering: equation" in capsys.readouterr().out
    assert main(["parse", renderer, "--numbering", "file"]) == 2
    err = capsys.readouterr().err
    assert "hand.txt:9" in err and err.count("\n") == 1


def test_every_reading_command_takes_the_option(hand, tmp_path):
    renderer, breeder = hand
    assert main(["breed", breeder, "-o", str(tmp_path / "next.txt"), "--seed", "1", "-q",
                 "--numbering", "equation"]) == 0
    assert main(["select", "--from", renderer, "--rank", "2,1", "-o", str(tmp_path / "sel.txt"),
                 "--seed", "1", "-q", "--numbering", "auto"]) == 0
    assert main(["render", renderer, "-o", str(tmp_path / "r.png"), "-q", "--numbering", "auto"]) == 0
    assert main(["render", renderer, "-o", str(tmp_path / "r2.png"), "-q", "--numbering", "file"]) == 2


def test_resolve_source_reads_either_numbering(hand):
    from workbench.vtk.validate import resolve_source

    renderer, breeder = hand
    with pytest.raises(FormatError, match="undefined constant a1"):
        resolve_source(renderer, grid=12, index=2, numbering="file")
    source = resolve_source(renderer, grid=12, index=2, numbering="equation")
    assert dict(source.expr.constants) == {"a1": 2.0, "a2": 300.0}
    assert resolve_source(renderer, grid=12, index=2).expr == source.expr  # auto by default
    assert dict(resolve_source(breeder, grid=12, index=2, numbering="auto").expr.constants) == {"a1": 100.0}


@pytest.mark.parametrize("command", ["validate", "inspect", "export"])
def test_validate_inspect_export_take_the_option(command, hand, tmp_path, capsys):
    renderer, _ = hand
    out = {"validate": ["-o", str(tmp_path / "v")],
           "inspect": ["--screenshot", str(tmp_path / "i.png")],
           "export": ["-o", str(tmp_path / "e.stl")]}[command]
    base = [command, renderer, "--index", "2", "--grid", "16", *out]
    size = ["--size", "64"] if command != "export" else []
    assert main([*base, *size, "--numbering", "file"]) == 2  # the paper's reading: a1 undefined
    err = capsys.readouterr().err
    assert "hand.txt:9" in err and err.count("\n") == 1
    assert main([*base, *size, "--numbering", "equation"]) in (0, 1)  # read; validate may flag agreement
    assert main([*base, *size]) in (0, 1)  # auto is the default
    written = {"validate": tmp_path / "v" / "report.json", "inspect": tmp_path / "i.png",
               "export": tmp_path / "e.stl"}[command]
    assert written.is_file() and written.stat().st_size > 0
