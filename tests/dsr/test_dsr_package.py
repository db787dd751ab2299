"""Package hygiene: a fast `import dsr`, and kernels that also run as plain Python."""

import os
import subprocess
import sys
from pathlib import Path

import dsr

ROOT = Path(__file__).resolve().parents[2]


def test_public_api():
    for name in dsr.__all__:
        assert hasattr(dsr, name), name
    assert {"render", "RenderResult", "Scene", "Light", "Material", "Volume", "voxelise",
            "Camera", "transverse_bounds", "auto_camera", "DEFAULT_DOMAIN"} <= set(dsr.__all__)


def test_import_dsr_loads_no_kernels_and_no_heavy_packages():
    code = (
        "import sys, dsr\n"
        "bad = [m for m in sys.modules if m.split('.')[0] in ('numba', 'vtk', 'vtkmodules',"
        " 'pyvista', 'ga', 'workbench', 'matplotlib') or m in ('dsr._kernels',"
        " 'dsr._numba_config', 'dsr._reference')]\n"
        "print(repr(sorted(bad)))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT,
                         check=True, timeout=120)
    assert out.stdout.strip() == "[]", out.stdout


def test_kernels_run_without_jit():
    # The same kernel-vs-reference and guard tests with numba's JIT off: the kernels stay valid
    # plain Python (STUMPY's coverage pattern).
    env = dict(os.environ, NUMBA_DISABLE_JIT="1")
    tests = ["tests/dsr/test_dsr_kernel_vs_reference.py", "tests/dsr/test_dsr_guards.py",
             "tests/dsr/test_dsr_cell_mask.py", "tests/dsr/test_dsr_tape.py", "tests/dsr/test_dsr_refine.py",
             "tests/dsr/test_dsr_poles.py", "tests/dsr/test_dsr_start_depths.py", "tests/dsr/test_dsr_verify.py",
             "tests/dsr/test_dsr_shade_batch.py"]
    out = subprocess.run(
        [sys.executable, "-m", "pytest", "-q", "-x",
         "-W", "ignore::RuntimeWarning", *tests],
        capture_output=True, text=True, cwd=ROOT, env=env, timeout=600)
    assert out.returncode == 0, out.stdout[-3000:] + out.stderr[-3000:]
    assert " passed" in out.stdout and "skipped" not in out.stdout


def test_inputs_are_normalised_to_two_kernel_signatures():
    # Compile time counts in CI: whatever the scene, outputs, method or camera, the image kernel
    # compiles once per volume dtype (float32, float64) and never for other layouts or types.
    import numpy as np

    from dsr import _kernels

    vols = [dsr.voxelise(lambda x, y, z: x * x + y * y + z * z - 100.0, 10),
            dsr.Volume(np.random.default_rng(0).random((5, 6, 7))),  # C-ordered float64 input
            dsr.Volume(np.arange(60, dtype=np.int16).reshape(3, 4, 5))]
    for vol in vols:
        for scene, outputs, method, parallel in [
            (None, None, "linear", False), (dsr.Scene(samples=4), "rgba", "exact", True),
            (dsr.Scene(lights=(dsr.Light.point((1, 2, 3), casts_shadows=True),)), "depth",
             "linear", True)]:
            cam = dsr.auto_camera(vol, 0.5, 6, 5, parallel_projection=parallel)
            dsr.render(vol, cam, scene, iso=0.5, outputs=outputs, method=method)
            # a cell mask is folded into the occupancy bits: no signature of its own
            mask = np.zeros(tuple(n - 1 for n in vol.shape), dtype=bool)
            mask[::2] = True
            dsr.render(vol, cam, scene, iso=0.5, outputs=outputs, method=method, cell_mask=mask)
    assert len(_kernels.render_image.signatures) <= 2
    # the first argument is the tuple (values, flat, occupancy): its first member the volume
    assert {sig[0][0].dtype.name for sig in _kernels.render_image.signatures} <= {"float32", "float64"}


def test_counter_names_agree_between_wrapper_and_kernel():
    from dsr import _kernels, rendering

    assert rendering._COUNTER_NAMES is _kernels.COUNTER_NAMES  # one list, dsr/_counters.py
    assert _kernels.NCOUNTERS == len(_kernels.COUNTER_NAMES)
    columns = [_kernels.C_RAYS, _kernels.C_CELLS, _kernels.C_TRANSVERSE, _kernels.C_HITS,
               _kernels.C_SHADOW, _kernels.C_NORMALS, _kernels.C_SPECULAR, _kernels.C_BLOCKS]
    assert columns == list(range(_kernels.NCOUNTERS))


def test_kernel_array_layouts_are_gapless_and_light_kinds_are_shared():
    from dsr import _layout, scene

    def slots(prefix, sizes, total):
        # every slot of the array is covered exactly once, in order
        names = sorted((v, k) for k, v in vars(_layout).items() if k.startswith(prefix))
        covered = [i for v, k in names for i in range(v, v + sizes.get(k, 1))]
        assert covered == list(range(total)), (prefix, names)

    slots("P_", {"P_ORIGIN": 3, "P_SPACING": 3, "P_CAM": 13, "P_BACKGROUND": 4}, _layout.NPARAMS)
    slots("F_", {"F_BOX": 6}, _layout.NFLAGS)
    slots("M_", {"M_COLOUR": 3, "M_BACK": 3, "M_SPECULAR_COLOUR": 3}, _layout.NMATERIAL)
    slots("L_", {"L_VEC": 3, "L_RGB": 3}, _layout.NLIGHT)
    assert scene._KINDS is _layout.LIGHT_KINDS  # one list: dsr/_layout.py
    codes = [_layout.LIGHT_HEAD, _layout.LIGHT_DIRECTIONAL, _layout.LIGHT_POINT]
    assert [_layout.LIGHT_KINDS[c] for c in codes] == ["headlight", "directional", "point"]
