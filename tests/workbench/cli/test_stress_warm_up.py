"""``workbench stress`` times the steady state: one tree runs every timed path before the clock.

The first call of a numba kernel compiles it or loads it from the cache; counted in the pole
figures' thread CPU time it made the mask cost read 350 % (10,000 trees, cold cache) instead of
~20 %.  The warm-up is only worth its name if its tree takes every path the figures time.
"""

import argparse

import dsr
from ga.postfix import to_postfix
from workbench.cli.commands import stress
from workbench.studies.analytic import render_analytic


def _args(**kw):
    base = dict(count=1, seed=0, grid=12, size=16, analytic_every=20, failures=None, quiet=True)
    base.update(kw)
    return argparse.Namespace(**base)


def test_the_warm_up_tree_takes_every_timed_path():
    failures = []
    figures = stress.warm_up(_args(), dsr.DEFAULT_DOMAIN, failures, dsr, to_postfix, render_analytic)
    assert failures == []
    assert figures["pole_trees"] == 1 and figures["pole_cells"] > 0       # the pole mask ran
    assert figures["hits_after"] > 0                                       # the masked render
    assert figures["hits_verified"] > 0                                    # the verified render
    assert figures["analytic"] == 1 and figures["roots_seen"] > 0          # the analytic renderer and lost roots
    assert figures["with_surface"] == 1


def test_the_warm_up_is_not_counted_and_its_failures_are(monkeypatch, capsys):
    from workbench.cli import main

    assert main(["stress", "--count", "3", "--grid", "8", "--size", "8", "--quiet"]) == 0
    assert "stress: 3 trees " in capsys.readouterr().out

    def broken(res, camera, shape=None):
        return ["a planted problem"]

    monkeypatch.setattr(stress, "check_render", broken)
    failures = []
    stress.warm_up(_args(), dsr.DEFAULT_DOMAIN, failures, dsr, to_postfix, render_analytic)
    assert failures and all("warm-up tree" in problem for _, problem, _ in failures)
