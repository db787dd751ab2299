"""Sessions that breed worth-looking-at generations (issue 12): the screen's records, paper mode,
diversity, closed newcomers, and the breeding flags of the CLI."""

from __future__ import annotations

import argparse
import itertools

import numpy as np
import pytest

from ga import files
from ga.random_trees import closed_in
from workbench.evolve.session import (
    DIVERSITY_RANGE,
    PAPER_RANKING,
    Session,
    SessionParams,
    diversity_settings,
)
from workbench.render.viability import fingerprint, similarity

BOX = ((-29.5, 29.5),) * 3


@pytest.fixture(scope="module")
def bred():
    session = Session.from_library(seed=4)
    session.set_ranking([0, 1, 2])
    session.breed()
    return session


def test_default_breeding_records_every_redraw(bred):
    gen = bred.current
    assert len(gen) == 20
    assert gen.redraws == sum(ind.retries for ind in gen.individuals) > 0
    redrawn = [ind for ind in gen.individuals if ind.retries]
    assert all(len(ind.rejected) == ind.retries for ind in redrawn)
    reasons = {r.split()[0] for ind in redrawn for r in ind.rejected}
    assert reasons <= {"empty", "poles", "plane", "repeat", "debris", "fringes", "cut", "kept:"}
    counters = bred.last_screen.counters
    assert counters["refused"] == gen.redraws
    # the records survive a save
    again = Session.from_json(bred.to_json())
    assert [(i.retries, i.rejected) for i in again.current.individuals] == \
        [(i.retries, i.rejected) for i in gen.individuals]


def test_default_children_have_surfaces_and_do_not_repeat_each_other(bred):
    gen = bred.current
    fps = [fingerprint(ind.expr, ind.domain) for ind in gen.individuals]
    checked = [k for k, ind in enumerate(gen.individuals)
               if "unchecked" not in ind.note and "kept" not in ind.note]
    assert all(fps[k].pixels >= 4 for k in checked)
    repeats = sum(1 for a, b in itertools.combinations(checked, 2) if similarity(fps[a], fps[b]) >= 0.9)
    assert repeats <= 1


def test_the_screen_judges_the_sessions_tiles_and_hands_their_volumes_to_the_render():
    from workbench.render.generation import render_generation

    session = Session.from_library(seed=4, params=SessionParams(grid=24))
    session.set_ranking([0, 1, 2])
    gen = session.breed()
    assert session.last_screen.grid == 24
    assert session.last_screen.counters["plane_render"] == sum(
        ind.rejected.count("plane (render)") for ind in gen.individuals)
    tiles = render_generation(gen.individuals, grid=24, size=48, progress=False)
    # every child the screen took was rendered from its volume (elites and the newcomers drawn
    # once the screen's budget was spent are never checked)
    checked = [not ind.op.startswith("k") and "unchecked" not in ind.note for ind in gen.individuals]
    handed = [t.voxelise_seconds == 0.0 for t in tiles]
    assert sum(checked) >= len(gen) // 2 and handed == checked
    assert all(t.volume.shape == (24, 24, 24) for t in tiles)


def test_the_same_seed_breeds_the_same_generation_screen_included():
    a, b = Session.from_library(seed=9), Session.from_library(seed=9)
    for s in (a, b):
        s.set_ranking([2, 0])
        s.breed()
    assert a.to_json() == b.to_json()


def test_paper_mode_is_the_papers_breeder():
    session = Session.from_library(seed=4, params=SessionParams(breed={"paper": True}))
    session.set_ranking([0, 1, 2])
    gen = session.breed()
    assert {line[0] for line in gen.description} <= {"m", "c"}
    assert session.last_screen is None
    assert gen.redraws == 0
    assert PAPER_RANKING["elites"] == 0 and PAPER_RANKING["blend"] == PAPER_RANKING["newcomer"] == 0


def test_random_start_is_closed_distinct_shapes_and_the_old_one_stays():
    session = Session.from_random(seed=2)
    inds = session.current.individuals
    closed = [closed_in(i.expr, i.domain) for i in inds]
    assert sum(closed) >= 0.9 * len(inds)
    fps = [fingerprint(i.expr, i.domain) for i in inds]
    near = sum(1 for a, b in itertools.combinations(fps, 2) if similarity(a, b) >= 0.95)
    assert near <= 1
    old = Session.from_random(seed=2, params=SessionParams(breed={"envelope": False}))
    assert sum(closed_in(i.expr, i.domain) for i in old.current.individuals) < 0.5 * len(inds)


def test_diversity_steers_spread_shares_and_threshold():
    from ga.ranking import RankingParams

    base = RankingParams()
    levels = [diversity_settings(d, base) for d in range(DIVERSITY_RANGE[0], DIVERSITY_RANGE[1] + 1)]
    spreads = [s["spread"] for s in levels]
    newcomers = [s["ranking"]["newcomer"] for s in levels]
    thresholds = [s["similarity"] for s in levels]
    assert spreads == sorted(spreads) and len(set(spreads)) == len(spreads)
    assert newcomers == sorted(newcomers)
    assert thresholds == sorted(thresholds, reverse=True)
    assert diversity_settings(0, base)["spread"] == 0.5
    with pytest.raises(ValueError):
        diversity_settings(DIVERSITY_RANGE[1] + 1, base)
    more = Session.from_library(seed=4, params=SessionParams(breed={"diversity": 3}))
    less = Session.from_library(seed=4, params=SessionParams(breed={"diversity": -3}))
    for s in (more, less):
        s.set_ranking([0, 1, 2])
        s.breed()
    assert sum(l.startswith("n") for l in more.current.description) > \
        sum(l.startswith("n") for l in less.current.description)


def test_library_children_live_in_their_first_parents_box(bred):
    parent = bred.generations[0]
    for ind in bred.current.individuals:
        if ind.parents:
            assert ind.domain == parent.individuals[ind.parents[0]].domain


# -- CLI ------------------------------------------------------------------------------------------
def test_evolve_breeding_flags_become_session_parameters():
    from workbench.cli.commands.evolve import breeding_options
    from workbench.errors import WorkbenchError

    ns = argparse.Namespace(paper=True, diversity=2, prefer_closed=True, envelope=False)
    assert breeding_options(ns) == {"paper": True, "diversity": 2, "viability": {"prefer_closed": True},
                                    "envelope": False}
    assert breeding_options(argparse.Namespace(paper=False, diversity=0, prefer_closed=False,
                                               envelope=True)) == {}
    with pytest.raises(WorkbenchError, match="diversity"):
        breeding_options(argparse.Namespace(paper=False, diversity=9, prefer_closed=False, envelope=True))


def test_breed_cli_paper_mode_and_screen(tmp_path, capsys):
    from workbench.cli import main

    gen0 = tmp_path / "g0.txt"
    assert main(["breed", "--init", "library", "--population", "20", "-o", str(gen0), "--seed", "1", "-q"]) == 0
    text = gen0.read_text()
    assert "domain -20.0 20.0 -20.0 20.0 -20.0 20.0" in text  # the torus in its own box, verbatim
    paper = tmp_path / "paper.txt"
    assert main(["breed", str(gen0), "--rank", "1,2,3", "--population", "20", "--paper", "-o", str(paper),
                 "--seed", "2"]) == 0
    out = capsys.readouterr().out
    lines = [l.split()[1] for l in out.splitlines() if l.strip()[:1].isdigit()]
    assert {l[0] for l in lines} <= {"m", "c"} and "screen:" not in out
    screened = tmp_path / "screened.txt"
    assert main(["breed", str(gen0), "--rank", "1,2,3", "--population", "20", "-o", str(screened),
                 "--seed", "2", "--lineage", str(tmp_path / "lin.json")]) == 0
    out = capsys.readouterr().out
    assert "screen:" in out
    import json

    record = json.loads((tmp_path / "lin.json").read_text())
    assert sum(c["retries"] for c in record["children"]) > 0
    parsed = files.read_file(screened)
    assert len(parsed.equations) == 20


@pytest.mark.parametrize("seed", [0, 4])
def test_the_first_library_generation_is_screened_too(seed):
    from workbench.render.viability import is_flat

    # seeds 0 and 4 drew stacks of planes (z^a1 + z*z - a2*a2) among their variations before
    session = Session.from_library(seed=seed)
    inds = session.current.individuals
    classics = [ind for ind in inds if not ind.op]
    variations = [ind for ind in inds if ind.op]
    assert len(classics) == 12 and len(variations) == 8
    assert any(ind.retries for ind in variations)
    assert all(len(ind.rejected) == ind.retries < 20 for ind in variations)
    fps = [fingerprint(ind.expr, ind.domain) for ind in inds]
    for ind, fp in zip(inds, fps):
        if ind.op:
            assert fp.pixels >= 4 and not is_flat(fp.curvatures)
    for k, ind in enumerate(inds):
        if ind.op:
            assert max(similarity(fps[k], fps[j]) for j in range(len(inds)) if j != k) < 0.9
    again = Session.from_library(seed=seed)
    assert again.to_json() == session.to_json()
    # paper mode: the variations only have to cross 0, as before (no screen, no records)
    paper = Session.from_library(seed=seed, params=SessionParams(breed={"paper": True}))
    assert all(ind.retries == 0 for ind in paper.current.individuals)


def test_breed_init_library_screens_its_variations(tmp_path):
    from workbench.cli import main
    from workbench.render.viability import is_flat

    out, paper = tmp_path / "g0.txt", tmp_path / "p0.txt"
    assert main(["breed", "--init", "library", "--population", "20", "-o", str(out), "--seed", "4", "-q"]) == 0
    assert main(["breed", "--init", "library", "--population", "20", "-o", str(paper), "--seed", "4", "-q",
                 "--paper"]) == 0
    screened, plain = files.read_file(str(out)), files.read_file(str(paper))
    assert screened.equations[:12] == plain.equations[:12]  # the classics, verbatim, either way
    assert screened.equations[12:] != plain.equations[12:]
    fps = [fingerprint(e, screened.domain_of(k) or BOX) for k, e in enumerate(screened.equations)]
    for k in range(12, 20):
        assert fps[k].pixels >= 4 and not is_flat(fps[k].curvatures)
        assert max(similarity(fps[k], fps[j]) for j in range(20) if j != k) < 0.9
