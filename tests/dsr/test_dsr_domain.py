"""dsr.Domain – the one validated box and the one default box – and dsr.voxelise's two paths
(issue 11, part 4): small grids in one call, large grids slab by slab, the same samples as the
slab-by-slab voxelisation of before, bit for bit."""

import pickle

import numpy as np
import pytest

import dsr
import dsr.volume
import ga
from dsr import DEFAULT_DOMAIN, Domain
from dsr.domain import grid_shape
from ga.evaluate import compile_expr
from ga.postfix import parse_postfix


# -- Domain ----------------------------------------------------------------------------------------
@pytest.mark.parametrize("box", [((-1, 2), (0, 4), (-3, -1)), [-1, 2, 0, 4, -3, -1],
                                 np.array([[-1, 2], [0, 4], [-3, -1]], np.float32)])
def test_domain_accepts_pairs_flat_and_arrays_and_stores_floats(box):
    d = Domain(box)
    assert d == ((-1.0, 2.0), (0.0, 4.0), (-3.0, -1.0)) and d.bounds == d
    assert all(type(v) is float for pair in d for v in pair)
    assert type(d.bounds) is tuple and all(type(pair) is tuple for pair in d.bounds)
    assert d.flat == (-1.0, 2.0, 0.0, 4.0, -3.0, -1.0)
    assert d.lower == (-1.0, 0.0, -3.0) and d.upper == (2.0, 4.0, -1.0)
    assert d.size == (3.0, 4.0, 2.0) and d.center == (0.5, 2.0, -2.0)


@pytest.mark.parametrize("box, message", [
    (((0, 1), (0, 1)), "domain must be"),
    ((0, 1, 0, 1, 0, 1, 0), "domain must be"),
    ("0 1 0 1 0 1", "domain must be"),
    (None, "domain must be"),
    (((0, 1), (0, 1), (0, np.nan)), "finite"),
    (((0, 1), (-np.inf, 1), (0, 1)), "finite"),
    (((0, 1), (0, 1), (1, 0)), "zmin 1.0 >= zmax 0.0"),
    (((0, 0), (0, 1), (0, 1)), "xmin 0.0 >= xmax 0.0"),
    (((0, 1), (2, -2), (0, 1)), "min < max"),
])
def test_domain_rejects_bad_boxes_naming_the_problem(box, message):
    with pytest.raises(ValueError, match=message):
        Domain(box)


def test_domain_is_immutable_hashable_and_pickles_to_itself():
    d = Domain(((-1, 2), (0, 4), (-3, -1)))
    with pytest.raises((AttributeError, TypeError)):
        d.bounds = ()
    with pytest.raises(TypeError):
        d[0] = (0, 1)
    with pytest.raises(AttributeError):
        d.extra = 1  # __slots__: no instance dict
    assert Domain(d) is d
    assert hash(d) == hash(((-1.0, 2.0), (0.0, 4.0), (-3.0, -1.0)))
    back = pickle.loads(pickle.dumps(d))
    assert type(back) is Domain and back == d
    assert repr(d) == "Domain(((-1.0, 2.0), (0.0, 4.0), (-3.0, -1.0)))"


def test_domain_survives_dataclasses_asdict_and_deepcopy():
    import copy
    import dataclasses

    @dataclasses.dataclass
    class Holder:
        domain: Domain

    d = Domain(((-1, 2), (0, 4), (-3, -1)))
    assert dataclasses.asdict(Holder(d))["domain"] == d  # rebuilds it from a generator
    assert type(dataclasses.astuple(Holder(d))[0]) is Domain
    assert copy.deepcopy(d) == d and type(copy.deepcopy(d)) is Domain
    assert Domain(iter([(-1, 2), (0, 4), (-3, -1)])) == d


def test_domain_spacing_and_axes_are_those_of_a_grid_with_samples_on_the_faces():
    d = Domain(((-1, 2), (0, 4), (-3, -1)))
    assert d.spacing((4, 5, 3)) == (1.0, 1.0, 1.0)
    assert d.spacing(3) == (1.5, 2.0, 1.0)
    x, y, z = d.axes((4, 5, 3))
    assert x.dtype == np.float64 and (x.shape, y.shape, z.shape) == ((4,), (5,), (3,))
    assert (x[0], x[-1], y[0], y[-1], z[0], z[-1]) == (-1.0, 2.0, 0.0, 4.0, -3.0, -1.0)
    np.testing.assert_array_equal(y, [0.0, 1.0, 2.0, 3.0, 4.0])
    with pytest.raises(ValueError, match="shape"):
        d.spacing((4, 1, 3))


@pytest.mark.parametrize("grid, shape", [(2, (2, 2, 2)), (np.int64(7), (7, 7, 7)), ((3, 4, 5), (3, 4, 5)),
                                         ([3, 4, 5], (3, 4, 5))])
def test_grid_shape(grid, shape):
    assert grid_shape(grid) == shape


@pytest.mark.parametrize("grid", [1, (2, 2), (3, 1, 3), (2, 2, 2, 2), "abc", None])
def test_grid_shape_rejects(grid):
    with pytest.raises(ValueError, match="grid shape"):
        grid_shape(grid)


def test_default_domain_is_a_domain_and_the_box_ga_uses():
    assert type(DEFAULT_DOMAIN) is Domain
    assert DEFAULT_DOMAIN == ((-29.5, 29.5),) * 3 and DEFAULT_DOMAIN.spacing(60) == (1.0, 1.0, 1.0)
    # ga may not import dsr: it keeps the numbers in one constant of its own, held equal here.
    assert ga.random_trees.DEFAULT_DOMAIN == DEFAULT_DOMAIN


def test_workbench_uses_dsrs_default_domain_and_validation():
    from workbench.evolve.session import Individual
    from workbench.render import EquationTask, RenderSettings

    assert RenderSettings().domain is DEFAULT_DOMAIN
    assert Individual(ga.X).domain is DEFAULT_DOMAIN
    assert type(RenderSettings(domain=(0, 1, 0, 1, 0, 1)).domain) is Domain
    assert type(EquationTask("x", (), domain=[[0, 1], [0, 1], [0, 2]]).domain) is Domain
    for make in (lambda d: RenderSettings(domain=d), lambda d: EquationTask("x", (), domain=d),
                 lambda d: Individual(ga.X, d)):
        with pytest.raises(ValueError, match="ymin 2.0 >= ymax 1.0"):
            make(((0, 1), (2, 1), (0, 1)))


# -- voxelise: one call or slabs, the same samples as before --------------------------------------
def _voxelise_slab_by_slab(function, shape, domain, dtype):
    """dsr.voxelise as it was before the fast path moved in (every grid slab by slab), with the
    storage rule of issue 13 (float32 overflow and ±inf stored as ±float32 max)."""
    box = Domain(domain)
    axes = [np.linspace(lo, hi, n) for (lo, hi), n in zip(box, shape)]
    values = np.empty(shape, dtype=dtype, order="F")
    gx, gy = np.meshgrid(axes[0], axes[1], indexing="ij")
    for k, zk in enumerate(axes[2]):
        gz = np.full_like(gx, zk)
        with np.errstate(all="ignore"):
            field = np.asarray(function(gx, gy, gz), dtype=np.float64)
        if dtype == np.float32:
            big = np.finfo(np.float32).max
            field = np.where(field > big, big, np.where(field < -big, -big, field))  # NaN passes
        values[:, :, k] = np.broadcast_to(field, gx.shape)
    spacing = tuple((hi - lo) / (n - 1) for (lo, hi), n in zip(box, shape))
    return dsr.Volume(values, origin=tuple(lo for lo, _ in box), spacing=spacing)


def _nasty_fields():
    # Division by zero on grid planes, logs of negatives, overflow past float32, protected
    # power, a constant, and every library surface as ga compiles it.
    yield "1/x", compile_expr(parse_postfix("a1x/", {"a1": 1.0}))
    yield "x^y", compile_expr(parse_postfix("xy^zz*-", {}))
    yield "overflow", compile_expr(parse_postfix("xx*x*x*x*x*x*x*x*x*x*x*x*x*x*x*x*x*x*x*x*x*x*x*x*x*x*x*", {}))
    yield "constant", compile_expr(parse_postfix("a1", {"a1": 2.5}))
    yield "numpy", lambda x, y, z: np.log(x) / (y - y) + np.sqrt(z)
    for name in ga.library.LIBRARY:
        yield name, compile_expr(ga.library.get(name).expr)


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
@pytest.mark.parametrize("shape, domain", [((9, 7, 5), ((-20, 18), (-17, 19), (-9, 9.5))),
                                           ((24, 24, 24), DEFAULT_DOMAIN),
                                           ((6, 11, 4), ((-2, 2), (0, 1e-3), (-1e6, 1e6)))])
def test_voxelise_is_bit_identical_to_the_slab_by_slab_voxelisation(shape, domain, dtype, monkeypatch):
    for name, f in _nasty_fields():
        ref = _voxelise_slab_by_slab(f, shape, domain, dtype)
        fast = dsr.voxelise(f, shape, domain, dtype)
        with monkeypatch.context() as m:
            m.setattr(dsr.volume, "WHOLE_GRID_POINTS", 0)
            slabs = dsr.voxelise(f, shape, domain, dtype)
        for vol in (fast, slabs):
            assert vol.values.dtype == dtype and vol.values.flags.f_contiguous, name
            # Same bits, NaN payloads and signed zeros included.
            assert vol.values.tobytes(order="F") == ref.values.tobytes(order="F"), name
            assert vol.origin == ref.origin and vol.spacing == ref.spacing, name


def test_voxelise_warns_about_nothing_on_either_path(monkeypatch):
    overflow = compile_expr(parse_postfix("xx*x*x*x*x*x*x*x*x*x*x*x*x*x*x*x*x*x*x*x*x*x*x*x*x*", {}))
    with np.errstate(all="raise"):
        dsr.voxelise(overflow, 8, dtype=np.float32)  # float32 cast of 1e40 → inf, silently
        monkeypatch.setattr(dsr.volume, "WHOLE_GRID_POINTS", 0)
        dsr.voxelise(overflow, 8, dtype=np.float32)


def test_domain_from_any_iterable_survives_dataclass_asdict():
    # dataclasses.asdict rebuilds tuple subclasses from a generator of their items.
    from dataclasses import asdict, dataclass

    @dataclass
    class Holder:
        domain: dsr.Domain

    box = dsr.Domain(((-1, 1), (-2, 2), (0, 3)))
    assert asdict(Holder(box))["domain"] == box
    assert dsr.Domain(iter([(-1, 1), (-2, 2), (0, 3)])) == box
    with pytest.raises(ValueError, match="domain must be"):
        dsr.Domain(iter([(-1, 1)]))
