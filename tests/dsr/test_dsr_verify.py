"""dsr.render(verify=(program, kinds)): hits in pole and mixed cells checked on the true field.

Small grids and images on purpose: the file also runs with NUMBA_DISABLE_JIT=1
(tests/dsr/test_dsr_package.py).
"""

import math

import numpy as np
import pytest

import dsr
from dsr._verify_reference import segment_root_reference, verified_cast_reference
from dsr.verify import SAMPLES_PER_CELL, STEPS
from ga import X, Y, Z, const
from ga.evaluate import compile_expr
from ga.poles import pole_programs

DOM = ((-10.0, 10.0),) * 3


def c(v, name="a1"):
    return const(name, v)


CASES = {
    "1/x - y": c(1.0) / X - Y,
    "root through a pole line": Z / (X * Y),
    "pole plane": c(1.0) / (X - c(3.0, "a2")),
    "root beside a pole": (X - c(0.6, "a2")) / (X + c(0.4, "a3")) + c(0.05, "a4") * Y,
}


def setup(expr, n=16, size=24, direction=(-1.0, -0.35, -0.3), parallel=False):
    vol = dsr.voxelise(compile_expr(expr), n, DOM)
    field, dens = pole_programs(expr)
    program = dsr.Tape(field)
    kinds = dsr.pole_cells(vol.values, DOM, program, [dsr.Tape(d) for d in dens], kinds=True)
    cam = dsr.Camera.fit(DOM, size, size, direction=direction, parallel_projection=parallel)
    return vol, program, kinds, cam


def pixel_ray(cam, row, col):
    eye, forward, half_right, half_up = cam.image_plane()
    uu = (col + 0.5) * (2.0 / cam.width) - 1.0
    vv = 1.0 - (row + 0.5) * (2.0 / cam.height)
    if cam.parallel_projection:
        return eye + uu * half_right + vv * half_up, forward
    return eye, forward + uu * half_right + vv * half_up


@pytest.mark.parametrize("method", ["linear", "exact"])
@pytest.mark.parametrize("name", sorted(CASES))
def test_the_kernel_equals_its_numpy_twin(name, method):
    vol, program, kinds, cam = setup(CASES[name], n=17 if name == "1/x - y" else 16)
    assert kinds.any()
    res = dsr.render(vol, cam, method=method, verify=(program, kinds))
    assert res.counters["verify_tested"] > 0
    agree = both = off = 0
    for row in range(cam.height):
        for col in range(cam.width):
            o, d = pixel_ray(cam, row, col)
            t, _cell = verified_cast_reference(vol, program, kinds, o, d, 0.0, method == "exact",
                                               SAMPLES_PER_CELL, STEPS)
            hit = t < math.inf
            if hit == res.hit_mask[row, col]:
                agree += 1
            if hit and res.hit_mask[row, col]:
                both += 1
                depth = t * float(d @ cam.image_plane()[1])
                # float32 depth; the twins' marches differ only in how they round on facets.
                off += abs(res.depth[row, col] - depth) > 1e-4 * abs(depth) + 1e-3 * vol.min_spacing
    if name == "pole plane":  # no root at all: nothing is drawn
        assert not res.hit_mask.any() and agree == cam.width * cam.height
    else:
        assert both > 20
    # A ray grazing a cell's edge may round either way; so may a sample that lands on a pole
    # exactly (g = ±1e12 by the protected division, its sign a matter of the last bit).
    assert agree >= cam.width * cam.height - 2 and off <= 2, (agree, off)


def test_segment_root_tells_roots_from_poles_and_jumps():
    from dsr._verify_kernels import segment_root

    prog = {name: dsr.Tape(compile_expr(e).instructions) for name, e in (
        ("root", X - c(0.3)), ("pole", c(1.0) / (X - c(0.3))), ("jump", (X - c(0.3)) / ((X - c(0.3)) * (X - c(0.3)))),
        ("pole then root", c(1.0) / (X - c(0.2)) + c(1.0, "a2") - X * c(0.0, "a3") - c(3.0, "a4")),
    )}
    o, d = np.zeros(3), np.array([1.0, 0.0, 0.0])
    for name, p in prog.items():
        cap = 33
        scratch = (np.empty(p.depth), np.empty((p.depth, cap)), *(np.empty(cap) for _ in range(5)))
        t, evals, poles = segment_root(p.codes, p.args, scratch, *o, *d, 0.0, 1.0, 0.0, 8, STEPS, 1e-9)
        t_ref, evals_ref, poles_ref = segment_root_reference(p, o, d, 0.0, 1.0, 0.0, 8, STEPS, 1e-9)
        assert poles == poles_ref, name
        if name == "root":
            assert abs(t - 0.3) < 1e-8 and poles == 0
        elif name == "pole then root":  # 1/(x − 0.2) − 2: a pole at 0.2, its root at 0.7
            assert abs(t - 0.7) < 1e-8 and poles == 1
        else:
            assert t == math.inf and t_ref == math.inf and poles == 1, name
        if t < math.inf:
            assert abs(t - t_ref) < 1e-8


def test_pole_pixels_go_and_root_pixels_stay():
    from ga.poles import pole_points

    expr = CASES["root through a pole line"]
    # Pole planes between samples; seen from above, the root plane z = 0 fills the view.
    vol, program, kinds, cam = setup(expr, n=20, size=32, direction=(-0.3, -0.2, -1.0))
    plain = dsr.render(vol, cam)
    masked = dsr.render(vol, cam, cell_mask=kinds == dsr.poles.POLE)
    verified = dsr.render(vol, cam, verify=(program, kinds))
    scale = float(np.median(np.abs(vol.values)))

    def poles(r):
        return int(pole_points(expr, r.world_points()[r.hit_mask], scale).sum())

    assert poles(plain) > 20
    assert poles(verified) == 0 and verified.hit_mask.sum() >= 0.9 * masked.hit_mask.sum()
    # The root plane z = 0: every hit lies near it (the grid's surface in unflagged cells; the
    # true root, to float32 depth's rounding, where a hit was verified).
    p = verified.world_points()[verified.hit_mask]
    assert len(p) > 0.2 * cam.width * cam.height and np.abs(p[:, 2]).max() < 0.25 * vol.min_spacing
    c_ = verified.counters
    assert c_["verify_rejected"] > 0 and c_["verify_roots"] > 0 and c_["verify_evaluations"] > 0
    assert c_["hits"] == int(verified.hit_mask.sum())


def test_nothing_runs_without_flagged_cells():
    # A denominator that never vanishes: no pole cell, no mixed cell.
    vol, program, kinds, cam = setup((X * X + Y * Y + Z * Z - c(30.0)) / (X * X + c(1.0, "a2")))
    assert not kinds.any()
    plain = dsr.render(vol, cam)
    res = dsr.render(vol, cam, verify=(program, kinds))
    assert res.counters["verify_pixels"] == res.counters["verify_evaluations"] == 0
    np.testing.assert_array_equal(res.rgba, plain.rgba)
    assert plain.counters["verify_pixels"] == 0  # the keys are always there


@pytest.mark.parametrize("samples", [1, 4])
def test_re_cast_pixels_get_the_image_kernels_bytes(samples):
    # Shadows make the pass re-render every hit pixel; flagged cells that hold no surface change
    # nothing, so each pixel must come out byte for byte as the image kernel made it.
    vol, program, _kinds, cam = setup((X * X + Y * Y + Z * Z - c(30.0)) / (X * X + c(1.0, "a2")))
    kinds = np.zeros(tuple(n - 1 for n in vol.shape), np.uint8)
    kinds[:2] = dsr.poles.POLE  # far from the sphere: no transverse cell there
    scene = dsr.Scene(lights=(dsr.Light.directional((-1.0, -0.5, -0.2), casts_shadows=True),), samples=samples)
    for method in ("linear", "exact"):
        plain = dsr.render(vol, cam, scene, method=method)
        res = dsr.render(vol, cam, scene, method=method, verify=(program, kinds))
        assert res.counters["verify_pixels"] >= plain.hit_mask.sum() > 20
        for name in ("rgba", "depth", "normals", "hit_mask"):
            np.testing.assert_array_equal(getattr(res, name), getattr(plain, name), err_msg=name)


def test_supersampled_every_sample_is_verified():
    # A pole plane and nothing else: every sample of every pixel near it is re-cast and passes
    # through, so the image is the background, coverage included (no half-covered edge pixels).
    vol, program, kinds, cam = setup(CASES["pole plane"], size=20)
    for samples in (1, 4):
        scene = dsr.Scene(samples=samples)
        plain = dsr.render(vol, cam, scene)
        res = dsr.render(vol, cam, scene, verify=(program, kinds))
        background = plain.rgba[0, 0]  # a corner: the pole plane is seen in the middle
        assert (plain.rgba != background).any(axis=-1).sum() > 50
        assert (res.rgba == background).all() and not res.hit_mask.any()
        assert res.counters["hits"] == 0


def test_bands_stitch_into_the_whole_image():
    vol, program, kinds, cam = setup(CASES["1/x - y"])
    whole = dsr.render(vol, cam, verify=(program, kinds))
    parts = [dsr.render(vol, cam, verify=(program, kinds), rows=r) for r in ((0, 9), (9, 24))]
    np.testing.assert_array_equal(np.concatenate([p.rgba for p in parts]), whole.rgba)


def test_bad_arguments_are_refused():
    vol, program, kinds, cam = setup(CASES["pole plane"])
    with pytest.raises(ValueError, match="pair"):
        dsr.render(vol, cam, verify=program)
    with pytest.raises(ValueError, match="linear"):
        dsr.render(vol, cam, method="refine", program=program, verify=(program, kinds))
    with pytest.raises(TypeError, match="Tape"):
        dsr.render(vol, cam, verify=(compile_expr(X), kinds))
    with pytest.raises(ValueError, match="shape"):
        dsr.render(vol, cam, verify=(program, kinds[1:]))
    with pytest.raises(TypeError, match="dtype"):
        dsr.render(vol, cam, verify=(program, kinds.astype(np.int32)))
