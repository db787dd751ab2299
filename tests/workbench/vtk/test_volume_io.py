"""workbench.vtk.volume_io.load_volume: every format, axis order, and clean errors for bad files."""

from __future__ import annotations

import gzip
import os

import numpy as np
import pytest
import vtk

import dsr
from dsr import Volume
from ga.errors import FormatError
from workbench.vtk.volume_io import VOLUME_EXTENSIONS, is_volume_path, load_volume
from workbench.vtk.bridge import volume_to_imagedata

SHAPE = (12, 5, 7)  # distinct sizes: a transposed read cannot pass; first axis > 9 (NRRD rule)
ORIGIN = (1.0, -2.0, 3.5)
SPACING = (0.5, 1.0, 2.0)


@pytest.fixture(scope="module")
def volume():
    rng = np.random.default_rng(7)
    return Volume(rng.random(SHAPE).astype(np.float32), origin=ORIGIN, spacing=SPACING)


def _write(volume: Volume, path: str) -> None:
    grid = volume_to_imagedata(volume)
    ext = ".nii.gz" if path.endswith(".nii.gz") else os.path.splitext(path)[1]
    if ext in (".vti", ".vtk"):
        grid.save(path)
    elif ext in (".mha", ".mhd"):
        writer = vtk.vtkMetaImageWriter()
        writer.SetInputData(grid)
        writer.SetFileName(path)
        writer.Write()
    elif ext == ".nrrd":  # VTK has no NRRD writer: a minimal attached header
        header = (
            "NRRD0004\ntype: float\ndimension: 3\n"
            f"sizes: {' '.join(map(str, volume.shape))}\n"
            f"spacings: {' '.join(map(str, volume.spacing))}\n"
            f"space origin: ({','.join(map(str, volume.origin))})\n"
            "endian: little\nencoding: raw\n\n"
        )
        with open(path, "wb") as fh:
            fh.write(header.encode() + volume.values.ravel(order="F").astype("<f4").tobytes())
    elif ext in (".nii", ".nii.gz"):
        import nibabel

        affine = np.diag([*volume.spacing, 1.0])
        nibabel.save(nibabel.Nifti1Image(np.asarray(volume.values), affine), path)
    elif ext == ".npy":
        np.save(path, volume.values)
    else:  # pragma: no cover
        raise AssertionError(ext)


FORMATS = [".vti", ".vtk", ".mha", ".mhd", ".nrrd", ".nii", ".nii.gz", ".npy"]


@pytest.mark.parametrize("ext", FORMATS)
def test_round_trip_keeps_values_and_axis_order(tmp_path, volume, ext):
    path = str(tmp_path / f"vol{ext}")
    _write(volume, path)
    got = load_volume(path)
    assert got.shape == SHAPE
    np.testing.assert_array_equal(got.values, volume.values)
    assert got.values.flags.f_contiguous
    if ext in (".nii", ".nii.gz"):
        assert got.spacing == SPACING and got.origin == (0.0, 0.0, 0.0)
    elif ext == ".npy":
        assert got.spacing == (1.0, 1.0, 1.0)
    else:
        assert got.spacing == SPACING and got.origin == ORIGIN


def test_npy_origin_and_spacing_from_arguments(tmp_path, volume):
    np.save(tmp_path / "v.npy", np.asarray(volume.values, order="C"))  # C order on disk too
    got = load_volume(tmp_path / "v.npy", origin=ORIGIN, spacing=SPACING)
    assert got.origin == ORIGIN and got.spacing == SPACING
    np.testing.assert_array_equal(got.values, volume.values)
    int_vol = np.arange(24, dtype=np.int16).reshape(2, 3, 4)
    np.save(tmp_path / "i.npy", int_vol)
    assert load_volume(tmp_path / "i.npy").dtype == np.float64


def test_nibabel_shipped_mri_matches_nibabel():
    """The scanned volume of the agreement tests: VTK's reader and nibabel see the same voxels."""
    import nibabel  # in the test extra: a broken install fails here, it does not skip
    from nibabel.testing import data_path

    path = os.path.join(data_path, "anatomical.nii")
    vol = load_volume(path, orientation="voxel")
    ref = np.asanyarray(nibabel.load(path).dataobj)
    assert vol.shape == ref.shape == (33, 41, 25)
    np.testing.assert_array_equal(vol.values, ref)  # qfac = -1: slice order restored
    assert vol.spacing == tuple(float(z) for z in nibabel.load(path).header.get_zooms())
    # In world coordinates (the default) x runs right to left in this file: affine diag(-2, 2, 2).
    affine = nibabel.load(path).affine
    world = load_volume(path)
    np.testing.assert_array_equal(world.values, ref[::-1])
    i, j, k = 5, 17, 9  # voxel (i, j, k) of the file sits at affine @ (i, j, k, 1)
    x, y, z = (affine @ [i, j, k, 1.0])[:3]
    idx = np.rint((np.array([x, y, z]) - world.origin) / world.spacing).astype(int)
    assert world.values[tuple(idx)] == ref[i, j, k]


def test_4d_nifti_is_rejected():
    from nibabel.testing import data_path

    with pytest.raises(FormatError, match="4-D NIfTI"):
        load_volume(os.path.join(data_path, "example4d.nii.gz"))


@pytest.mark.parametrize("ext", [".vti", ".vtk", ".mha", ".nrrd", ".nii.gz", ".npy"])
def test_truncated_files_raise_format_error(tmp_path, volume, ext):
    good = str(tmp_path / f"good{ext}")
    _write(volume, good)
    data = open(good, "rb").read()
    bad = str(tmp_path / f"bad{ext}")
    # Every cut that loses data must be reported (the last byte of legacy .vtk is a newline).
    cuts = sorted(set(np.linspace(0, len(data) - 2, 12).astype(int)))
    for cut in cuts:
        with open(bad, "wb") as fh:
            fh.write(data[:cut])
        with pytest.raises(FormatError) as info:
            load_volume(bad)
        assert str(info.value).startswith(bad), str(info.value)


@pytest.mark.parametrize("ext", [".vti", ".vtk", ".mha", ".nrrd", ".nii", ".npy"])
def test_binary_garbage_raises_format_error(tmp_path, ext):
    rng = np.random.default_rng(3)
    path = tmp_path / f"junk{ext}"
    path.write_bytes(rng.integers(0, 256, 4000, dtype=np.uint8).tobytes())
    with pytest.raises(FormatError):
        load_volume(path)


def test_non_scalar_and_wrong_shape_files(tmp_path):
    import pyvista as pv

    grid = pv.ImageData(dimensions=(4, 4, 4))
    grid.point_data["v"] = np.ones((64, 3))
    grid.save(tmp_path / "vec.vti")
    with pytest.raises(FormatError, match="3 components"):
        load_volume(tmp_path / "vec.vti")
    pv.Sphere().save(tmp_path / "poly.vtk")
    with pytest.raises(FormatError, match="not a regular image grid"):
        load_volume(tmp_path / "poly.vtk")
    np.save(tmp_path / "flat.npy", np.zeros((4, 4)))
    with pytest.raises(FormatError, match="3-D"):
        load_volume(tmp_path / "flat.npy")
    np.save(tmp_path / "thin.npy", np.zeros((4, 1, 4)))
    with pytest.raises(FormatError, match="at least 2"):
        load_volume(tmp_path / "thin.npy")
    np.save(tmp_path / "cplx.npy", np.zeros((3, 3, 3), complex))
    with pytest.raises(FormatError, match="real"):
        load_volume(tmp_path / "cplx.npy")
    np.save(tmp_path / "obj.npy", np.array([None, 1], dtype=object), allow_pickle=True)
    with pytest.raises(FormatError, match="plain .npy"):
        load_volume(tmp_path / "obj.npy")
    np.save(tmp_path / "rgb.npy", np.zeros((3, 3, 3, 3)))
    with pytest.raises(FormatError, match="components"):
        load_volume(tmp_path / "rgb.npy")
    (tmp_path / "small.nrrd").write_bytes(
        b"NRRD0004\ntype: float\ndimension: 3\nsizes: 3 4 5\nencoding: raw\n\n" + bytes(240)
    )
    with pytest.raises(FormatError, match="vector components"):
        load_volume(tmp_path / "small.nrrd")
    (tmp_path / "nosizes.nrrd").write_bytes(b"NRRD0004\ntype: float\ndimension: 3\n\n")
    with pytest.raises(FormatError, match="no 'sizes'"):
        load_volume(tmp_path / "nosizes.nrrd")  # vtkNrrdReader itself would crash here


def test_path_errors(tmp_path):
    with pytest.raises(FileNotFoundError):
        load_volume(tmp_path / "missing.vti")
    (tmp_path / "x.txt").write_text("hello")
    with pytest.raises(FormatError, match="unknown volume extension"):
        load_volume(tmp_path / "x.txt")
    with pytest.raises(FormatError, match="directory"):
        load_volume(tmp_path)
    gz = tmp_path / "bad.nii.gz"
    gz.write_bytes(gzip.compress(b"not a nifti header" * 30))
    with pytest.raises(FormatError):
        load_volume(gz)


def test_extension_helper():
    assert all(is_volume_path(f"a{e}") for e in VOLUME_EXTENSIONS)
    assert is_volume_path("A.NII.GZ") and not is_volume_path("eq.txt")


def _world_field(points: np.ndarray) -> np.ndarray:
    """A smooth field of world position: a sphere of radius 9 about (4, -3, 7), plus a slope."""
    c = np.array([4.0, -3.0, 7.0])
    return np.linalg.norm(points - c, axis=-1) - 9.0 + 0.05 * points[..., 0]


def _oblique_nifti(path, affine, shape=(30, 34, 28)):
    import nibabel

    idx = np.stack(np.meshgrid(*[np.arange(n) for n in shape], indexing="ij"), axis=-1).astype(float)
    world = idx @ affine[:3, :3].T + affine[:3, 3]
    nibabel.save(nibabel.Nifti1Image(_world_field(world).astype(np.float32), affine), str(path))


def _rotation(axis, degrees):
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    t = np.radians(degrees)
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + np.sin(t) * k + (1 - np.cos(t)) * k @ k


def test_oblique_nifti_is_resampled_into_world_coordinates(tmp_path):
    nibabel = pytest.importorskip("nibabel")
    affine = np.eye(4)
    affine[:3, :3] = _rotation((1, 2, 0.5), 35.0) @ np.diag([0.9, 0.8, 1.1])
    affine[:3, 3] = (-10.0, -16.0, -6.0)
    path = tmp_path / "oblique.nii.gz"
    _oblique_nifti(path, affine)
    from workbench.vtk.volume_io import nifti_affine

    np.testing.assert_allclose(nifti_affine(path), nibabel.load(str(path)).affine, atol=1e-6)
    vol = load_volume(path)
    assert vol.spacing == pytest.approx((0.8, 0.8, 0.8))
    values = np.asarray(vol.values)
    pts = np.stack(np.meshgrid(*[o + s * np.arange(n) for o, s, n in zip(vol.origin, vol.spacing, vol.shape)],
                               indexing="ij"), axis=-1)
    inside = np.isfinite(values)
    assert 0.3 < inside.mean() < 0.9  # the scan's rotated box within its world bounding box
    # Trilinear resampling of a smooth field: its error is ~h²·curvature (about 0.01 here); a
    # voxel of misplacement would be ~1.
    err = np.abs(values[inside] - _world_field(pts[inside]))
    assert np.median(err) < 0.03 and np.percentile(err, 99) < 0.1, (np.median(err), err.max())
    # The surface comes out where the user's data has it: DSR hits lie on the world sphere.
    res = dsr.render(vol, dsr.auto_camera(vol, 0.0, width=64, height=64), iso=0.0, outputs="depth")
    hits = res.world_points()[np.isfinite(res.depth)]
    assert len(hits) > 300
    assert np.abs(_world_field(hits)).max() < 0.1


def test_axis_aligned_flipped_nifti_is_exact_and_voxel_keeps_the_file_order(tmp_path):
    pytest.importorskip("nibabel")
    affine = np.array([[0.0, 0.0, -1.5, 20.0], [2.0, 0.0, 0.0, -30.0], [0.0, -1.0, 0.0, 12.0],
                       [0.0, 0.0, 0.0, 1.0]])  # world x = -k, y = i, z = -j
    path = tmp_path / "permuted.nii"
    shape = (12, 10, 14)
    _oblique_nifti(path, affine, shape)
    vol = load_volume(path)
    assert vol.shape == (14, 12, 10) and vol.spacing == (1.5, 2.0, 1.0)
    pts = np.stack(np.meshgrid(*[o + s * np.arange(n) for o, s, n in zip(vol.origin, vol.spacing, vol.shape)],
                               indexing="ij"), axis=-1)
    np.testing.assert_allclose(vol.values, _world_field(pts), atol=1e-4)
    raw = load_volume(path, orientation="voxel")
    assert raw.shape == shape and raw.origin == (0.0, 0.0, 0.0)


def test_nrrd_space_directions_place_the_volume(tmp_path):
    directions = np.array([[0.0, 1.25, 0.0], [-0.5, 0.0, 0.0], [0.0, 0.0, 2.0]])  # columns: i, j, k
    origin = np.array([3.0, 1.0, -4.0])
    shape = (11, 12, 6)
    idx = np.stack(np.meshgrid(*[np.arange(n) for n in shape], indexing="ij"), axis=-1).astype(float)
    world = idx @ directions + origin  # row vectors: point = i·d_i + j·d_j + k·d_k + origin
    data = _world_field(world).astype("<f4")
    vecs = " ".join("(" + ",".join(repr(float(v)) for v in row) + ")" for row in directions)
    header = ("NRRD0004\ntype: float\ndimension: 3\nspace: right-anterior-superior\n"
              f"sizes: {' '.join(map(str, shape))}\nspace directions: {vecs}\n"
              f"space origin: ({','.join(map(repr, map(float, origin)))})\nendian: little\nencoding: raw\n\n")
    path = tmp_path / "oriented.nrrd"
    path.write_bytes(header.encode() + data.ravel(order="F").tobytes())
    vol = load_volume(path)
    assert vol.spacing == (0.5, 1.25, 2.0)
    pts = np.stack(np.meshgrid(*[o + s * np.arange(n) for o, s, n in zip(vol.origin, vol.spacing, vol.shape)],
                               indexing="ij"), axis=-1)
    np.testing.assert_allclose(vol.values, _world_field(pts), atol=1e-4)


def test_orientation_argument_is_checked(tmp_path, volume):
    path = str(tmp_path / "v.vti")
    _write(volume, path)
    with pytest.raises(ValueError, match="orientation"):
        load_volume(path, orientation="scanner")
