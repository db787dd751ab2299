"""dsr._analytic_pixels: the compiled rays are ``Camera.rays()`` bit for bit; the compiled depth,
normals and shading are the NumPy twin's (``Camera.depth_of``, ``hit_normals``, ``shade_headlight``)."""

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import dsr
from dsr.analytic import camera_roots, hit_normals, shade_headlight, tile_order
from dsr.tape import Tape

ROOT = Path(__file__).resolve().parents[2]


def _cameras():
    yield dsr.Camera(position=(9.0, -7.0, 5.0), focal_point=(0.1, 0.2, -0.3), view_up=(0, 0, 1), width=37, height=29,
                     view_angle=34.0)
    yield dsr.Camera(position=(0.3, 0.2, 30.0), focal_point=(0, 0, 0), view_up=(0, 1, 0), width=21, height=40,
                     parallel_projection=True, parallel_scale=2.5)
    # Not a multiple of the 8-pixel tile either way, and wide.
    yield dsr.Camera(position=(-4.0, 6.0, -3.0), focal_point=(0, 0, 0), view_up=(0, 1, 0), width=83, height=9)


@pytest.mark.parametrize("k", range(3))
def test_tile_rays_are_the_cameras_rays_bit_for_bit(k):
    from dsr.analytic import _tile_rays

    cam = list(_cameras())[k]
    o3, d3 = cam.rays()
    order = tile_order(cam.height, cam.width, 8)
    o, d = _tile_rays(cam, order)
    np.testing.assert_array_equal(o.view(np.uint64), o3.reshape(-1, 3)[order].view(np.uint64))
    np.testing.assert_array_equal(d.view(np.uint64), d3.reshape(-1, 3)[order].view(np.uint64))


def _sphere_and_heart():
    from ga.evaluate import compile_expr
    from ga.library import LIBRARY
    from workbench.render import analytic_gradient

    for name in ("sphere", "heart", "torus"):
        s = LIBRARY[name]
        yield name, s, Tape(compile_expr(s.expr).instructions), analytic_gradient(s.expr)


@pytest.mark.parametrize("case", list(_sphere_and_heart()), ids=lambda c: c[0])
def test_compiled_shading_is_the_numpy_twin(case):
    name, s, tape, grad = case
    size = max(hi - lo for lo, hi in s.domain)
    cams = [dsr.Camera(position=(0.3 * size, -0.4 * size, 0.9 * size), focal_point=(0, 0, 0), view_up=(0, 0, 1),
                       width=40, height=33),
            dsr.Camera(position=(0.2, 0.1, 2.0 * size), focal_point=(0, 0, 0), view_up=(0, 1, 0), width=33,
                       height=40, parallel_projection=True, parallel_scale=0.35 * size)]
    scene = dsr.Scene(background=(0.2, 0.4, 0.6))
    for cam in cams:
        got = dsr.render_analytic(tape, cam, scene, iso=s.iso, domain=s.domain, gradient=grad)
        t, _ = camera_roots(tape, cam, s.iso, domain=s.domain)
        t = t.reshape(-1)
        hit = ~np.isnan(t)
        assert hit.sum() > 100
        np.testing.assert_array_equal(got.hit_mask.reshape(-1), hit)
        o, d = (a.reshape(-1, 3) for a in cam.rays())
        points = o[hit] + t[hit, None] * d[hit]
        np.testing.assert_array_equal(got.depth.reshape(-1)[hit], cam.depth_of(points).astype(np.float32))
        assert np.all(np.isnan(got.depth.reshape(-1)[~hit]))
        unit = hit_normals(tape, points, d[hit], gradient=grad)
        # The gradient's integer powers by binary powering (refine's interpreter): a few ulps.
        np.testing.assert_allclose(got.normals.reshape(-1, 3)[hit], unit.astype(np.float32), rtol=0, atol=2e-7)
        assert np.all(np.isnan(got.normals.reshape(-1, 3)[~hit]))
        rgb = got.rgba.reshape(-1, 4)
        want = shade_headlight(unit, d[hit]).astype(int)
        diff = np.abs(rgb[hit, :3].astype(int) - want)
        assert diff.max() <= 1 and (diff > 0).mean() < 0.01
        back = np.clip(np.round(np.asarray(getattr(scene, "background", (0, 0, 0)))[:3] * 255), 0, 255)
        np.testing.assert_array_equal(rgb[~hit, :3], np.broadcast_to(back.astype(np.uint8), (int((~hit).sum()), 3)))
        assert np.all(rgb[:, 3] == 255)
        # Depth alone: no gradient evaluated, the same depth.
        only = dsr.render_analytic(tape, cam, iso=s.iso, domain=s.domain, gradient=grad, outputs=("depth",))
        assert only.rgba is None and only.normals is None and only.counters["normals_evaluated"] == 0
        np.testing.assert_array_equal(only.depth, got.depth)


def test_a_vanishing_or_nan_gradient_falls_back_to_the_reversed_ray():
    # f = x² + y² + z² − 1 with a "gradient" that is 0 everywhere, or NaN in one component.
    from ga import X, Y, Z, const
    from ga.evaluate import compile_expr

    f = X * X + Y * Y + Z * Z - const("a", 1.0)
    tape = Tape(compile_expr(f).instructions)
    zero = Tape(compile_expr(X - X).instructions)
    nan = Tape([("const", float("nan"))])
    cam = dsr.Camera(position=(0.1, 0.2, 6.0), focal_point=(0, 0, 0), view_up=(0, 1, 0), width=24, height=24)
    for grad in ((zero, zero, zero), (tape, nan, tape)):
        got = dsr.render_analytic(tape, cam, iso=0.0, domain=((-2, 2),) * 3, gradient=grad)
        hit = got.hit_mask.reshape(-1)
        o, d = (a.reshape(-1, 3) for a in cam.rays())
        t, _ = camera_roots(tape, cam, 0.0, domain=((-2, 2),) * 3)
        points = o[hit] + t.reshape(-1)[hit, None] * d[hit]
        unit = hit_normals(tape, points, d[hit], gradient=grad)
        assert np.all(np.isfinite(got.normals.reshape(-1, 3)[hit]))
        np.testing.assert_allclose(got.normals.reshape(-1, 3)[hit], unit.astype(np.float32), atol=2e-7)


def test_pixel_passes_run_without_jit():
    code = (
        "import numpy as np, dsr\n"
        "from ga.library import LIBRARY\n"
        "from ga.evaluate import compile_expr\n"
        "from workbench.render import analytic_gradient\n"
        "from dsr.analytic import camera_roots, hit_normals, shade_headlight\n"
        "s = LIBRARY['heart']\n"
        "cam = dsr.Camera(position=(0.2, 0.1, 5.0), focal_point=(0, 0, 0), view_up=(0, 1, 0), width=7, height=6)\n"
        "tape = dsr.Tape(compile_expr(s.expr).instructions)\n"
        "grad = analytic_gradient(s.expr)\n"
        "r = dsr.render_analytic(tape, cam, iso=s.iso, domain=s.domain, gradient=grad)\n"
        "t, _ = camera_roots(tape, cam, s.iso, domain=s.domain, rays=cam.rays())\n"
        "hit = ~np.isnan(t.reshape(-1))\n"
        "assert hit.sum() > 5 and np.array_equal(hit, r.hit_mask.reshape(-1))\n"
        "o, d = (a.reshape(-1, 3) for a in cam.rays())\n"
        "p = o[hit] + t.reshape(-1)[hit, None] * d[hit]\n"
        "np.testing.assert_array_equal(r.depth.reshape(-1)[hit], cam.depth_of(p).astype(np.float32))\n"
        "u = hit_normals(tape, p, d[hit], gradient=grad)\n"
        "np.testing.assert_allclose(r.normals.reshape(-1, 3)[hit], u.astype(np.float32), atol=2e-7)\n"
        "assert np.abs(r.rgba.reshape(-1, 4)[hit, :3].astype(int) - shade_headlight(u, d[hit])).max() <= 1\n"
        "print('ok', int(hit.sum()))\n"
    )
    env = dict(os.environ, NUMBA_DISABLE_JIT="1", PYTHONPATH=str(ROOT))
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, env=env, timeout=600)
    assert out.returncode == 0, out.stdout[-2000:] + out.stderr[-3000:]
    assert out.stdout.startswith("ok")
