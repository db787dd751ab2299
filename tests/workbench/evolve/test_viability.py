"""The viability screen (workbench.render.viability): each rule both ways – a bad child is caught,
a good one is not – and the screen inside a session (issue 12)."""

from __future__ import annotations

import itertools
import json

import numpy as np
import pytest

from ga import X, Y, Z, const
from workbench.render.viability import (
    Screen,
    ViabilityParams,
    fingerprint,
    hit_curvatures,
    is_closed,
    is_flat,
    is_planar,
    pole_only_surface,
    pole_report,
    silhouette_iou,
    similarities,
    similarity,
    surface_kind,
    tile_hits,
    fringe_share,
)

BOX = ((-29.5, 29.5),) * 3


def c(name, value):
    return const(name, float(value))


SPHERE = X * X + Y * Y + Z * Z - c("r", 400.0)
TORUS_LIKE = (X * X + Y * Y + Z * Z + c("a", 100.0)) * (X * X + Y * Y + Z * Z + c("a", 100.0)) - c(
    "b", 800.0) * (X * X + Y * Y)


def screen(**params):
    return Screen(ViabilityParams(**params), lambda line: BOX)


# -- rule (a): no surface ----------------------------------------------------------------------
def test_an_empty_child_is_refused_a_surface_is_not():
    s = screen()
    assert s.check(X * X + c("a", 1.0), "m1").reason == "empty"
    assert s.check(SPHERE, "m1") is None
    assert s.counters["empty"] == 1 and s.counters["checked"] == 2


# -- rule (c): planes and unions of planes -----------------------------------------------------
@pytest.mark.parametrize("expr", [
    X + Y * c("k", 0.5) - c("a", 3.0),                           # a plane
    X * Y,                                                        # two planes
    (X - c("a", 3.0)) * (X - c("a", 3.0)) * (X - c("a", 3.0)),   # a plane from a cubic
    X * Y * Z,                                                    # three planes
    Y * Y / (Z * Z) - c("a", 1.0),                               # y = ±z, with a pole at z = 0
], ids=["plane", "two", "cubic", "three", "pole"])
def test_planes_are_refused(expr):
    assert screen().check(expr, "c1,2").reason == "plane"


@pytest.mark.parametrize("expr", [
    X * Y * Z * (X + Y + Z - c("a", 5.0)),                        # four directions, seven planes
    (X * X - c("a", 100.0)) * (Y * Y - c("b", 49.0)),            # a grid of four planes
    Z * Z * Z * Z - c("a", 50.0) * Z * Z + c("b", 300.0),        # a stack of parallel planes
], ids=["four-directions", "grid", "stack"])
def test_unions_of_planes_in_any_number_of_directions_are_refused(expr):
    assert screen().check(expr, "c1,2").reason == "plane"


def test_a_sheet_that_bows_by_less_than_a_voxel_is_a_plane():
    # a hyperbolic sheet bred from the library's sphere (box ±1.5): two nearly flat branches
    small = ((-1.5, 1.5),) * 3
    near_planes = Y * X + Y * Y * c("k", 2.0) - c("a", 1.0)
    assert Screen(ViabilityParams(), lambda line: small).check(near_planes, "c3,1").reason == "plane"
    assert Screen(ViabilityParams(plane_curvature=0.1), lambda line: small).check(near_planes, "c3,1") is None


@pytest.mark.parametrize("expr", [SPHERE, X * X + Y * Y - c("a", 100.0), X * Y - Z * c("k", 10.0),
                                  X * X + Y * Y - Z * Z, TORUS_LIKE,
                                  (X * X + Y * Y) / c("k", 400.0) - Z,
                                  Z * (X + Y + Z) - c("a", 9.0),
                                  X * X * c("k", 0.0576) + Y * Y * c("k", 0.0576) + Z * Z - c("r", 36.0)],
                         ids=["sphere", "cylinder", "saddle", "cone", "torus", "gently-curved-sheet",
                              "hyperbolic-sheet", "pancake"])
def test_curved_surfaces_are_not_planes(expr):
    assert screen().check(expr, "m1") is None


def test_curvatures_are_the_surfaces_own():
    # sphere of radius r: both principal curvatures 1/r, |S|_F = sqrt(2)/r, times the box's side
    rng = np.random.default_rng(3)
    d = rng.normal(size=(40, 3))
    d /= np.linalg.norm(d, axis=1)[:, None]
    normals, curv = hit_curvatures(SPHERE, 20.0 * d * 1.02, BOX)  # hits a little off the surface
    np.testing.assert_allclose(curv, np.sqrt(2) / 20.0 * 59.0, rtol=1e-4)
    np.testing.assert_allclose(np.abs(np.einsum("ij,ij->i", normals, d)), 1.0, atol=1e-6)
    # a cylinder of radius 10: one principal curvature 1/10
    p = np.column_stack([10.0 * np.cos(d[:, 0]), 10.0 * np.sin(d[:, 0]), 20.0 * d[:, 2]])
    _, curv = hit_curvatures(X * X + Y * Y - c("a", 100.0), p, BOX)
    np.testing.assert_allclose(curv, 5.9, rtol=1e-4)
    # planes written in ways whose fields curve off the surface: flat on it (away from where
    # the planes of x*y cross)
    for expr, x0 in ((X * Y, 0.0), ((X - c("a", 3.0)) * (X - c("a", 3.0)) * (X - c("a", 3.0)), 3.0)):
        pts = np.column_stack([np.full(40, x0 + 0.3), 5.0 + 20.0 * np.abs(d[:, 1]), 25.0 * d[:, 2]])
        _, curv = hit_curvatures(expr, pts, BOX)
        assert np.nanmax(curv) < 1e-6
    assert is_flat(np.r_[np.zeros(9), 5.0]) and not is_flat(np.r_[np.zeros(8), 5.0, 5.0])
    assert not is_flat(np.array([np.nan, np.nan])) and not is_flat(np.zeros(0))


# Children of the scripted-user benchmark (bench.breeding, default breeder) that the screen let
# through and that are planes on their tiles (issue 12, the last 0.03-0.05 planes a generation).
PENCIL_WITH_POLE = ("xx*xa1^-xy*/a2-", {"a1": 4.0, "a2": 0.1})  # (x - x³)/y = 0.1 in ±1.3: 3 sheets
NEAR_POLE_STACK = (  # the ellipsoid envelope of z/x next to its poles z = -6.04 x, z = -7.41 x
    "xx*a1*yy*a1*+zz*a1*+a2-a3a4a5a6a7*+a8a9a10*zx/+-/*a2a4a5a6a7*+a8a9a10*zx/+*/*a4a5a6a7*+a8a9a10*zx/+-/**++*+",
    {"a1": 0.0031919307989402793, "a2": 1.0, "a3": 1.6749393076543218, "a4": 4.17088048578526,
     "a5": 0.928, "a6": -0.566, "a7": 4.2, "a8": 1.37, "a9": 0.822, "a10": 9.02})


def test_the_benchmarks_planes_are_refused():
    from ga.postfix import parse_postfix

    for (postfix, constants), box in ((PENCIL_WITH_POLE, ((-1.3, 1.3),) * 3), (NEAR_POLE_STACK, BOX)):
        child = parse_postfix(postfix, constants)
        assert Screen(ViabilityParams(), lambda line: box).check(child, "m1").reason == "plane"
        assert Screen(ViabilityParams(planes=False, poles=False, fringes=False),
                      lambda line: box).check(child, "m1") is None


def test_a_plane_with_a_fold_is_refused_within_the_screens_sampling_error():
    # bred by the default breeder (bench.breeding, random start): 33.8 z x² = 0.003 r² − 1, the
    # plane z ≈ 0 folded down along x = 0 – flat at ≥ 90 % of its tile's hits, 88 % of the
    # fingerprint's 256; the screen's share (0.85) sits below the benchmark's (0.9) by its
    # sampling error
    fold = Z * X * X * c("k", 33.8) - (c("a", 0.003) * (X * X + Y * Y + Z * Z) - c("b", 1.0))
    assert screen().check(fold, "m1").reason == "plane"
    assert screen(plane_share=0.9, tile_planes=False).check(fold, "m1") is None
    # ... and on its tile's own hits (no sampling gap there) it is a plane at 0.9 too
    assert screen(plane_share=0.9).check(fold, "m1").reason == "plane (render)"


# The one plane the screen let through in bench.breeding's default rows at the last stop (random
# start, random three ranked, seed 4, generation 7, tile 12): a tilted plane whose fingerprint
# hits, on the 16³ grid, lie |f| ≈ 10 off it and are carried by Newton onto a curved part of the
# surface (30 % flat); 99 % of its tile's own hits are flat.
TILTED_PLANE = (
    "ya1-ya2^*yy*a3*+zz*a3*+a4-a5a6a7y-xy/-xx-a8z/-/z~a9^xzx*/-**a4a6a7y-xy/-xx-a8z/-/z~a9^xzx*/-**"
    "a6a7y-xy/-xx-a8z/-/z~a9^xzx*/-***+/*+",
    {"a1": -3.39, "a2": 3.0, "a3": 0.0031919307989402793, "a4": 1.0, "a5": 2.1206411976012793,
     "a6": 0.00017456941161193279, "a7": -1.34, "a8": -15.5, "a9": 2.0})


def tile_is_flat(expr, box=BOX, grid=40, params=ViabilityParams()):
    """The tile rule alone: the plane rule on the hits of the tile's own grid."""
    hits = tile_hits(expr, box, 0.0, grid, params.tile_image)
    assert len(hits.points) >= params.min_pixels  # there is a surface to judge
    points = hits.points[np.unique(np.linspace(0, len(hits.points) - 1, params.plane_points).round().astype(int))]
    return is_flat(hit_curvatures(expr, points, box)[1], tolerance=params.plane_curvature, share=params.plane_share)


def test_the_benchmarks_last_plane_is_refused_on_its_tile():
    from ga.postfix import parse_postfix

    plane = parse_postfix(*TILTED_PLANE)
    fp = fingerprint(plane, BOX)
    assert not is_flat(fp.curvatures, share=0.85)  # the fingerprint alone misses it
    assert screen(tile_planes=False).check(plane, "c17,8") is None
    s = screen()
    assert s.check(plane, "c17,8").reason == "plane (render)"
    assert s.counters["plane_render"] == 1 and s.counters["plane"] == 0 and s.counters["refused"] == 1
    assert screen(planes=False).check(plane, "c17,8") is None  # rule (c) off: both of its checks


@pytest.mark.parametrize("expr", [
    X * c("k", 0.7) + Y * c("l", 0.5) - Z - c("a", 3.0),           # a tilted plane
    X * Y * Z,                                                     # three planes
    (X - Y) * (X + Y * c("k", 0.3) - c("a", 4.0)),                 # two crossing tilted planes
    Z * Z * Z * Z - c("a", 50.0) * Z * Z + c("b", 300.0),          # a stack of four
], ids=["tilted", "three", "crossing", "stack"])
def test_planes_are_flat_on_their_tiles(expr):
    assert tile_is_flat(expr)


@pytest.mark.parametrize("expr", [SPHERE, X * X + Y * Y - c("a", 100.0), X * Y - Z * c("k", 10.0),
                                  X * X + Y * Y - Z * Z, TORUS_LIKE,
                                  (X * X + Y * Y) / c("k", 400.0) - Z,
                                  Z * (X + Y + Z) - c("a", 9.0),
                                  X * X * c("k", 0.0576) + Y * Y * c("k", 0.0576) + Z * Z - c("r", 36.0),
                                  X * X * X / c("k", 400.0) - Z,
                                  Z * X * X * c("k", 0.02) - (c("a", 0.003) * (X * X + Y * Y + Z * Z) - c("b", 1.0)),
                                  (X * X + Y * Y + Z * Z - c("r", 400.0)) / X],
                         ids=["sphere", "cylinder", "saddle", "cone", "torus", "gently-curved-sheet",
                              "hyperbolic-sheet", "pancake", "cubic-fold", "soft-fold", "sphere-across-a-pole"])
def test_curved_surfaces_are_not_flat_on_their_tiles(expr):
    assert not tile_is_flat(expr)
    assert not tile_is_flat(expr, grid=24)  # a coarser session grid
    assert screen().check(expr, "m1") is None


def test_a_re_draw_after_a_plane_on_the_tile_is_recorded_in_the_lineage():
    from ga.breeding import breed
    from ga.postfix import parse_postfix

    plane = parse_postfix(*TILTED_PLANE)
    s = screen()
    (child,) = breed([plane], ["m1"], np.random.default_rng(1), domain=BOX, screen=s, retries=2)
    assert "plane (render)" in child.lineage.rejected
    assert child.lineage.retries == len(child.lineage.rejected) >= 1
    assert s.counters["plane_render"] == child.lineage.rejected.count("plane (render)")


def test_curvatures_by_the_compiled_program_are_ga_evaluates():
    import dsr
    from ga.evaluate import compile_expr
    from ga.postfix import parse_postfix

    rng = np.random.default_rng(7)
    for expr in (TORUS_LIKE, parse_postfix(*TILTED_PLANE), parse_postfix(*FRINGED_BLOB)):
        hits = tile_hits(expr, BOX)
        points = hits.points[:: max(1, len(hits.points) // 100)] + rng.normal(0, 0.1, (1, 3))
        program = dsr.Tape(compile_expr(expr).instructions)
        n0, c0 = hit_curvatures(expr, points, BOX)
        n1, c1 = hit_curvatures(expr, points, BOX, program=program)
        np.testing.assert_allclose(n1, n0, rtol=1e-6, atol=1e-9)
        np.testing.assert_allclose(c1, c0, rtol=1e-5, atol=1e-6)  # NaN where NaN
        assert np.isfinite(c0).sum() > 0.5 * len(points)
        assert fringe_share(expr, hits, BOX, program=program) == pytest.approx(fringe_share(expr, hits, BOX), abs=0.01)


def test_tile_hits_are_the_tiles_own():
    from workbench.render.generation import render_individual
    from workbench.evolve.session import Individual

    hits = tile_hits(SPHERE, BOX, grid=40, image=64)
    assert hits.volume.shape == (40, 40, 40) and not hits.near_poles.any()
    np.testing.assert_allclose(np.linalg.norm(hits.points, axis=1), 20.0, atol=0.05)
    tile = render_individual(Individual(SPHERE, BOX), grid=40, size=64)
    assert len(hits.points) == int(np.count_nonzero(tile.hit_mask))  # its tile's rays, its tile's hits
    np.testing.assert_array_equal(hits.volume.values, tile.volume.values)
    across = tile_hits((X * X + Y * Y + Z * Z - c("r", 400.0)) / X, BOX)
    near = across.near_poles
    assert near.any() and not near.all()
    assert np.all(np.abs(across.points[near, 0]) < 3 * 59.0 / 39)  # within a cell or two of x = 0


@pytest.mark.parametrize("expr", [TORUS_LIKE, (X * X + Y * Y + Z * Z - c("r", 400.0)) / (X - c("a", 2.0))],
                         ids=["torus", "sphere-across-a-pole"])
def test_the_screens_volume_is_the_one_the_tile_is_rendered_from(expr):
    from workbench.evolve.session import Individual
    from workbench.render.generation import generation_settings, generation_tasks, render_generation
    from workbench.render.tasks import render_equation_task

    s = screen(planes=True)
    child = expr.renamed_constants()
    assert s.check(child, "m1") is None
    s.take(child, "m1")
    ind = Individual(child, BOX)
    (offered,) = render_generation([ind], grid=40, size=48, progress=False)
    assert offered.voxelise_seconds == 0.0  # not voxelised again
    fresh = render_equation_task(generation_tasks([ind])[0], generation_settings(40, 48), True)
    assert fresh.voxelise_seconds > 0.0
    np.testing.assert_array_equal(offered.rgba, fresh.rgba)
    np.testing.assert_array_equal(offered.volume.values, fresh.volume.values)
    (other_grid,) = render_generation([ind], grid=24, size=48, progress=False)
    assert other_grid.volume.shape == (24, 24, 24)


def test_a_pencil_of_planes_is_flat_next_to_its_axis():
    # z = 3x with a pole at x = 0: at 1/1000 of the box (0.059) the differences straddle the
    # pole for hits nearer than that to the axis, and called the planes curved
    rng = np.random.default_rng(4)
    x = rng.uniform(0.01, 0.05, 40) * rng.choice([-1, 1], 40)
    pts = np.column_stack([x, rng.uniform(-25, 25, 40), 3.0 * x])
    _, curv = hit_curvatures(Z / X - c("a", 3.0), pts, BOX)
    assert np.all(np.isfinite(curv)) and np.max(curv) < 0.01
    # ... and a curved surface next to a pole keeps its curvature: the circle x² + z² = 25 in a
    # field with a pole at y = 0 (hits 0.01 from it)
    t = rng.uniform(0, 2 * np.pi, 40)
    ring = np.column_stack([5 * np.cos(t), rng.choice([-0.01, 0.01], 40), 5 * np.sin(t)])
    _, curv = hit_curvatures((X * X + Z * Z - c("r", 25.0)) / Y, ring, BOX)
    np.testing.assert_allclose(curv, 59.0 / 5.0, rtol=1e-3)


def test_hits_on_a_pole_are_lost_hits_on_the_surface_are_not():
    # 1/x + y/10 = 0: the hyperbola x = -10/y is the surface; x = 0 is a pole, whose sign change
    # a renderer may draw.  Newton walks away from a pole (|x| doubles), so those hits have no
    # zero of the field near them, however short the walk.
    rng = np.random.default_rng(5)
    y = rng.uniform(5, 25, 30)
    on_pole = np.column_stack([rng.choice([-0.02, 0.02], 30), y, rng.uniform(-25, 25, 30)])
    on_curve = np.column_stack([-10.0 / y * 1.01, y, rng.uniform(-25, 25, 30)])
    expr = c("a", 1.0) / X + Y / c("s", 10.0)
    _, lost = hit_curvatures(expr, on_pole, BOX)
    _, kept = hit_curvatures(expr, on_curve, BOX)
    assert np.all(np.isnan(lost))
    # the hyperbola's own curvature |y''| / (1 + y'²)^1.5 of y = -10/x, times the box's side
    x = -10.0 / y
    exact = 20.0 / np.abs(x) ** 3 / (1.0 + 100.0 / x ** 4) ** 1.5 * 59.0
    np.testing.assert_allclose(kept, exact, rtol=0.05)


def test_is_planar_on_normals():
    rng = np.random.default_rng(0)
    sphere = rng.normal(size=(500, 3))
    sphere /= np.linalg.norm(sphere, axis=1)[:, None]
    assert not is_planar(sphere)
    two = np.repeat([[1.0, 0, 0], [0, -0.6, 0.8]], 250, axis=0) * rng.choice([-1, 1], size=(500, 1))
    assert is_planar(two)
    assert not is_planar(two, directions=1)
    assert not is_planar(np.zeros((0, 3)))


# -- rule (d): repeats -------------------------------------------------------------------------
def test_a_repeat_of_a_parent_is_caught_a_distinct_surface_is_not():
    known = [("parent 1", SPHERE, BOX)]
    s = Screen(ViabilityParams(), lambda line: BOX, 0.0, known)
    # the same sphere a little larger: on its framed tile it looks the same
    assert s.check(X * X + Y * Y + Z * Z - c("r", 380.0), "m1").reason == "repeat of parent 1"
    # the same surface written inside-out is a repeat too
    assert s.check(c("z", 0.0) - SPHERE, "m1").reason == "repeat of parent 1"
    assert s.check(TORUS_LIKE, "m1") is None
    assert s.check(X * X * c("k", 4.0) + Y * Y + Z * Z - c("r", 400.0), "m1") is None  # flat ellipsoid


def test_a_repeat_of_a_sibling_is_caught_once_the_sibling_took_its_tile():
    s = screen()
    assert s.check(TORUS_LIKE, "m1") is None
    s.take(TORUS_LIKE, "m1")
    assert s.check(TORUS_LIKE, "m2").reason == "repeat of sibling 1"
    s2 = screen(repeats=False)
    s2.take(TORUS_LIKE, "m1")
    assert s2.check(TORUS_LIKE, "m2") is None


def test_vectorised_similarities_match_the_pairwise_similarity():
    exprs = [SPHERE, TORUS_LIKE, X * Y - Z * c("k", 10.0), X * X + Y * Y - c("a", 100.0), X * X + c("a", 1.0)]
    fps = [fingerprint(e, BOX) for e in exprs]
    for fp in fps:
        np.testing.assert_allclose(similarities(fp, fps), [similarity(fp, o) for o in fps], atol=1e-12)
    assert all(similarity(fp, fp) == pytest.approx(1.0) for fp in fps[:4])
    assert max(similarity(a, b) for a, b in itertools.combinations(fps[:4], 2)) < 0.9


def test_silhouette_iou():
    a = np.zeros((4, 4), bool)
    a[:2] = True
    b = np.zeros((4, 4), bool)
    b[1:3] = True
    assert silhouette_iou(a, b) == pytest.approx(4 / 12)
    assert silhouette_iou(np.zeros((2, 2), bool), np.zeros((2, 2), bool)) == 1.0


# -- closed or cut -----------------------------------------------------------------------------
def test_closed_and_cut_surfaces():
    axis = np.linspace(-29.5, 29.5, 20)
    x, y, z = np.meshgrid(axis, axis, axis, indexing="ij")
    assert surface_kind(x * x + y * y + z * z - 400.0) == "closed"
    assert surface_kind(x - 3.0) == "cut"
    assert surface_kind(x * x + 1.0) == "empty"
    assert not is_closed(x * x + y * y + z * z - 860.0)  # reaches the faces
    s = screen(prefer_closed=True)
    verdict = s.check(X * X + Y * Y - Z * c("k", 10.0) - c("a", 30.0), "m1")
    assert verdict.reason == "cut" and verdict.soft
    assert s.check(SPHERE, "m1") is None


def test_params_are_validated_and_read_from_a_dict():
    assert ViabilityParams.from_dict({"prefer_closed": True}).prefer_closed
    with pytest.raises(ValueError, match="unknown viability parameter"):
        ViabilityParams.from_dict({"prefered_closed": True})
    with pytest.raises(ValueError):
        ViabilityParams(similarity=1.5)
    with pytest.raises(ValueError):
        ViabilityParams(retries=-1)


def test_pole_rule_hook_is_used_when_given():
    calls = []

    def only_poles(expr, domain, iso):
        calls.append(domain)
        return expr is SPHERE

    s = Screen(ViabilityParams(), lambda line: BOX, 0.0, (), only_poles)
    assert s.check(SPHERE, "m1").reason == "poles"
    assert s.check(TORUS_LIKE, "m1") is None
    assert calls == [BOX, BOX]
    off = Screen(ViabilityParams(poles=False), lambda line: BOX, 0.0, (), only_poles)
    assert off.check(SPHERE, "m1") is None


@pytest.mark.parametrize("expr, only_poles", [
    (c("a", 1.0) / ((X - c("b", 3.0)) * (Y + Z)), True),           # two crossing pole planes, no zero set
    (c("a", 1.0) / (X * X + Y * Y + Z * Z - c("r", 100.0)), True),  # a pole on a sphere
    (c("a", 1.0) / X - Y / c("s", 10.0), False),                   # the hyperbola branches are real
    (SPHERE, False),                                               # no denominator: never refused here
    (c("a", 1.0) / (X * X + c("b", 1.0)), False),                  # a denominator that never vanishes
])
def test_the_pole_rule_refuses_children_that_are_only_poles(expr, only_poles):
    assert pole_only_surface(expr, BOX) is only_poles
    verdict = Screen(ViabilityParams(repeats=False, planes=False), lambda line: BOX).check(expr, "m1")
    assert (verdict is not None and verdict.reason == "poles") is only_poles


def test_a_small_closed_surface_is_framed_to_fill_its_tile():
    from workbench.evolve.session import Individual
    from workbench.render.generation import render_individual
    from workbench.render.viability import tile_badge

    small = Individual(X * X + Y * Y + Z * Z - c("r", 49.0), BOX)  # radius 7 in a box of 59
    tile = render_individual(small, grid=40, size=64)
    share = float(np.asarray(tile.hit_mask).mean())
    assert share > 0.1  # framed on the box instead it would cover about 1.5 % of the tile
    assert tile_badge(tile) == "closed"
    cut = render_individual(Individual(X - c("a", 3.0), BOX), grid=40, size=64)
    assert tile_badge(cut) == "cut"


def test_a_picture_that_is_mostly_a_pole_is_refused():
    # A newcomer bred from the sphere's box: its ellipsoid shrank to nothing and what shows is
    # the sign change across the pole plane x = z (a thin sliver on its tile).
    from ga.postfix import parse_postfix

    postfix = ("xx*a1*yy*a1*+zz*a1*+a2-a3a4a5a6+a7^xa8*xz-/+a9y+~a10a11+a12a13++/+*a2a4a5a6+a7^xa8*"
               "xz-/+a9y+~a10a11+a12a13++/+*a4a5a6+a7^xa8*xz-/+a9y+~a10a11+a12a13++/+**+/*+")
    constants = {"a1": 1.234567901234568, "a2": 1.0, "a3": 3.26943669054037, "a4": 0.004282123753775811,
                 "a5": -8.17, "a6": 23.5, "a7": 2.0, "a8": -5.09, "a9": -18.4, "a10": -1.56,
                 "a11": -3.98, "a12": 13.4, "a13": 17.3}
    sliver = parse_postfix(postfix, constants)
    small = ((-1.5, 1.5),) * 3
    assert Screen(ViabilityParams(), lambda line: small).check(sliver, "n").reason == "poles"
    # without rule (b), what its tile shows besides the pole is a flat sliver along x = z
    assert Screen(ViabilityParams(poles=False), lambda line: small).check(sliver, "n").reason == "plane (render)"
    assert Screen(ViabilityParams(poles=False, tile_planes=False), lambda line: small).check(sliver, "n") is None
    # a real surface next to a pole is not: 1/x - y/10 has its hyperbola branches
    assert Screen(ViabilityParams(), lambda line: BOX).check(c("a", 1.0) / X - Y / c("s", 10.0), "m1") is None


# -- rule (e): debris next to poles --------------------------------------------------------------
# A child of the random start (its ellipsoid envelope with y/z inside the denominator): a sphere
# with specks and scraps around its pole sheets on its 40³ tile.
SPECKLED_SPHERE = (
    "xx*a1*yy*a1*+zz*a1*+a2-a3a4a5a6^yz/-x-xa7*xz**a8/**a2a4a5a6^yz/-x-xa7*xz**a8/**a5a6^*+/*+",
    {"a1": 0.0031919307989402793, "a2": 1.0, "a3": 2.3838059877271847, "a4": 1.599191325781584e-05,
     "a5": -4.95, "a6": 2.0, "a7": -14.2, "a8": 8.2})


def test_a_child_with_debris_around_its_poles_is_refused():
    from ga.postfix import parse_postfix

    speckled = parse_postfix(*SPECKLED_SPHERE)
    report = pole_report(speckled, BOX)
    assert report.fragments >= 3 and 0 < report.fragment_cells < 0.05 * report.crossing
    assert Screen(ViabilityParams(), lambda line: BOX).check(speckled, "m1").reason == "debris"
    # its specks lie along fringes of the same pole seams: rule (f) refuses it too
    assert Screen(ViabilityParams(debris=False), lambda line: BOX).check(speckled, "m1").reason == "fringes"
    assert Screen(ViabilityParams(debris=False, fringes=False), lambda line: BOX).check(speckled, "m1") is None
    # the screen counts them on its tile's grid (Screen.grid, 40³): more of them show there
    tile = pole_report(speckled, BOX, grid=40)
    assert tile.fragments >= report.fragments
    assert Screen(ViabilityParams(debris_fragments=tile.fragments, fringes=False),
                  lambda line: BOX).check(speckled, "m1").reason == "debris"
    assert Screen(ViabilityParams(debris_fragments=tile.fragments + 1, fringes=False),
                  lambda line: BOX).check(speckled, "m1") is None


@pytest.mark.parametrize("expr, box", [
    ((X * X + Y * Y + Z * Z - c("r", 400.0)) / X, BOX),          # a sphere and the pole plane x = 0 across it
    (c("a", 1.0) / X - Y / c("s", 10.0), BOX),                   # hyperbola branches beside their pole
    (X * X / (Z * Y) + Z * Z - c("a", 1.0), ((-1.5, 1.5),) * 3),  # a library child: lobes between two pole planes
], ids=["sphere-across-a-pole", "hyperbola", "lobes"])
def test_a_surface_that_crosses_a_pole_sheet_has_no_debris(expr, box):
    report = pole_report(expr, box)
    assert report.poles > 0 and report.fragments == 0
    assert Screen(ViabilityParams(planes=False), lambda line: box).check(expr, "m1") is None


# -- rule (f): fringes along pole seams ----------------------------------------------------------
# Children the default breeder showed (bench.breeding, random start, seed 0, generation 8, tiles 4
# and 2): shapes with serrated fringes joined to them along a pole seam (roots hugging the pole
# sheets of y/z), connected to the shape, so no debris for rule (e).
FRINGED_BLOB = (
    "xx*a1*yy*a1*+zz*a1*+a2-a3a4a5a6^yz/-x-xa7*xz**a8/**a2a4a5a6^yz/-x-xa7*xz**a8/**a4a5a6^yz/-x-za7*xz**a8/***+/*+",
    {"a1": 0.0031919307989402793, "a2": 1.0, "a3": 2.3838059877271847, "a4": 1.599191325781584e-05,
     "a5": -4.95, "a6": 2.0, "a7": -14.2, "a8": 8.2})
FRINGED_SHEETS = (
    "xx*a1*yy*a1*+yz*a1*+a2-a3a4a5a6^yz/-x-xa7*xz**a8/**a2a4a5a6^yz/-x-xa7*xy**a8/**a4a5a6^yz/-x-xa7*xz**a8/***+/*+",
    FRINGED_BLOB[1])


@pytest.mark.parametrize("child", [FRINGED_BLOB, FRINGED_SHEETS], ids=["blob", "sheets"])
def test_a_child_with_fringes_along_a_pole_seam_is_refused(child):
    from ga.postfix import parse_postfix

    expr = parse_postfix(*child)
    share = fringe_share(expr, tile_hits(expr, BOX), BOX)
    assert share > ViabilityParams().fringe_share
    assert pole_report(expr, BOX).fragments < ViabilityParams().debris_fragments  # no debris
    s = screen()
    assert s.check(expr, "m1").reason == "fringes" and s.counters["fringes"] == 1
    assert screen(fringes=False).check(expr, "m1") is None
    assert screen(fringe_share=min(1.0, 1.5 * share)).check(expr, "m1") is None


@pytest.mark.parametrize("expr, box", [
    ((X * X + Y * Y + Z * Z - c("r", 400.0)) / X, BOX),          # a sphere and the pole plane x = 0 across it
    (c("a", 1.0) / X - Y / c("s", 10.0), BOX),                   # hyperbola branches beside their asymptote
    (X * X / (Z * Y) + Z * Z - c("a", 1.0), ((-1.5, 1.5),) * 3),  # lobes between two pole planes
    (Z / (X * Y) - c("a", 0.05), BOX),                           # the plane through the pole lines of z/(xy)
    (SPHERE, BOX),                                               # no poles: nothing evaluated
], ids=["sphere-across-a-pole", "hyperbola", "lobes", "plane-through-pole-lines", "sphere"])
def test_a_real_surface_beside_its_pole_has_few_fringe_hits(expr, box):
    hits = tile_hits(expr, box)
    share = fringe_share(expr, hits, box)
    assert share <= 0.5 * ViabilityParams().fringe_share
    if expr is SPHERE:
        assert share == 0.0 and not hits.near_poles.any()


def test_the_pole_rules_use_the_compiled_pole_cells_which_are_the_numpy_rules(monkeypatch):
    import dsr
    import ga.poles
    from ga.evaluate import compile_expr
    from ga.postfix import parse_postfix
    from workbench.render.tasks import volume_pole_mask
    from workbench.render.viability import POLE_GRID

    for expr in (parse_postfix(*SPECKLED_SPHERE), c("a", 1.0) / X - Y / c("s", 10.0),
                 c("a", 1.0) / ((X - c("b", 3.0)) * (Y + Z))):
        volume = dsr.voxelise(compile_expr(expr), POLE_GRID, BOX)
        numpy_cells = ga.poles.pole_mask(expr, volume.bounds, volume.shape, values=volume.values)
        np.testing.assert_array_equal(volume_pole_mask(expr, volume, 0.0), numpy_cells)
        assert pole_report(expr, BOX).poles == int(np.count_nonzero(numpy_cells & dsr.transverse_cells(volume, 0.0)))

    def refuse(*args, **kwargs):
        raise AssertionError("the screen called the NumPy pole mask")

    monkeypatch.setattr(ga.poles, "pole_mask", refuse)
    assert pole_only_surface(c("a", 1.0) / ((X - c("b", 3.0)) * (Y + Z)), BOX)
    assert Screen(ViabilityParams(), lambda line: BOX).check(parse_postfix(*SPECKLED_SPHERE), "m1").reason == "debris"
