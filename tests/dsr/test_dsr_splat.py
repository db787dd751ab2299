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
                   ("_splat_lanes", (rd, 0, 1, 2, 3, 4, *c, 0.0))):
    f = numba.njit(**kw)(getattr(K, name).py_func)  # a fresh compile: cached code has no IR
    f(*args)
    ir = "".join(f.inspect_llvm().values())
    asm = "".join(f.inspect_asm().values())
    print(name, len(re.findall(r"<\d+ x double>", ir)), len(re.findall(r"\bcontract\b|llvm\.fmuladd|llvm\.fma\.", ir)),
          len(re.findall(r"\bv?fn?m(add|sub)\d", asm)))
"""


def test_the_lane_passes_are_vectorised_without_fma():
    # The point of _splat_visits / _splat_lanes: LLVM turns their lane loops into vector code.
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
    assert set(rows) == {"_splat_visits", "_splat_lanes"}
    for name, (vectors, contractions, fmas) in rows.items():
        assert vectors > 0, f"{name} not vectorised"
        assert contractions == 0 and fmas == 0, f"{name}: FMA contraction"
