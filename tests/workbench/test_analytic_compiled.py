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
    s = LIBRARY[name]
    cam = _camera(s, 24)
    fast = render_analytic(s.expr, cam, s.iso, domain=s.domain)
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
    fast = render_analytic(f, cam, domain=box)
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
        "t, c = first_roots(dsr.Tape(compile_expr(s.expr).instructions), o, d, s.iso, t0=t0, t1=t1, tile=4)\n"
        "w, _ = twin(s.expr, o, d, s.iso, t0=t0, t1=t1)\n"
        "assert np.isfinite(w).sum() > 5\n"
        "np.testing.assert_array_equal(t, w)\n"
        "print('ok', int(np.isfinite(t).sum()))\n"
    )
    import os

    env = dict(os.environ, NUMBA_DISABLE_JIT="1", PYTHONPATH=str(ROOT))
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, env=env, timeout=600)
    assert out.returncode == 0, out.stdout[-2000:] + out.stderr[-3000:]
    assert out.stdout.startswith("ok")
