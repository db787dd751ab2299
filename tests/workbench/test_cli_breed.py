"""``workbench breed`` and ``workbench select``: the paper's genetic breeder and equation selector."""

from __future__ import annotations

import json
import os

import numpy as np
import pytest

from ga import files
from ga.evaluate import evaluate
from ga.operators import crossover_at, mutation_points
from ga.ranking import parent_counts
from workbench.cli import main

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
PAPER_BREEDER = os.path.join(ROOT, "examples", "data", "paper_breeder.txt")

# The paper's example exactly as printed in section 4 (our own copy, should the shipped one move).
PAPER_TEXT = """\
2           # Number of equations
4           # Constants in first equation
3           # Value for constant 1 (a1)
2           # Value for constant 2 (a2)
0.9        # a3
1           # a4
xx*a0*yy*a1*+zz*a2*-a3+ # Postfix notation for equation
3           # Constants in second equation
12         # a5
5          # a6
4          # a7
xx*yy*+zz*+a4a4*a5a5*+-xx*yy*+zz*+a4a4*a5a5*+-*a6a4*a4*a5a5
*zz*-*--   # Torus (postfix notation)
2           # Equations in next generation
m2         # Generate a mutation of eq. 2
c1,2      # Cross-over with parents 1 and 2
"""


@pytest.fixture
def paper(tmp_path):
    path = tmp_path / "paper_breeder.txt"
    path.write_text(PAPER_TEXT)
    return str(path)


def signature(expr):
    return tuple((n.kind, n.name if n.kind == "var" else "", n.value) for n in expr.nodes)


def test_shipped_example_is_the_papers(paper):
    shipped = files.read_breeder_file(PAPER_BREEDER)
    ours = files.read_breeder_file(paper)
    assert shipped.equations == ours.equations and shipped.description == ours.description


def test_paper_example_gives_a_mutation_of_2_and_a_crossover_of_1_and_2(paper, tmp_path, capsys):
    out, lineage = tmp_path / "next.txt", tmp_path / "next.json"
    assert main(["breed", paper, "-o", str(out), "--seed", "1", "--lineage", str(lineage)]) == 0
    parents = files.read_breeder_file(paper).equations
    children = files.read_equation_file(out).equations
    assert len(children) == 2
    record = json.loads(lineage.read_text())
    first, second = record["children"]
    assert (first["op"], first["parents"], second["op"], second["parents"]) == ("m", [2], "c", [1, 2])
    # the mutant differs from equation 2 at the recorded node only (or lost a negation there)
    (node,) = first["nodes"]
    assert node in mutation_points(parents[1])
    if parents[1].nodes[node].kind == "neg":
        assert children[0].size == parents[1].size - 1
    else:
        diff = [k for k in range(parents[1].size)
                if signature(children[0])[k] != signature(parents[1])[k]]
        assert diff == [node]
    # the crossover child is equation 1 with the recorded subtree of equation 2
    i, j = second["nodes"]
    assert signature(children[1]) == signature(crossover_at(parents[0], parents[1], i, j)[0])
    text = capsys.readouterr().out
    assert "m2 at node" in text and "c1,2 at node" in text
    x = np.linspace(-29.5, 29.5, 9)
    for child in children:
        assert np.all(np.isfinite(evaluate(child, x[:, None, None], x[None, :, None], x[None, None, :])))


def test_same_seed_same_bytes_other_seed_other_bytes(paper, tmp_path):
    def run(seed, name):
        out = tmp_path / name
        lineage = tmp_path / (name + ".json")
        assert main(["breed", paper, "-o", str(out), "--seed", str(seed), "--lineage", str(lineage),
                     "--describe", "m1 m2 c1,2 c2,1 b1,2,0.3 n k2", "-q"]) == 0
        return out.read_bytes() + lineage.read_bytes()

    assert run(5, "a.txt") == run(5, "b.txt")
    assert run(5, "a.txt") != run(6, "c.txt")


def test_simplify_keeps_the_values(paper, tmp_path):
    plain, simple = tmp_path / "plain.txt", tmp_path / "simple.txt"
    args = ["--seed", "9", "--describe", "m1 m2 c1,2 c2,1 b1,2", "-q"]
    assert main(["breed", paper, "-o", str(plain), *args]) == 0
    assert main(["breed", paper, "-o", str(simple), "--simplify", *args]) == 0
    rng = np.random.default_rng(0)
    points = [rng.uniform(-29.5, 29.5, 500) for _ in range(3)]
    a, b = files.read_equation_file(plain).equations, files.read_equation_file(simple).equations
    assert sum(e.size for e in b) < sum(e.size for e in a)  # the blend's 0.5 * ... folds
    for e, f in zip(a, b):
        np.testing.assert_array_equal(evaluate(e, *points), evaluate(f, *points))


def test_bred_file_is_read_by_breed_and_render(paper, tmp_path):
    gen1, gen2 = tmp_path / "gen1.txt", tmp_path / "gen2.txt"
    assert main(["breed", paper, "-o", str(gen1), "--seed", "2", "-q"]) == 0
    # an equation file has no description: --rank (or --describe) supplies it
    assert main(["breed", str(gen1), "-o", str(gen2), "--seed", "3", "--rank", "2,1",
                 "--population", "9", "-q"]) == 0
    second = files.read_equation_file(gen2)
    assert len(second.equations) == 9 and second.grid == files.read_equation_file(gen1).grid
    png = tmp_path / "gen2.png"
    assert main(["render", str(gen2), "-o", str(png), "--size", "24", "--grid", "8", "-q"]) == 0
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_select_writes_a_breeder_file_with_falling_parent_counts(paper, tmp_path, capsys):
    gen1, breedfile, gen2 = tmp_path / "gen1.txt", tmp_path / "breed.txt", tmp_path / "gen2.txt"
    assert main(["breed", paper, "-o", str(gen1), "--seed", "4", "--describe",
                 "m1 m2 c1,2 c2,1 m1", "-q"]) == 0
    assert main(["select", "--rank", "4,2,5", "--from", str(gen1), "-o", str(breedfile),
                 "--population", "30", "--seed", "1"]) == 0
    assert "parents per choice" in capsys.readouterr().out
    chosen = files.read_breeder_file(breedfile)
    generation = files.read_equation_file(gen1).equations
    # the chosen equations in rank order, renumbered 1, 2, 3
    assert [signature(e) for e in chosen.equations] == [signature(generation[k - 1]) for k in (4, 2, 5)]
    assert len(chosen.description) == 30
    counts = parent_counts(chosen.description, [1, 2, 3])
    assert counts[0] > counts[1] > counts[2] > 0
    assert main(["breed", str(breedfile), "-o", str(gen2), "--seed", "1", "-q"]) == 0
    assert len(files.read_equation_file(gen2).equations) == 30
    # and it is reproducible
    again = tmp_path / "again.txt"
    assert main(["select", "--rank", "4,2,5", "--from", str(gen1), "-o", str(again),
                 "--population", "30", "--seed", "1", "-q"]) == 0
    assert again.read_bytes() == breedfile.read_bytes()


@pytest.mark.parametrize("init", ["library", "random"])
def test_initial_populations(init, tmp_path):
    out = tmp_path / "gen0.txt"
    assert main(["breed", "--init", init, "--population", "12", "-o", str(out), "--seed", "1", "-q"]) == 0
    assert len(files.read_equation_file(out).equations) == 12
    if init == "library":
        assert main(["breed", "--init", init, "-o", str(out), "--spread", "-1"]) == 2


@pytest.mark.parametrize(
    "argv, message",
    [
        (["--rank", "3,1"], "no equation 3"),
        (["--describe", "m7"], "out of range"),
        (["--describe", "q1"], "unknown breeder operation"),
        (["--rank", "1,1"], "repeats"),
        (["--rank", "1", "--describe", "m1"], "either --describe or --rank"),
        (["--population", "5"], "--population"),
        (["--grid", "1"], "grid"),
        (["--spread", "-1"], "spread"),
        (["--domain", "0", "1", "0", "1", "1", "0"], "min < max"),
    ],
)
def test_bad_arguments_are_one_line_errors(paper, tmp_path, capsys, argv, message):
    out = tmp_path / "next.txt"
    assert main(["breed", paper, "-o", str(out), "--seed", "1", *argv]) == 2
    err = capsys.readouterr().err.strip()
    assert message in err and "\n" not in err
    assert not out.exists()


def test_equation_file_without_description_and_bad_files(paper, tmp_path, capsys):
    gen1 = tmp_path / "gen1.txt"
    assert main(["breed", paper, "-o", str(gen1), "--seed", "1", "-q"]) == 0
    assert main(["breed", str(gen1), "-o", str(tmp_path / "x.txt")]) == 2
    assert "--rank" in capsys.readouterr().err
    bad = tmp_path / "bad.txt"
    bad.write_text(PAPER_TEXT.replace("c1,2", "c1,9"))
    assert main(["breed", str(bad), "-o", str(tmp_path / "y.txt"), "--seed", "1"]) == 2
    err = capsys.readouterr().err
    assert "bad.txt:" in err and "out of range" in err
    assert main(["breed", str(tmp_path / "missing.txt"), "-o", str(tmp_path / "z.txt")]) == 2
    assert main(["select", "--rank", "9", "--from", str(gen1), "-o", str(tmp_path / "s.txt")]) == 2
    assert "no equation 9" in capsys.readouterr().err
    assert main(["breed", "-o", str(tmp_path / "w.txt")]) == 2


def test_without_seed_the_printed_seed_repeats_the_run(paper, tmp_path, capsys):
    first, second = tmp_path / "first.txt", tmp_path / "second.txt"
    assert main(["breed", paper, "-o", str(first), "--describe", "m1 m2 c1,2 n", "-q"]) == 0
    err = capsys.readouterr().err
    seed = err.split("seed")[-1].strip()
    assert seed.isdigit()
    assert main(["breed", paper, "-o", str(second), "--describe", "m1 m2 c1,2 n", "-q",
                 "--seed", seed]) == 0
    assert first.read_bytes() == second.read_bytes()


def test_breeding_figures_example_runs(tmp_path):
    import importlib.util

    spec = importlib.util.spec_from_file_location("breeding_figures", os.path.join(ROOT, "examples", "breeding_figures.py"))
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    pngs = module.figures(str(tmp_path), size=12, grid=8)
    assert len(pngs) == 3 and all(open(p, "rb").read(8) == b"\x89PNG\r\n\x1a\n" for p in pngs)
    mutations = files.read_equation_file(tmp_path / "fig6_mutations.txt").equations
    assert len(mutations) == 16 and len(set(mutations)) > 8
