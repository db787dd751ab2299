"""dsr.pole_cells: the compiled pole-cell test, held cell for cell to its NumPy twin ga.poles.pole_mask.

Small grids on purpose: the file also runs with NUMBA_DISABLE_JIT=1 (tests/dsr/test_dsr_package.py).
"""

import numpy as np
import pytest

import dsr
from ga import X, Y, Z, const, parse_postfix
from ga.breed import library_population, random_population
from ga.evaluate import compile_expr
from ga.poles import pole_mask, pole_programs, pole_sites

DOM = ((-10.0, 10.0),) * 3
#: Counters both implementations keep with the same meaning (the compiled one evaluates fewer
#: points: interval bounds spare it the denominators far from their zeros).
SHARED = ("crossing_edges", "tested_edges", "pole_edges", "pole_cells")


def c(v, name="a1"):
    return const(name, v)


def compiled(expr, values, domain, iso=0.0, counters=None):
    field, dens = pole_programs(expr)
    return dsr.pole_cells(values, domain, dsr.Tape(field), [dsr.Tape(d) for d in dens], iso, counters=counters)


def assert_twins(expr, n, domain=DOM, iso=0.0, dtype=np.float32, values=None):
    if values is None:
        values = dsr.voxelise(compile_expr(expr), n, domain, dtype).values
    ref_counts, counts = {}, {}
    ref = pole_mask(expr, domain, values.shape, values=values, iso=iso, counters=ref_counts)
    got = compiled(expr, values, domain, iso, counts)
    np.testing.assert_array_equal(got, ref, err_msg=str(expr))
    assert {k: counts[k] for k in SHARED} == {k: ref_counts[k] for k in SHARED}, str(expr)
    assert counts["pole_cells"] == int(got.sum())
    # The cell kinds agree too, and are the mask's refinement: POLE exactly where the mask is True.
    field, dens = pole_programs(expr)
    kinds = dsr.pole_cells(values, domain, dsr.Tape(field), [dsr.Tape(d) for d in dens], iso, kinds=True)
    ref_kinds = pole_mask(expr, domain, values.shape, values=values, iso=iso, kinds=True)
    assert kinds.dtype == np.uint8 and ref_kinds.dtype == np.uint8 and kinds.shape == got.shape
    np.testing.assert_array_equal(kinds, ref_kinds, err_msg=str(expr))
    np.testing.assert_array_equal(kinds == dsr.poles.POLE, got)
    assert set(np.unique(kinds)) <= {dsr.poles.NO_POLE, dsr.poles.POLE, dsr.poles.MIXED}
    # The voxeliser's path: the denominators as spans of f's program, their classes recorded
    # while voxelising (the values' own grid), no denominator evaluated for the class test.
    fast_counts = {}
    fast = with_classes(expr, values, domain, iso, fast_counts, kinds=True)
    np.testing.assert_array_equal(fast, ref_kinds, err_msg=str(expr))
    assert {k: fast_counts[k] for k in SHARED} == {k: ref_counts[k] for k in SHARED}, str(expr)
    assert fast_counts["boxes_bounded"] == 0
    # only the tested edges are evaluated: D at both ends, <= steps Illinois steps, f at the
    # bracket (and 2 steps bisections of f where D vanishes along a grid line)
    assert fast_counts["points_evaluated"] <= 16 * fast_counts["tested_edges"]
    return got, counts


def with_classes(expr, values, domain, iso=0.0, counters=None, kinds=False):
    """dsr.pole_cells as workbench.render.volume_pole_mask calls it for a volume it voxelised."""
    field = compile_expr(expr).instructions
    sites, spans = pole_sites(field)
    tape = dsr.Tape(field)
    _, classes = dsr.voxelise(tape, values.shape, domain, values.dtype, sites=sites)
    return dsr.pole_cells(values, domain, tape, spans, iso, counters=counters, kinds=kinds, classes=classes)


HARD = {
    "pole plane": c(1.0) / (X - c(3.0, "a2")),
    "two crossing pole planes": c(1.0) / ((X - c(3.0, "a2")) * (Y + Z)),
    "pole on a sphere": c(1.0) / (X * X + Y * Y + Z * Z - c(25.0, "a2")),
    "1/x - y": c(1.0) / X - Y,
    "root through a pole line": Z / (X * Y),
    "negative powers": (X - c(2.0)) ** c(-1.0, "a2") + (Y + c(1.0, "a3")) ** c(-3.0, "a4"),
    "fractional negative power": (X - c(1.0)) ** c(-1.0 / 3.0, "a2") + Z * c(1e-9, "a3"),
    "removable": (X - c(1.0)) / (X - c(1.0)) - c(0.5, "a2"),
    "true root through 0/0": (X - c(1.0)) * (X - c(1.0)) / (X - c(1.0)),
    "variable exponent": X ** Y - c(0.5),
    "overflow next to a root": c(1e300) / (X * Y * Z) + c(1e300) * (X - c(2.0, "a2")),
    "nested denominators": c(1.0) / (c(1.0) / X - Y) - Z,
}


@pytest.mark.parametrize("n", [16, 21])
@pytest.mark.parametrize("name", sorted(HARD))
def test_equals_the_numpy_twin_on_the_hard_cases(name, n):
    got, counts = assert_twins(HARD[name], n)
    if name in ("pole plane", "two crossing pole planes", "pole on a sphere", "1/x - y"):
        assert got.any() and counts["tested_edges"] > 0


def test_equals_the_twin_with_zeros_on_grid_planes_float64_and_another_iso():
    # x = 1 and y = 0 on the grid: denominators exactly 0 (guard band) at whole planes of samples.
    dom = ((-9.0, 11.0), (-10.0, 10.0), (-10.0, 10.0))
    for expr in (HARD["removable"], HARD["true root through 0/0"], c(1.0) / (Y * (X - c(1.0, "a2")))):
        got, counts = assert_twins(expr, 21, dom)
        assert counts["crossing_edges"] > 0
    for dtype in (np.float32, np.float64):
        for iso in (0.0, 2.0, -0.75):
            assert_twins(HARD["1/x - y"], 17, iso=iso, dtype=dtype)


def test_equals_the_twin_with_nan_samples():
    values = np.array(dsr.voxelise(compile_expr(HARD["1/x - y"]), 14, DOM).values)
    values[:, :, :6] = np.nan
    values[3, 4, 9] = np.nan
    got, _ = assert_twins(HARD["1/x - y"], 14, values=values)
    assert not got[:, :, :5].any()


def test_equals_the_twin_on_the_library_and_random_populations():
    rng = np.random.default_rng(3)
    trees = list(library_population(12, rng)) + list(random_population(60, np.random.default_rng(5)))
    tested = 0
    for expr in trees:
        if pole_programs(expr) is None:
            continue
        _, counts = assert_twins(expr, 15, dsr.DEFAULT_DOMAIN)
        tested += counts["tested_edges"] > 0
    assert tested > 10


def test_denominators_far_from_the_surface_are_bounded_not_evaluated():
    # A denominator that vanishes outside the box (x = 25): bounded once per block of cells the
    # surface crosses, never evaluated at a point.
    counts = {}
    got, counts = assert_twins((X * X + Y * Y + Z * Z - c(25.0)) / (X - c(25.0, "a2")), 21)
    assert counts["crossing_edges"] > 300 and counts["boxes_bounded"] > 0
    assert counts["points_evaluated"] == 0 and not got.any()
    # Vanishing at x = 9, away from the sphere r = 5: evaluated only in the blocks of the pole
    # plane, which is found and dropped; the sphere is kept.
    ref = {}
    expr = (X * X + Y * Y + Z * Z - c(25.0)) / (X - c(9.0, "a2"))
    pole_mask(expr, DOM, 21, counters=ref)
    got, counts = assert_twins(expr, 21)
    assert 0 < counts["points_evaluated"] < ref["points_evaluated"]
    assert got[-2:].any() and not got[:16].any()


def test_no_denominators_no_cells():
    values = dsr.voxelise(lambda x, y, z: x * x + y * y - 9.0, 12, DOM).values
    counts = {}
    mask = dsr.pole_cells(values, DOM, dsr.Tape(compile_expr(X * X + Y * Y - c(9.0)).instructions), [],
                          counters=counts)
    assert mask.shape == (11, 11, 11) and mask.dtype == bool and not mask.any()
    assert counts["points_evaluated"] == 0 and counts["crossing_edges"] == 0


def test_bad_arguments():
    expr = parse_postfix("a1x/y-", {"a1": 1.0})
    field, dens = pole_programs(expr)
    f, d = dsr.Tape(field), [dsr.Tape(p) for p in dens]
    values = dsr.voxelise(compile_expr(expr), 8, DOM).values
    with pytest.raises(TypeError, match="field"):
        dsr.pole_cells(values, DOM, field, d)
    with pytest.raises(TypeError, match="denominator 0"):
        dsr.pole_cells(values, DOM, f, dens)
    with pytest.raises(TypeError, match="float32 or float64"):
        dsr.pole_cells(values.astype(np.int32), DOM, f, d)
    with pytest.raises(ValueError, match="3-D"):
        dsr.pole_cells(values[0], DOM, f, d)
    with pytest.raises(ValueError, match="3-D"):
        dsr.pole_cells(values[:1], DOM, f, d)
    with pytest.raises(ValueError, match="min < max"):
        dsr.pole_cells(values, ((1, 0), (0, 1), (0, 1)), f, d)
    with pytest.raises(ValueError, match="iso"):
        dsr.pole_cells(values, DOM, f, d, np.inf)
    with pytest.raises(ValueError, match="steps"):
        dsr.pole_cells(values, DOM, f, d, steps=0)


def test_equals_the_twin_with_more_than_four_denominators():
    # Six denominators: their classes take two bytes per sample, and the class test reads the
    # second byte (whose fields 2 and 3 are unused) – the first denominator that changes class wins.
    dens = [X - c(1.0, "b1"), Y - c(2.0, "b2"), Z + c(3.0, "b3"), X + Y, Y - Z, X - Z - c(1.5, "b4")]
    expr = c(1.0) / dens[0]
    for d in dens[1:]:
        expr = expr + c(1.0) / d
    expr = expr - c(0.25, "a2")
    field = compile_expr(expr).instructions
    assert len(pole_sites(field)[1]) == 6
    for n in (15, 16):
        _, counts = assert_twins(expr, n)
        assert counts["tested_edges"] > 0 and counts["pole_edges"] > 0


def test_a_grid_too_long_for_the_packed_edges_is_refused_from_its_shape():
    expr = parse_postfix("a1x/y-", {"a1": 1.0})
    field, dens = pole_programs(expr)
    huge = np.broadcast_to(np.float32(1.0), (2**20, 2, 2))  # no memory behind it: refused before any copy
    with pytest.raises(ValueError, match="fewer than"):
        dsr.pole_cells(huge, DOM, dsr.Tape(field), [dsr.Tape(d) for d in dens])


def test_kinds_tell_pole_cells_from_mixed_cells():
    # z / (x y): the root plane z = 0 passes through the pole lines; the cells where it meets
    # the pole planes x = 0, y = 0 hold a root edge and a pole edge – mixed, not pole cells.
    expr = HARD["root through a pole line"]
    values = dsr.voxelise(compile_expr(expr), 16, DOM).values
    field, dens = pole_programs(expr)
    kinds = dsr.pole_cells(values, DOM, dsr.Tape(field), [dsr.Tape(d) for d in dens], kinds=True)
    assert (kinds == dsr.poles.POLE).sum() > 50 and (kinds == dsr.poles.MIXED).sum() > 10
    mixed = np.argwhere(kinds == dsr.poles.MIXED)
    # every mixed cell straddles z = 0 (the root plane; 16 samples: the plane lies between k = 7 and 8)
    assert set(mixed[:, 2]) == {7}
    # A pole without a root nearby has no mixed cell; a tree's kinds are None-free arrays.
    kinds = dsr.pole_cells(dsr.voxelise(compile_expr(HARD["pole plane"]), 16, DOM).values, DOM,
                           *(lambda f, d: (dsr.Tape(f), [dsr.Tape(p) for p in d]))(*pole_programs(HARD["pole plane"])),
                           kinds=True)
    assert (kinds == dsr.poles.POLE).any() and not (kinds == dsr.poles.MIXED).any()


def test_spans_and_classes_are_checked():
    expr = parse_postfix("a1x/y-", {"a1": 1.0})
    field = compile_expr(expr).instructions
    sites, spans = pole_sites(field)
    assert spans == ((1, 2),)
    tape = dsr.Tape(field)
    values, classes = dsr.voxelise(tape, 8, DOM, sites=sites)
    want = pole_mask(expr, DOM, 8, values=values.values)
    np.testing.assert_array_equal(dsr.pole_cells(values.values, DOM, tape, spans, classes=classes), want)
    np.testing.assert_array_equal(dsr.pole_cells(values.values, DOM, tape, spans), want)  # no classes: evaluated
    with pytest.raises(ValueError, match="whole program"):
        dsr.pole_cells(values.values, DOM, tape, [(1, 3)])
    with pytest.raises(ValueError, match="inside"):
        dsr.pole_cells(values.values, DOM, tape, [(2, 9)])
    with pytest.raises(TypeError, match="span"):
        dsr.pole_cells(values.values, DOM, tape, ["ab"])
    with pytest.raises(ValueError, match="classes"):
        dsr.pole_cells(values.values, DOM, tape, spans, classes=classes[:, :, :4])
    with pytest.raises(ValueError, match="classes"):
        dsr.pole_cells(values.values, DOM, tape, spans, classes=classes.astype(np.int16))
    with pytest.raises(ValueError, match="sites"):
        dsr.voxelise(lambda x, y, z: x, 8, DOM, sites=sites)


def test_spans_and_domains_in_any_accepted_form_give_the_same_kinds():
    # The wrapper's fast paths (a volume's bounds as plain floats, spans as tuples of ints) and
    # its general ones (a Domain, arrays, NumPy integers, lists) hand the kernel the same numbers.
    expr = parse_postfix("a1x/y-a2z/+", {"a1": 1.0, "a2": 2.0})
    field = compile_expr(expr).instructions
    sites, spans = pole_sites(field)
    tape = dsr.Tape(field)
    volume, classes = dsr.voxelise(tape, 9, DOM, sites=sites)
    want = pole_mask(expr, volume.bounds, 9, values=volume.values, kinds=True)
    assert (want == dsr.poles.POLE).any()
    forms = [(volume.bounds, spans), (dsr.Domain(DOM), [list(s) for s in spans]),
             (np.array(volume.bounds), [tuple(np.int64(v) for v in s) for s in spans]),
             ([[-10, 10]] * 3, np.array(spans))]
    for domain, span_form in forms:
        got = dsr.pole_cells(volume.values, domain, tape, span_form, classes=classes, kinds=True)
        np.testing.assert_array_equal(got, want)
    with pytest.raises(ValueError, match="min < max"):
        dsr.pole_cells(volume.values, ((1.0, 1.0), (0.0, 1.0), (0.0, 1.0)), tape, spans)
    with pytest.raises(ValueError, match="whole program"):
        dsr.pole_cells(volume.values, DOM, tape, [spans[0], (0, 2)])


def test_sites_are_checked_before_voxelising():
    # 1/x - y: instructions const, x, /, y, -; a site may only sit at the '/' (or a '^').
    field = compile_expr(parse_postfix("a1x/y-", {"a1": 1.0})).instructions
    tape = dsr.Tape(field)
    sites, _ = pole_sites(field)
    assert list(sites) == [-1, -1, 0, -1, -1]
    _, classes = dsr.voxelise(tape, 6, DOM, sites=np.array(sites))
    assert classes.shape == (6, 6, 6, 1)
    for bad in ([-1, -1, 0, -1], [-1, 0, -1, -1, -1], [-1, -1, -2, -1, -1], [-1, -1, 0, -1, 1]):
        with pytest.raises(ValueError, match="sites"):
            dsr.voxelise(tape, 6, DOM, sites=bad)


def test_edges_that_agree_where_the_denominator_looks_share_its_bracket():
    # D = x − 3 reads x alone: every tested edge (all along x, across the plane) gets the same
    # D values along it, so D is evaluated on one of them – its two ends and <= 4 Illinois steps
    # – and f at the two ends of each edge's bracket.
    expr = c(1.0) / (X - c(3.0, "a2")) - c(0.25, "a3") * Y
    assert_twins(expr, 21)
    values = dsr.voxelise(compile_expr(expr), 21, DOM).values
    counts = {}
    with_classes(expr, values, DOM, counters=counts)
    assert counts["tested_edges"] > 100
    assert counts["points_evaluated"] <= 2 * counts["tested_edges"] + 2 + dsr.poles.DEFAULT_STEPS
    # A cylinder of poles along y (D reads x and z): the edges along x and z of one (i, k) share
    # (each edge its own bracket: >= 5 points an edge, D at both ends, a step, f at both ends).
    expr = c(1.0) / (X * X + Z * Z - c(30.0, "a2")) - c(0.1, "a3") * Y
    _, twin_counts = assert_twins(expr, 21)
    counts = {}
    with_classes(expr, dsr.voxelise(compile_expr(expr), 21, DOM).values, DOM, counters=counts)
    assert counts["tested_edges"] == twin_counts["tested_edges"] > 100
    assert counts["points_evaluated"] < 3 * counts["tested_edges"]
