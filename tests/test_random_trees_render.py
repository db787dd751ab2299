"""Random bred trees never break the renderer (issue 7, part 4), on a bounded CI budget.

Each example breeds a short lineage from a seed (random trees, the rescaled classics, mutation,
crossover, blend – :func:`workbench.cli.commands.stress.breed_stream`), voxelises the last tree on a
small grid and renders it with both DSR methods and the analytic renderer.  The long run is
``workbench stress --count 10000`` (see its module).
"""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

import dsr
from ga.evaluate import compile_expr
from workbench.studies.analytic import render_analytic
from workbench.cli.commands.stress import _full_scene, breed_stream, check_render


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), generations=st.integers(1, 12), grid=st.sampled_from([6, 11, 16]),
       full_scene=st.booleans())
def test_random_bred_trees_render_cleanly(seed, generations, grid, full_scene):
    rng = np.random.default_rng(seed)
    *_, tree = breed_stream(rng, generations)
    volume = dsr.voxelise(compile_expr(tree), grid, dsr.DEFAULT_DOMAIN)
    camera = dsr.auto_camera(volume, 0.0, width=20, height=16)
    hits = {}
    scene = _full_scene() if full_scene else None  # shadow rays and 4 samples per pixel
    for method in ("linear", "exact"):
        res = dsr.render(volume, camera, scene, iso=0.0, method=method)
        assert check_render(res, camera, volume.shape) == []
        hits[method] = res.hit_mask
    small = camera.with_size(10, 8)
    res = render_analytic(tree, small, 0.0, domain=dsr.DEFAULT_DOMAIN, max_steps=2000)
    assert check_render(res, small) == []
    assert res.counters["unresolved"] <= res.counters["rays"]


def test_check_render_catches_broken_results():
    # The checker itself must be able to fail: a NaN depth on a hit pixel and a wrong counter.
    volume = dsr.voxelise(lambda x, y, z: x * x + y * y + z * z - 100.0, 12)
    camera = dsr.auto_camera(volume, width=12, height=12)
    res = dsr.render(volume, camera)
    assert check_render(res, camera, volume.shape) == []
    depth = res.depth.copy()
    depth[res.hit_mask] = np.nan

    class Broken:
        rgba, normals, hit_mask = res.rgba, res.normals, res.hit_mask
        counters = {**res.counters, "hits": res.counters["hits"] + 1}

    Broken.depth = depth
    problems = check_render(Broken, camera, volume.shape)
    assert any("non-finite depth" in p for p in problems)
    assert any("counters['hits']" in p for p in problems)


def test_stress_command_small_run(capsys):
    from workbench.cli import main

    assert main(["stress", "--count", "6", "--grid", "8", "--size", "12", "--analytic-every", "3", "--quiet"]) == 0
    out = capsys.readouterr().out
    assert "6 trees" in out and "failures: 0" in out


def test_breed_stream_is_reproducible():
    from ga.postfix import to_postfix

    a = [to_postfix(t) for t in breed_stream(np.random.default_rng(5), 30)]
    b = [to_postfix(t) for t in breed_stream(np.random.default_rng(5), 30)]
    assert a == b and len(set(a)) > 20


def test_stress_reports_pole_figures(capsys):
    # 60 bred trees, every 2nd analytic: the mask removes pole pixels and loses (almost) no true
    # root.  Measured: pole pixels 35 -> 12, 1 of 389 root pixels lost (a 16³ cell, 4 units
    # wide, whose only sign changes are across a pole with a root branch hugging it).
    import re

    from workbench.cli import main

    assert main(["stress", "--count", "60", "--grid", "16", "--size", "24", "--analytic-every", "2", "--quiet"]) == 0
    out = capsys.readouterr().out
    m = re.search(r"pole pixels of linear before (\d+) of (\d+) hits, after (\d+) of (\d+); "
                  r"true-root pixels lost against the analytic renderer (\d+) of (\d+)", out)
    assert m, out
    before, _, after, _, lost, seen = (int(g) for g in m.groups())
    assert before > after and lost <= 0.01 * seen and seen > 100
    assert "for trees with denominators" in out
