"""workbench.render.volume_pole_mask: the mask handed over by the voxeliser (classes recorded while
voxelising, programs compiled once) is the rule's mask, and a tree without denominators costs nothing."""

import numpy as np

import dsr
from dsr import _tape_kernels
from ga import X, Y, Z, const
from ga.breed import random_population
from ga.poles import pole_mask
from workbench.render import EquationTask, RenderSettings, volume_pole_mask, voxelise_expr, voxelise_task
from workbench.render import tasks


def test_the_voxelisers_mask_is_the_rules_mask_on_a_random_population():
    trees = random_population(60, np.random.default_rng(5))
    handed = 0
    for expr in trees:
        for dtype in (np.float32, np.float64):
            volume = voxelise_expr(expr, 13, dsr.DEFAULT_DOMAIN, dtype)
            counts = {}
            mask = volume_pole_mask(expr, volume, 0.0, counts)
            want = pole_mask(expr, dsr.DEFAULT_DOMAIN, 13, values=volume.values)
            if want is None:
                assert mask is None and counts["skipped"] == 1 and counts["points_evaluated"] == 0
                continue
            handed += tasks._POLE_INPUTS[volume][1] is not None
            np.testing.assert_array_equal(mask, want, err_msg=str(expr))
            # The same tree parsed again (a task's) is recognised; another tree is not.
            again = volume_pole_mask(EquationTask.from_expr(expr).expr(), volume, 0.0)
            np.testing.assert_array_equal(again, want)
    assert handed > 30


def test_a_volume_from_elsewhere_gets_the_same_mask():
    expr = const("a1", 1.0) / X - Y
    volume = dsr.voxelise(lambda x, y, z: 1.0 / x - y + 0.0 * z, 17, dsr.DEFAULT_DOMAIN)  # no program
    other = volume_pole_mask(expr, volume, 0.0)
    mine = volume_pole_mask(expr, voxelise_expr(expr, 17), 0.0)
    np.testing.assert_array_equal(other, pole_mask(expr, dsr.DEFAULT_DOMAIN, 17, values=volume.values))
    assert mine.any() and mine.shape == other.shape
    # A volume voxelised from one tree and asked about another takes the tree's own programs.
    sphere = X * X + Y * Y + Z * Z - const("a1", 100.0)
    assert volume_pole_mask(sphere, voxelise_expr(expr, 17), 0.0) is None


def test_a_tree_without_denominators_evaluates_nothing_and_records_no_class(monkeypatch):
    # The counter proof: no point evaluated, no pole kernel called, and the voxeliser ran with
    # no sites (the one compiled variant, no class recorded).
    calls = []
    real = _tape_kernels.tape_grid

    def spy(codes, args, sites, *rest):
        calls.append((sites.shape[0], rest[-1].shape[3]))
        return real(codes, args, sites, *rest)

    monkeypatch.setattr(_tape_kernels, "tape_grid", spy)
    monkeypatch.setattr(dsr.poles, "_kernels", lambda: (_ for _ in ()).throw(AssertionError("pole kernel called")))
    settings = RenderSettings(size=(16, 16), grid=(12,) * 3)
    for expr in (X * X + Y * Y + Z * Z - const("a1", 100.0), X ** const("a1", 2.0) - Y, X * Y - Z):
        volume = voxelise_task(EquationTask.from_expr(expr), settings)
        counts = {}
        assert volume_pole_mask(expr, volume, 0.0, counts) is None
        assert counts["skipped"] == 1 and counts["points_evaluated"] == 0 and counts["denominators"] == 0
    assert calls == [(0, 0)] * 3


def test_the_suspect_threshold_median_is_numpys_bit_for_bit():
    # pole_render_keywords' threshold: one partition instead of np.median's two ranks – the same
    # value for odd and even lengths, both dtypes, infinities; NaN anywhere gives NaN (no cell
    # suspect), as np.median.
    import warnings

    rng = np.random.default_rng(1)
    for n in (1, 2, 3, 10, 9142, 9143):
        for dtype in (np.float32, np.float64):
            values = np.abs(rng.standard_cauchy(n)).astype(dtype)
            assert tasks._median(values) == float(np.median(values)), (n, dtype)
            assert tasks._median(values[::7]) == float(np.median(values[::7])), (n, dtype)
    assert tasks._median(np.array([np.inf, 1.0, 2.0, np.inf], np.float32)) == np.inf
    with_nan = np.ones(10, np.float32)
    with_nan[3] = np.nan
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        assert np.isnan(tasks._median(with_nan)) and np.isnan(np.median(with_nan))


def test_a_field_clamped_at_the_float32_limit_warns_nothing():
    # Tree 1623 of `workbench stress` (seed 0): most of its 16³ samples are clamped at ±3.4e38,
    # and the median of the suspect-cell rule added two of them in float32 – "overflow
    # encountered in reduce" on the user's terminal.  The scale is what np.median gives (inf),
    # silently.
    import warnings

    import numpy as np

    import dsr
    from ga.postfix import parse_postfix
    from workbench.render import pole_render_keywords, volume_pole_kinds, voxelise_expr

    tree = parse_postfix("zz*xx-/a1^a2x+a3^xa4^~-*za5+ya6**a7-za8/a9y/+xz*z/*-+",
                         {"a1": 3.0, "a2": 13.2, "a3": 2.0, "a4": 0.5, "a5": 6.11, "a6": 0.657, "a7": 7.23,
                          "a8": 25.3, "a9": -5.45})
    volume = voxelise_expr(tree, 16, dsr.DEFAULT_DOMAIN)
    assert np.count_nonzero(np.abs(volume.values) >= np.finfo(np.float32).max) > volume.values.size // 2
    kinds, program = volume_pole_kinds(tree, volume, 0.0, {})
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        keywords = pole_render_keywords(kinds, program, "linear", volume)
    assert keywords  # the tree has denominators: the render is verified
