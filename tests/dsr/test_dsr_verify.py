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


def _scratch(p, nden, cap=33):
    from dsr._verify_kernels import split_scratch

    return (np.empty(p.depth), np.empty((p.depth, cap)), *(np.empty(cap) for _ in range(5)),
            np.empty((cap, max((nden + 3) // 4, 1)), np.uint8), split_scratch(p.depth, nden))


def test_segment_root_tells_roots_from_poles_and_jumps():
    from dsr._verify_kernels import segment_root

    prog = {name: dsr.Tape(compile_expr(e).instructions) for name, e in (
        ("root", X - c(0.3)), ("pole", c(1.0) / (X - c(0.3))), ("jump", (X - c(0.3)) / ((X - c(0.3)) * (X - c(0.3)))),
        ("pole then root", c(1.0) / (X - c(0.2)) + c(1.0, "a2") - X * c(0.0, "a3") - c(3.0, "a4")),
    )}
    o, d = np.zeros(3), np.array([1.0, 0.0, 0.0])
    none = np.zeros(0, dtype=np.int64)
    for name, p in prog.items():
        t, evals, poles, splits = segment_root(p.codes, p.args, (none, none, none), _scratch(p, 0), *o, *d, 0.0, 1.0,
                                               0.0, 8, STEPS, 1e-9)
        t_ref, evals_ref, poles_ref, splits_ref = segment_root_reference(p, o, d, 0.0, 1.0, 0.0, 8, STEPS, 1e-9)
        assert poles == poles_ref and splits == splits_ref == 0, name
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


def _sites(expr):
    from ga.poles import pole_sites

    instructions = compile_expr(expr).instructions
    sites, spans = pole_sites(instructions)
    return dsr.Tape(instructions), (sites, spans)


def _arrays(found):
    sites, spans = found
    spans = np.asarray(spans, dtype=np.int64).reshape(-1, 2)
    return (np.asarray(sites, dtype=np.int64), np.ascontiguousarray(spans[:, 0]), np.ascontiguousarray(spans[:, 1]))


def _along_x(expr):
    """``segment_root`` and its NumPy twin on the ray o = 0, d = +x over [0, 1] (8 samples), with
    the expression's denominators: ``((t, evaluations, poles, splits), the twin's)``."""
    from dsr._verify_kernels import segment_root

    p, found = _sites(expr)
    dens = _arrays(found)
    o, d = np.zeros(3), np.array([1.0, 0.0, 0.0])
    kernel = segment_root(p.codes, p.args, dens, _scratch(p, dens[1].shape[0]), *o, *d, 0.0, 1.0, 0.0, 8, STEPS,
                          1e-9)
    return kernel, segment_root_reference(p, o, d, 0.0, 1.0, 0.0, 8, STEPS, 1e-9, found)


# Along x on [0, 1], 8 samples (at multiples of 1/8): a pole at 0.53 between the samples 0.5 and
# 0.625, and roots closer to it than the samples.
HUGGING = {
    # 1 − 1e-3/(x − 0.53): one root at 0.531, a hundredth of a sample step past the pole; the
    # samples straddle both sign changes and see neither.
    "root past a pole": (c(1.0) - c(1e-3, "a2") / (X - c(0.53, "a3")), 0.531),
    # (x − 0.53) − 1e-4/(x − 0.53): roots at 0.52 and 0.54 around the pole, one sign change of
    # the samples for three of g.
    "roots around a pole": ((X - c(0.53, "a3")) - c(1e-4, "a2") / (X - c(0.53, "a3")), 0.52),
    # (x − 0.53)²/(x − 0.53): removable (0/±eps = 0 at 0.53), a root at the denominator's zero.
    "removable": ((X - c(0.53, "a3")) * (X - c(0.53, "a3")) / (X - c(0.53, "a3")), 0.53),
    # a nested denominator: 1/(1/(x − 0.53) − 50) − 0.01 has its pole at 0.55 (where the inner
    # fraction is 50) and a root where 1/(x − 0.53) = 150, at 0.53 + 1/150.
    "nested": (c(1.0) / (c(1.0, "a2") / (X - c(0.53, "a3")) - c(50.0, "a4")) - c(0.01, "a5"), 0.53 + 1.0 / 150.0),
}


@pytest.mark.parametrize("name", sorted(HUGGING))
def test_the_split_at_a_denominators_zero_finds_a_root_hugging_the_pole(name):
    from dsr._verify_kernels import segment_root

    expr, truth = HUGGING[name]
    p, found = _sites(expr)
    o, d = np.zeros(3), np.array([1.0, 0.0, 0.0])
    none = np.zeros(0, dtype=np.int64)
    dens = _arrays(found)
    t, _ev, poles, splits = segment_root(p.codes, p.args, dens, _scratch(p, dens[1].shape[0]), *o, *d, 0.0, 1.0,
                                         0.0, 8, STEPS, 1e-9)
    t_ref, _ev_ref, poles_ref, splits_ref = segment_root_reference(p, o, d, 0.0, 1.0, 0.0, 8, STEPS, 1e-9, found)
    assert abs(t - truth) < 1e-6, (name, t)
    assert abs(t - t_ref) < 1e-8 and poles == poles_ref and splits == splits_ref >= 1, (name, t_ref, poles, poles_ref)
    # Without the denominators the samples alone miss these two: the split is what finds them.
    t0, _ev, _poles, splits0 = segment_root(p.codes, p.args, (none, none, none), _scratch(p, 0), *o, *d, 0.0, 1.0,
                                            0.0, 8, STEPS, 1e-9)
    assert splits0 == 0
    if name in ("root past a pole", "nested"):
        assert t0 == math.inf, (name, t0)


def test_the_split_keeps_a_pole_a_pole():
    # No root anywhere: the split brackets are poles (|g| grows), nothing is found.
    for expr in (c(1.0) / (X - c(0.53)), c(1.0) / ((X - c(0.53)) * (X - c(0.66, "a2"))),
                 c(1.0) / (X - c(0.53)) - c(1.0, "a2") / (X - c(0.56, "a3"))):
        (t, _ev, poles, splits), (t_ref, _e, poles_ref, splits_ref) = _along_x(expr)
        assert t == t_ref == math.inf and poles == poles_ref >= 1 and splits == splits_ref >= 1, expr


@pytest.mark.parametrize("method", ["linear", "exact"])
@pytest.mark.parametrize("name", sorted(CASES))
def test_with_denominators_the_kernel_equals_its_numpy_twin(name, method):
    vol, program, kinds, cam = setup(CASES[name], n=17 if name == "1/x - y" else 16)
    _p, found = _sites(CASES[name])
    res = dsr.render(vol, cam, method=method, verify=(program, kinds, found))
    assert res.counters["verify_tested"] > 0
    plain = dsr.render(vol, cam, method=method)
    cells, flagged = _weak_reference(vol, plain, kinds, CASES[name])
    assert len(cells) > 0 or name == "pole plane"  # there every hit is in a pole cell
    weak = kinds.copy()
    weak[tuple(cells[flagged].T)] = dsr.verify.WEAK
    # Every unflagged cell bounded: the kernel bounds those the march reaches after a rejection.
    every = np.argwhere(kinds == 0)
    bounded = _holds_zero(vol, every, CASES[name])
    weak_all = np.zeros(kinds.shape, dtype=bool)
    weak_all[tuple(every[bounded].T)] = True
    agree = off = 0
    for row in range(cam.height):
        for col in range(cam.width):
            o, d = kernel_ray(cam, row, col)
            t, _cell = verified_cast_reference(vol, program, weak, o, d, 0.0, method == "exact",
                                               SAMPLES_PER_CELL, STEPS, denominators=found, weak=weak_all)
            hit = t < math.inf
            agree += hit == res.hit_mask[row, col]
            if hit and res.hit_mask[row, col]:
                depth = t * float(d @ cam.image_plane()[1])
                off += abs(res.depth[row, col] - depth) > 1e-4 * abs(depth) + 1e-3 * vol.min_spacing
    assert agree >= cam.width * cam.height - 2 and off <= 2, (agree, off)


def kernel_ray(cam, row, col):
    """:func:`pixel_ray` summed in the image kernel's order (``f + (u·r + v·u)``), bit for bit:
    a split at a denominator's zero near a pole line is decided on the last bits of the ray."""
    eye, forward, half_right, half_up = cam.image_plane()
    uu = (col + 0.5) * (2.0 / cam.width) - 1.0
    vv = 1.0 - (row + 0.5) * (2.0 / cam.height)
    if cam.parallel_projection:
        return eye + (uu * half_right + vv * half_up), forward
    return eye, forward + (uu * half_right + vv * half_up)


def _weak_reference(vol, plain, kinds, expr):
    """The cells verify_pass bounds (the unflagged hit cells of the plain render) and which of
    them a denominator's bounds hold 0 on – by workbench.studies.interval, the NumPy rules."""
    p = plain.world_points()[plain.hit_mask]
    origin, h = np.asarray(vol.origin, float), np.asarray(vol.spacing, float)
    cells = np.clip(np.floor((p - origin) / h).astype(np.int64), 0, np.array(kinds.shape) - 1)
    cells = np.unique(cells, axis=0)
    cells = cells[kinds[tuple(cells.T)] == 0]
    return cells, _holds_zero(vol, cells, expr)


def _holds_zero(vol, cells, expr):
    """Which of the cells (n, 3) a denominator's interval bound holds 0 on (NumPy rules)."""
    from ga.poles import denominators
    from workbench.studies.interval import interval_evaluate

    origin, h = np.asarray(vol.origin, float), np.asarray(vol.spacing, float)
    lo_box, hi_box = origin + cells * h - 1e-6 * h, origin + (cells + 1) * h + 1e-6 * h
    flagged = np.zeros(len(cells), dtype=bool)
    for den in denominators(expr):
        lo, hi, *_ = interval_evaluate(den, lo_box[:, 0], hi_box[:, 0], lo_box[:, 1], hi_box[:, 1], lo_box[:, 2],
                                       hi_box[:, 2])
        flagged |= (lo <= 0.0) & (hi >= 0.0)
    return flagged


def test_the_interval_bounds_see_the_same_operands_as_the_analytic_renderer():
    # dsr.verify keeps its own copy of the rule (importing dsr.analytic would close a cycle).
    from dsr.analytic import same_operands
    from dsr.verify import _same_operands
    from ga.breed import random_population

    exprs = [*CASES.values(), *(e for e, _t in HUGGING.values()), X * X / (X * X + c(1.0)) - (Y - Z) / (Y - Z),
             *random_population(30, np.random.default_rng(3))]
    flagged = 0
    for e in exprs:
        tape = dsr.Tape(compile_expr(e).instructions)
        np.testing.assert_array_equal(_same_operands(tape), same_operands(tape))
        flagged += int(same_operands(tape).sum())
    assert flagged >= 3


@pytest.mark.parametrize("name,expr,zero,most", [
    ("linear", X - c(0.3), 0.3, 2),
    ("quadratic", X * X - c(0.3), math.sqrt(0.3), 6),
    ("nested", c(1.0) / (X - c(0.1)) - c(3.0, "a2"), 0.1 + 1.0 / 3.0, 8),
    ("triple zero", (X - c(0.2)) * (X - c(0.2)) * (X - c(0.2)) * (X + c(1.0, "a2")), 0.2, 36),
])
def test_a_denominators_zero_is_bracketed_in_few_evaluations(name, expr, zero, most):
    # denominator_zero: a regula falsi step and a probe past it.  Brackets of a quarter cell
    # closed to 1e-5 of it; the old Illinois steps took 12-14 on the first three, 45 on the last.
    from dsr._interval_kernels import point_value_range
    from dsr._verify_kernels import denominator_zero
    from dsr._verify_reference import _zero_bracket

    p = dsr.Tape(compile_expr(expr).instructions)
    stack = np.empty(max(p.depth, 1))

    def d(t):
        return float(point_value_range(p.codes, p.args, 0, len(p), t, 0.0, 0.0, stack))

    rng = np.random.default_rng(0)
    counts = []
    for _ in range(100):
        h = 0.25 * rng.uniform(0.2, 1.0)
        lo = zero - h * rng.uniform(0.01, 0.99)
        hi = lo + h
        a, b, evals = denominator_zero(p.codes, p.args, 0, len(p), stack, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, lo, hi,
                                       d(lo), d(hi), 1e-5)
        # Sides by the sign bit, as the protected division sees them (+0 divides by +eps).
        assert lo <= a < b <= hi and b - a <= 1e-5, (name, a, b)
        assert math.copysign(1.0, d(a)) != math.copysign(1.0, d(b)), (name, a, b)
        side = math.copysign(1.0, d(lo)) > 0.0
        assert (a, b) == _zero_bracket(d, lo, hi, d(lo), d(hi), side, 1e-5), name  # the NumPy twin
        counts.append(evals)
    assert max(counts) <= most, (name, max(counts), np.mean(counts))


def test_a_root_pair_hugging_a_pole_beside_its_bracket_is_found():
    # (x − 0.51)(1 + 1e-4/(x − 0.53)): roots at 0.51 and 0.5299, then the pole at 0.53, all
    # between the samples 0.5 and 0.625.  g is negative at 0.5 and at the pole bracket's left
    # end (−∞ towards the pole), positive right of it: the split's pairs show no sign change
    # beside the pole, and before the probes towards the pole bracket (hugging_root) nothing
    # was found – the pattern of bench.poles tree 16, where a root sheet meets a pole plane.
    from dsr._verify_kernels import hugging_root

    expr = (X - c(0.51)) * (c(1.0, "a2") + c(1e-4, "a3") / (X - c(0.53, "a4")))
    (t, _ev, poles, splits), (t_ref, _ev_ref, poles_ref, splits_ref) = _along_x(expr)
    p = _sites(expr)[0]
    o, d = np.zeros(3), np.array([1.0, 0.0, 0.0])
    assert abs(t - 0.51) < 1e-6 and abs(t - t_ref) < 1e-8, (t, t_ref)
    assert splits == splits_ref == 1 and poles == poles_ref
    # The probes alone, on the pair (0.5, pole bracket's end): the root; on a pure pole's pair, none.
    g = compile_expr(expr)
    lo = 0.53 - 2e-9
    stack = np.empty(p.depth)
    qt, qg = np.empty(32), np.empty(32)
    ga, gb = float(g(np.array([0.5]), np.zeros(1), np.zeros(1))[0]), float(g(np.array([lo]), np.zeros(1), np.zeros(1))[0])
    assert ga < 0.0 and gb < 0.0
    root, _ = hugging_root(p.codes, p.args, stack, *o, *d, 0.5, lo, ga, gb, False, True, 0.0, STEPS, 1e-9, qt, qg)
    assert abs(root - 0.51) < 1e-6
    pole = dsr.Tape(compile_expr(c(1.0) / (X - c(0.53, "a4"))).instructions)
    root, evals = hugging_root(pole.codes, pole.args, np.empty(pole.depth), *o, *d, 0.5, lo, -1.0 / 0.03, -5e8,
                               False, True, 0.0, STEPS, 1e-9, qt, qg)
    assert root == math.inf and evals == 1  # a pure pole: one probe, |g| grew


def test_an_exact_zero_at_a_protected_0_over_0_is_no_root():
    # (x − 0.5)/(x − 0.5) is 1 everywhere but at 0.5 itself, where the protected division gives
    # 0/eps = 0: an isolated 0, no root.  bench.poles tree 75 had samples land exactly on such
    # points (y = 0 of y(12.7 z − y)/(y² − y)³), and an exact 0 at a bracket's end was taken as
    # a root at once; the halving test decides it now, as any bracket.
    from dsr._verify_kernels import bracket_root

    expr = (X - c(0.5)) / (X - c(0.5))
    p = dsr.Tape(compile_expr(expr).instructions)
    g = compile_expr(expr)
    assert float(g(np.array([0.5]), np.zeros(1), np.zeros(1))[0]) == 0.0
    assert float(g(np.array([0.49]), np.zeros(1), np.zeros(1))[0]) == pytest.approx(1.0)
    o, d = np.zeros(3), np.array([1.0, 0.0, 0.0])
    stack = np.empty(p.depth)
    t, _ = bracket_root(p.codes, p.args, stack, *o, *d, 0.375, 0.5, 1.0, 0.0, 0.0, STEPS, 1e-9, False)
    assert t == math.inf
    from dsr._verify_reference import _bracket_reference

    assert _bracket_reference(p, o, d, 0.375, 0.5, 1.0, 0.0, 0.0, STEPS, 1e-9)[0] == math.inf
    # A true root exactly at a bracket's end is still one (|g| shrinks towards it).
    lin = dsr.Tape(compile_expr(X - c(0.5)).instructions)
    t, _ = bracket_root(lin.codes, lin.args, np.empty(lin.depth), *o, *d, 0.375, 0.5, -0.125, 0.0, 0.0, STEPS,
                        1e-9, False)
    assert t == 0.5


def test_the_twin_probes_as_far_as_the_kernel():
    # The twin keeps its own copy of the probe count (it must not import numba); they must agree.
    from dsr import _verify_kernels, _verify_reference

    assert _verify_reference.PROBES == _verify_kernels.PROBES


def _many_poles(count, first=0.505, gap=0.01, scale=100.0):
    """1/(s (x − c_1))/(s (x − c_2))/… – ``count`` denominators, each with one simple pole,
    c_i = first + i·gap, all between the samples 0.5 and 0.625 of :func:`_along_x` – and no
    root anywhere."""
    f = c(1.0)
    for i in range(count):
        f = f / (c(scale, f"s{i}") * (X - c(first + i * gap, f"c{i}")))
    return f


def test_more_pole_brackets_than_the_split_scratch_holds_are_no_roots():
    # Nine poles between two samples: the split brackets SPLITS (8) of them and the scratch is full.
    # The pair left untested holds the ninth, and g changes sign across it; it used to be bisected
    # as "trusted" (no denominator changes sign in it – it was never tested) and its pole taken for
    # a root at once.  An untested pair is decided by the halving test now: a pole, no root.
    from dsr._verify_kernels import SPLITS

    for count in (SPLITS - 1, SPLITS + 1, SPLITS + 3):
        (t, _ev, poles, splits), (t_ref, _e, poles_ref, splits_ref) = _along_x(_many_poles(count))
        assert t == t_ref == math.inf, (count, t, t_ref)
        assert splits == splits_ref == min(count, SPLITS) and poles == poles_ref >= 1, (count, splits, poles)


def test_a_root_past_a_full_split_scratch_is_still_found():
    # The same nine poles, and a root (where the small polynomial part crosses 0) past the
    # ninth pole within the same pair of samples: the untested pair's halving test finds it
    # (|g| shrinks towards it) where the trusted bisection would have stopped at the pole.
    expr = _many_poles(9) + (X - c(0.6, "r"))
    (t, _ev, _poles, splits), (t_ref, _e, _poles_ref, splits_ref) = _along_x(expr)
    assert splits == splits_ref == 8
    assert t < math.inf and abs(t - t_ref) < 1e-8, (t, t_ref)
    g = compile_expr(expr)
    assert abs(float(g(np.array([t]), np.zeros(1), np.zeros(1))[0])) < 1e-3


@pytest.mark.parametrize("offset", [0.0, 3e-14, -3e-14])
def test_a_removable_zero_on_a_sample_keeps_its_root(offset):
    # Stress tree 1320, a1/(a2/y)·a3 = (a1 a3/a2) y: the root plane y = 0 is the inner
    # denominator's zero, a removable singularity of the outer one (f is continuous, linear).  A
    # window sample landed within 1e-13 of it; the split bracketed y's zero next to that sample, so
    # the pole bracket's neighbour was the sample itself – |g| there as tiny as at the bracket's
    # ends, no reference – and the root was called a pole (5 of the tree's 81 root pixels lost).
    # A zero within a bracket's width of a point is not split at now, and the root found by the
    # pair's bisection is kept: |g| shrinks at it (dsr._verify_kernels.pole_at).
    expr = c(1.77) / (c(23.1, "a2") / (X - c(0.5 + offset, "a3"))) * c(1.63, "a4")
    (t, _ev, poles, _splits), (t_ref, _e, poles_ref, _splits_ref) = _along_x(expr)
    assert abs(t - 0.5) < 1e-6 and abs(t_ref - 0.5) < 1e-6, (t, t_ref)
    assert poles == poles_ref == 0


def test_a_root_found_at_a_denominators_sign_change_is_checked():
    # pole_at, kernel and twin: a pole (|g| ~ c/tol beside it) is one, a removable root (|g|
    # shrinking) is none, and so is a point where no denominator changes sign.  The guard band of
    # x/(x·x) (|x| < 1e-6) is told at the verification's tolerances (1e-5 of a cell, ~1e-6 world
    # units at 16³ over the default box and more); a far smaller tol would see only the band's
    # continuous x/eps.  A sign change with a denominator in its guard band at both t ± tol is
    # the protected division's N/eps, no root, whether |g| shrinks there or not – the measure's
    # rule (ga.poles.hit_kinds), held to it here: stress tree 6614 had an even power |D| ~ 1e-16
    # over 1e-4 of a cell, its N/eps sign change 1.7e-4 of a cell past another pole, and kept
    # it (8 pole pixels).  So is y/(y·y) + x − 0.3 on a ray *in* the plane y = 0 (y·y = 0
    # all along: 0/eps + x − 0.3, the substitution's; it used to be kept as a root); off the
    # plane it is a root.
    from dsr._verify_kernels import pole_at
    from dsr._verify_reference import _pole_at
    from ga.poles import HIT_ROOT, hit_kinds

    x_axis = np.array([1.0, 0.0, 0.0])
    wide = c(1e-14, "a3") * (Y * Y + c(1.0, "a4"))  # |D| < eps everywhere: a band wider than any tol
    for expr, o, t, pole in ((c(1.0) / (X - c(0.3, "a2")), np.zeros(3), 0.3, True),
                             (c(2.0) / (c(4.0, "a2") / (X - c(0.3, "a3"))), np.zeros(3), 0.3, False),
                             (c(1.0) / (X - c(0.3, "a2")) - c(1.0, "a3"), np.zeros(3), 1.3, False),
                             (Y / (Y * Y) + X - c(0.3, "a2"), np.zeros(3), 0.3, True),
                             (Y / (Y * Y) + X - c(0.3, "a2") - c(2.0, "a3"), np.array([0.0, 0.5, 0.0]), 0.3, False),
                             ((X - c(0.3, "a2")) / wide, np.zeros(3), 0.3, True),
                             (X / (X * X), np.zeros(3), 0.0, True)):
        p, found = _sites(expr)
        dens = _arrays(found)
        kernel, _ev = pole_at(p.codes, p.args, dens[1], dens[2], dens[1].shape[0], np.empty(max(p.depth, 1)), *o,
                              *x_axis, t, 2e-6, 0.0)
        twin = _pole_at(p, [p.slice(a, b) for a, b in found[1]], o, x_axis, t, 2e-6, 0.0)
        assert kernel == twin == pole, (expr, kernel, twin)
        q = o + t * x_axis
        measure = hit_kinds(expr, q[None, :], x_axis[None, :], 1e-4)[0]
        assert (measure != HIT_ROOT) == pole, (expr, measure)


def test_a_root_beside_another_pole_bracket_is_decided_where_it_lies():
    # 1/(0.01/(x − 0.53) + 1) = (x − 0.53)/(x − 0.52): a pole at 0.52 (the outer denominator's
    # zero) and, at 0.53, the inner one's zero – a pole of 0.01/(x − 0.53) but a simple root of f.
    # Both between the samples 0.5 and 0.625 (g > 0 at both): the split brackets them side by
    # side, and a pole bracket beside another was called a pole outright (its neighbour's |g| is
    # the other pole's, no reference) – stress tree 1179's pattern, C/(z/(a + z) + y^b), 16 pole
    # pixels and 13 lost roots.  Bisected and decided by pole_at now: the root kept, the pole not.
    expr = c(1.0) / (c(0.01, "a2") / (X - c(0.53, "a3")) + c(1.0, "a4"))
    (t, _ev, poles, splits), (t_ref, _e, poles_ref, splits_ref) = _along_x(expr)
    assert abs(t - 0.53) < 1e-6 and abs(t - t_ref) < 1e-8, (t, t_ref)
    assert splits == splits_ref == 2 and poles == poles_ref == 1, (splits, poles, poles_ref)
    # Two poles side by side and no root (the rule's reason), and the first case less 1 (its root
    # at 0.53 becomes −0.01/(x − 0.52): none): no root.
    for expr in (c(1.0) / (X - c(0.52, "a2")) - c(1.0, "a4") / (X - c(0.53, "a3")),
                 c(1.0) / (c(0.01, "a2") / (X - c(0.53, "a3")) + c(1.0, "a4")) - c(1.0, "a5")):
        (t, _ev, poles, splits), (t_ref, _e, poles_ref, splits_ref) = _along_x(expr)
        assert t == t_ref == math.inf and poles == poles_ref >= 1 and splits == splits_ref == 2, (expr, t, t_ref)


def test_a_denominators_zero_within_a_bracket_width_of_a_point_ends_a_pole_bracket_there():
    # Between the samples 0.5 and 0.625: x − 0.55 is split at as ever; x − (0.5 + 4e-10) changes
    # sign within a bracket's width (1e-9) of the sample 0.5.  It was not split at, and the pair
    # (0.5, the next point) then held a denominator's sign change but was trusted as free of
    # poles by its ends' classes.  Now the sample ends that zero's pole bracket, a point a width
    # off the zero on the pair's side begins the next pair: marks [1, 0, 1, 0], kernel and twin.
    from dsr._verify_kernels import segment_root

    o, d = np.zeros(3), np.array([1.0, 0.0, 0.0])
    expr = c(1.0) / (X - c(0.55)) + c(1e-3, "a2") / (X - c(0.5 + 4e-10, "a3")) + c(30.0, "a4")
    p, found = _sites(expr)
    dens = _arrays(found)
    for ta, tb, want in ((0.5, 0.625, [1, 0, 1, 0]),
                         # A pair barely wider than a width: nothing to split, but untested (2),
                         # decided by the halving test – no longer trusted (0).
                         (0.5, 0.5 + 1.2e-9, [2])):
        scratch = _scratch(p, dens[1].shape[0])
        t, _ev, poles, splits = segment_root(p.codes, p.args, dens, scratch, *o, *d, ta, tb, 0.0, 1, STEPS, 1e-9)
        _pts, _vals, marks = R_split(p, [p.slice(a, b) for a, b in found[1]], o, d, ta, tb, 1e-9)
        ppole = scratch[-1][3]
        assert marks == want and list(ppole[:len(want)]) == want, (ta, tb, marks, ppole[:len(want)])
        t_ref, _e, poles_ref, splits_ref = segment_root_reference(p, o, d, ta, tb, 0.0, 1, STEPS, 1e-9, found)
        assert (t == t_ref or abs(t - t_ref) < 1e-8) and poles == poles_ref and splits == splits_ref, (t, t_ref)


def test_a_root_on_a_sample_at_a_nested_denominators_zero_behind_a_hidden_pole_is_found():
    # Stress tree 5380, a1 (y + y) + K/((a6 + y) − a7/y) = y (2 a1 + K/((y + 0.05)(y − 3))) here (y
    # = x − 0.5, a6 = −2.95, a7 = 0.15): a root at y = 0 (the inner denominator's zero, removable
    # for the outer) and a pole at y = −0.05 (the outer's zero).  The sample 0.5 lands on y = 0
    # (g = K/(−a7/eps) ~ −6e-12) and g < 0 at the samples either side: the pole and the root
    # both lie between 0.375 and 0.5, the outer denominator's class is the same at both (it
    # changes sign twice: at its zero and through ∞ at y = 0), and y's zero is at the sample, so
    # nothing was split and the root lost (5 of the tree's 76 root pixels).  The sample now ends
    # y's pole bracket: its other end shows the outer denominator's class change (split: the
    # pole), and the bracket's sign change is the root (pole_at: |g| shrinks at it).
    a1, K, a6, a7 = 0.0575, 0.856, -2.95, 0.15
    y = X - c(0.5, "b")
    expr = c(a1) * (y + y) + c(K, "a2") / ((c(a6, "a6") + y) - c(a7, "a7") / y)
    (t, _ev, poles, splits), (t_ref, _e, poles_ref, splits_ref) = _along_x(expr)
    assert abs(t - 0.5) < 1e-8 and abs(t - t_ref) < 1e-8, (t, t_ref)
    assert splits == splits_ref == 2 and poles == poles_ref >= 1, (splits, splits_ref, poles, poles_ref)


def R_split(p, dens, o, d, t0, t1, width):
    """The twin's split of the pair (t0, t1): points, g, pair marks."""
    from dsr._verify_reference import _g, _split

    g0, g1 = (float(v) for v in _g(p, o, d, [t0, t1], 0.0))
    return _split(p, dens, o, d, t0, t1, g0, g1, 0.0, width, 18)
