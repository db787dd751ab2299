"""The object-order path (``dsr/_splat_kernels.py``) draws the march's bytes.

Every render here is made twice – ``dsr.rendering.OBJECT_ORDER`` "never" (the march) and
"always" (object order wherever it applies) – and the outputs compared bit for bit; the kernel's
geometry is also held to its NumPy twin (``dsr/_splat_reference.py``), which tests every cell
against every pixel.  The last test runs the comparisons with ``NUMBA_DISABLE_JIT=1``.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import dsr
from dsr import rendering
from dsr._splat_reference import splat_reference
from dsr.rendering import _acceleration

from dsr_testing import random_volume, sphere_volume

ROOT = Path(__file__).resolve().parents[2]


def _torus(n, dtype=np.float32):
    return dsr.voxelise(lambda x, y, z: (x * x + y * y + z * z + 144.0 - 25.0) ** 2
                        - 4.0 * 144.0 * (x * x + y * y), n, dtype=dtype)


def _heart(n, dtype=np.float32):
    def f(x, y, z):
        inner = 2.0 * x * x + y * y + z * z - 1.0
        return -(inner ** 3) - 0.1 * x * x * z ** 3 - y * y * z ** 3

    return dsr.voxelise(f, n, ((-1.5, 1.5), (-1.5, 1.5), (-1.5, 1.5)), dtype=dtype)


def _fit(volume, w, h, iso=0.0, **kw):
    bounds = dsr.transverse_bounds(volume, iso)
    return dsr.Camera.fit(bounds if bounds is not None else volume.bounds, w, h, **kw)


def _both(monkeypatch, volume, camera, scene=None, **kw):
    """Render by the march and by object order; assert the same bytes; return both results."""
    out = {}
    for mode in ("never", "always"):
        monkeypatch.setattr(rendering, "OBJECT_ORDER", mode)
        out[mode] = dsr.render(volume, camera, scene, **kw)
    march, splat = out["never"], out["always"]
    assert march.counters["object_order"] == 0
    for name in ("rgba", "depth", "normals", "hit_mask"):
        a, b = getattr(march, name), getattr(splat, name)
        assert (a is None) == (b is None), name
        if a is not None:
            assert a.dtype == b.dtype and a.shape == b.shape
            assert a.tobytes() == b.tobytes(), f"{name}: {int(np.sum(a.view(np.uint8) != b.view(np.uint8)))} bytes differ"
    for key in ("hits", "normals_evaluated", "shadow_rays", "specular_terms", "rays",
                "samples_per_pixel", "masked_cells", "masked_cells_tested"):
        assert march.counters[key] == splat.counters[key], key
    return march, splat


SURFACES = {
    "torus": lambda: _torus(30),
    "heart": lambda: _heart(28, np.float64),
    "sphere": lambda: sphere_volume(24),
    "random": lambda: random_volume(3, shape=(9, 8, 10)),
    "random_f32": lambda: random_volume(11, shape=(7, 9, 8), dtype=np.float32),
}
DIRECTIONS = [(1.0, -1.4, 0.9), (-0.3, 0.2, -1.0), (0.0, 0.0, 1.0), (1.0, 0.0, 0.0), (0.7, 0.7, 0.0)]


@pytest.mark.parametrize("surface", sorted(SURFACES))
@pytest.mark.parametrize("direction", DIRECTIONS, ids=lambda d: "d" + "_".join(f"{x:g}" for x in d))
@pytest.mark.parametrize("parallel", [False, True], ids=["perspective", "orthographic"])
def test_object_order_draws_the_marchs_bytes(monkeypatch, surface, direction, parallel):
    volume = SURFACES[surface]()
    # Odd sizes: the centre row / column rays have a zero component on axis-aligned views.
    camera = _fit(volume, 61, 47, direction=direction,
                  view_up=(0.0, 1.0, 0.0) if direction[:2] == (0.0, 0.0) else (0.0, 0.0, 1.0),
                  parallel_projection=parallel)
    march, splat = _both(monkeypatch, volume, camera)
    assert splat.counters["object_order"] == 1
    assert march.counters["hits"] > 0


def test_nasty_fields_and_a_close_camera_inside_the_grid(monkeypatch):
    # Isolated voxels, voxels exactly at iso, an infinite voxel, NaN holes; the eye inside the
    # volume's box but in front of every transverse cell.
    rng = np.random.default_rng(5)
    values = rng.choice([-1.0, 0.0, 1.0], size=(14, 13, 12)).astype(np.float64)
    values[3, 4, 5] = np.inf
    values[7, 7, 7] = np.nan
    values[:, :, :3] = -1.0
    values[:, :, 9:] = -1.0
    volume = dsr.Volume(values, origin=(0.0, 0.0, 0.0), spacing=(1.0, 0.8, 1.3))
    for iso in (0.0, -0.5, 0.5):
        for position in [(6.0, 5.0, 14.5), (6.5, 5.5, 1.0), (30.0, -20.0, 25.0)]:
            camera = dsr.Camera(position=position, focal_point=(6.5, 5.2, 7.0), width=53, height=41,
                                view_up=(0.0, 1.0, 0.0), view_angle=70.0)
            march, splat = _both(monkeypatch, volume, camera, iso=iso)
            assert splat.counters["object_order"] == 1


def test_a_camera_inside_the_surface_is_left_to_the_march(monkeypatch):
    volume = sphere_volume(24)
    camera = dsr.Camera(position=(1.0, 2.0, 0.5), focal_point=(10.0, 0.0, 0.0), width=40, height=30)
    march, splat = _both(monkeypatch, volume, camera)
    assert splat.counters["object_order"] == 0  # cells behind the eye: no rectangles
    assert march.counters["hits"] > 0


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_shadows_bands_masks_and_outputs(monkeypatch, dtype):
    volume = _torus(26, dtype)
    camera = _fit(volume, 64, 52, direction=(0.4, -1.0, 0.7))
    scene = dsr.Scene(lights=(dsr.Light.headlight(),
                              dsr.Light.directional((0.3, 0.5, -1.0), casts_shadows=True),
                              dsr.Light.point((30.0, 10.0, 25.0), casts_shadows=True)),
                      background=(0.1, 0.2, 0.3, 0.5))
    march, splat = _both(monkeypatch, volume, camera, scene)
    assert march.counters["shadow_rays"] > 0 and splat.counters["object_order"] == 1
    for rows in [(0, 1), (5, 20), (17, 52), (8, 16)]:
        _both(monkeypatch, volume, camera, scene, rows=rows)
    for outputs in ["hit_mask", "depth", ("normals", "hit_mask"), "rgba"]:
        _both(monkeypatch, volume, camera, scene, outputs=outputs)
    mask = np.zeros(tuple(n - 1 for n in volume.shape), dtype=bool)
    mask[:13] = True
    march, splat = _both(monkeypatch, volume, camera, scene, cell_mask=mask)
    assert splat.counters["masked_cells"] > 0


def test_what_object_order_does_not_serve_goes_to_the_march(monkeypatch):
    volume = _torus(20)
    camera = _fit(volume, 40, 30)
    monkeypatch.setattr(rendering, "OBJECT_ORDER", "always")
    assert dsr.render(volume, camera, method="exact").counters["object_order"] == 0
    assert dsr.render(volume, camera, dsr.Scene(samples=4)).counters["object_order"] == 0
    assert dsr.render(volume, camera, dsr.Scene(samples=4), outputs="depth").counters["object_order"] == 1
    assert dsr.render(volume, camera, iso=1e12).counters["object_order"] == 0  # no surface at all
    monkeypatch.setattr(rendering, "OBJECT_ORDER", "never")
    assert dsr.render(volume, camera).counters["object_order"] == 0


@pytest.mark.parametrize("case", range(6))
def test_kernel_geometry_matches_the_numpy_twin(monkeypatch, case):
    rng = np.random.default_rng(100 + case)
    if case < 3:
        volume = random_volume(20 + case, shape=(7, 8, 6), dtype=np.float64 if case else np.float32)
    else:
        volume = [sphere_volume(14), _torus(16), _heart(14)][case - 3]
    direction = tuple(rng.normal(size=3)) if case != 4 else (0.0, 1.0, 0.0)
    camera = _fit(volume, 37, 29, direction=direction, parallel_projection=case % 2 == 1,
                  view_up=(0.0, 0.0, 1.0))
    monkeypatch.setattr(rendering, "OBJECT_ORDER", "always")
    got = dsr.render(volume, camera, outputs=("depth", "hit_mask"))
    assert got.counters["object_order"] == 1
    ref = splat_reference(volume, camera)
    assert ref is not None
    hit, depth = ref
    np.testing.assert_array_equal(got.hit_mask, hit)
    assert got.depth.tobytes() == depth.tobytes()


def test_the_twin_refuses_cells_behind_the_eye():
    volume = sphere_volume(14)
    camera = dsr.Camera(position=(0.0, 0.0, 0.0), focal_point=(1.0, 0.0, 0.0), width=8, height=6)
    assert splat_reference(volume, camera) is None


_NO_JIT = r"""
import numpy as np, dsr
from dsr import rendering
from dsr._splat_reference import splat_reference
from dsr.rendering import _acceleration
vol = dsr.Volume(np.random.default_rng(2).normal(size=(6, 5, 7)), origin=(-1.0, 0.5, 2.0),
                 spacing=(0.5, 0.7, 1.1))
for parallel in (False, True):
    cam = dsr.Camera.fit(vol.bounds, 13, 9, direction=(1.0, -0.6, 0.8), parallel_projection=parallel)
    out = {}
    for mode in ("never", "always"):
        rendering.OBJECT_ORDER = mode
        out[mode] = dsr.render(vol, cam, dsr.Scene(lights=(dsr.Light.headlight(casts_shadows=True),)))
    assert out["always"].counters["object_order"] == 1
    for name in ("rgba", "depth", "normals", "hit_mask"):
        assert getattr(out["never"], name).tobytes() == getattr(out["always"], name).tobytes(), name
    hit, depth = splat_reference(vol, cam)
    assert depth.tobytes() == out["always"].depth.tobytes()
print("ok", int(out["always"].counters["hits"]))
"""


def test_kernels_run_without_jit():
    env = dict(os.environ, NUMBA_DISABLE_JIT="1", PYTHONPATH=str(ROOT))
    out = subprocess.run([sys.executable, "-c", _NO_JIT], capture_output=True, text=True, cwd=ROOT,
                         env=env, timeout=600)
    assert out.returncode == 0, out.stdout[-3000:] + out.stderr[-3000:]
    assert out.stdout.startswith("ok ") and int(out.stdout.split()[1]) > 0


def test_auto_takes_object_order_where_it_pays(monkeypatch):
    monkeypatch.setattr(rendering, "OBJECT_ORDER", "auto")
    volume = _torus(24)
    masks, _box = _acceleration(np.asfortranarray(volume.values), 0.0, rendering.BLOCK_SIZE)
    cells = int(np.bitwise_count(masks).sum())  # the transverse cells
    side = int(np.ceil(np.sqrt(cells / rendering.OBJECT_ORDER_CELLS_PER_PIXEL)))
    assert dsr.render(volume, _fit(volume, side + 2, side + 2)).counters["object_order"] == 1
    assert dsr.render(volume, _fit(volume, side - 2, side - 2)).counters["object_order"] == 0
    # a band of rows counts its own pixels
    big = _fit(volume, side + 2, side + 2)
    assert dsr.render(volume, big, rows=(0, side // 2)).counters["object_order"] == 0


def test_the_image_kernel_compiles_once_per_volume_dtype(monkeypatch):
    from dsr import _splat_kernels

    monkeypatch.setattr(rendering, "OBJECT_ORDER", "always")
    for dtype in (np.float32, np.float64):
        volume = random_volume(4, shape=(8, 7, 9), dtype=dtype)
        for parallel in (False, True):
            camera = _fit(volume, 30, 20, parallel_projection=parallel)
            for outputs in ("rgba", "depth", ("normals", "hit_mask")):
                dsr.render(volume, camera, outputs=outputs, rows=(3, 17))
                dsr.render(volume, camera, dsr.Scene(samples=4), outputs=outputs)
    if hasattr(_splat_kernels.splat_image, "signatures"):  # not under NUMBA_DISABLE_JIT=1
        assert len(_splat_kernels.splat_image.signatures) <= 2
        assert len(_splat_kernels.splat_cells.signatures) <= 1


_VECTOR_CHECK = r"""
import re, numpy as np, numba
from dsr import _splat_kernels as K
kw = dict(cache=False, nogil=True, error_model="numpy", fastmath=False, boundscheck=False)
rd = np.zeros(K._R_N)
c = np.ones(8)
for name, args in (("_splat_visits", (rd, 0, 0, K._LANES, 1, 2, 3, 0.0, K._LANES)),
                   ("_splat_lanes", (rd, 0, 1, 2, 3, 4, *c, 0.0)),
                   ("_tile_rays", (rd, K._TT, 0, 8, 0, 8, 0.01, 0.01, 0.0, 0.0, -5.0, 0.0, 0.0, 1.0,
                                   1.0, 0.0, 0.0, 0.0, 1.0, 0.0, False, -1.0, -1.0, -1.0, 2.0, 2.0, 2.0))):
    f = numba.njit(**kw)(getattr(K, name).py_func)  # a fresh compile: cached code has no IR
    f(*args)
    ir = "".join(f.inspect_llvm().values())
    asm = "".join(f.inspect_asm().values())
    print(name, len(re.findall(r"<\d+ x double>", ir)), len(re.findall(r"\bcontract\b|llvm\.fmuladd|llvm\.fma\.", ir)),
          len(re.findall(r"\bv?fn?m(add|sub)\d", asm)))
"""


def test_the_lane_passes_are_vectorised_without_fma():
    # The point of _splat_visits / _splat_lanes / _tile_rays: LLVM turns their lane loops into
    # vector code.
    # And it must not contract a multiply and an add into an FMA (one rounding instead of two
    # would change the march's bits).  Checked on the compiled code, in a subprocess (the
    # module's own dispatchers load cached code, which numba cannot inspect).
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    # The shipped build: no JIT-less run, and no bounds checks (a checked index blocks vectorising).
    env.pop("NUMBA_DISABLE_JIT", None)
    env.pop("NUMBA_BOUNDSCHECK", None)
    out = subprocess.run([sys.executable, "-c", _VECTOR_CHECK], capture_output=True, text=True, cwd=ROOT,
                         env=env, timeout=600)
    assert out.returncode == 0, out.stdout[-3000:] + out.stderr[-3000:]
    rows = {line.split()[0]: [int(x) for x in line.split()[1:]] for line in out.stdout.splitlines()}
    assert set(rows) == {"_splat_visits", "_splat_lanes", "_tile_rays"}
    for name, (vectors, contractions, fmas) in rows.items():
        assert vectors > 0, f"{name} not vectorised"
        assert contractions == 0 and fmas == 0, f"{name}: FMA contraction"


def _lane_twin(ray, best, cell, lo, hi, zstop, c, iso):
    """One lane of the vectorised (cell, pixel) test in plain Python: the scalar loop's rules
    (the march's plane parameters, visit test, entry, span test and equation 2), taken one
    branch at a time.  Returns (examined, span tested, taken, the new best (tcur, ent, t, q))."""
    l, o, d, inv = ray
    b_tc, b_ent, b_t, b_q = best
    if not (lo <= l < hi) or b_tc < zstop:
        return False, False, False, best
    en, ex = [], []
    for a in range(3):
        lo_p, hi_p = (cell[a] - o[a]) * inv[a], (cell[a] + 1 - o[a]) * inv[a]
        en.append(lo_p if inv[a] > 0.0 else hi_p)
        ex.append(hi_p if inv[a] > 0.0 else lo_p)
    for a in range(3):
        for b in range(3):
            if a != b and not (en[a] < ex[b] or (en[a] == ex[b] and a < b)):
                return True, False, False, best
    tcur, ent = en[0], 0
    for a in (1, 2):
        if en[a] >= tcur:
            tcur, ent = en[a], a
    if tcur > b_tc or (tcur == b_tc and ent > b_ent):
        return True, False, False, best
    tnext = min(ex)
    alpha = [min(max(o[a] + tcur * d[a] - cell[a], 0.0), 1.0) for a in range(3)]
    beta = [min(max(o[a] + tnext * d[a] - cell[a], 0.0), 1.0) for a in range(3)]
    alpha[ent] = 0.0 if inv[ent] > 0.0 else 1.0
    for a in range(3):
        if tnext == ex[a]:
            beta[a] = 1.0 if inv[a] > 0.0 else 0.0
    c000, c100, c010, c110, c001, c101, c011, c111 = c

    def f(u, v, w):
        c00 = c000 + u * (c100 - c000)
        c10 = c010 + u * (c110 - c010)
        c01 = c001 + u * (c101 - c001)
        c11 = c011 + u * (c111 - c011)
        c0 = c00 + v * (c10 - c00)
        c1 = c01 + v * (c11 - c01)
        return c0 + w * (c1 - c0)

    fa, fb = f(*alpha), f(*beta)
    if (fa <= iso < fb) or (fb <= iso < fa):
        return True, True, True, (tcur, float(ent), tcur + (iso - fa) / (fb - fa) * (tnext - tcur), 7.0)
    return True, True, False, best


@np.errstate(all="ignore")  # infinite voxels and huge inverses: NaN and overflow on purpose
def _check_lane_passes(seed, rounds=300):
    """_splat_visits then _splat_lanes on random tile buffers against _lane_twin, lane by lane
    and bit for bit: rays from grid planes and cell corners (ties of plane parameters between
    axes), directions with components of ±1e-300 … 1e3, best hits equal to a lane's entry with
    another axis, lanes stopped early, partial lane ranges, voxels at iso and infinite."""
    from dsr import _splat_kernels as K

    rng = np.random.default_rng(seed)
    T, L = K._TT, K._LANES
    examined = tested = taken = 0
    for _ in range(rounds):
        rd = np.zeros(K._R_N)
        cell = [int(x) for x in rng.integers(-3, 4, 3)]
        p0 = L * int(rng.integers(0, T // L))
        for l in range(L):
            p = p0 + l
            o = rng.uniform(-4.0, 5.0, 3)
            kind = rng.integers(0, 3)
            if kind == 1:
                o = np.floor(o)  # a cell corner: the three planes' parameters tie pairwise
            elif kind == 2:
                o[rng.integers(0, 3)] = cell[0]  # on a grid plane
            d = rng.normal(size=3) * 10.0 ** rng.uniform(-3.0, 3.0, 3)
            if rng.random() < 0.3:  # aimed at the cell's corner or centre: exact τ at corners
                d = (np.array(cell) + rng.integers(0, 2, 3) * rng.random() - o)
            d = np.where(d == 0.0, 1e-300, d)
            inv = 1.0 / d
            inv = np.where(np.abs(inv) < np.inf, inv, 1e300)
            d = 1.0 / inv
            for a in range(3):
                rd[a * T + p] = o[a]
                rd[(3 + a) * T + p] = d[a]
                rd[(6 + a) * T + p] = inv[a]
            rd[K._R_TC + p], rd[K._R_ENT + p], rd[K._R_T + p], rd[K._R_Q + p] = np.inf, 3.0, np.inf, -1.0
        c = rng.choice([-1.0, 0.0, 1.0, 0.5, -0.25, np.inf, -np.inf], 8) if rng.random() < 0.3 \
            else rng.normal(size=8)
        iso = float(rng.choice([0.0, c[0], 0.1]))
        # Best hits: some lanes at the entry this cell would give (ties of parameter, other axis).
        for l in range(L):
            p = p0 + l
            if rng.random() < 0.4:
                o = [rd[a * T + p] for a in range(3)]
                inv = [rd[(6 + a) * T + p] for a in range(3)]
                en = [((cell[a] if inv[a] > 0 else cell[a] + 1) - o[a]) * inv[a] for a in range(3)]
                rd[K._R_TC + p] = max(en) if rng.random() < 0.7 else rng.uniform(-5.0, 5.0)
                rd[K._R_ENT + p] = float(rng.integers(0, 3))
                rd[K._R_T + p] = rd[K._R_TC + p] + 0.5
                rd[K._R_Q + p] = 3.0
        lo = int(rng.integers(0, L))
        hi = int(rng.integers(lo, L + 1))
        zstop = float(rng.choice([-np.inf, 0.0, rng.uniform(-3.0, 3.0)]))
        twins = []
        for l in range(L):
            p = p0 + l
            ray = (l, [rd[a * T + p] for a in range(3)], [rd[(3 + a) * T + p] for a in range(3)],
                   [rd[(6 + a) * T + p] for a in range(3)])
            best = (rd[K._R_TC + p], rd[K._R_ENT + p], rd[K._R_T + p], rd[K._R_Q + p])
            with np.errstate(invalid="ignore", over="ignore"):
                twins.append(_lane_twin(ray, best, cell, lo, hi, zstop, c, iso))
        with np.errstate(invalid="ignore", over="ignore", divide="ignore"):
            d00, d10, d01, d11 = c[1] - c[0], c[3] - c[2], c[5] - c[4], c[7] - c[6]
            nc, nt = K._splat_visits(rd, p0, lo, hi, *cell, zstop, L)
            nk = K._splat_lanes(rd, p0, *cell, 7.0, c[0], c[2], c[4], c[6], d00, d10, d01, d11, iso) \
                if nt > 0 else 0
        assert nc == sum(t[0] for t in twins) and nt == sum(t[1] for t in twins)
        got = [tuple(rd[off + p0 + l] for off in (K._R_TC, K._R_ENT, K._R_T, K._R_Q)) for l in range(L)]
        want = [t[3] for t in twins]
        assert np.array(got).tobytes() == np.array(want, dtype=np.float64).tobytes(), (got, want)
        assert nk == sum(t[2] for t in twins)
        examined += nc
        tested += nt
        taken += nk
    return examined, tested, taken


def test_the_lane_passes_match_a_scalar_twin():
    examined, tested, taken = _check_lane_passes(5)
    # The random cases reach every branch: lanes examined, span tested and taken.
    assert examined > 0 and tested > 0 and taken > 0


def _without_jit(call):
    """Run ``t.<call>`` of this module in a subprocess with ``NUMBA_DISABLE_JIT=1``; its printed
    results as a list of strings."""
    code = ("import sys; sys.path.insert(0, 'tests/dsr'); import test_dsr_splat as t; "
            f"r = t.{call}; print('ok', *(r if isinstance(r, tuple) else (r,)))")
    env = dict(os.environ, NUMBA_DISABLE_JIT="1", PYTHONPATH=str(ROOT))
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT,
                         env=env, timeout=600)
    assert out.returncode == 0, out.stdout[-3000:] + out.stderr[-3000:]
    assert out.stdout.startswith("ok ")
    return out.stdout.split()[1:]


def test_the_lane_passes_match_a_scalar_twin_without_jit():
    assert int(_without_jit("_check_lane_passes(6, 60)")[2]) > 0


def _check_tile_rays(seed, rounds=200):
    """_tile_rays against render_image's ray expressions in NumPy (IEEE float64 elementwise:
    the same bits), and its count of irregular rays against the definition, on random cameras
    with zero, tiny (1 / d overflows) and non-finite components and partial tiles."""
    from dsr import _splat_kernels as K

    rng = np.random.default_rng(seed)
    T, S = 1 << K.SPLAT_TILE_SHIFT, K.SPLAT_TILE_SHIFT
    irregular_tiles = 0
    for _ in range(rounds):
        cam = rng.normal(size=12)
        cam[rng.random(12) < 0.15] = 0.0
        if rng.random() < 0.1:
            cam[rng.integers(3, 6)] = rng.choice([1e-310, np.inf, np.nan])
        parallel = bool(rng.random() < 0.4)
        W, H = int(rng.integers(1, 40)), int(rng.integers(1, 40))
        sw, sh = 2.0 / W, 2.0 / H
        ra, ca = int(rng.integers(0, H)), T * int(rng.integers(0, (W + T - 1) // T))
        nrow, ncol = min(T, H - ra), min(T, W - ca)
        org, ih = rng.normal(size=3), 1.0 / rng.uniform(0.1, 2.0, 3)
        rd = np.full(K._R_N, 7.0)
        with np.errstate(all="ignore"):
            nbad = K._tile_rays(rd, K._TT, ra, nrow, ca, ncol, sw, sh, *cam, parallel, *org, *ih)
            row, col = np.mgrid[ra:ra + nrow, ca:ca + ncol]
            uu = (col + 0.5) * sw - 1.0
            vv = 1.0 - (row + 0.5) * sh
            r = [uu * cam[6 + a] + vv * cam[9 + a] for a in range(3)]
            wo = [cam[a] + r[a] if parallel else np.full(uu.shape, cam[a]) for a in range(3)]
            wd = [np.full(uu.shape, cam[3 + a]) if parallel else cam[3 + a] + r[a] for a in range(3)]
            o = [(wo[a] - org[a]) * ih[a] for a in range(3)]
            d = [wd[a] * ih[a] for a in range(3)]
            inv = [1.0 / d[a] for a in range(3)]
        p = ((row - ra) << S) | (col - ca)
        for a in range(3):
            for off, want in ((a * K._TT, o[a]), ((3 + a) * K._TT, d[a]), ((6 + a) * K._TT, inv[a])):
                assert rd[off + p].tobytes() == want.tobytes()
        assert np.all(rd[K._R_TC + p] == np.inf) and np.all(rd[K._R_ENT + p] == 3.0)
        regular = np.all([np.isfinite(x) for x in (*o, *d, *inv)], axis=0)
        assert nbad == int(np.sum(~regular))
        irregular_tiles += nbad > 0
    return irregular_tiles


def test_the_tile_rays_are_render_images():
    assert 0 < _check_tile_rays(8) < 200


def test_the_tile_rays_are_render_images_without_jit():
    assert int(_without_jit("_check_tile_rays(9, 40)")[0]) > 0
