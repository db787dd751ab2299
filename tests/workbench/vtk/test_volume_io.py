"""workbench.vtk.volume_io.load_volume: every format, axis order, and clean errors for bad files."""

from __future__ import annotations

import gzip
import os

import numpy as np
import pytest
import vtk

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
    nibabel = pytest.importorskip("nibabel")  # in the test extra; skip only without it
    from nibabel.testing import data_path

    path = os.path.join(data_path, "anatomical.nii")
    vol = load_volume(path)
    ref = np.asanyarray(nibabel.load(path).dataobj)
    assert vol.shape == ref.shape == (33, 41, 25)
    np.testing.assert_array_equal(vol.values, ref)  # qfac = -1: slice order restored
    assert vol.spacing == tuple(float(z) for z in nibabel.load(path).header.get_zooms())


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
