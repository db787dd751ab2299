"""Sessions: headless logic, exact JSON round trip, refusal of bad files, saves that lose nothing."""

from __future__ import annotations

import json
import math
import os

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ga import X, Y, Z, Expr, Node, const
from ga.errors import FormatError
from ga import atomic  # the recipe workbench.evolve.session writes with
from workbench.evolve.session import SCHEMA_VERSION, SESSION_FILE, Individual, Session, SessionParams, ancestry


def _sphere(r2=100.0):
    return X * X + Y * Y + Z * Z - const("a1", r2)


def _equations():
    return [
        _sphere(),
        X * X + const("a2", 2.0) * Y * Y + Z * Z - const("a1", 150.0),
        X * Y * Z - const("a1", 10.0),
        X * X + Y * Y - const("a1", 0.1) * Z - const("a2", 49.0),
    ]


def _session(**kw):
    return Session.from_equations(_equations(), seed=kw.pop("seed", 7), params=SessionParams(population=6), **kw)


# -- logic ---------------------------------------------------------------------------------------
def test_rank_breed_back_and_branch():
    s = _session()
    with pytest.raises(ValueError, match="rank"):
        s.breed()
    s.set_ranking([2, 0])
    g1 = s.breed()
    assert (g1.id, g1.parent, s.current_id, len(g1)) == (1, 0, 1, 6)
    assert len(g1.description) == 6
    # Every child names its parents in generation 0 (0-based) and the line that made it.
    for ind in g1.individuals:
        assert all(p in (2, 0) for p in ind.parents)
        assert ind.op[0] in "mckbn"
    assert g1.individuals[0].op == "k3" and g1.individuals[0].expr == s.generations[0].individuals[2].expr
    assert s.back() and s.current_id == 0 and not s.back()
    assert s.generations[0].ranking == [2, 0]  # going back keeps the ranking
    s.set_ranking([1])
    g2 = s.breed()  # a branch: generation 1 is kept
    assert (g2.id, g2.parent) == (2, 0) and len(s.generations) == 3
    s.back()
    assert s.forward() and s.current_id == 2  # forward goes to the newest child


def test_breeding_is_a_function_of_seed_and_history():
    a, b = _session(seed=11), _session(seed=11)
    for s in (a, b):
        s.set_ranking([1, 3, 0])
        s.breed()
        s.set_ranking([0, 2])
        s.breed()
    assert a.to_json() == b.to_json()
    c = _session(seed=12)
    c.set_ranking([1, 3, 0])
    c.breed()
    assert [i.expr for i in c.current.individuals] != [i.expr for i in a.generations[1].individuals]


def test_resumed_session_breeds_what_the_open_one_would(tmp_path):
    live = _session(directory=tmp_path)
    live.set_ranking([3, 1])
    live.breed()
    live.autosave()
    resumed = Session.load(tmp_path)
    for s in (live, resumed):
        s.set_ranking([0, 5, 2])
        s.breed()
    assert resumed.to_json() == live.to_json()


def test_ranking_validation_and_favourites():
    s = _session()
    with pytest.raises(ValueError):
        s.set_ranking([1, 1])
    with pytest.raises(IndexError):
        s.set_ranking([4])
    assert s.toggle_favourite(2) and s.favourites == [(0, 2)]
    assert not s.toggle_favourite(2) and s.favourites == []


def test_ancestry_walks_generations():
    s = _session()
    s.set_ranking([2, 0])
    s.breed()
    s.set_ranking([0, 1])
    s.breed()
    nodes, links = ancestry(s, 2, 0)  # k1 of generation 1's k3 of generation 0
    assert nodes[:3] == [(2, 0), (1, 0), (0, 2)]
    assert links[0].op == "k1" and links[0].parents == ((1, 0),)
    assert links[1].op == "k3" and links[1].parents == ((0, 2),)
    assert all(g < c[0] for link in links for c in [link.child] for g, _ in link.parents)


def test_long_ancestry_is_iterative():
    # 3000 generations of "keep": the walk must not recurse.
    from workbench.evolve.session import Generation

    ind = Individual(_sphere())
    gens = [Generation(0, None, [ind])]
    for g in range(1, 3000):
        gens.append(Generation(g, g - 1, [Individual(_sphere(), op="k1", parents=(0,))], [0]))
    s = Session(SessionParams(population=1), 0, gens, current=2999)
    nodes, links = s.lineage(0)
    assert len(nodes) == 3000 and len(links) == 2999


# -- JSON ----------------------------------------------------------------------------------------
NASTY = [0.1, -0.0, 5e-324, 1.7976931348623157e308, 1 / 3, math.pi * 1e-300, 123456789.123456789]


def test_constants_round_trip_exactly(tmp_path):
    exprs = [X * const("a1", v) - const("a2", -v) for v in NASTY]
    s = Session.from_equations(exprs, seed=3, directory=tmp_path)
    s.save()
    back = Session.load(tmp_path)
    for a, b in zip(s.current.individuals, back.current.individuals):
        assert a.expr == b.expr  # Expr equality is bitwise on constants (-0.0 != 0.0)
        assert [v.hex() for v in a.expr.constants.values()] == [v.hex() for v in b.expr.constants.values()]
    assert '"0.1"' in (tmp_path / SESSION_FILE).read_text()  # readable, not only exact


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 2**32 - 1))
def test_random_trees_round_trip(seed):
    from ga.random_trees import random_population

    rng = np.random.default_rng(seed)
    trees = random_population(4, rng, ensure_crossing=False)
    s = Session.from_equations(trees, seed=seed)
    back = Session.from_json(s.to_json())
    assert [i.expr for i in back.current.individuals] == [i.expr for i in s.current.individuals]
    assert back.to_json() == s.to_json()


def test_json_is_strict_sorted_and_stable(tmp_path):
    s = _session(directory=tmp_path)
    s.set_ranking([1, 0])
    s.breed()
    s.save()
    first = (tmp_path / SESSION_FILE).read_bytes()
    s.save()
    assert (tmp_path / SESSION_FILE).read_bytes() == first  # two saves, identical bytes
    text = first.decode()
    data = json.loads(text, parse_constant=lambda c: pytest.fail(f"non-JSON token {c}"))
    assert data["schema_version"] == SCHEMA_VERSION
    assert json.dumps(data, sort_keys=True, indent=1, ensure_ascii=False) + "\n" == text
    assert "NaN" not in text and "Infinity" not in text
    # No float literals at all: every float is an exact repr string.
    def walk(v):
        assert not isinstance(v, float), v
        if isinstance(v, dict):
            [walk(x) for x in v.values()]
        if isinstance(v, list):
            [walk(x) for x in v]
    walk(data)


def test_nan_and_infinite_constants_stay_json(tmp_path):
    s = Session.from_equations([X - const("a1", math.inf), Y * const("a1", math.nan)], directory=tmp_path)
    s.save()
    json.loads((tmp_path / SESSION_FILE).read_text(), parse_constant=lambda c: pytest.fail(c))
    back = Session.load(tmp_path)
    assert back.current.individuals[0].expr == s.current.individuals[0].expr
    assert math.isnan(back.current.individuals[1].expr.constants["a1"])


def test_breed_params_round_trip():
    params = SessionParams(population=6, breed={"spread": 0.3, "steepness": 1.5, "elites": 2,
                                                "blend_weights": [0.1, 0.9]})
    s = Session.from_equations(_equations(), params=params)
    back = Session.from_json(s.to_json())
    assert back.params == params
    s.set_ranking([0, 1, 2])
    back.set_ranking([0, 1, 2])
    assert s.breed().individuals[:2] == back.breed().individuals[:2]  # elites=2 honoured


# -- refusing bad files --------------------------------------------------------------------------
def _saved(tmp_path):
    s = _session(directory=tmp_path)
    s.set_ranking([0])
    s.breed()
    return s.save()


def _one_line_error(path):
    with pytest.raises(FormatError) as info:
        Session.load(path)
    message = str(info.value)
    assert "\n" not in message and message.startswith(str(path))
    return message


@pytest.mark.parametrize("keep", [0, 1, 40, 0.5, 0.99])
def test_truncated_file_is_refused(tmp_path, keep):
    path = _saved(tmp_path)
    data = open(path, "rb").read()
    n = int(len(data) * keep) if isinstance(keep, float) else keep
    open(path, "wb").write(data[:n])
    message = _one_line_error(path)
    assert "truncated" in message or "corrupt" in message


@pytest.mark.parametrize(
    "edit, words",
    [
        (lambda d: d.update(schema_version=SCHEMA_VERSION + 1), "newer"),
        (lambda d: d.pop("schema_version"), "schema_version"),
        (lambda d: d.update(format="something else"), "not a workbench session"),
        (lambda d: d["generations"][0]["individuals"][0].update(postfix="xx*q+"), "postfix"),
        (lambda d: d["generations"][0]["individuals"][0]["constants"].update(a1="1.50"), "exact float"),
        (lambda d: d["generations"][1].update(parent=5), "parent"),
        (lambda d: d["generations"][0].update(ranking=[0, 99]), "ranking"),
        (lambda d: d.update(current=9), "generation"),
        (lambda d: d["params"].update(population="six"), "population"),
        (lambda d: d["generations"][0]["individuals"][0].update(domain=[["0x1p+0", "0x0p+0"]] * 3), "domain"),
    ],
)
def test_corrupt_and_newer_files_are_refused(tmp_path, edit, words):
    path = _saved(tmp_path)
    data = json.loads(open(path).read())
    edit(data)
    open(path, "w").write(json.dumps(data))
    assert words in _one_line_error(path)


def test_bare_nan_token_and_binary_garbage_are_refused(tmp_path):
    path = _saved(tmp_path)
    text = open(path).read().replace('"seed": 7', '"seed": NaN')
    open(path, "w").write(text)
    assert "NaN" in _one_line_error(path)
    open(path, "wb").write(b"\xff\xfe\x00garbage")
    assert "UTF-8" in _one_line_error(path)


def test_cli_style_error_is_one_line(tmp_path):
    path = tmp_path / SESSION_FILE
    path.write_text('{"format": "dsr-workbench-session", "schema_version": 1, "gen')
    message = _one_line_error(path)
    assert message.startswith(f"{path}:1:")


# -- saves that lose nothing ---------------------------------------------------------------------
class _Boom(OSError):
    pass


@pytest.mark.parametrize("step", ["open", "write", "flush", "fsync", "replace"])
def test_failed_save_keeps_previous_session(tmp_path, monkeypatch, step):
    s = _session(directory=tmp_path)
    s.set_ranking([1])
    s.save()
    before = (tmp_path / SESSION_FILE).read_bytes()
    s.set_ranking([1, 2, 3])  # a new state that fails to save

    import io

    class Failing(io.FileIO):
        def write(self, data):
            if step == "write":
                super().write(bytes(data)[:10])
                raise _Boom("write")
            return super().write(data)

        def flush(self):
            if step == "flush":
                raise _Boom("flush")
            return super().flush()

    def boom(*a, **k):
        raise _Boom(step)

    if step == "open":
        real_open = os.open

        def failing_create(path, flags, *a, **k):  # the temporary file is the only file created
            if flags & os.O_CREAT:
                raise _Boom("open")
            return real_open(path, flags, *a, **k)

        monkeypatch.setattr(atomic.os, "open", failing_create)
    elif step in ("write", "flush"):
        monkeypatch.setattr(atomic.os, "fdopen", lambda fd, mode="r", *a, **k: Failing(fd, "wb"))
    elif step == "fsync":
        monkeypatch.setattr(atomic.os, "fsync", boom)
    else:
        monkeypatch.setattr(atomic.os, "replace", boom)
    with pytest.raises(_Boom):
        s.save()
    monkeypatch.undo()
    assert sorted(os.listdir(tmp_path)) == [SESSION_FILE]
    assert (tmp_path / SESSION_FILE).read_bytes() == before
    assert Session.load(tmp_path).current.ranking == [1]


def test_individual_canonicalises_constant_names():
    e = X * 2.0 + Y * 2.0 - const("r", 3.0)  # literal names k<hex> and a custom name
    ind = Individual(e)
    assert list(ind.expr.constants) == ["a1", "a2"]
    assert Session.from_json(Session.from_equations([e]).to_json()).current.individuals[0] == ind


def test_a_100000_node_tree_saves_and_loads(tmp_path):
    # A chain x + a1 + a1 + ... : deep enough to break anything recursive.
    nodes = [Node("var", "x")]
    for _ in range(49_999):
        nodes += [Node("const", "a1", 0.5), Node("+")]
    big = Expr(nodes)
    assert big.size == 99_999
    s = Session.from_equations([big, _sphere()], directory=tmp_path)
    s.save()
    back = Session.load(tmp_path)
    assert back.current.individuals[0].expr == s.current.individuals[0].expr
