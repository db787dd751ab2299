"""The batched normals and shading (``dsr._kernels.unit_normals`` / ``shade_hits``, issue 15 part 1)
against the per-hit code they replace (to the bit) and against their NumPy twin
(``dsr._reference.shade_hits_reference``).  Also run with NUMBA_DISABLE_JIT=1
(tests/dsr/test_dsr_package.py).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import dsr
from dsr import _kernels, rendering
from dsr._reference import shade_hits_reference

_H = dsr.Light.headlight
SCENES = {
    "headlight": dsr.Scene(lights=(_H(),)),
    "no specular": dsr.Scene(lights=(_H(),), material=dsr.Material(specular=0.0)),
    "exponent 7.5, back colour": dsr.Scene(
        lights=(_H(),), material=dsr.Material(exponent=7.5, back_colour=(0.2, 0.9, 0.1))),
    "exponent 0": dsr.Scene(lights=(_H(),), material=dsr.Material(exponent=0.0, specular=0.9)),
    "exponent 1024": dsr.Scene(lights=(_H(),), material=dsr.Material(exponent=1024.0)),
    "three kinds": dsr.Scene(
        lights=(_H(intensity=0.5), dsr.Light.directional((1.0, 0.3, -0.5), colour=(1.0, 0.5, 0.2)),
                dsr.Light.point((3.0, -2.0, 1.0), intensity=0.7)),
        material=dsr.Material(specular=0.8, exponent=5.0, ambient=0.3)),
    "point light on a hit": dsr.Scene(lights=(dsr.Light.point((0.0, 0.0, 0.0)),)),
}
FORWARD = np.array([0.3, -0.4, 0.8]) / np.linalg.norm([0.3, -0.4, 0.8])


def _hits(n, seed):
    """Random hits, with the nasty ones: zero, NaN and infinite gradients, a hit at the point
    light, back-facing normals, a normal facing the headlight exactly, a tiny gradient."""
    rng = np.random.default_rng(seed)
    points = rng.uniform(-2.0, 2.0, (n, 3))
    dirs = FORWARD + rng.normal(0.0, 0.3, (n, 3))
    dirs /= np.linalg.norm(dirs, axis=1)[:, None]
    grads = rng.normal(0.0, 1.0, (n, 3)) * rng.uniform(1e-3, 1e3, (n, 1))
    grads[0] = 0.0
    grads[1] = (np.nan, 1.0, 0.0)
    grads[2] = (np.inf, 0.0, 0.0)
    grads[3] = -dirs[3]  # faces the viewer exactly
    grads[4] = dirs[4]  # back-facing exactly
    grads[5] = (1e-300, 0.0, 0.0)
    points[6] = 0.0  # the point light of "point light on a hit"
    return points, dirs, grads


def _buffer(points, dirs, grads):
    hb = np.full((_kernels.NHB, len(points) + 3), 7.0)  # spare columns: must stay untouched
    hb[_kernels.HB_PX:_kernels.HB_PZ + 1, :len(points)] = points.T
    hb[_kernels.HB_UX:_kernels.HB_UZ + 1, :len(points)] = dirs.T
    hb[_kernels.HB_NX:_kernels.HB_NZ + 1, :len(points)] = grads.T
    return hb


def _arrays(scene):
    params = np.zeros(rendering._L.NPARAMS)
    params[rendering._L.P_CAM + 3:rendering._L.P_CAM + 6] = FORWARD
    return params, rendering._light_table(scene), rendering._material_array(scene)


def _per_hit_normals(grads, dirs):
    """render_image's per-hit expressions."""
    out = np.empty_like(grads)
    for h, ((gx, gy, gz), (ux, uy, uz)) in enumerate(zip(grads.tolist(), dirs.tolist())):
        gl = math.sqrt(gx * gx + gy * gy + gz * gz)
        out[h] = (gx / gl, gy / gl, gz / gl) if 0.0 < gl < math.inf else (-ux, -uy, -uz)
    return out


@pytest.mark.parametrize("n", [1, 7, 64, 200])
def test_unit_normals_are_the_per_hit_bits(n):
    points, dirs, grads = _hits(max(n, 8), n)
    points, dirs, grads = points[:n], dirs[:n], grads[:n]
    hb = _buffer(points, dirs, grads)
    _kernels.unit_normals(hb, n)
    got = hb[_kernels.HB_NX:_kernels.HB_NZ + 1, :n].T
    assert got.tobytes() == _per_hit_normals(grads, dirs).tobytes()
    assert (hb[:, n:] == 7.0).all()
    ref, _ = shade_hits_reference(points, dirs, grads, SCENES["headlight"], FORWARD)
    np.testing.assert_allclose(got, ref, rtol=1e-12, atol=1e-15)


def _no_volume():
    # shade_hits reads the volume only for shadow rays: a one-cell grid that holds no surface
    flat = np.zeros(8)
    cand = np.zeros(1, dtype=np.int64)
    grid = _kernels.grid_tuple((2, 2, 2), (1, 1, 1), 2, (0, 0, 0, 1, 1, 1))
    return flat, cand, grid


@pytest.mark.parametrize("name", list(SCENES))
def test_shade_hits_are_shades_bits_and_match_the_twin(name):
    scene = SCENES[name]
    n = 150
    points, dirs, grads = _hits(n, 3)
    normals = _per_hit_normals(grads, dirs)
    hb = _buffer(points, dirs, normals)
    params, lights, material = _arrays(scene)
    shin = material[rendering._L.M_EXPONENT]
    shin_int = int(shin) if (shin == math.floor(shin) and shin <= 1024.0) else -1
    flat, cand, grid = _no_volume()
    counts = _kernels.shade_hits(hb, n, flat, cand, grid, params, lights, material, shin_int, False)
    want = np.empty((n, 3))
    want_counts = np.zeros(5, dtype=np.int64)
    for h in range(n):
        *rgb, ns, nsp, nc, nt, nb = _kernels.shade(
            flat, cand, grid, params, lights, material, shin_int, False,
            *points[h], *normals[h], *dirs[h])
        want[h] = rgb
        want_counts += (ns, nsp, nc, nt, nb)
    got = hb[_kernels.HB_R:_kernels.HB_B + 1, :n].T
    assert got.tobytes() == want.tobytes()
    assert tuple(int(c) for c in counts) == tuple(int(c) for c in want_counts)
    assert (hb[:, n:] == 7.0).all()
    if scene.material.specular > 0:
        assert counts[1] > 0
    with np.errstate(invalid="ignore", divide="ignore"):  # the twin at the point light
        _, ref = shade_hits_reference(points, dirs, grads, scene, FORWARD)
    if name == "point light on a hit":
        # the twin has no rule for a light at the hit (it divides by the distance 0); the kernel
        # leaves that light out
        assert np.isnan(ref[6]).all()
        ref[6] = scene.material.ambient * np.asarray(scene.material.colour)
    np.testing.assert_allclose(got, ref, rtol=1e-9, atol=1e-12)
    assert 0.0 <= got.min() and got.max() <= 1.0


def test_shadow_casting_lights_shade_hit_by_hit_with_their_rays():
    # with a shadow-casting light, shade_hits is shade per hit: the same bits and the same work
    vol = dsr.voxelise(lambda x, y, z: x * x + y * y + z * z - 4.0, 16, ((-3, 3),) * 3)
    values = np.asfortranarray(vol.values)
    cand, box = rendering._volume_acceleration(vol, values, 0.0, rendering.BLOCK_SIZE)
    grid = _kernels.grid_tuple(values.shape, cand.shape, 2, box)
    flat, occ = values.ravel(order="K"), cand.ravel(order="F")
    scene = dsr.Scene(lights=(_H(intensity=0.4), dsr.Light.directional((1.0, 0.3, -0.5), casts_shadows=True)))
    params, lights, material = _arrays(scene)
    params[rendering._L.P_ORIGIN:rendering._L.P_ORIGIN + 3] = vol.origin
    params[rendering._L.P_SPACING:rendering._L.P_SPACING + 3] = vol.spacing
    params[rendering._L.P_SHADOW_BIAS] = 1e-3
    rng = np.random.default_rng(5)
    n = 60
    normals = rng.normal(size=(n, 3))
    normals /= np.linalg.norm(normals, axis=1)[:, None]
    points = 2.0 * normals  # on the sphere: half of them lit, some shadowed by it
    dirs = np.tile(FORWARD, (n, 1))
    hb = _buffer(points, dirs, normals)
    counts = _kernels.shade_hits(hb, n, flat, occ, grid, params, lights, material, 30, False)
    want = []
    want_counts = np.zeros(5, dtype=np.int64)
    for h in range(n):
        *rgb, ns, nsp, nc, nt, nb = _kernels.shade(flat, occ, grid, params, lights, material, 30, False,
                                                   *points[h], *normals[h], *dirs[h])
        want.append(rgb)
        want_counts += (ns, nsp, nc, nt, nb)
    assert hb[_kernels.HB_R:_kernels.HB_B + 1, :n].T.tobytes() == np.array(want).tobytes()
    assert tuple(int(c) for c in counts) == tuple(int(c) for c in want_counts)
    assert counts[0] > 0  # shadow rays were cast


def test_an_empty_batch_does_nothing():
    hb = np.full((_kernels.NHB, 4), 7.0)
    _kernels.unit_normals(hb, 0)
    params, lights, material = _arrays(SCENES["three kinds"])
    flat, cand, grid = _no_volume()
    assert tuple(_kernels.shade_hits(hb, 0, flat, cand, grid, params, lights, material, 5, False)) == (0,) * 5
    assert (hb == 7.0).all()


_ASM = """
import re, sys
import numpy as np
from dsr import _kernels
import tests.dsr.test_dsr_shade_batch as t
hb = t._buffer(*t._hits(8, 0))
_kernels.unit_normals(hb, 8)
params, lights, material = t._arrays(t.SCENES["three kinds"])
_kernels.shade_hits(hb, 8, *t._no_volume(), params, lights, material, 5, False)
for f in (_kernels.unit_normals, _kernels.shade_hits):
    (asm,) = f.inspect_asm().values()
    print(f.__name__, len(re.findall(r"\\bv?f(n)?m(add|sub)[0-9]{3}", asm)), "ymm" in asm, "sqrtpd" in asm)
"""


@pytest.mark.slow  # compiles shade_hits (and the shadow rays' march) afresh: ~25 s idle
def test_the_batched_loops_vectorise_without_contraction(tmp_path):
    # Contraction of a * b + c into one FMA would round once instead of twice: other bits than
    # the per-hit code.  The loops must vectorise (ymm registers where the CPU has AVX2) and hold
    # no FMA instruction.  A fresh numba cache: cached code cannot be inspected.
    import os
    import pathlib
    import subprocess
    import sys

    root = pathlib.Path(__file__).resolve().parents[2]
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path), PYTHONPATH=str(root))
    # The shipped build: no JIT-less run, and no bounds checks (a checked index blocks vectorising).
    env.pop("NUMBA_DISABLE_JIT", None)
    env.pop("NUMBA_BOUNDSCHECK", None)
    out = subprocess.run([sys.executable, "-W", "ignore", "-c", _ASM], capture_output=True, text=True,
                         cwd=root, env=env, timeout=600)
    assert out.returncode == 0, out.stderr[-3000:]
    flags = pathlib.Path("/proc/cpuinfo").read_text() if pathlib.Path("/proc/cpuinfo").exists() else ""
    avx2 = " avx2" in flags
    lines = dict(line.split(" ", 1) for line in out.stdout.strip().splitlines())
    assert set(lines) == {"unit_normals", "shade_hits"}
    for name, rest in lines.items():
        fma, ymm, sqrtpd = rest.split()
        assert fma == "0", name
        if avx2:
            assert ymm == "True" and sqrtpd == "True", (name, rest)
