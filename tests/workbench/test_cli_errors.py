"""User acceptance: what a new user gets wrong gives one line on stderr and exit 2, no traceback.

Each test is a mistake found by using the CLI: a path that cannot be written, a float argparse
took for an option, a non-finite or out-of-range option value, a typo in a ranking, a directory
that is not a session.  Most run ``main`` in-process (fast); one runs the real executable to see
that nothing reaches stderr but the one line.
"""

from __future__ import annotations

import errno
import os
import subprocess
import sys
from pathlib import Path

import pytest

from ga.atomic import atomic_write_text
from workbench import cli
from workbench.cli import main
from workbench.cli.options import check_bounds
from workbench.errors import WorkbenchError

DATA = Path(__file__).resolve().parents[2] / "examples" / "data"
BREEDER = str(DATA / "paper_breeder.txt")
RENDERER = str(DATA / "paper_renderer.txt")


def _error(capsys, argv) -> str:
    """Run ``argv``, assert exit 2 and one error line; return that line."""
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    assert err[0].startswith(f"workbench {argv[0]}: error: ")
    assert "Traceback" not in err[0] and "Errno" not in err[0]
    return err[0]


def _argparse_error(capsys, argv) -> str:
    with pytest.raises(SystemExit) as info:
        main(argv)
    assert info.value.code == 2
    return capsys.readouterr().err.strip().splitlines()[-1]


# -- output paths ---------------------------------------------------------------------------
def test_missing_output_directory_names_the_target_not_the_temp_file(tmp_path, capsys):
    target = tmp_path / "no" / "such" / "gen1.txt"
    line = _error(capsys, ["breed", BREEDER, "-o", str(target), "--seed", "1", "-q"])
    assert str(target) in line and "does not exist" in line
    assert ".tmp" not in line
    assert not (tmp_path / "no").exists()


def test_output_in_a_directory_that_refuses_files(tmp_path, capsys):
    # /proc takes no new files (ENOENT even for root); a read-only directory does the same for
    # ordinary users.  Either way: the target is named, no temporary name leaks.
    line = _error(capsys, ["select", "--rank", "1", "--from", BREEDER, "-o", "/proc/x.txt", "-q",
                           "--seed", "1"])
    assert "/proc/x.txt: cannot create a file in /proc" in line


def test_atomic_write_error_names_the_target(tmp_path):
    target = tmp_path / "missing" / "a.txt"
    with pytest.raises(FileNotFoundError) as info:
        atomic_write_text(target, "x")
    assert info.value.filename == str(target)
    assert info.value.errno == errno.ENOENT
    assert "does not exist" in info.value.strerror


def test_oserror_with_a_filename_is_one_line(capsys, monkeypatch):
    def boom(args):
        raise OSError(errno.ENOSPC, "No space left on device", "/data/out.png")

    monkeypatch.setattr(cli, "build_parser", _parser_running(boom))
    line = _error(capsys, ["parse", "x"])
    assert line.endswith("error: /data/out.png: No space left on device")


def test_oserror_without_a_filename_is_a_bug_and_keeps_its_traceback(monkeypatch):
    def boom(args):
        raise OSError("socket went away")

    monkeypatch.setattr(cli, "build_parser", _parser_running(boom))
    with pytest.raises(OSError, match="socket went away"):
        main(["parse", "x"])


def test_other_exceptions_are_not_swallowed(monkeypatch):
    def boom(args):
        raise ValueError("a real bug")

    monkeypatch.setattr(cli, "build_parser", _parser_running(boom))
    with pytest.raises(ValueError, match="a real bug"):
        main(["parse", "x"])


def test_memory_error_is_one_line_with_a_hint(capsys, monkeypatch):
    def boom(args):
        raise MemoryError("Unable to allocate 37.3 GiB for an array")

    monkeypatch.setattr(cli, "build_parser", _parser_running(boom))
    line = _error(capsys, ["parse", "x"])
    assert "out of memory" in line and "37.3 GiB" in line and "smaller" in line


def test_workbench_traceback_shows_the_expected_failure_too(monkeypatch):
    def boom(args):
        raise WorkbenchError("expected")

    monkeypatch.setattr(cli, "build_parser", _parser_running(boom))
    monkeypatch.setenv("WORKBENCH_TRACEBACK", "1")
    with pytest.raises(WorkbenchError):
        main(["parse", "x"])


def _parser_running(func):
    original = cli.build_parser

    def build():
        parser = original()
        parser.set_defaults(func=func)
        # The subparser's own default wins over the parent's; replace it there.
        for action in parser._subparsers._group_actions:
            for sub in action.choices.values():
                sub.set_defaults(func=func)
        return parser

    return build


# -- numbers argparse took for options ---------------------------------------------------------
@pytest.mark.parametrize("value", ["-1e3", "-2.5E-1", "-inf", "-.5", "-7"])
def test_negative_floats_in_every_spelling_are_values(value):
    args = cli.build_parser().parse_args(["render", RENDERER, "-o", "x.png", "--iso", value])
    assert args.iso == float(value)


def test_negative_exponent_domain_reaches_the_command(tmp_path, capsys):
    out = tmp_path / "g.txt"
    assert main(["breed", BREEDER, "-o", str(out), "--seed", "1", "-q",
                 "--domain", "-3e1", "3e1", "-30", "30", "-30", "30", "--iso", "-1e-3"]) == 0
    assert "-30.0 30.0" in out.read_text() or "-30 30" in out.read_text()


# -- option values ------------------------------------------------------------------------------
@pytest.mark.parametrize("option,value", [("--iso", "nan"), ("--iso", "inf"), ("--spread", "inf"),
                                          ("--grid", "abc"), ("--domain", "nan")])
def test_breed_rejects_bad_option_values_by_name(tmp_path, capsys, option, value):
    values = [value] * (6 if option == "--domain" else 1)
    line = _argparse_error(capsys, ["breed", BREEDER, "-o", str(tmp_path / "o.txt"), option, *values])
    assert f"argument {option}:" in line and repr(value) in line
    assert not (tmp_path / "o.txt").exists()


@pytest.mark.parametrize("argv,expected", [(["--spread", "-1"], "--spread must be >= 0, got -1.0"),
                                           (["--grid", "1"], "--grid must be between 2 and 4096, got 1")])
def test_breed_range_errors_name_the_option_not_the_file(tmp_path, capsys, argv, expected):
    line = _error(capsys, ["breed", BREEDER, "-o", str(tmp_path / "o.txt"), "--seed", "1", *argv])
    assert line.endswith(expected) and "paper_breeder" not in line
    assert not (tmp_path / "o.txt").exists()


def test_ranking_with_an_empty_part_is_a_typo(tmp_path, capsys):
    line = _argparse_error(capsys, ["select", "--rank", "1,,2", "--from", BREEDER,
                                    "-o", str(tmp_path / "b.txt")])
    assert "'1,,2'" in line
    assert not (tmp_path / "b.txt").exists()


@pytest.mark.parametrize("command", ["inspect", "validate"])
def test_non_finite_iso_is_one_line(tmp_path, capsys, command):
    argv = [command, "torus", "--iso", "nan", "--grid", "8"]
    argv += ["--screenshot", str(tmp_path / "i.png")] if command == "inspect" else ["-o", str(tmp_path / "v")]
    line = _error(capsys, argv)
    assert "--iso must be a finite number, got nan" in line


@pytest.mark.parametrize("argv,expected", [
    (["stress", "--size", "0"], "--size must be >= 1, got 0"),
    (["stress", "--grid", "1"], "--grid must be >= 2, got 1"),
    (["demo", "--population", "101"], "--population must be between 1 and 100, got 101"),
    (["demo", "--grid", "4"], "--grid must be >= 8, got 4"),
])
def test_range_errors_name_the_option(capsys, argv, expected, tmp_path):
    if argv[0] == "demo":
        argv = argv + ["-o", str(tmp_path / "d"), "--no-interactive"]
    assert _error(capsys, argv).endswith(expected)


def test_check_bounds():
    class A:
        count, size = 3, 0

    check_bounds(A, count=(1, None))
    with pytest.raises(WorkbenchError, match=r"^--size must be <= -1, got 0$"):
        check_bounds(A, count=(1, 10), size=(None, -1))


# -- sessions -----------------------------------------------------------------------------------
def test_lineage_of_a_directory_without_a_session(tmp_path, capsys):
    line = _error(capsys, ["lineage", str(tmp_path), "1", "-o", str(tmp_path / "l.png")])
    assert line.endswith(f"{tmp_path}: not a session directory (it has no session.json)")


def test_lineage_thumb_bound_is_named(tmp_path, capsys):
    from ga.tree import X, Y, Z, const
    from workbench.evolve.session import Session

    # The bound is checked after the session is read; a one-surface session will do.
    session = Session.from_equations([X * X + Y * Y + Z * Z - const("a1", 300.0)], seed=0)
    session.save(tmp_path / "s")
    line = _error(capsys, ["lineage", str(tmp_path / "s"), "1", "--thumb", "5", "-o", str(tmp_path / "l.png")])
    assert line.endswith("--thumb must be between 16 and 1024, got 5")
    assert not (tmp_path / "l.png").exists()


# -- mutation records ---------------------------------------------------------------------------
def test_constant_mutation_record_is_short():
    import numpy as np

    from ga.operators import mutate_traced
    from ga.postfix import parse_postfix

    tree = parse_postfix("xa1*", {"a1": 1.0 / 3.0})
    for seed in range(20):
        child, index, change = mutate_traced(tree, np.random.default_rng(seed), None, 0.5, "leaf")
        if tree.nodes[index].kind == "const":
            old, new = change.split(" ")[1], change.split(" ")[3]
            assert old == "0.333333" and len(new) <= 12
            assert float(new) == pytest.approx(child.nodes[index].value, rel=1e-5)
            break
    else:  # pragma: no cover
        pytest.fail("no constant mutation in 20 seeds")


# -- the real executable --------------------------------------------------------------------------
def test_executable_prints_exactly_one_line(tmp_path):
    exe = Path(sys.executable).with_name("workbench")
    if not exe.exists():  # pragma: no cover
        exe = None
    argv = [str(exe)] if exe else [sys.executable, "-m", "workbench.cli"]
    env = dict(os.environ)
    env.pop("WORKBENCH_TRACEBACK", None)
    proc = subprocess.run(argv + ["render", RENDERER, "-o", str(tmp_path / "a" / "b.png"), "-q"],
                          capture_output=True, text=True, env=env, timeout=120)
    assert proc.returncode == 2
    assert proc.stdout == ""
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "does not exist" in lines[0], proc.stderr


# -- volume files of the wrong kind ---------------------------------------------------------------
PNG_BYTES = b"\x89PNG\r\n\x1a\n" + bytes(range(64))


@pytest.mark.parametrize("name", ["img.npy", "img.vti", "img.nii.gz"])
def test_a_png_named_as_a_volume_is_called_a_png(tmp_path, capsys, name):
    path = tmp_path / name
    path.write_bytes(PNG_BYTES)
    line = _error(capsys, ["validate", str(path), "--iso", "0", "-o", str(tmp_path / "v")])
    assert line.endswith(f"{path}:1:1: this is a PNG image, not a {name[3:]} file")


def test_text_named_npy(tmp_path):
    from ga.errors import FormatError
    from workbench.vtk.volume_io import load_volume

    path = tmp_path / "t.npy"
    path.write_text("hello\n")
    with pytest.raises(FormatError, match=r"this is text beginning b'hello\\n', not a \.npy file"):
        load_volume(path)


def test_vtk_reader_messages_lose_source_locations_and_addresses(tmp_path):
    from ga.errors import FormatError
    from workbench.vtk.volume_io import load_volume

    path = tmp_path / "b.vti"
    path.write_text("  <VTKFile broken")
    with pytest.raises(FormatError) as info:
        load_volume(path)
    message = str(info.value)
    assert "cannot read .vti file: Error parsing XML" in message
    assert "0x" not in message and ".cxx" not in message


def test_inspect_without_a_display_says_so_instead_of_returning_silently(monkeypatch, capsys):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    line = _error(capsys, ["inspect", "torus", "--grid", "8"])
    assert "no display (DISPLAY is not set)" in line and "--screenshot" in line


# -- stress: Ctrl-C and an unwritable --failures --------------------------------------------------
def test_stress_ctrl_c_reports_the_trees_checked_and_writes_failures(tmp_path, capsys, monkeypatch):
    from workbench.cli.commands import stress

    real = stress.breed_stream

    def two_then_ctrl_c(rng, count):
        stream = real(rng, count)
        yield next(stream)
        yield next(stream)
        raise KeyboardInterrupt

    monkeypatch.setattr(stress, "breed_stream", two_then_ctrl_c)
    out = tmp_path / "fails.txt"
    assert main(["stress", "--count", "100", "--grid", "6", "--size", "8", "--quiet",
                 "--analytic-every", "0", "--failures", str(out)]) == 130
    captured = capsys.readouterr()
    assert "stress: 2 trees (interrupted)" in captured.out
    assert captured.err.strip().splitlines()[-1] == "workbench stress: interrupted"
    assert "Traceback" not in captured.err
    assert out.exists()  # the (here empty) list of failures was not lost


def test_stress_refuses_an_unwritable_failures_path_before_it_starts(tmp_path, capsys, monkeypatch):
    from workbench.cli.commands import stress

    def never(rng, count):  # pragma: no cover - must not be reached
        raise AssertionError("stress started although --failures cannot be written")
        yield

    monkeypatch.setattr(stress, "breed_stream", never)
    line = _error(capsys, ["stress", "--failures", str(tmp_path / "no" / "f.txt")])
    assert line.endswith(f"directory {tmp_path / 'no'} does not exist")


def test_stress_help_has_examples_and_no_rst_markup(capsys):
    with pytest.raises(SystemExit):
        main(["stress", "--help"])
    text = capsys.readouterr().out
    assert "examples:" in text and "workbench stress --count" in text and "``" not in text


# -- a breeder file where an equation-renderer file is wanted -------------------------------------
def test_breeder_file_given_to_render_is_named_as_such(tmp_path, capsys):
    line = _error(capsys, ["render", BREEDER, "-o", str(tmp_path / "r.png"), "-q"])
    assert f"{BREEDER}:1:1: a genetic-breeder file" in line and "workbench breed" in line
    assert not (tmp_path / "r.png").exists()


def test_other_bad_grid_lines_keep_their_message():
    from ga.errors import FormatError
    from ga.files import parse_equation_text

    with pytest.raises(FormatError, match=r"^<string>:1:6: expected the voxel grid size .nx ny nz.: 3 integers, found 2$"):
        parse_equation_text("20 20\n1 1\n")


def test_inspect_screenshot_of_no_surface_says_why_it_is_empty(tmp_path, capsys):
    out = tmp_path / "i.png"
    assert main(["inspect", "torus", "--grid", "8", "--iso", "1e12", "--size", "64",
                 "--screenshot", str(out)]) == 0
    err = capsys.readouterr().err
    assert "warning: no surface at iso 1e+12 in torus (values span [" in err
    assert out.exists()


# -- outputs that would replace inputs ---------------------------------------------------------
@pytest.mark.parametrize("argv", [
    ["render", "{gen}", "-o", "{gen}", "-q"],
    ["inspect", "{gen}", "--screenshot", "{gen}"],
    ["breed", "{breeder}", "-o", "{breeder}", "--seed", "1", "-q"],
    ["select", "--rank", "1", "--from", "{breeder}", "-o", "{dir}/./b.txt", "-q"],
])
def test_an_output_never_replaces_an_input(tmp_path, capsys, argv):
    gen, breeder = tmp_path / "gen.txt", tmp_path / "b.txt"
    gen.write_text(Path(RENDERER).read_text())
    breeder.write_text(Path(BREEDER).read_text())
    before = {p: p.read_bytes() for p in (gen, breeder)}
    argv = [a.format(gen=gen, breeder=breeder, dir=tmp_path) for a in argv]
    line = _error(capsys, argv)
    assert "would overwrite the input" in line
    assert {p: p.read_bytes() for p in (gen, breeder)} == before


def test_lineage_png_never_replaces_the_session(tmp_path, capsys):
    from ga.tree import X, Y, Z, const
    from workbench.evolve.session import Session

    Session.from_equations([X * X + Y * Y + Z * Z - const("a1", 300.0)], seed=0).save(tmp_path / "s")
    before = (tmp_path / "s" / "session.json").read_bytes()
    line = _error(capsys, ["lineage", str(tmp_path / "s"), "1", "-o", str(tmp_path / "s" / "session.json")])
    assert "would overwrite the input" in line
    assert (tmp_path / "s" / "session.json").read_bytes() == before


def test_two_outputs_of_one_run_must_differ(tmp_path, capsys):
    out = tmp_path / "x.txt"
    line = _error(capsys, ["breed", BREEDER, "-o", str(out), "--lineage", str(out), "--seed", "1"])
    assert line.endswith(f"-o and --lineage name the same file {out}")
    assert not out.exists()


# -- files of another kind given as equation files ----------------------------------------------
@pytest.mark.parametrize("data,what", [
    (PNG_BYTES, "a PNG image"),
    ("60 60 60\n1 1\n0\nxx*\n".encode("utf-16"), "UTF-16 text (save it as UTF-8)"),
    (b"\x93NUMPY\x01\x00", "a NumPy .npy array"),
])
@pytest.mark.parametrize("command", ["parse", "breed", "render"])
def test_a_non_text_file_is_named_by_what_it_is(tmp_path, capsys, data, what, command):
    path = tmp_path / "eq.txt"
    path.write_bytes(data)
    argv = {"parse": ["parse", str(path)],
            "breed": ["breed", str(path), "-o", str(tmp_path / "o.txt"), "--seed", "1"],
            "render": ["render", str(path), "-o", str(tmp_path / "o.png"), "-q"]}[command]
    line = _error(capsys, argv)
    assert f"{path}:1:1: this is {what}" in line and "not an equation file" in line


# -- description lines: where the mistake is ---------------------------------------------------
@pytest.mark.parametrize("describe,where", [("m1 x9", "--describe:1:4: unknown breeder operation 'x9'"),
                                            ("m1  m9", "--describe:1:6: equation number 9 out of range"),
                                            ("m1 b1,2,7", "--describe (b1,2,7.0): blend weight must lie in [0, 1], got 7")])
def test_describe_errors_point_at_the_operation(tmp_path, capsys, describe, where):
    line = _error(capsys, ["breed", BREEDER, "--describe", describe, "-o", str(tmp_path / "o.txt"), "--seed", "1"])
    assert where in line


def test_empty_describe_names_the_option(tmp_path, capsys):
    line = _error(capsys, ["breed", BREEDER, "--describe", " ", "-o", str(tmp_path / "o.txt"), "--seed", "1"])
    assert line.endswith("--describe is empty; give description lines such as 'm1 c1,2'")


def test_blend_weight_out_of_range_in_a_breeder_file_names_the_line(tmp_path, capsys):
    path = tmp_path / "b.txt"
    path.write_text(Path(BREEDER).read_text().replace("c1,2", "b1,2,7"))
    line = _error(capsys, ["breed", str(path), "-o", str(tmp_path / "o.txt"), "--seed", "1"])
    assert line.endswith(f"{path}: description line 2 (b1,2,7.0): blend weight must lie in [0, 1], got 7")


# -- validate.png: the verdict fits the figure ---------------------------------------------------
def test_validate_verdict_is_wrapped_and_cut():
    from workbench.vtk.validate import verdict_text

    assert verdict_text([]) == "PASS"
    failures = [f"DSR vs VTK contour: metric_{k} = 0.{k}, needs >= 0.98" for k in range(10)]
    text = verdict_text(failures)
    lines = text.split("\n")
    assert len(lines) == 3 and all(len(line) <= 160 for line in lines)
    assert lines[0].startswith("FAIL (10): ") and lines[-1].endswith("... (all in report.md)")
    assert verdict_text(failures[:1]) == f"FAIL (1): {failures[0]}"


# -- demo: a rerun never destroys a session bred on by hand ---------------------------------------
def test_demo_rerun_replaces_its_own_session_but_not_one_bred_on(tmp_path, capsys):
    argv = ["demo", "-o", str(tmp_path), "--no-interactive", "--population", "4", "--grid", "8"]
    assert main(argv + ["--generations", "2"]) == 0
    sheets = tmp_path / "session" / "generations"
    assert sorted(p.name for p in sheets.iterdir()) == ["gen-0000.png", "gen-0001.png", "gen-0002.png"]
    assert main(argv + ["--generations", "0"]) == 0  # its own: replaced, stale sheets removed
    assert sorted(p.name for p in sheets.iterdir()) == ["gen-0000.png"]
    session = tmp_path / "session" / "session.json"
    session.write_bytes(session.read_bytes() + b" ")  # what `workbench evolve --session` would do
    before = session.read_bytes()
    capsys.readouterr()
    line = _error(capsys, argv + ["--generations", "0"])
    assert f"{tmp_path / 'session'}: holds a session the demo did not write" in line
    assert session.read_bytes() == before


# -- lineage picture: parents above their children, links not crossed needlessly ------------------
def test_lineage_rows_follow_their_children():
    from ga.tree import X, Y, Z, const
    from workbench.evolve.lineage import lineage_image
    from workbench.evolve.session import Session, SessionParams, ancestry

    eqs = [X * X + Y * Y + Z * Z - const("a1", 300.0),
           X * X + const("a2", 3.0) * Y * Y + Z * Z - const("a1", 250.0),
           X * Y * Z - const("a1", 100.0),
           X * X + Y * Y - const("a1", 10.0) * Z - const("a2", 100.0)]
    s = Session.from_equations(eqs, seed=4, params=SessionParams(population=6, grid=12))
    for ranking in ([3, 1, 0], [4, 2, 1], [1, 0, 5]):
        s.set_ranking(ranking)
        s.breed()
    checked = 0
    for index in range(6):
        nodes, links = ancestry(s, s.current_id, index, max_depth=8)
        _, layout = lineage_image(s, s.current_id, index, thumb=32, return_layout=True)
        kids = {}
        for link in links:
            for parent in link.parents:
                kids.setdefault(parent, []).append(link.child)
        rows = {}
        for node, (x, y) in layout.items():
            rows.setdefault(y, []).append((x, node))
        for members in rows.values():
            means = [sum(layout[c][0] for c in kids[n]) / len(kids[n]) for _, n in sorted(members) if n in kids]
            assert means == sorted(means)
            checked += len(means) > 1
    assert checked  # some row had two parents to order


# -- SOURCE: a missing path is a missing file, a typo gets a suggestion ------------------------------
@pytest.mark.parametrize("source", ["missing/gen5.txt", "gen5.txt", "head.vti"])
def test_missing_source_path_is_no_such_file(tmp_path, capsys, source):
    line = _error(capsys, ["validate", source, "-o", str(tmp_path / "v")])
    assert line.endswith(f"error: {source}: no such file")


def test_library_typo_gets_a_suggestion(tmp_path, capsys):
    line = _error(capsys, ["inspect", "tors", "--screenshot", str(tmp_path / "i.png")])
    assert line.endswith("unknown SOURCE 'tors': not a file and not a library surface; did you mean 'torus'?")


def test_inspect_text_uses_only_characters_vtk_can_draw(tmp_path):
    # VTK's default font has no Greek: "τ = 0" was drawn as "  = 0".
    import numpy as np

    from workbench.vtk.inspect import InspectState
    from workbench.vtk.validate import resolve_source

    path = tmp_path / "v.npy"
    x, y, z = np.meshgrid(*[np.linspace(-1, 1, 8)] * 3, indexing="ij")
    np.save(path, x * x + y * y + z * z)
    state = InspectState(resolve_source(str(path), iso=0.5))
    assert state.infix == "volume v.npy, iso = 0.5"
    assert state.infix.isascii()


def test_argparse_errors_are_one_line_too(capsys):
    with pytest.raises(SystemExit) as info:
        main(["breed", BREEDER, "-o", "x.txt", "--grid", "abc"])
    assert info.value.code == 2
    captured = capsys.readouterr()
    assert captured.err == ("workbench breed: error: argument --grid: expected a positive integer, "
                            "got 'abc' (see workbench breed --help)\n")


def test_vtk_reader_errors_are_caught_even_with_vtk_warnings_silenced(tmp_path):
    import vtk

    from ga.errors import FormatError
    from workbench.vtk.volume_io import load_volume

    path = tmp_path / "b.vti"
    path.write_text("  <VTKFile broken")
    vtk.vtkObject.GlobalWarningDisplayOff()  # as `workbench accuracy` does on headless machines
    try:
        with pytest.raises(FormatError, match="cannot read .vti file: Error parsing XML"):
            load_volume(path)
        assert not vtk.vtkObject.GetGlobalWarningDisplay()  # the caller's setting is restored
    finally:
        vtk.vtkObject.GlobalWarningDisplayOn()
