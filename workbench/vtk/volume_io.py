"""Load scanned or simulated scalar volumes into a :class:`dsr.Volume`.

Supported formats
-----------------
=====================  ==========================================  ======================
extension              reader                                      origin / spacing from
=====================  ==========================================  ======================
``.vti``               ``vtkXMLImageDataReader``                   the file
``.vtk``               ``vtkDataSetReader`` (structured points)    the file
``.nrrd``, ``.nhdr``   ``vtkNrrdReader``                           the file (``space
                                                                   directions``/``origin``)
``.mha``, ``.mhd``     ``vtkMetaImageReader``                      the file
``.nii``, ``.nii.gz``  ``vtkNIFTIImageReader``                     the affine (sform/qform)
``.npy``               ``numpy.load`` (no VTK)                     arguments (default 0, 1)
=====================  ==========================================  ======================

Orientation (``orientation="world"``, the default)
--------------------------------------------------
A volume is placed where the file says its voxels are, so that DSR images, picked points and
exported meshes share the coordinates of the user's other data.  NIfTI: the voxel-to-world
affine nibabel calls ``img.affine`` (the sform when ``sform_code > 0``, else the qform when
``qform_code > 0``, else ``pixdim`` scaling; NIfTI-1 headers).  NRRD: ``space directions`` and
``space origin``.  A ``dsr.Volume`` is axis-aligned with positive spacing, so

* an affine that only permutes and flips axes (the usual scanner case, e.g. x running
  right-to-left) is applied exactly: the axes of ``values`` are permuted and flipped;
* an oblique affine is resampled (trilinear) onto an axis-aligned grid covering the scan's
  world bounding box at the finest voxel size; samples outside the scan are NaN (no surface
  there).  Refused before allocating when that grid exceeds :data:`MAX_RESAMPLED`.

``orientation="voxel"`` keeps the file's voxel order instead: ``values[i, j, k]`` is voxel
``(i, j, k)`` of the file (the index order nibabel gives; ``vtkNIFTIImageReader``'s slice
reversal for ``qfac = -1`` is undone), at origin 0 with spacing ``pixdim`` for NIfTI.

Anything that cannot be read – a missing or truncated file, an unknown extension, a dataset that
is not a regular grid, a multi-component (vector, RGB) or 4-D array, fewer than 2 samples along
an axis, non-finite spacing – raises :class:`ga.errors.FormatError` naming the file.
"""

from __future__ import annotations

import gzip
import os
import re
import zlib
from pathlib import Path
from tokenize import TokenError

import numpy as np

from dsr import Volume
from ga.errors import FormatError

from workbench.vtk.volume_headers import (MET_TYPE_BYTES, NRRD_TYPE_BYTES, check_volume_file, read_metaimage_header,
                                           read_nrrd_header)

__all__ = ["load_volume", "VOLUME_EXTENSIONS", "is_volume_path", "nifti_affine", "MAX_RESAMPLED"]

#: Most samples an oblique volume is resampled to (float64 while resampling).
MAX_RESAMPLED = 512 ** 3

VOLUME_EXTENSIONS = (".vti", ".vtk", ".nrrd", ".nhdr", ".mha", ".mhd", ".nii", ".nii.gz", ".npy")


def _extension(path: Path) -> str:
    name = path.name.lower()
    if name.endswith(".nii.gz"):
        return ".nii.gz"
    return path.suffix.lower()


def is_volume_path(path) -> bool:
    """True if ``path`` has one of :data:`VOLUME_EXTENSIONS`."""
    return _extension(Path(path)) in VOLUME_EXTENSIONS


def load_volume(path, *, array_name: str | None = None, origin=None, spacing=None, max_bytes=None,
                orientation: str = "world"):
    """Read a scalar volume file.

    Parameters
    ----------
    path : str or os.PathLike
        One of :data:`VOLUME_EXTENSIONS`.
    array_name : str, optional
        Point array to use when the file holds several (VTK formats); default the active
        scalars.
    origin, spacing : (3,) float, optional
        Override the file's (for ``.npy``, which has none, the defaults are 0 and 1); they
        replace the file's orientation as well.
    orientation : {"world", "voxel"}, default: "world"
        Place the samples by the file's voxel-to-world transform (module notes), or keep the
        file's voxel order.
    max_bytes : workbench.budget.Budget or int, optional
        Memory budget the declared volume must fit (default: a share of available memory);
        checked from the header, with the body's size, before any reader runs.

    Returns
    -------
    dsr.Volume
        ``values`` (nx, ny, nz), x fastest; float32 and float64 are kept, other real types
        become float64.

    Raises
    ------
    ga.errors.FormatError
        For anything that is not a readable 3-D scalar volume.
    FileNotFoundError
        When ``path`` does not exist.
    """
    path = Path(os.fspath(path))
    where = str(path)
    if not path.exists():
        raise FileNotFoundError(f"{where}: no such file")
    if path.is_dir():
        raise FormatError("is a directory; expected a volume file", where)
    ext = _extension(path)
    if ext not in VOLUME_EXTENSIONS:
        raise FormatError(
            f"unknown volume extension {ext!r}; expected one of {', '.join(VOLUME_EXTENSIONS)}", where
        )
    if orientation not in ("world", "voxel"):
        raise ValueError(f"orientation must be 'world' or 'voxel', got {orientation!r}")
    _check_magic(path, ext)
    check_volume_file(path, max_bytes)
    if ext == ".npy":
        values, file_origin, file_spacing = _read_npy(path)
    else:
        values, file_origin, file_spacing = _read_vtk(path, ext, array_name)
        if orientation == "world" and origin is None and spacing is None:
            affine = _file_affine(path, ext)
            if affine is not None:
                values, file_origin, file_spacing = _apply_affine(np.asarray(values), affine, where)
    origin = file_origin if origin is None else origin
    spacing = file_spacing if spacing is None else spacing
    if values.ndim != 3:
        raise FormatError(f"expected a 3-D scalar array, got shape {values.shape}", where)
    if min(values.shape) < 2:
        raise FormatError(f"every axis needs at least 2 samples, got shape {values.shape}", where)
    if not (np.issubdtype(values.dtype, np.number) and not np.iscomplexobj(values)) or values.dtype == bool:
        raise FormatError(f"expected real scalar samples, got dtype {values.dtype}", where)
    try:
        return Volume(values, origin=origin, spacing=spacing)
    except (ValueError, TypeError) as exc:
        raise FormatError(str(exc), where) from None


#: First bytes of files people give by mistake, to say what a file is rather than how a reader
#: choked on it ("pickled data", "XML not well-formed").
_MAGIC = (
    (b"\x89PNG\r\n\x1a\n", "a PNG image"), (b"\xff\xd8\xff", "a JPEG image"),
    (b"GIF8", "a GIF image"), (b"%PDF", "a PDF document"), (b"PK\x03\x04", "a zip archive"),
    (b"\x1f\x8b", "gzip-compressed data"), (b"\x93NUMPY", "a NumPy .npy array"),
    (b"NRRD000", "a NRRD volume"), (b"# vtk DataFile", "a legacy VTK file"),
)

#: What each extension's file must start with (after leading whitespace for XML).
_EXPECTED_MAGIC = {".npy": (b"\x93NUMPY",), ".vti": (b"<?xml", b"<VTKFile"), ".nii.gz": (b"\x1f\x8b",)}


def _check_magic(path: Path, ext: str) -> None:
    expected = _EXPECTED_MAGIC.get(ext)
    if expected is None:
        return
    with open(path, "rb") as fh:
        head = fh.read(64)
    if ext == ".vti":
        head = head.lstrip()
    if not head or any(head.startswith(m) for m in expected):
        return  # an empty file is left to the reader, which says "empty"
    what = next((name for magic, name in _MAGIC if head.startswith(magic)), None)
    if what is None:
        what = "text" if _looks_like_text(head) else "binary data"
        what = f"{what} beginning {head[:12]!r}"
    raise FormatError(f"this is {what}, not a {ext} file", str(path), 1, 1)


def _looks_like_text(head: bytes) -> bool:
    try:
        head.decode("utf-8")
    except UnicodeDecodeError:
        return False
    return b"\x00" not in head


def _one_line(exc: BaseException) -> str:
    return " ".join(str(exc).split()) or type(exc).__name__


def _read_npy(path: Path):
    where = str(path)
    try:
        values = np.load(path, allow_pickle=False, mmap_mode=None)
    except (ValueError, SyntaxError, TokenError, OverflowError, MemoryError) as exc:
        # numpy parses the header with ``ast.literal_eval``: a damaged header can surface as any
        # of the tokenizer's or parser's errors, and a damaged shape as an impossible allocation.
        raise FormatError(f"not a plain .npy array ({_one_line(exc)})", where) from None
    except (OSError, EOFError) as exc:
        raise FormatError(f"cannot read .npy file ({exc})", where) from None
    if not isinstance(values, np.ndarray):
        raise FormatError("not a single .npy array", where)
    if values.dtype.fields is not None:
        raise FormatError(f"structured dtype {values.dtype}; expected real scalars", where)
    if values.ndim == 4 and values.shape[-1] > 1:
        raise FormatError(f"array of shape {values.shape} has {values.shape[-1]} components; "
                          "expected scalars", where)
    return values, (0.0, 0.0, 0.0), (1.0, 1.0, 1.0)


def _header_lines(path: Path, limit: int = 1 << 16) -> bytes:
    """The first bytes of a file, enough for any sane NRRD / MetaImage header."""
    with open(path, "rb") as fh:
        head = fh.read(limit)
    return head


def _check_nrrd(path: Path) -> None:
    """Validate a NRRD header before VTK sees it: ``vtkNrrdReader`` crashes on some bad ones."""
    where = str(path)
    header = read_nrrd_header(path)
    if header.bad_line is not None:
        number, line = header.bad_line
        raise FormatError(f"expected 'field: value', got {line[:40]!r}", where, number, 1)
    fields = header.fields
    for key in ("type", "dimension", "sizes"):
        if key not in fields:
            raise FormatError(f"NRRD header has no '{key}' field", where)
    try:
        dim = int(fields["dimension"][0])
        sizes = [int(v) for v in fields["sizes"][0].split()]
    except ValueError:
        raise FormatError("NRRD 'dimension'/'sizes' must be integers", where, fields["sizes"][1], 1) from None
    if len(sizes) != dim:
        raise FormatError(f"NRRD 'sizes' lists {len(sizes)} numbers for dimension {dim}", where,
                          fields["sizes"][1], 1)
    if dim != 3:
        raise FormatError(f"NRRD array of dimension {dim}; expected a 3-D scalar volume", where,
                          fields["dimension"][1], 1)
    if sizes[0] <= 9:
        # vtkNrrdReader reads a first axis of <= 9 samples as vector components.
        raise FormatError(f"first axis has {sizes[0]} samples; vtkNrrdReader reads an axis of "
                          "<= 9 as vector components, not a scalar volume", where, fields["sizes"][1], 1)
    kind = fields["type"][0].lower()
    if kind not in NRRD_TYPE_BYTES:
        raise FormatError(f"unknown NRRD type {kind!r}", where, fields["type"][1], 1)
    encoding = fields.get("encoding", ("raw", 0))[0].lower()
    if encoding not in ("raw", "ascii", "txt", "text", "gzip", "gz"):
        raise FormatError(f"unsupported NRRD encoding {encoding!r}; expected raw, ascii or gzip",
                          where, fields.get("encoding", ("", 0))[1], 1)
    if "data file" in fields or "datafile" in fields:
        raise FormatError("detached NRRD data files are not supported; use an attached header", where)
    if encoding == "raw":
        need = NRRD_TYPE_BYTES[kind] * int(np.prod(sizes))
        have = path.stat().st_size - header.data_offset
        if have < need:
            raise FormatError(f"truncated NRRD data: {have} bytes, expected {need}", where)


def _check_metaimage(path: Path) -> None:
    """Validate a MetaImage header (``vtkMetaImageReader`` reads short data silently)."""
    where = str(path)
    header = read_metaimage_header(path)
    if header.bad_line is not None:
        number, line = header.bad_line
        raise FormatError(f"expected 'Key = value', got {line[:40]!r}", where, number, 1)
    if header.data_offset is None:
        raise FormatError("MetaImage header has no ElementDataFile line", where)
    fields, offset = header.fields, header.data_offset
    for key in ("NDims", "DimSize", "ElementType"):
        if key not in fields:
            raise FormatError(f"MetaImage header has no '{key}'", where)
    try:
        ndims = int(fields["NDims"][0])
        sizes = [int(v) for v in fields["DimSize"][0].split()]
        channels = int(fields.get("ElementNumberOfChannels", ("1", 0))[0])
    except ValueError:
        raise FormatError("MetaImage NDims/DimSize must be integers", where, fields["DimSize"][1], 1) from None
    if ndims != 3 or len(sizes) != 3:
        raise FormatError(f"MetaImage of {ndims} dimensions; expected a 3-D volume", where,
                          fields["NDims"][1], 1)
    if channels != 1:
        raise FormatError(f"MetaImage has {channels} channels per voxel; expected scalars", where)
    etype = fields["ElementType"][0]
    if etype not in MET_TYPE_BYTES:
        raise FormatError(f"unknown ElementType {etype!r}", where, fields["ElementType"][1], 1)
    need = MET_TYPE_BYTES[etype] * int(np.prod(sizes))
    if fields.get("CompressedData", ("False", 0))[0].lower() == "true":
        try:
            need = int(fields["CompressedDataSize"][0])
        except (KeyError, ValueError):
            raise FormatError("compressed MetaImage without a valid CompressedDataSize", where) from None
    data_file = fields["ElementDataFile"][0]
    if data_file == "LOCAL":
        have = path.stat().st_size - offset
    else:
        target = path.parent / data_file
        if not target.is_file():
            raise FormatError(f"MetaImage data file {data_file!r} not found", where,
                              fields["ElementDataFile"][1], 1)
        have = target.stat().st_size
    if have < need:
        raise FormatError(f"truncated MetaImage data: {have} bytes, expected {need}", where)


_VTK_TYPES = {
    "bit": 0, "unsigned_char": 1, "char": 1, "unsigned_short": 2, "short": 2, "unsigned_int": 4,
    "int": 4, "unsigned_long": 8, "long": 8, "float": 4, "double": 8, "vtktypeint64": 8,
    "vtktypeuint64": 8,
}


def _check_legacy_vtk(path: Path) -> None:
    """Size check for binary legacy files, whose reader fills a short array silently."""
    where = str(path)
    head = _header_lines(path)
    lines = head.split(b"\n")
    if len(lines) < 4 or not lines[0].startswith(b"# vtk DataFile"):
        raise FormatError("not a legacy VTK file (no '# vtk DataFile' line)", where, 1, 1)
    if lines[2].strip().upper() != b"BINARY":
        return  # ASCII: the reader itself reports short data
    offset = 0
    npoints = None
    scalar_bytes = None  # bytes per point of the SCALARS array, once its line is seen
    for raw in lines:
        offset += len(raw) + 1
        words = raw.decode("latin-1").split()
        if not words:
            continue
        key = words[0].upper()
        if key == "DATASET" and len(words) > 1 and words[1].upper() != "STRUCTURED_POINTS":
            raise FormatError(f"legacy VTK {words[1]}, not a regular image grid", where)
        if key == "POINT_DATA" and len(words) > 1:
            npoints = int(words[1]) if words[1].isdigit() else None
        if key == "SCALARS":
            if npoints is None or len(words) < 3 or words[2].lower() not in _VTK_TYPES:
                return
            ncomp = int(words[3]) if len(words) > 3 and words[3].isdigit() else 1
            scalar_bytes = ncomp * _VTK_TYPES[words[2].lower()]
            continue
        if key == "LOOKUP_TABLE" and npoints is not None and scalar_bytes is not None:
            need = npoints * scalar_bytes
            have = path.stat().st_size - offset
            if have < need:
                raise FormatError(f"truncated binary VTK data: {have} bytes, expected {need}", where)
            return


def _check_gzip(path: Path) -> None:
    """Decompress once to check the stream: VTK's gzip reading ignores a damaged trailer."""
    try:
        with gzip.open(path, "rb") as fh:
            while fh.read(1 << 22):
                pass
    except (EOFError, OSError, zlib.error) as exc:
        raise FormatError(f"damaged gzip stream ({exc})", str(path)) from None


def _reader(path: Path, ext: str):
    import vtk

    if ext == ".nii.gz":
        _check_gzip(path)

    if ext == ".vtk":
        _check_legacy_vtk(path)

    if ext in (".nrrd", ".nhdr"):
        _check_nrrd(path)
    elif ext in (".mha", ".mhd"):
        _check_metaimage(path)

    if ext == ".vti":
        reader = vtk.vtkXMLImageDataReader()
    elif ext == ".vtk":
        reader = vtk.vtkDataSetReader()
        reader.ReadAllScalarsOn()
    elif ext in (".nrrd", ".nhdr"):
        reader = vtk.vtkNrrdReader()
    elif ext in (".mha", ".mhd"):
        reader = vtk.vtkMetaImageReader()
    else:
        reader = vtk.vtkNIFTIImageReader()
    if hasattr(reader, "CanReadFile") and ext not in (".vtk", ".vti"):
        if not reader.CanReadFile(str(path)):
            raise FormatError(f"not a readable {ext} file", str(path))
    reader.SetFileName(str(path))
    return reader


def _read_vtk(path: Path, ext: str, array_name):
    # VTK only here: loading a .npy volume (and `workbench render` of an equation file, which
    # asks is_volume_path) must not import VTK or PyVista.
    import pyvista as pv
    import vtk

    from workbench.vtk.bridge import imagedata_to_volume

    where = str(path)
    reader = _reader(path, ext)
    # VTK readers report through the output window, often from internal helper readers, and
    # carry on with partial data: catch every error raised while reading.
    # Errors reach the catcher only while VTK's global warning display is on; another part of
    # the process (a command that silences VTK's X warnings) may have turned it off.
    warnings_were_on = vtk.vtkObject.GetGlobalWarningDisplay()
    vtk.vtkObject.GlobalWarningDisplayOn()
    try:
        with pv.VtkErrorCatcher(raise_errors=True, send_to_logging=False):
            reader.Update()
    except RuntimeError as exc:
        # Keep VTK's message, not its source location and object address ("ERROR: In
        # vtkXMLParser.cxx, line 364 vtkXMLDataParser (0x5612...): "), which change run to run.
        parts = re.split(r"(?:ERROR|Warning):\s*In\s+\S+,\s*line\s+\d+\s+\S+\s+\(0x[0-9a-fA-F]+\):\s*",
                         " ".join(str(exc).split()))
        # "Algorithm vtkX (0x..) returned failure for request: vtkInformation (0x..) ..." is a
        # dump of the pipeline's state: noise to a user.
        parts = [p.split(" Algorithm vtk")[0].strip() for p in parts if not p.strip().startswith("Algorithm vtk")]
        first = "; ".join(dict.fromkeys(p for p in parts if p))
        first = re.sub(r"\s*\(0x[0-9a-fA-F]+\)", "", first)[:300]
        raise FormatError(f"cannot read {ext} file: {first}", where) from None
    finally:
        vtk.vtkObject.SetGlobalWarningDisplay(warnings_were_on)
    data = reader.GetOutputDataObject(0)
    if data is None or not isinstance(data, vtk.vtkImageData):
        kind = type(data).__name__ if data is not None else "nothing"
        raise FormatError(f"{ext} file holds {kind}, not a regular image grid", where)
    grid = pv.wrap(data)
    if grid.n_points == 0:
        raise FormatError(f"empty or unreadable {ext} file", where)
    if ext in (".nii", ".nii.gz"):
        if reader.GetTimeDimension() > 1:
            raise FormatError(
                f"4-D NIfTI image ({reader.GetTimeDimension()} volumes); expected one scalar volume",
                where,
            )
    try:
        volume = imagedata_to_volume(grid, array_name)
    except ValueError as exc:
        raise FormatError(str(exc), where) from None
    values = volume.values
    if ext in (".nii", ".nii.gz") and reader.GetQFac() < 0:
        values = values[:, :, ::-1]  # undo the reader's slice reversal (module notes)
    if ext in (".nii", ".nii.gz"):
        origin = (0.0, 0.0, 0.0)
    else:
        origin = volume.origin
    return np.asarray(values), origin, volume.spacing


# -- orientation -------------------------------------------------------------------------------
def nifti_affine(path) -> np.ndarray | None:
    """The voxel-to-world affine (4, 4) of a NIfTI-1 file, as nibabel's ``img.affine``.

    The sform when ``sform_code > 0``, else the qform when ``qform_code > 0`` (quaternion,
    ``qfac`` from ``pixdim[0]``), else ``diag(pixdim)``.  None for a header that is not
    NIfTI-1 (NIfTI-2: voxel coordinates are kept).
    """
    import gzip
    import struct

    path = Path(path)
    opener = gzip.open if _extension(path) == ".nii.gz" else open
    with opener(path, "rb") as fh:
        head = fh.read(348)
    if len(head) < 348:
        return None
    for endian in "<>":
        if struct.unpack(endian + "i", head[:4])[0] == 348:
            break
    else:
        return None
    pixdim = np.array(struct.unpack(endian + "8f", head[76:108]), np.float64)
    qform_code, sform_code = struct.unpack(endian + "hh", head[252:256])
    if sform_code > 0:
        rows = np.array(struct.unpack(endian + "12f", head[280:328]), np.float64).reshape(3, 4)
        return np.vstack([rows, [0.0, 0.0, 0.0, 1.0]])
    affine = np.eye(4)
    if qform_code > 0:
        b, c, d, qx, qy, qz = struct.unpack(endian + "6f", head[256:280])
        a = np.sqrt(max(0.0, 1.0 - (b * b + c * c + d * d)))
        rot = np.array([
            [a * a + b * b - c * c - d * d, 2 * (b * c - a * d), 2 * (b * d + a * c)],
            [2 * (b * c + a * d), a * a + c * c - b * b - d * d, 2 * (c * d - a * b)],
            [2 * (b * d - a * c), 2 * (c * d + a * b), a * a + d * d - c * c - b * b],
        ])
        qfac = -1.0 if pixdim[0] < 0 else 1.0
        affine[:3, :3] = rot * np.array([pixdim[1], pixdim[2], qfac * pixdim[3]])
        affine[:3, 3] = (qx, qy, qz)
    else:
        affine[:3, :3] = np.diag(pixdim[1:4])
    return affine


def _nrrd_affine(path: Path) -> np.ndarray | None:
    """Affine from ``space directions`` / ``space origin`` of a NRRD header, None without them."""
    fields = {key: value for key, (value, _) in read_nrrd_header(path).fields.items()}
    directions = fields.get("space directions")
    if directions is None:
        return None
    vectors = re.findall(r"\(([^)]*)\)", directions)
    if len(vectors) != 3:
        raise FormatError(f"NRRD 'space directions' needs 3 vectors, got {directions[:60]!r}", str(path))
    try:
        cols = np.array([[float(v) for v in vec.split(",")] for vec in vectors], np.float64).T
        found = re.findall(r"\(([^)]*)\)", fields.get("space origin", ""))
        shift = np.array([float(v) for v in found[0].split(",")]) if found else np.zeros(3)
    except ValueError:
        raise FormatError("NRRD 'space directions'/'space origin' must be numbers", str(path)) from None
    if cols.shape != (3, 3) or shift.shape != (3,) or not np.isfinite(cols).all():
        raise FormatError("NRRD orientation is not a 3-D space", str(path))
    affine = np.eye(4)
    affine[:3, :3] = cols
    affine[:3, 3] = shift
    return affine


def _file_affine(path: Path, ext: str) -> np.ndarray | None:
    if ext in (".nii", ".nii.gz"):
        return nifti_affine(path)
    if ext in (".nrrd", ".nhdr"):
        return _nrrd_affine(path)
    return None  # the other formats are axis-aligned and carry origin/spacing themselves


def _apply_affine(values: np.ndarray, affine: np.ndarray, where: str):
    """``(values, origin, spacing)`` of the axis-aligned volume in world coordinates."""
    m = affine[:3, :3]
    if not np.isfinite(affine).all() or abs(np.linalg.det(m)) < 1e-12 * max(np.abs(m).max(), 1e-300) ** 3:
        raise FormatError("the voxel-to-world transform is singular", where)
    scale = np.abs(m).max()
    big = np.abs(m) > 1e-9 * scale
    if (big.sum(axis=0) == 1).all() and (big.sum(axis=1) == 1).all():
        # A permutation with flips and scaling: exact, a view of the samples.
        axis_of = np.argmax(big, axis=0)  # voxel axis v runs along world axis axis_of[v]
        order = np.argsort(axis_of)  # voxel axis for each world axis
        out = np.transpose(values, order)
        steps = np.array([m[w, order[w]] for w in range(3)])
        flips = tuple(slice(None, None, -1) if s < 0 else slice(None) for s in steps)
        out = out[flips]
        shape = np.array(values.shape)[order]
        first = affine[:3, 3] + np.where(steps < 0, steps * (shape - 1), 0.0)
        return np.asfortranarray(out), tuple(first), tuple(np.abs(steps))
    return _resample(values, affine, where)


def _resample(values: np.ndarray, affine: np.ndarray, where: str):
    from scipy.ndimage import map_coordinates

    shape = np.array(values.shape)
    corners = np.array(np.meshgrid(*[[0, n - 1] for n in shape], indexing="ij")).reshape(3, -1)
    world = affine[:3, :3] @ corners + affine[:3, 3:4]
    lo, hi = world.min(axis=1), world.max(axis=1)
    step = float(np.linalg.norm(affine[:3, :3], axis=0).min())
    dims = np.maximum(2, np.floor((hi - lo) / step + 1e-9).astype(np.int64) + 1)
    if int(np.prod(dims)) > MAX_RESAMPLED:
        raise FormatError(f"oblique volume: resampling it axis-aligned needs {tuple(dims)} samples, "
                          f"more than {MAX_RESAMPLED}; load it with orientation='voxel'", where)
    inverse = np.linalg.inv(affine)
    src = np.asarray(values, np.float64)
    out = np.empty(tuple(dims), np.float64, order="F")
    gx, gy = np.meshgrid(lo[0] + step * np.arange(dims[0]), lo[1] + step * np.arange(dims[1]), indexing="ij")
    for k in range(dims[2]):  # one slab at a time: the coordinates stay small
        pts = np.stack([gx.ravel(), gy.ravel(), np.full(gx.size, lo[2] + step * k), np.ones(gx.size)])
        idx = (inverse @ pts)[:3]
        out[:, :, k] = map_coordinates(src, idx, order=1, mode="constant", cval=np.nan,
                                       prefilter=False).reshape(gx.shape)
    return out, tuple(lo), (step, step, step)
