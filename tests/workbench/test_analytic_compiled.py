"""The compiled analytic renderer (dsr.analytic) against its NumPy twin (workbench.studies.analytic)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import dsr
from dsr.analytic import interval_tape, same_operands
from dsr.tape import OPCODES
from ga import X, Y, Z, const
from ga.evaluate import compile_expr
from ga.library import LIBRARY
from ga.random_trees import random_expr
from workbench.studies.analytic import render_analytic
from workbench.studies.interval import interval_evaluate

ROOT = Path(__file__).resolve().parents[2]


def _bits(a):
    a = np.asarray(a, dtype=np.float64)
    return np.where(np.isnan(a), np.uint64(0x7FF8000000000000), a.view(np.uint64))


def test_interval_kernel_is_the_numpy_interval_evaluator_bit_for_bit():
    # Where the program is the tree node for node (no constants folded) and the same-operand
    # flags are the tree evaluator's (u − u and u / u only), the compiled bounds are its bounds.
    rng = np.random.default_rng(11)
    compared = 0
    for _ in range(150):
        e = random_expr(rng, max_height=5, power_probability=0.2, negation_probability=0.1)
        program = compile_expr(e).instructions
        if len(program) != len(e.nodes):
            continue
        tape = dsr.Tape(program)
        same = same_operands(tape) & np.isin(tape.codes, [OPCODES["-"], OPCODES["/"]])
        centre = rng.uniform(-4, 4, (40, 3))
        half = rng.uniform(0, 3, (40, 3)) * rng.choice([0.0, 1e-6, 1e-2, 1.0], (40, 1))
        lo3, hi3 = centre - half, centre + half
        boxes = np.stack([lo3[:, 0], hi3[:, 0], lo3[:, 1], hi3[:, 1], lo3[:, 2], hi3[:, 2]], axis=1)
        got = interval_tape(tape, boxes, same=same)
        want = interval_evaluate(e, *boxes.T, zero_signs=True)
        for g, w in zip(got, want):
            np.testing.assert_array_equal(_bits(g) if g.dtype.kind == "f" else g,
                                          _bits(w) if w.dtype.kind == "f" else w)
        compared += 1
    assert compared >= 60  # 82 of the 150 trees of this seed have no folded constants


def _camera(s, size):
    vol = dsr.voxelise(compile_expr(s.expr), 24, s.domain)
    return dsr.auto_camera(vol, s.iso, width=size, height=size)


@pytest.mark.parametrize("name", sorted(LIBRARY))
def test_compiled_and_numpy_engines_report_the_same_hits(name):
    # The per-ray compiled search is the NumPy twin's, bit for bit.
    s = LIBRARY[name]
    cam = _camera(s, 24)
    fast = render_analytic(s.expr, cam, s.iso, domain=s.domain, engine="rays")
    slow = render_analytic(s.expr, cam, s.iso, domain=s.domain, engine="numpy")
    assert fast.counters["unresolved"] == 0 == slow.counters["unresolved"]
    assert slow.hit_mask.sum() > 20
    np.testing.assert_array_equal(fast.hit_mask, slow.hit_mask)
    np.testing.assert_array_equal(fast.t, slow.t)  # the same points searched, the same formulas
    np.testing.assert_allclose(fast.normals[fast.hit_mask], slow.normals[slow.hit_mask], atol=1e-6)
    np.testing.assert_array_equal(fast.rgba, slow.rgba)
    assert fast.counters["poles_rejected"] == slow.counters["poles_rejected"]
    # Culling whole tiles and the square rule only ever save work.
    assert fast.counters["intervals_evaluated"] <= slow.counters["intervals_evaluated"] + fast.counters["rays"]


def test_poles_are_rejected_by_both_engines():
    # 1/(x − 1) + 1/(y + 2) − 0.1: sign changes across x = 1 and y = −2 that are poles.
    f = const("a1", 1.0) / (X - const("a2", 1.0)) + const("a3", 1.0) / (Y + const("a4", 2.0)) - const("a5", 0.1)
    box = ((-6.0, 6.0),) * 3
    cam = dsr.Camera(position=(0.5, 0.3, 30.0), focal_point=(0.0, 0.0, 0.0), view_up=(0.0, 1.0, 0.0),
                     width=20, height=20, parallel_projection=True, parallel_scale=6.0)
    fast = render_analytic(f, cam, domain=box, engine="rays")
    slow = render_analytic(f, cam, domain=box, engine="numpy")
    assert fast.counters["poles_rejected"] > 0
    assert fast.counters["poles_rejected"] == slow.counters["poles_rejected"]
    np.testing.assert_array_equal(fast.t, slow.t)
    # no hit on a pole: at every hit f is (nearly) τ, never the ±1e12 of a pole
    hits = fast.points[fast.hit_mask]
    vals = compile_expr(f)(hits[:, 0], hits[:, 1], hits[:, 2])
    assert np.all(np.abs(vals) < 1e-3)


def test_the_engine_is_checked():
    s = LIBRARY["sphere"]
    with pytest.raises(ValueError, match="engine"):
        render_analytic(s.expr, _camera(s, 8), domain=s.domain, engine="fortran")


def test_compiled_search_runs_without_jit():
    code = (
        "import numpy as np, dsr\n"
        "from dsr.analytic import first_roots\n"
        "from ga.library import LIBRARY\n"
        "from ga.evaluate import compile_expr\n"
        "from workbench.studies.analytic import clip_rays, first_roots as twin\n"
        "s = LIBRARY['heart']\n"
        "cam = dsr.Camera(position=(0.2, 0.1, 5.0), focal_point=(0, 0, 0), view_up=(0, 1, 0), width=6, height=6,"
        " parallel_projection=True, parallel_scale=1.2)\n"
        "o, d = (a.reshape(-1, 3) for a in cam.rays())\n"
        "t0, t1 = clip_rays(o, d, dsr.Domain(s.domain))\n"
        "tape = dsr.Tape(compile_expr(s.expr).instructions)\n"
        "t, c = first_roots(tape, o, d, s.iso, t0=t0, t1=t1, tile=4, algorithm='rays')\n"
        "w, _ = twin(s.expr, o, d, s.iso, t0=t0, t1=t1)\n"
        "assert np.isfinite(w).sum() > 5\n"
        "np.testing.assert_array_equal(t, w)\n"
        "u, c = first_roots(tape, o, d, s.iso, t0=t0, t1=t1, tile=16)\n"
        "np.testing.assert_array_equal(np.isnan(u), np.isnan(w))\n"
        "assert np.nanmax(np.abs(u - w) / (t1 - t0)) <= 2e-10\n"
        "for b in (0, 7):  # groups over the tile pass's budget: their parents' ranges, the same hits\n"
        "    v, _ = first_roots(tape, o, d, s.iso, t0=t0, t1=t1, tile=16, slab_budget=b)\n"
        "    g, _ = first_roots(tape, o, d, s.iso, t0=t0, t1=t1, tile=16, slab_budget=b, batched=False)\n"
        "    np.testing.assert_array_equal(np.isnan(v), np.isnan(w))\n"
        "    np.testing.assert_array_equal(np.isnan(g), np.isnan(w))\n"
        "    assert np.nanmax(np.abs(v - w) / (t1 - t0)) <= 2e-10 and np.nanmax(np.abs(g - w) / (t1 - t0)) <= 2e-10\n"
        "print('ok', int(np.isfinite(t).sum()))\n"
    )
    import os

    env = dict(os.environ, NUMBA_DISABLE_JIT="1", PYTHONPATH=str(ROOT))
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, env=env, timeout=600)
    assert out.returncode == 0, out.stdout[-2000:] + out.stderr[-3000:]
    assert out.stdout.startswith("ok")


# -- the tiled search (the default engine) against the per-ray one ---------------------------------

@pytest.mark.parametrize("name", sorted(LIBRARY))
def test_tiled_search_agrees_with_the_per_ray_search(name):
    from dsr.analytic import clip_rays

    s = LIBRARY[name]
    cam = _camera(s, 40)
    tiled = render_analytic(s.expr, cam, s.iso, domain=s.domain)
    rays = render_analytic(s.expr, cam, s.iso, domain=s.domain, engine="rays")
    assert tiled.counters["unresolved"] == 0 == rays.counters["unresolved"]
    assert rays.hit_mask.sum() > 50
    np.testing.assert_array_equal(tiled.hit_mask, rays.hit_mask)
    o, d = (a.reshape(-1, 3) for a in cam.rays())
    t0, t1 = clip_rays(o, d, dsr.Domain(s.domain))
    hit = rays.hit_mask.reshape(-1)
    err = np.abs(tiled.t.reshape(-1) - rays.t.reshape(-1))[hit] / (t1 - t0)[hit]
    assert err.max() <= 2e-10
    np.testing.assert_allclose(tiled.normals[tiled.hit_mask], rays.normals[rays.hit_mask], atol=1e-5)
    # The tile pass and the slope test only ever save work.
    assert tiled.counters["intervals_evaluated"] < rays.counters["intervals_evaluated"]


def _random_rays(rng, n, box=6.0):
    o = rng.uniform(-box, box, (n, 3)) * np.array([1, 1, 0]) + np.array([0, 0, 3 * box])
    d = rng.normal(size=(n, 3)) * 0.05 + np.array([0, 0, -1.0])
    return o, d


@pytest.mark.parametrize("seed", range(6))
def test_tiled_search_on_random_trees_and_poles(seed):
    # Random trees (divisions, powers, negations: poles, jumps, NaN layers) on scattered rays
    # whose runs of 16 are no image squares.  The tiled search keeps every hit of the per-ray
    # search, within the documented ε – or earlier: a crossing the per-ray search skips as half
    # of a sub-δ pair (within one leaf of a pole, say) may be proved by the slope test – and
    # each of its hits is a sign change of f − τ across ±ε, never a pole's.
    from dsr.analytic import clip_rays, first_roots

    rng = np.random.default_rng(100 + seed)
    checked = 0
    for _ in range(25):
        e = random_expr(rng, max_height=5, power_probability=0.2, negation_probability=0.1)
        tape = dsr.Tape(compile_expr(e).instructions)
        o, d = _random_rays(rng, 64)
        t0, t1 = clip_rays(o, d, ((-6.0, 6.0),) * 3)
        want, cw = first_roots(tape, o, d, t0=t0, t1=t1, tile=16, algorithm="rays", max_steps=20000)
        got, cg = first_roots(tape, o, d, t0=t0, t1=t1, tile=16, max_steps=20000)
        if cw["unresolved"] or cg["unresolved"]:
            continue
        width = t1 - t0
        ref = ~np.isnan(want)
        assert not np.any(ref & np.isnan(got)), str(e)
        err = (got - want)[ref] / width[ref]
        assert np.all((np.abs(err) <= 2e-10) | (err < 0)), str(e)
        hit = ~np.isnan(got)
        eps = 2e-10 * width[hit]
        pa = o[hit] + (got[hit] - eps)[:, None] * d[hit]
        pb = o[hit] + (got[hit] + eps)[:, None] * d[hit]
        pt = o[hit] + got[hit][:, None] * d[hit]
        fa, ft, fb = (dsr.evaluate_tape(tape, *p.T) for p in (pa, pt, pb))
        # "Above" is f > τ (a touch of exactly 0 from above counts, as in both searches).
        assert np.all(((fa > 0) != (ft > 0)) | ((ft > 0) != (fb > 0))), str(e)
        assert np.all(np.isfinite(fa) & np.isfinite(fb)), str(e)
        assert np.all(np.abs(fa) < 1e9) and np.all(np.abs(fb) < 1e9), str(e)  # not a guarded ±1/eps
        checked += int(ref.sum())
    assert checked > 0


def test_slope_test_proves_monotone_segments_only():
    # d/dt of x·x + y − 1 along (1, 0, 0) is 2x: positive on x in [0.5, 1], unknown across 0;
    # and a division whose denominator may vanish is never "smooth".
    from dsr.analytic import slope_tape

    tape = dsr.Tape([("x", None), ("x", None), ("*", None), ("y", None), ("+", None), ("const", 1.0), ("-", None)])
    boxes = np.array([[0.5, 1.0, 0, 1, 0, 1], [-0.5, 1.0, 0, 1, 0, 1], [-1.0, -0.5, 0, 1, 0, 1]])
    dirs = np.tile([1.0, 0.0, 0.0], (3, 1))
    ok, lo, hi = slope_tape(tape, boxes, dirs)
    assert ok.all()
    assert lo[0] > 0 and lo[0] <= 1.0 <= 2.0 <= hi[0]
    assert lo[1] < 0 < hi[1]
    assert hi[2] < 0
    pole = dsr.Tape([("const", 1.0), ("x", None), ("/", None)])
    ok, lo, hi = slope_tape(pole, boxes, dirs)
    assert ok[0] and not ok[1] and ok[2]
    assert hi[0] < 0 and hi[2] < 0  # 1/x falls on either side of its pole
    # Sampled slopes lie inside the bounds (a random smooth tree, random boxes and directions).
    rng = np.random.default_rng(5)
    for _ in range(40):
        e = random_expr(rng, max_height=4, power_probability=0.2, negation_probability=0.1)
        tape = dsr.Tape(compile_expr(e).instructions)
        c = rng.uniform(-3, 3, 3)
        h = rng.uniform(0.01, 0.5, 3)
        v = rng.normal(size=3)
        box = np.array([[c[0] - h[0], c[0] + h[0], c[1] - h[1], c[1] + h[1], c[2] - h[2], c[2] + h[2]]])
        ok1, lo1, hi1 = slope_tape(tape, box, v[None, :])
        if not ok1[0]:
            continue
        p = c + (rng.uniform(-1, 1, (200, 3)) * h) * 0.999
        step = 1e-6
        f = lambda q: dsr.evaluate_tape(tape, q[:, 0], q[:, 1], q[:, 2])  # noqa: E731
        slope = (f(p + step * v) - f(p - step * v)) / (2 * step)
        scale = 1e-4 * (np.abs(slope) + 1)
        assert np.all(slope >= lo1[0] - scale) and np.all(slope <= hi1[0] + scale), str(e)
