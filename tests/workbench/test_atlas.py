"""``workbench atlas``: variants, sheets and index, resumption after an interruption (issue 8, part 3)."""

from __future__ import annotations

import csv
import os

import numpy as np
import pytest

from ga import library
from ga.postfix import parse_postfix
from workbench.studies.atlas import (
    ATLAS_FILE,
    INDEX_FILE,
    AtlasMismatch,
    breed_variant,
    breed_variants,
    build_atlas,
    sheet_path,
    tile_path,
)
from workbench.render import LocalExecutor, RenderSettings, TaskError
from workbench.imaging import decode_png

SETTINGS = RenderSettings(size=(24, 20), grid=12)
LAYOUT = (2, 3)
NAMES = ("torus", "heart", "goursat")
PARENTS = [library.get(n).expr for n in NAMES]
DOMAINS = [library.get(n).domain for n in NAMES]
COUNT = 8  # two sheets of 6, the second one short


def _atlas(directory, count=COUNT, **kw):
    kw.setdefault("seed", 5)
    kw.setdefault("settings", SETTINGS)
    kw.setdefault("layout", LAYOUT)
    kw.setdefault("domains", DOMAINS)
    return build_atlas(PARENTS, count, directory, **kw)


def _snapshot(directory) -> dict[str, bytes]:
    """Every file of an atlas: relative path → bytes."""
    out = {}
    for root, _, files in os.walk(directory):
        for name in files:
            path = os.path.join(root, name)
            rel = os.path.relpath(path, directory)
            with open(path, "rb") as fh:
                out[rel] = fh.read()
    return out


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """An uninterrupted atlas, the yardstick of the resumption tests."""
    d = tmp_path_factory.mktemp("reference")
    result = _atlas(d)
    assert result.complete and result.rendered == COUNT
    return d, _snapshot(d)


class CountingExecutor(LocalExecutor):
    """Local threads that count the tasks they are given, and may stop after ``fail_after`` results."""

    def __init__(self, fail_after=None, replace=None):
        super().__init__(2)
        self.submitted = 0
        self.fail_after = fail_after
        self.replace = replace or {}  # batch position → TaskError to return instead

    def map(self, fn, items, *, args=(), progress=None):
        items = list(items)
        self.submitted += len(items)
        for n, (index, result) in enumerate(super().map(fn, items, args=args, progress=progress)):
            if self.fail_after is not None and n == self.fail_after:
                raise KeyboardInterrupt  # what Ctrl-C does halfway through a batch
            yield index, self.replace.get(index, result)


# -- variants ---------------------------------------------------------------------------------
def test_variants_are_seeded_per_tile_and_do_not_depend_on_the_count():
    five = breed_variants(PARENTS, DOMAINS, 5, seed=3)
    eight = breed_variants(PARENTS, DOMAINS, 8, seed=3)
    assert [v.expr for v in five] == [v.expr for v in eight[:5]]
    assert breed_variant(PARENTS, DOMAINS, 6, 3).expr == eight[6].expr
    other = breed_variants(PARENTS, DOMAINS, 8, seed=4)
    assert [v.expr for v in other] != [v.expr for v in eight]


def test_variants_are_mutations_and_crossovers_of_the_parents_in_their_boxes():
    variants = breed_variants(PARENTS, DOMAINS, 60, seed=0)
    ops = {v.line[0] for v in variants}
    assert ops == {"m", "c"}
    for v in variants:
        numbers = [int(p) for p in v.line[1:].split(",")]
        assert all(1 <= p <= len(PARENTS) for p in numbers)
        if v.line[0] == "c":
            assert numbers[0] != numbers[1]  # two different parents when there are several
        assert v.domain == DOMAINS[numbers[0] - 1]
    assert all(v.line[0] == "m" for v in breed_variants(PARENTS, DOMAINS, 10, 0, crossover=0.0))
    assert all(v.line == "c1,1" for v in breed_variants(PARENTS[:1], DOMAINS[:1], 5, 0, crossover=1.0))
    with pytest.raises(ValueError):
        breed_variant([], [], 0, 0)


# -- the atlas on disk --------------------------------------------------------------------------
def test_sheets_tiles_and_index_agree(reference):
    d, files = reference
    rows, cols = LAYOUT
    with open(os.path.join(d, INDEX_FILE), newline="") as fh:
        index = list(csv.DictReader(fh, delimiter="\t"))
    assert [int(r["tile"]) for r in index] == list(range(1, COUNT + 1))
    variants = breed_variants(PARENTS, DOMAINS, COUNT, seed=5)
    for r, v in zip(index, variants):
        k = int(r["tile"]) - 1
        assert (int(r["sheet"]), int(r["row"]), int(r["col"])) == (k // 6 + 1, (k % 6) // cols + 1, k % cols + 1)
        consts = dict(item.split("=") for item in r["constants"].split())
        assert parse_postfix(r["postfix"], {n: float(x) for n, x in consts.items()}) == v.expr
        assert r["op"] == v.line
        assert tuple(float(x) for x in r["domain"].split()) == tuple(x for pair in v.domain for x in pair)
        tile = decode_png(files[os.path.relpath(tile_path(str(d), k), d)])
        assert tile.shape == (20, 24, 4)
    # The sheets: tiles laid out in the layout, numbered through the atlas (gap 2 px).
    sheet1, sheet2 = (decode_png(files[f"sheet-000{s}.png"]) for s in (1, 2))
    assert sheet1.shape == (rows * 20 + (rows - 1) * 2, cols * 24 + (cols - 1) * 2, 3)
    assert sheet2.shape == sheet1.shape
    # A tile's pixels appear on its sheet (away from the number in the corner).
    t5 = decode_png(files[os.path.join("tiles", "000005.png")])
    cell = sheet1[22:42, 26:50]
    alpha = t5[..., 3:4].astype(int)
    composited = (t5[..., :3].astype(int) * alpha + np.array([24, 24, 28]) * (255 - alpha) + 127) // 255
    assert np.array_equal(cell[12:, 12:], composited[12:, 12:])
    assert not np.array_equal(sheet1[:20, :24], sheet2[:20, :24])
    # atlas.json names the parents that the breeder lines number.
    import json

    meta = json.loads(files[ATLAS_FILE])
    assert meta["count"] == COUNT and meta["seed"] == 5
    assert [parse_postfix(p["postfix"], {k: float(x) for k, x in p["constants"].items()})
            for p in meta["parent_equations"]] == [e.renamed_constants() for e in PARENTS]
    # Each sheet's equations, as an equation-renderer file, are the index's.
    from ga.files import read_equation_file

    second = read_equation_file(os.path.join(d, "sheet-0002.txt"))
    assert second.layout == LAYOUT and second.grid == SETTINGS.grid
    assert [e.renamed_constants() for e in second.equations] == [v.expr for v in variants[6:]]  # a1.. per equation


def test_an_interrupted_atlas_resumes_without_redoing_tiles_and_ends_identical(tmp_path, reference):
    _, expected = reference
    d = tmp_path / "atlas"
    with pytest.raises(KeyboardInterrupt):
        _atlas(d, executor=CountingExecutor(fail_after=3))
    done = sorted(os.listdir(d / "tiles"))
    assert len(done) == 3  # what arrived before the interruption is on disk, nothing half-written
    assert not os.path.exists(sheet_path(str(d), 1))
    stamps = {name: os.stat(d / "tiles" / name).st_mtime_ns for name in done}

    again = CountingExecutor()
    result = _atlas(d, executor=again)
    assert again.submitted == COUNT - 3  # only the missing tiles were rendered
    assert (result.rendered, result.skipped, result.missing) == (COUNT - 3, 3, 0)
    assert {name: os.stat(d / "tiles" / name).st_mtime_ns for name in done} == stamps
    assert _snapshot(d) == expected

    third = CountingExecutor()
    result = _atlas(d, executor=third)
    assert third.submitted == 0 and result.skipped == COUNT and _snapshot(d) == expected


def test_a_truncated_tile_is_rendered_again_and_stale_parts_removed(tmp_path, reference):
    _, expected = reference
    d = tmp_path / "atlas"
    _atlas(d)
    tile3 = d / "tiles" / "000003.png"
    tile3.write_bytes(tile3.read_bytes()[:-20])  # what a power cut may leave of an unflushed file
    (d / "tiles" / "000004.png").write_bytes(b"")
    (d / "tiles" / ".000005.png.part-999").write_bytes(b"half")  # a process killed mid-write
    counter = CountingExecutor()
    result = _atlas(d, executor=counter)
    assert counter.submitted == 2 and result.rendered == 2 and result.complete
    assert _snapshot(d) == expected


def test_a_limited_run_then_a_rerun_completes_the_atlas(tmp_path, reference):
    _, expected = reference
    d = tmp_path / "atlas"
    first = _atlas(d, limit=6)
    assert (first.rendered, first.missing, first.complete) == (6, 2, False)
    assert first.sheets == [sheet_path(str(d), 0)]  # tiles 1–6 make sheet 1; sheet 2 waits
    assert not os.path.exists(sheet_path(str(d), 1))
    counter = CountingExecutor()
    second = _atlas(d, executor=counter)
    assert counter.submitted == 2 and second.complete
    assert _snapshot(d) == expected


def test_a_larger_count_extends_an_atlas(tmp_path, reference):
    _, expected = reference
    d = tmp_path / "atlas"
    _atlas(d, count=4)
    counter = CountingExecutor()
    _atlas(d, executor=counter)
    assert counter.submitted == COUNT - 4
    assert _snapshot(d) == expected


def test_an_atlas_of_other_settings_is_refused(tmp_path, reference):
    d = tmp_path / "atlas"
    _atlas(d, count=2)
    before = _snapshot(d)
    with pytest.raises(AtlasMismatch, match="seed"):
        _atlas(d, count=2, seed=6)
    with pytest.raises(AtlasMismatch, match="settings"):
        _atlas(d, count=2, settings=RenderSettings(size=(24, 20), grid=13))
    assert _snapshot(d) == before
    (d / ATLAS_FILE).write_text("{not json")
    with pytest.raises(AtlasMismatch, match="not an atlas"):
        _atlas(d, count=2)


def test_failed_tiles_are_reported_kept_and_lost_workers_retried(tmp_path, reference):
    _, expected = reference
    d = tmp_path / "atlas"
    bad = TaskError(1, "xx*+", "FormatError: bad equation")
    lost = TaskError(4, "zz*", "its worker died repeatedly", "worker")
    result = _atlas(d, executor=CountingExecutor(replace={1: bad, 4: lost}))
    assert result.errors == ["tile 2 (xx*+): FormatError: bad equation"]
    assert result.missing == 1 and not os.path.exists(tile_path(str(d), 4))
    sheet = decode_png((d / "sheet-0002.png").read_bytes())  # tiles 7, 8: complete
    assert sheet.shape[0] > 0
    counter = CountingExecutor()
    result = _atlas(d, executor=counter)
    assert counter.submitted == 1  # the lost tile, not the failed one
    assert result.complete and len(result.errors) == 1
    sheet1 = decode_png((d / "sheet-0001.png").read_bytes())
    assert np.all(sheet1[16:20, 26:50] == (90, 20, 24))  # tile 2 is marked as failed
    files = _snapshot(d)
    assert files.pop(os.path.join("tiles", "000002.err")).startswith(b"tile 2 (xx*+)")
    assert set(files) == set(expected) - {os.path.join("tiles", "000002.png")}
    assert files[os.path.join("tiles", "000005.png")] == expected[os.path.join("tiles", "000005.png")]


def test_module_examples_run():
    import doctest

    import workbench.studies.atlas

    result = doctest.testmod(workbench.studies.atlas, optionflags=doctest.ELLIPSIS)
    assert result.attempted > 0 and result.failed == 0


# -- the command ----------------------------------------------------------------------------
def _cli(*argv):
    from workbench.cli import main

    return main(["atlas", *argv])


def test_command_from_a_file_and_from_a_session(tmp_path, capsys):
    from ga.files import write_equation_file
    from workbench.evolve.session import Session

    eq = tmp_path / "parents.txt"
    write_equation_file(eq, PARENTS[:2], grid=12, domains=DOMAINS[:2])
    out = tmp_path / "from-file"
    assert _cli("--from", str(eq), "--count", "5", "-o", str(out), "--size", "24", "--grid", "12",
                "--sheet", "2x2", "-q", "--workers", "1") == 0
    printed = capsys.readouterr().out.split()
    assert printed == [str(out / "index.tsv"), str(out / "sheet-0001.png"), str(out / "sheet-0002.png")]
    # Same parents through a session: the same atlas, byte for byte.
    session = Session.from_file(str(eq), directory=str(tmp_path / "session"))
    session.save()
    out2 = tmp_path / "from-session"
    assert _cli("--from", str(tmp_path / "session"), "--count", "5", "-o", str(out2), "--size", "24",
                "--grid", "12", "--sheet", "2x2", "-q") == 0
    a, b = _snapshot(out), _snapshot(out2)
    a.pop(ATLAS_FILE), b.pop(ATLAS_FILE)  # they name different sources
    assert a == b
    capsys.readouterr()
    assert _cli("--from", str(tmp_path / "session"), "--ranked", "--count", "5", "-o", str(tmp_path / "x")) == 2
    assert "no ranking" in capsys.readouterr().err
    assert _cli("--from", "torus,nonesuch", "--count", "2", "-o", str(tmp_path / "y")) == 2
    assert "library" in capsys.readouterr().err
    # A rerun with another seed into the same directory is refused with one line.
    assert _cli("--from", str(eq), "--count", "5", "-o", str(out), "--size", "24", "--grid", "12",
                "--sheet", "2x2", "-q", "--seed", "9") == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "seed" in err[0]


@pytest.mark.xdist_group("cluster")
def test_atlas_through_a_local_dask_cluster_is_byte_identical(tmp_path, reference):
    import distributed  # in the test extra: a broken install fails, it does not skip
    from workbench.render import DaskExecutor

    _, expected = reference
    with distributed.LocalCluster(n_workers=2, processes=True, threads_per_worker=1, host="127.0.0.1",
                                  dashboard_address=None, silence_logs=40,
                                  # the scheduler's HTTP server on an ephemeral port: 8787 may be taken
                                  scheduler_kwargs={"dashboard_address": "127.0.0.1:0"}) as lc, \
            distributed.Client(lc, set_as_default=False) as client:
        client.wait_for_workers(2, timeout=60)
        d = tmp_path / "atlas"
        result = _atlas(d, executor=DaskExecutor(client))
        assert result.complete
        # The command through --scheduler: the same atlas as with local threads.
        args = ["--from", "torus,heart", "--count", "5", "--size", "24", "--grid", "12", "--sheet", "2x2", "-q"]
        assert _cli(*args, "-o", str(tmp_path / "cli-dask"), "--scheduler", lc.scheduler_address) == 0
    assert _snapshot(d) == expected
    assert _cli(*args, "-o", str(tmp_path / "cli-local")) == 0
    assert _snapshot(tmp_path / "cli-dask") == _snapshot(tmp_path / "cli-local")
