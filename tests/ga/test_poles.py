"""ga.poles: the rule that tells a pole or jump of f from a crossing, on both sides.

Truth comes from the functions themselves, not from the code's output: where the pole and the
root sets of each test function lie is known in closed form.
"""

import numpy as np
import pytest

from ga import X, Y, Z, Expr, Node, const, parse_postfix
from ga.evaluate import compile_expr
from ga.poles import COUNTER_KEYS, denominators, has_denominators, pole_mask

DOM = ((-10.0, 10.0),) * 3


def c(v, name="a1"):
    return const(name, v)


def grid_values(expr, n, domain=DOM):
    axes = [np.linspace(lo, hi, n) for lo, hi in domain]
    v = compile_expr(expr)(axes[0][:, None, None], axes[1][None, :, None], axes[2][None, None, :])
    return np.broadcast_to(v, (n, n, n)), axes


def transverse(values, iso=0.0):
    a = values > iso
    n = tuple(s - 1 for s in a.shape)
    count = np.zeros(n, int)
    for di in (0, 1):
        for dj in (0, 1):
            for dk in (0, 1):
                count += a[di : di + n[0], dj : dj + n[1], dk : dk + n[2]]
    return (count > 0) & (count < 8)


def cell_ranges(axes, axis):
    """(lo, hi) world coordinates of the cells along ``axis``, broadcastable to the cell grid."""
    ax = axes[axis]
    shape = [1, 1, 1]
    shape[axis] = -1
    return ax[:-1].reshape(shape), ax[1:].reshape(shape)


# -- denominators ------------------------------------------------------------------------------
def test_denominators_of_division_and_negative_powers():
    assert denominators(X * X + Y - c(3.0)) == ()
    assert denominators(X / c(2.0)) == ()  # a constant denominator never changes sign
    assert denominators(c(1.0) / X - Y) == (X,)
    assert denominators(X / (Y + Z) + Z / (Y + Z)) == (Y + Z,)  # once
    assert denominators((X - c(1.0)) ** c(-1.0, "a2")) == (X - c(1.0),)
    assert denominators((X - c(1.0)) ** c(2.0, "a2")) == ()
    assert denominators((X - c(1.0)) ** (c(1.0, "a2") - c(3.0, "a3"))) == (X - c(1.0),)  # folded: -2
    assert denominators(X ** Y) == (X,)  # a variable exponent may be negative
    assert not has_denominators(X * Y) and has_denominators(X / Y)


def test_denominators_of_a_100000_node_chain_without_recursion():
    nodes = list((c(1.0) / X).nodes)
    for i in range(50_000):
        nodes += [Node("var", "y"), Node("+" if i % 2 else "-")]
    big = Expr(nodes)
    assert big.size > 100_000
    assert denominators(big) == (X,)


# -- nothing to do: nothing paid -----------------------------------------------------------------
def test_a_tree_without_denominators_pays_nothing():
    counters = {}
    assert pole_mask(X * X + Y * Y + Z * Z - c(25.0), DOM, 40, counters=counters) is None
    assert counters["calls"] == 1 and counters["skipped"] == 1
    assert counters["points_evaluated"] == 0 and counters["crossing_edges"] == 0
    assert set(counters) == set(COUNTER_KEYS)
    # ... even for a grid too large to allocate: it returns before looking at the grid.
    assert pole_mask(X + Y, DOM, 100_000) is None


# -- no pole kept ----------------------------------------------------------------------------
@pytest.mark.parametrize("n", [40, 41])
@pytest.mark.parametrize("name,expr", [
    ("two crossing pole planes", c(1.0) / ((X - c(3.0, "a2")) * (Y + Z))),
    ("a pole on a sphere", c(1.0) / (X * X + Y * Y + Z * Z - c(25.0, "a2"))),
    ("a pole plane of a negative power", (X - c(1.0)) ** c(-1.0, "a2")),
    ("a pole plane of a fractional negative power", (X - c(1.0)) ** c(-1.0 / 3.0, "a2") + Z * c(1e-9, "a3")),
])
def test_without_a_zero_set_every_transverse_cell_is_a_pole_cell(name, expr, n):
    values, _ = grid_values(expr, n)
    mask = pole_mask(expr, DOM, n)
    trans = transverse(values)
    assert trans.sum() > 100
    np.testing.assert_array_equal(mask, trans)


@pytest.mark.parametrize("n", [40, 41])
def test_one_over_x_minus_y_keeps_both_branches_and_drops_the_pole_plane(n):
    expr = c(1.0) / X - Y
    values, axes = grid_values(expr, n)
    mask = pole_mask(expr, DOM, n)
    xlo, xhi = cell_ranges(axes, 0)
    ylo, yhi = cell_ranges(axes, 1)
    straddles_pole = (xlo <= 0) & (xhi >= 0) & np.ones(mask.shape, bool)
    # Every pole cell straddles x = 0 ...
    assert mask.any() and not (mask & ~straddles_pole).any()
    # ... and no cell the hyperbola xy = 1 passes through is one: a cell off x = 0 holds the
    # branch when x*y - 1 changes sign over its corners.
    off = ~straddles_pole & transverse(values)
    assert off.sum() > 200  # both branches are there to keep
    assert not (mask & off).any()
    # The plane x = 0 is dropped where nothing else is: a cell across it holds a branch only
    # where y reaches 1/xhi (x > 0 part) or -1/|xlo| (x < 0 part).
    with np.errstate(divide="ignore"):
        reach_pos = np.where(xhi > 0, 1.0 / xhi, np.inf)
        reach_neg = np.where(xlo < 0, 1.0 / np.abs(xlo), np.inf)
    lonely = straddles_pole & transverse(values) & (yhi < 0.9 * reach_pos) & (ylo > -0.9 * reach_neg)
    assert lonely.sum() > 300
    assert mask[lonely].all()


def test_removable_singularity_on_a_grid_plane_is_dropped_and_the_true_root_kept():
    n = 41  # x = 1 is... not on this grid; shift the domain so that it is
    dom = ((-9.0, 11.0), (-10.0, 10.0), (-10.0, 10.0))  # x = -9 + 0.5 i: x = 1 at i = 20
    removable = (X - c(1.0)) / (X - c(1.0))  # 1, but 0 (0/0 protected) on the plane x = 1
    values, axes = grid_values(removable, n, dom)
    assert (values == 0).any()
    mask = pole_mask(removable, dom, n)
    trans = transverse(values)
    assert trans.sum() > 1000  # both layers of cells next to the plane look transverse
    np.testing.assert_array_equal(mask, trans)
    # (x − 1)²/(x − 1) is x − 1 with a true root at x = 1: nothing is dropped.
    root = (X - c(1.0)) * (X - c(1.0)) / (X - c(1.0))
    values, _ = grid_values(root, n, dom)
    assert transverse(values).sum() > 1000
    assert not pole_mask(root, dom, n).any()


def test_removable_singularity_off_the_grid_draws_nothing_either():
    f = (X - c(1.0)) / (X - c(1.0)) - c(0.5, "a2")
    values, _ = grid_values(f, 40)
    assert not transverse(values).any()  # the voxels never see the 0/0 point
    assert not pole_mask(f, DOM, 40).any()


# -- no true root lost -------------------------------------------------------------------------
@pytest.mark.parametrize("n", [40, 41])
@pytest.mark.parametrize("name,expr,root_axis", [
    ("a root plane through a pole plane", Y / X, 1),
    ("a root plane through a pole line", Z / (X * Y), 2),
])
def test_a_root_through_a_pole_is_kept(name, expr, root_axis, n):
    values, axes = grid_values(expr, n)
    mask = pole_mask(expr, DOM, n)
    lo, hi = cell_ranges(axes, root_axis)
    on_root = (lo <= 0) & (hi >= 0) & transverse(values)
    assert on_root.sum() > 1000
    assert not (mask & on_root).any()
    assert mask.sum() > 1000  # and the pole sheets away from the root are dropped


def test_smooth_surfaces_with_divisions_lose_nothing():
    # Denominators that never vanish in the box, or vanish away from f's zero set.
    for expr in (
        (X * X + Y * Y + Z * Z - c(25.0)) / (X * X + c(1.0, "a2")),
        (X * X + Y * Y + Z * Z - c(25.0)) / (Z - c(8.0, "a2")) ** c(2.0, "a3"),
        X / (Y * Y + c(1.0, "a2")) + Z,
    ):
        values, _ = grid_values(expr, 40)
        assert transverse(values).sum() > 500
        mask = pole_mask(expr, DOM, 40)
        assert mask is not None and not mask.any(), str(expr)


def test_float32_samples_give_the_same_mask():
    expr = c(1.0) / X - Y
    values, _ = grid_values(expr, 40)
    np.testing.assert_array_equal(pole_mask(expr, DOM, 40, values=values.astype(np.float32)),
                                  pole_mask(expr, DOM, 40))


def test_iso_shifts_the_test():
    # f = 1/x has no zero set at τ = 0, but at τ = 2 the level set x = 1/2 is real.
    expr = c(1.0) / X
    for iso in (0.0, 2.0):
        values, axes = grid_values(expr, 40)
        mask = pole_mask(expr, DOM, 40, iso=iso)
        xlo, xhi = cell_ranges(axes, 0)
        straddles = ((xlo <= 0) & (xhi >= 0)) & np.ones(mask.shape, bool)
        trans = transverse(values, iso)
        np.testing.assert_array_equal(mask, trans & straddles)
        if iso:
            assert (trans & ~straddles).sum() > 1000  # the plane x = 1/2 stays


def test_nan_and_bad_arguments():
    expr = c(1.0) / X - Y
    values, _ = grid_values(expr, 12)
    poisoned = np.array(values)
    poisoned[:, :, :6] = np.nan
    mask = pole_mask(expr, DOM, 12, values=poisoned)
    assert mask.shape == (11, 11, 11) and not mask[:, :, :5].any()
    with pytest.raises(ValueError, match="shape"):
        pole_mask(expr, DOM, 13, values=values)
    with pytest.raises(ValueError, match="iso"):
        pole_mask(expr, DOM, 12, iso=np.nan)
    with pytest.raises(ValueError, match="domain"):
        pole_mask(expr, ((1, 0), (0, 1), (0, 1)), 12)
    with pytest.raises(TypeError):
        pole_mask("1/x", DOM, 12)


def test_parsed_postfix_tree():
    expr = parse_postfix("a1x/y-", {"a1": 1.0})
    assert pole_mask(expr, DOM, 20).any()


def test_pole_sites_find_the_denominators_on_the_program():
    # The program-side statement of "denominator" (what the voxeliser records) is the tree-side
    # one (denominators), on the library, a random population and hand-made edge cases.
    from ga.breed import library_population, random_population
    from ga.poles import pole_programs, pole_sites

    trees = list(library_population(12, np.random.default_rng(3))) + list(random_population(150, np.random.default_rng(5)))
    trees += [X ** c(-2.0) + Y, X ** (c(1.0) - c(3.0, "a2")), X ** (c(3.0) - c(1.0, "a2")), Y ** X, c(2.0) ** X,
              c(1.0) / (X + (c(1.0, "a2") + c(2.0, "a3"))) + c(1.0) / (X + c(3.0, "a4")),  # equal once folded
              c(1.0) / X + Y / X, c(1.0) / c(2.0, "a2") + X, (c(1.0) / X) / (c(1.0) / X)]
    with_dens = 0
    for expr in trees:
        field = compile_expr(expr).instructions
        found = pole_sites(field)
        want = []
        for d in denominators(expr):
            program = compile_expr(d).instructions
            if program not in want:
                want.append(program)
        if found is None:
            assert want == [] and pole_programs(expr) is None, str(expr)
            continue
        with_dens += 1
        sites, spans = found
        assert [field[a:b] for a, b in spans] == want, str(expr)
        assert pole_programs(expr) == (field, tuple(want))
        assert sorted(q for q in sites if q >= 0) == list(range(len(spans)))
        for p, q in enumerate(sites):
            if q >= 0:
                assert field[p][0] in ("/", "^")
                a, b = spans[q]
                assert b == p if field[p][0] == "/" else b < p
    assert with_dens > 60


def test_pole_sites_of_nested_denominators_take_linear_time():
    # 20,000 nested divisions: telling the denominators apart must not compare their programs.
    import time

    from ga.poles import pole_sites

    # 1 / (1 / (... 1 / (x + 0.5) ...) + 0.5) in postfix: a1 … a1 x (a2 + /) … (a2 + /)
    nodes = [Node("const", "a1", 1.0)] * 20_000 + list(X.nodes) + [Node("const", "a2", 0.5), Node("+"), Node("/")] * 20_000
    field = compile_expr(Expr(nodes)).instructions
    t0 = time.process_time()
    sites, spans = pole_sites(field)
    assert len(spans) == 20_000 and time.process_time() - t0 < 5.0


def test_the_field_scale_is_f_in_float64_not_the_clamped_samples():
    # f = 1e60·x: a float32 grid clamps nearly every sample at ±3.4e38, so the median of the
    # stored samples is 3.4e38 and every true root of a steeper f read as "on a pole".
    from ga.poles import field_scale, pole_points

    axis = np.linspace(-2.0, 2.0, 9)
    expr = const("a1", 1e60) * X
    truth = float(np.median(np.abs(1e60 * np.meshgrid(axis, axis, axis, indexing="ij")[0])))
    assert field_scale(expr, axis, axis, axis) == pytest.approx(truth, rel=1e-12)
    assert truth > 1e59 > float(np.finfo(np.float32).max)
    # With it, a point beside the root x = 0 is not on a pole; one on the scale's own magnitude
    # times 1000 is.
    near, far = np.array([[1e-6, 0.0, 0.0]]), np.array([[1e4, 0.0, 0.0]])
    scale = field_scale(expr, axis, axis, axis)
    assert not pole_points(expr, near, scale)[0] and pole_points(expr, far, scale)[0]
    # f ≡ 0: the neutral scale 1.
    assert field_scale(const("a1", 0.0) * X, axis, axis, axis) == 1.0


# --- The measure (issue 13's criterion for pole pixels and for the analytic hits that count) ---

_RAY = np.array([[1.0, 0.3, 0.2]])  # a ray direction with every component non-zero


def _kind(expr, point, step=1e-5):
    from ga.poles import hit_kinds

    return int(hit_kinds(expr, np.array([point], dtype=float), _RAY, step)[0])


@pytest.mark.parametrize("name, expr, point", [
    # A steep root stored half a float32 depth ulp off: |f| there is 1e12 × 2e-8 = 2e4, far above
    # any field scale, and it is a root – |f| shrinks linearly towards the sign change.
    ("steep root", const("a1", 1e12) * (X - const("a2", 0.3)), (0.3 + 2e-8, 0.0, 0.0)),
    ("plain root", X - const("a2", 0.3), (0.3, 0.0, 0.0)),
    # A removable singularity's root (x − a)²/(x − a) at x = a: |f| shrinks towards it.
    ("removable", (X - const("a2", 0.3)) * (X - const("a2", 0.3)) / (X - const("a2", 0.3)), (0.3 + 1e-9, 0.0, 0.0)),
    # A root hugging a pole 1e-3 away (1 − 1e-3/(x − 0.3)): the window ±1e-5 holds the root only.
    ("root beside a pole", const("a1", 1.0) - const("a2", 1e-3) / (X - const("a3", 0.3)), (0.301, 0.0, 0.0)),
    # Stress tree 5480's kind: a root hugging a double pole, −1e-8/z² − 1e-4/z = 0 at z = −1e-4,
    # the hit stored 3e-7 off it, the pole 1e-4 away (its tree's 94 "pole pixels" were such
    # roots, where |g| is not monotone across the window: the test at the located sign change
    # tells them, test_the_measure_keeps_the_roots_of_stress_tree_5480).
    ("root beside a double pole", const("a1", -1e-8) / (Z * Z) - const("a2", 1e-4) / Z, (0.0, 0.0, -1e-4 + 3e-7)),
])
def test_the_measure_keeps_true_roots(name, expr, point):
    from ga.poles import HIT_ROOT, pole_hits

    assert _kind(expr, point) == HIT_ROOT, name
    assert not pole_hits(expr, np.array([point]), _RAY, 1e-3, 1e-5)[0], name


@pytest.mark.parametrize("name, expr, point, kind, large", [
    ("pole", const("a1", 1.0) / (X - const("a2", 0.3)), (0.3 + 1e-9, 0.0, 0.0), "grows", True),
    # y/(y·y): 1/y outside the guard band |y| < 1e-6, y/eps inside – continuous there, with a
    # "root" at y = 0 that the window's first bisections step into at once (its ends straddle the
    # band): the final bracket lies inside the band, so it is the protected division's.
    ("guard band of an even power", Y / (Y * Y), (0.0, 1.1e-6, 0.0), "grows", True),
    ("guard band, 15.1 x / x²", const("a1", 15.1) * X / (X * X), (1e-7, 0.0, 0.0), "grows", True),
    # A double pole (no sign change of f across it); an isolated protected 0/0 (f = 1 but 0 at
    # x = 0 itself: the hit on it is a "sign change" whose |f| never shrinks – a jump).
    ("double pole", const("a1", 1.0) / ((X - const("a2", 0.3)) * (X - const("a2", 0.3))), (0.3 + 1e-9, 0.0, 0.0),
     "none", True),
    ("isolated 0/0", X / X - const("a1", 1e-9) * Y, (0.0, 0.0, 0.0), "grows", False),
    ("tangent", (X - const("a2", 0.3)) * (X - const("a2", 0.3)) + const("a1", 1e-12), (0.3, 0.0, 0.0), "none", False),
])
def test_the_measure_tells_poles_and_non_roots(name, expr, point, kind, large):
    from ga.poles import HIT_GROWS, HIT_NO_SIGN_CHANGE, pole_hits, pole_points

    assert _kind(expr, point) == {"grows": HIT_GROWS, "none": HIT_NO_SIGN_CHANGE}[kind], name
    p = np.array([point])
    # A pole pixel exactly when |f| is large too (the cases say which are): no root to spare it.
    assert pole_points(expr, p, 1e-3)[0] == large, name
    assert pole_hits(expr, p, _RAY, 1e-3, 1e-5)[0] == large, name


def test_the_measure_on_many_hits_at_once_and_along_image_rays():
    # hit_kinds is vectorised: the same kinds one by one and all together; ray_hit_kinds finds
    # the hits of an image from their depths (and -1 where it is not asked).
    from ga.poles import HIT_GROWS, HIT_ROOT, hit_kinds, ray_hit_kinds

    expr = const("a1", 1.0) / (X - const("a2", 0.3)) - Y  # the pole plane x = 0.3, the root y = 1/(x − 0.3)
    points = np.array([[0.3 + 1e-9, 0.5, 0.1], [0.8, 2.0, 0.0], [1.3, 1.0, 0.2], [0.3 - 1e-9, -1.0, 0.0]])
    dirs = np.repeat(np.array([[1.0, 0.2, 0.1]]), 4, axis=0)
    kinds = hit_kinds(expr, points, dirs, 1e-5)
    assert kinds.tolist() == [HIT_GROWS, HIT_ROOT, HIT_ROOT, HIT_GROWS]
    assert [int(hit_kinds(expr, points[i:i + 1], dirs[i:i + 1], 1e-5)[0]) for i in range(4)] == kinds.tolist()
    forward = np.array([1.0, 0.0, 0.0])
    origins = (points - 2.0 * dirs).reshape(2, 2, 3)
    depth = np.full((2, 2), 2.0 * (dirs[0] @ forward))
    mask = np.array([[True, True], [False, True]])
    judged = ray_hit_kinds(expr, origins, dirs.reshape(2, 2, 3), forward, depth, mask, 1e-5)
    assert judged.tolist() == [[HIT_GROWS, HIT_ROOT], [-1, HIT_GROWS]]


def test_the_measure_keeps_the_roots_of_stress_tree_5480():
    # f = (x⁻¹ − x/z − (a2/a3) y/z)² (a5 y³ z − (a7^½^½ + x)) + x: a double pole at z = 0 and roots
    # hugging it, 1e-4 away.  Hits on them (the verified render's, stored in float32, ~1e-5 off
    # the root along the ray) have |f| ~ 1e11 – "pole pixels" by |f| alone – and |g| across the
    # window ±1.3e-4 rises past the root and falls back: a root by the located sign change.
    from ga.poles import HIT_ROOT, hit_kinds

    expr = parse_postfix("xa1^xz/-a2a3/yz/*-a4^a5ya6^z**a7a8^a8^x+-*x+",
                         {"a1": -1.0, "a2": 3.1, "a3": -1.44, "a4": 2.0, "a5": -13.3, "a6": 3.0, "a7": -5.83,
                          "a8": 0.5})
    # The verified render's hit of its pixel (14, 24) at 32², and that pixel's ray direction.
    p = np.array([[1.83631853e01, 2.76183518e01, -5.05727900e-05]])
    g = compile_expr(expr)
    assert abs(float(g(p[:, 0], p[:, 1], p[:, 2])[0])) > 1e11
    direction = np.array([[-0.40178495, 0.8048846, -0.43672604]])
    assert int(hit_kinds(expr, p, direction, 1e-4 * 20.0 / 15.0)[0]) == HIT_ROOT
