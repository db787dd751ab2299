"""dsr.volume: Volume validation, Fortran order, voxelise, the default domain (issue 2, part 7)."""

import numpy as np
import pytest

import dsr
import dsr.volume
from dsr import DEFAULT_DOMAIN, Volume, voxelise


# -- validation ------------------------------------------------------------------------------------
@pytest.mark.parametrize("shape", [(4, 4), (4, 4, 4, 1), (4,), ()])
def test_volume_rejects_non_3d(shape):
    with pytest.raises(ValueError, match="3-D"):
        Volume(np.zeros(shape))


@pytest.mark.parametrize("shape", [(1, 4, 4), (4, 1, 4), (4, 4, 1), (0, 3, 3)])
def test_volume_rejects_dimensions_below_two(shape):
    with pytest.raises(ValueError, match="at least 2"):
        Volume(np.zeros(shape))


@pytest.mark.parametrize("values", [np.zeros((2, 2, 2), complex), np.full((2, 2, 2), "a"),
                                    np.zeros((2, 2, 2), object), np.zeros((2, 2, 2), bool)])
def test_volume_rejects_non_real_dtypes(values):
    with pytest.raises(TypeError):
        Volume(values)


@pytest.mark.parametrize("dtype", [np.int16, np.int64, np.uint8, np.float16])
def test_volume_converts_other_real_dtypes_to_float64(dtype):
    vol = Volume(np.arange(8).reshape(2, 2, 2).astype(dtype))
    assert vol.dtype == np.float64
    assert vol.values[1, 1, 1] == np.arange(8).astype(dtype).astype(np.float64)[7]


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_volume_keeps_float32_and_float64(dtype):
    assert Volume(np.zeros((2, 3, 4), dtype)).dtype == dtype


@pytest.mark.parametrize("spacing", [0.0, -1.0, np.nan, np.inf, (1.0, 0.0, 1.0), (1, 1, -2)])
def test_volume_rejects_bad_spacing(spacing):
    with pytest.raises(ValueError, match="spacing"):
        Volume(np.zeros((2, 2, 2)), spacing=spacing)


@pytest.mark.parametrize("origin", [np.nan, (0, np.inf, 0), (0, 0, -np.inf)])
def test_volume_rejects_non_finite_origin(origin):
    with pytest.raises(ValueError, match="origin"):
        Volume(np.zeros((2, 2, 2)), origin=origin)


def test_volume_rejects_wrong_length_origin():
    with pytest.raises(ValueError):
        Volume(np.zeros((2, 2, 2)), origin=(1.0, 2.0))


def test_volume_broadcasts_scalar_origin_and_spacing():
    vol = Volume(np.zeros((3, 4, 5)), origin=-2, spacing=0.5)
    assert vol.origin == (-2.0, -2.0, -2.0)
    assert vol.spacing == (0.5, 0.5, 0.5)
    assert all(isinstance(v, float) for v in vol.origin + vol.spacing)


def test_volume_geometry():
    vol = Volume(np.zeros((3, 4, 5)), origin=(1, 2, 3), spacing=(0.5, 2, 1))
    assert vol.shape == (3, 4, 5)
    assert vol.bounds == ((1.0, 2.0), (2.0, 8.0), (3.0, 7.0))
    assert vol.min_spacing == 0.5
    ax, ay, az = vol.axes()
    np.testing.assert_allclose(ax, [1.0, 1.5, 2.0])
    np.testing.assert_allclose(ay, [2.0, 4.0, 6.0, 8.0])
    assert az[-1] == vol.bounds[2][1]


# -- Fortran order -------------------------------------------------------------------------------
def test_volume_stores_fortran_order_from_c_input():
    c = np.arange(24, dtype=np.float32).reshape(2, 3, 4)
    vol = Volume(c)
    assert vol.values.flags.f_contiguous
    np.testing.assert_array_equal(vol.values, c)  # same indexing, different memory order
    # x varies fastest in memory: VTK's point order, a view without copy.
    flat = vol.values.ravel(order="K")
    assert flat[1] == c[1, 0, 0]
    assert np.shares_memory(vol.values.ravel(order="F"), vol.values)


def test_volume_does_not_copy_fortran_float_input_and_is_read_only():
    f = np.asfortranarray(np.random.default_rng(0).random((3, 3, 3)).astype(np.float32))
    vol = Volume(f)
    assert np.shares_memory(vol.values, f) and vol.values.shape == f.shape
    with pytest.raises(ValueError):
        vol.values[0, 0, 0] = 1.0
    f[0, 0, 0] = 2.0  # the caller's array stays writeable
    assert vol.values[0, 0, 0] == 2.0


def test_astype_keeps_geometry_and_order():
    vol = Volume(np.ones((2, 3, 4)), origin=(1, 1, 1), spacing=(2, 2, 2)).astype(np.float32)
    assert vol.dtype == np.float32 and vol.values.flags.f_contiguous
    assert vol.origin == (1.0, 1.0, 1.0) and vol.spacing == (2.0, 2.0, 2.0)


# -- voxelise --------------------------------------------------------------------------------------
def test_voxelise_samples_the_function_at_grid_points():
    domain = ((-1, 2), (0, 4), (-3, -1))

    def f(x, y, z):
        return x + 10 * y + 100 * z

    vol = voxelise(f, (4, 5, 3), domain, dtype=np.float64)
    assert vol.shape == (4, 5, 3)
    x, y, z = np.meshgrid(*vol.axes(), indexing="ij")
    np.testing.assert_allclose(vol.values, f(x, y, z))
    assert vol.bounds == ((-1.0, 2.0), (0.0, 4.0), (-3.0, -1.0))
    np.testing.assert_allclose(vol.spacing, (1.0, 1.0, 1.0))
    assert vol.values.flags.f_contiguous


def test_voxelise_accepts_broadcastable_results_and_flat_domain():
    vol = voxelise(lambda x, y, z: 3.0, 3, (0, 1, 0, 1, 0, 1))
    assert np.all(vol.values == 3.0)


def test_voxelise_calls_function_slab_by_slab_above_whole_grid_points(monkeypatch):
    monkeypatch.setattr(dsr.volume, "WHOLE_GRID_POINTS", 5 * 6 * 7 - 1)
    shapes = []

    def f(x, y, z):
        shapes.append(x.shape)
        assert np.all(z == z.flat[0])  # one z per call
        return x

    voxelise(f, (5, 6, 7))
    assert shapes == [(5, 6)] * 7


def test_voxelise_calls_function_once_on_broadcast_axes_up_to_whole_grid_points():
    calls = []

    def f(x, y, z):
        calls.append((x.shape, y.shape, z.shape))
        return x + y + z

    assert 5 * 6 * 7 <= dsr.volume.WHOLE_GRID_POINTS
    vol = voxelise(f, (5, 6, 7))
    assert calls == [((5, 1, 1), (1, 6, 1), (1, 1, 7))]
    assert vol.shape == (5, 6, 7) and vol.values.flags.f_contiguous


def test_voxelise_silences_floating_point_warnings():
    with np.errstate(all="raise"):
        vol = voxelise(lambda x, y, z: np.log(x) / (y - y), 4, dtype=np.float64)
    assert vol.values.dtype == np.float64  # no exception escaped


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_voxelise_dtype(dtype):
    assert voxelise(lambda x, y, z: x, 3, dtype=dtype).dtype == dtype


@pytest.mark.parametrize("dtype", [np.int32, np.float16, complex])
def test_voxelise_rejects_other_dtypes(dtype):
    with pytest.raises(TypeError):
        voxelise(lambda x, y, z: x, 3, dtype=dtype)


@pytest.mark.parametrize("shape", [1, (2, 2), (3, 1, 3), (2, 2, 2, 2)])
def test_voxelise_rejects_bad_shapes(shape):
    with pytest.raises(ValueError, match="shape"):
        voxelise(lambda x, y, z: x, shape)


@pytest.mark.parametrize("domain", [((0, 1), (0, 1)), ((1, 0), (0, 1), (0, 1)),
                                    ((0, 0), (0, 1), (0, 1)), ((0, np.inf), (0, 1), (0, 1))])
def test_voxelise_rejects_bad_domains(domain):
    with pytest.raises(ValueError, match="domain"):
        voxelise(lambda x, y, z: x, 3, domain)


def test_from_function_is_voxelise():
    a = Volume.from_function(lambda x, y, z: x * y - z, 5)
    b = voxelise(lambda x, y, z: x * y - z, 5)
    np.testing.assert_array_equal(a.values, b.values)
    assert a.origin == b.origin and a.spacing == b.spacing


# -- default domain ---------------------------------------------------------------------------------
@pytest.mark.parametrize("n", [2, 20, 41, 60])
def test_default_domain_is_the_same_box_at_every_resolution(n):
    vol = voxelise(lambda x, y, z: x, n)
    np.testing.assert_allclose(vol.bounds, DEFAULT_DOMAIN)
    np.testing.assert_allclose(vol.spacing, [59.0 / (n - 1)] * 3)


def test_default_domain_has_unit_spacing_at_60_and_holds_the_torus():
    vol = voxelise(lambda x, y, z: x, 60)
    assert vol.spacing == (1.0, 1.0, 1.0)
    (x0, x1), (y0, y1), (z0, z1) = DEFAULT_DOMAIN
    # torus a = 12, b = 5 reaches ±17 in x, y and ±5 in z: inside, with a margin
    assert x0 < -17 and x1 > 17 and y0 < -17 and y1 > 17 and z0 < -5 and z1 > 5
