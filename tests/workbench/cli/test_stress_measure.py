"""``workbench stress``'s per-tree figures: ``--only`` re-checks trees of the stream by index,
``--per-tree FILE`` lists the trees with verified pole pixels or lost root pixels."""

import argparse

import pytest

from workbench.cli import main
from workbench.cli.commands import stress


def test_only_checks_the_listed_trees_of_the_same_stream(capsys, tmp_path):
    per_tree = tmp_path / "trees.tsv"
    assert main(["stress", "--count", "12", "--only", "3,7-8", "--grid", "8", "--size", "8", "--quiet",
                 "--per-tree", str(per_tree), "--analytic-every", "1"]) == 0
    assert "stress: 3 trees " in capsys.readouterr().out
    header = per_tree.read_text().splitlines()[0]
    assert header.split("\t") == ["# tree", *stress.PER_TREE, "postfix"]


def test_the_index_list_is_checked():
    assert stress._index_list("3, 7-9,12") == frozenset({3, 7, 8, 9, 12})
    for bad in ("x", "-3", "", "4-a"):
        with pytest.raises(argparse.ArgumentTypeError):
            stress._index_list(bad)


def test_a_tree_with_a_pole_pixel_is_listed(tmp_path, monkeypatch):
    # The per-tree rows are the deltas of the run's sums: a tree whose verified render is given a
    # pole pixel (planted) is listed with it, the others are not.
    real = stress._verified_stats

    def planted(stats, tree, volume, res, scale):
        real(stats, tree, volume, res, scale)
        stats["pole_hits_verified"] += 1

    monkeypatch.setattr(stress, "_verified_stats", planted)
    per_tree = tmp_path / "trees.tsv"
    main(["stress", "--count", "6", "--grid", "8", "--size", "8", "--quiet", "--per-tree", str(per_tree)])
    rows = [line.split("\t") for line in per_tree.read_text().splitlines()[1:]]
    assert rows and all(int(r[1]) >= 1 for r in rows)
    assert len({r[0] for r in rows}) == len(rows)
