"""Volume files checked from their headers before any reader runs.

VTK's readers trust a file's header: ``vtkNrrdReader`` on an ascii or gzip NRRD, ``vtkXMLImageDataReader``
on an ascii ``.vti`` and ``vtkMetaImageReader`` on a compressed ``.mha`` that declare 2000³ samples
over a few bytes of body allocate what the header says and abort the whole process
(``std::bad_alloc``, exit 134); a compressed ``.mha`` declaring 1000³ over 72 bytes renders whatever
was in the allocation.  :func:`check_volume_file` reads only the header and streams the body
(never holding more than a block of it) to check, for every format and encoding,

* the declared size against the memory budget (:class:`workbench.budget.Budget`), and
* the declared size against the bytes (or, for ascii, the numbers) actually present,

so that a reader is called only on a file it can read.  It also keeps VTK's own log (which
prints several coloured lines for an empty or hostile ``.vti``) off the terminal: the loader
reports VTK's errors as one line (``WORKBENCH_TRACEBACK=1`` lets the log through).

Formats: ``.npy`` (numpy header), ``.nrrd`` / ``.nhdr`` (raw, ascii, gzip), ``.mha`` / ``.mhd``
(raw, zlib), ``.vti`` (ascii, base64 binary, raw or base64 appended, zlib-compressed or not),
``.vtk`` legacy (binary or ascii), ``.nii`` / ``.nii.gz`` (the 348-byte header).
"""

from __future__ import annotations

import base64
import gzip
import math
import os
import re
import struct
import zlib
from dataclasses import dataclass
from pathlib import Path

from ga.errors import FormatError

from workbench.budget import Budget

__all__ = ["check_volume_file", "declared_volume", "data_files", "NrrdHeader", "read_nrrd_header",
           "MetaImageHeader", "read_metaimage_header", "NRRD_TYPE_BYTES", "MET_TYPE_BYTES"]

_BLOCK = 1 << 20

#: Bytes per sample of each NRRD ``type`` spelling.
NRRD_TYPE_BYTES = {
    "signed char": 1, "int8": 1, "int8_t": 1, "uchar": 1, "unsigned char": 1, "uint8": 1, "uint8_t": 1,
    "short": 2, "short int": 2, "signed short": 2, "signed short int": 2, "int16": 2, "int16_t": 2,
    "ushort": 2, "unsigned short": 2, "unsigned short int": 2, "uint16": 2, "uint16_t": 2, "int": 4,
    "signed int": 4, "int32": 4, "int32_t": 4, "uint": 4, "unsigned int": 4, "uint32": 4, "uint32_t": 4,
    "longlong": 8, "long long": 8, "long long int": 8, "signed long long": 8, "signed long long int": 8,
    "int64": 8, "int64_t": 8, "ulonglong": 8, "unsigned long long": 8, "unsigned long long int": 8,
    "uint64": 8, "uint64_t": 8, "float": 4, "double": 8,
}
#: Bytes per sample of each MetaImage ``ElementType``.
MET_TYPE_BYTES = {"MET_CHAR": 1, "MET_UCHAR": 1, "MET_SHORT": 2, "MET_USHORT": 2, "MET_INT": 4, "MET_UINT": 4,
              "MET_LONG": 4, "MET_ULONG": 4, "MET_LONG_LONG": 8, "MET_ULONG_LONG": 8, "MET_FLOAT": 4,
              "MET_DOUBLE": 8}
_VTK_BYTES = {"int8": 1, "uint8": 1, "int16": 2, "uint16": 2, "int32": 4, "uint32": 4, "int64": 8,
              "uint64": 8, "float32": 4, "float64": 8, "bit": 1, "unsigned_char": 1, "char": 1,
              "unsigned_short": 2, "short": 2, "unsigned_int": 4, "int": 4, "unsigned_long": 8, "long": 8,
              "float": 4, "double": 8, "vtktypeint64": 8, "vtktypeuint64": 8}
_NIFTI_BYTES = {2: 1, 4: 2, 8: 4, 16: 4, 64: 8, 256: 1, 512: 2, 768: 4, 1024: 8, 1280: 8}


def _extension(path: Path) -> str:
    name = path.name.lower()
    return ".nii.gz" if name.endswith(".nii.gz") else path.suffix.lower()


def check_volume_file(path, budget: Budget | int | None = None) -> tuple[int, int] | None:
    """Check a volume file's declared size against ``budget`` and against its body.

    Parameters
    ----------
    path : str or os.PathLike
        A volume file (see :data:`workbench.vtk.volume_io.VOLUME_EXTENSIONS`).
    budget : Budget, int or None
        The memory limit (bytes if an int; ``None``: the default share of available memory).

    Returns
    -------
    (voxels, bytes_per_voxel) or None
        What the header declares (``None`` when the format's header says nothing checkable,
        e.g. a legacy ascii ``.vtk`` whose reader checks itself).

    Raises
    ------
    ga.errors.FormatError
        Header unreadable, or fewer bytes / numbers than it declares (naming file, line, column).
    workbench.errors.WorkbenchError
        The declared volume does not fit the budget.
    """
    path = Path(os.fspath(path))
    if not isinstance(budget, Budget):
        budget = Budget.from_option(budget)
    ext = _extension(path)
    if ext not in (".npy",):
        _quiet_vtk_log()
    declared = declared_volume(path)
    if declared is None:
        return None
    voxels, itemsize = declared[:2]
    # The reader's array and the float copy the renderer works on.
    budget.check(voxels * (itemsize + 8), f"{path}: the volume it declares ({voxels:,} samples of {itemsize} bytes)",
                 "use a smaller volume")
    declared[2]()  # the body: only once the size is known to be affordable
    return voxels, itemsize


def data_files(path) -> list[str]:
    """The files a volume header reads its samples from (``.mhd`` ElementDataFile, ``.nhdr``
    data file), so that no output replaces them; empty for anything else or unreadable."""
    path = Path(os.fspath(path))
    ext = _extension(path)
    if ext not in (".mha", ".mhd", ".nrrd", ".nhdr") or not path.is_file():
        return []
    try:
        with open(path, "rb") as fh:
            head = fh.read(1 << 16)
    except OSError:
        return []
    names = []
    if ext in (".mha", ".mhd"):
        match = re.search(rb"^\s*ElementDataFile\s*=\s*(.+?)\s*$", head, re.MULTILINE)
        if match and match.group(1) not in (b"LOCAL", b"LIST") and not match.group(1).startswith(b"LIST"):
            names = [match.group(1)]
    else:
        end = head.find(b"\n\n")
        header = head if end < 0 else head[:end]
        match = re.search(rb"^data ?file:\s*(.+?)\s*$", header, re.MULTILINE | re.IGNORECASE)
        if match and not match.group(1).upper().startswith(b"LIST"):
            names = [match.group(1).split()[0]]
    return [str(path.parent / n.decode("latin-1")) for n in names]


def declared_volume(path: Path):
    """``(voxels, bytes_per_voxel, check_body)`` from the header, or None (see module notes)."""
    ext = _extension(path)
    where = str(path)
    size = path.stat().st_size
    if size == 0:
        raise FormatError("empty file; expected a volume", where)
    with open(path, "rb") as fh:
        head = fh.read(64)
    # A file that is not what its extension says is the loader's to name ("this is a PNG image").
    magic = {".npy": (b"\x93NUMPY",), ".vti": (b"<?xml", b"<VTKFile"), ".nrrd": (b"NRRD",), ".nhdr": (b"NRRD",),
             ".nii.gz": (b"\x1f\x8b",)}.get(ext)
    if magic is not None and not head.lstrip().startswith(magic):
        return None
    if ext == ".npy":
        return _npy(path)
    if ext in (".nrrd", ".nhdr"):
        return _nrrd(path)
    if ext in (".mha", ".mhd"):
        return _metaimage(path)
    if ext == ".vti":
        return _vti(path)
    if ext == ".vtk":
        return _legacy(path)
    if ext in (".nii", ".nii.gz"):
        return _nifti(path, ext)
    return None


def _quiet_vtk_log() -> None:
    # vtkLogger writes its own coloured lines to stderr besides the output window that the
    # loader catches; WORKBENCH_TRACEBACK=1 keeps them for debugging.
    if os.environ.get("WORKBENCH_TRACEBACK"):
        return
    try:
        from vtkmodules.vtkCommonCore import vtkLogger
    except ImportError:  # pragma: no cover - VTK is a dependency
        return
    vtkLogger.SetStderrVerbosity(vtkLogger.VERBOSITY_OFF)


def _product(sizes, where, line=None) -> int:
    if any(n < 1 for n in sizes):
        raise FormatError(f"sizes must be positive, got {' '.join(map(str, sizes))}", where, line, 1 if line else None)
    return math.prod(sizes)


def _short(have, need, what, where) -> FormatError:
    return FormatError(f"the header declares {need:,} {what} but the file holds only {have:,}", where)


# -- streams of the body ----------------------------------------------------------------------
def _inflated_bytes(chunks, limit: int, where: str, kind: str, wbits: int) -> int:
    """Bytes a zlib/gzip stream inflates to, counting without keeping more than a block."""
    d = zlib.decompressobj(wbits)
    total = 0
    try:
        for chunk in chunks:
            while chunk and total <= limit:
                out = d.decompress(chunk, _BLOCK)
                total += len(out)
                chunk = d.unconsumed_tail
            if total > limit or d.eof:
                break
        if total <= limit and not d.eof:
            total += len(d.flush())
    except zlib.error as exc:
        raise FormatError(f"damaged {kind} data ({exc})", where) from None
    return total


def _file_chunks(path: Path, offset: int, length: int | None = None):
    with open(path, "rb") as fh:
        fh.seek(offset)
        left = math.inf if length is None else length
        while left > 0:
            chunk = fh.read(int(min(_BLOCK, left)))
            if not chunk:
                return
            left -= len(chunk)
            yield chunk


def _count_numbers(chunks, limit: int) -> int:
    """Whitespace-separated tokens in a stream, counting up to ``limit`` + 1."""
    count = 0
    carry = b""
    for chunk in chunks:
        data = carry + chunk
        parts = data.split()
        if parts and not data[-1:].isspace():
            carry = parts.pop()
        else:
            carry = b""
        count += len(parts)
        if count > limit:
            return count
    return count + (1 if carry.strip() else 0)


# -- the header parsers (the size check here and the loader's format check share them) ---------
#: Bytes read for a NRRD or MetaImage header: enough for any sane one.
HEADER_WINDOW = 1 << 16


@dataclass(frozen=True)
class NrrdHeader:
    """The fields of a NRRD header, as :func:`read_nrrd_header` found them.

    Attributes
    ----------
    fields : dict
        ``field`` (lower case) -> ``(value, line)``, 1-based line numbers; comments and
        ``key:=value`` lines are left out.
    data_offset : int
        Byte offset of the body (after the blank line).
    bad_line : (int, str) or None
        The first line that is not ``field: value`` (number, text), for a strict check.
    """

    fields: dict
    data_offset: int
    bad_line: tuple | None


def read_nrrd_header(path) -> NrrdHeader:
    """Parse the header of a NRRD file (the first :data:`HEADER_WINDOW` bytes).

    Raises
    ------
    ga.errors.FormatError
        No ``NRRD000x`` magic, or no blank line before the data.
    """
    path = Path(os.fspath(path))
    where = str(path)
    with open(path, "rb") as fh:
        head = fh.read(HEADER_WINDOW)
    if not head.startswith(b"NRRD"):
        raise FormatError("not a NRRD file (no 'NRRD000x' magic)", where, 1, 1)
    end = head.find(b"\n\n")
    if end < 0:
        raise FormatError("truncated NRRD header (no blank line before the data)", where)
    fields, bad = {}, None
    for number, raw in enumerate(head[:end].split(b"\n")[1:], start=2):
        line = raw.decode("latin-1").rstrip("\r")
        if not line or line.startswith("#") or ":=" in line:
            continue
        if ": " not in line:
            bad = bad or (number, line)
            continue
        key, value = line.split(": ", 1)
        fields[key.strip().lower()] = (value.strip(), number)
    return NrrdHeader(fields, end + 2, bad)


@dataclass(frozen=True)
class MetaImageHeader:
    """The fields of a MetaImage header, as :func:`read_metaimage_header` found them.

    Attributes
    ----------
    fields : dict
        ``Key`` (as spelt) -> ``(value, line)``, up to and including ``ElementDataFile``.
    data_offset : int or None
        Byte offset of the body after the ``ElementDataFile`` line; None without that line.
    bad_line : (int, str) or None
        The first line that is not ``Key = value`` (number, text), for a strict check.
    """

    fields: dict
    data_offset: int | None
    bad_line: tuple | None


def read_metaimage_header(path) -> MetaImageHeader:
    """Parse the header of a ``.mha`` / ``.mhd`` file (the first :data:`HEADER_WINDOW` bytes)."""
    path = Path(os.fspath(path))
    with open(path, "rb") as fh:
        head = fh.read(HEADER_WINDOW)
    fields, bad = {}, None
    offset = 0
    for number, raw in enumerate(head.split(b"\n"), start=1):
        offset += len(raw) + 1
        line = raw.decode("latin-1").strip()
        if not line:
            continue
        if "=" not in line:
            bad = bad or (number, line)
            continue
        key, value = (part.strip() for part in line.split("=", 1))
        fields[key] = (value, number)
        if key == "ElementDataFile":
            return MetaImageHeader(fields, offset, bad)
    return MetaImageHeader(fields, None, bad)


# -- formats ----------------------------------------------------------------------------------
def _npy(path: Path):
    import numpy as np

    where = str(path)
    with open(path, "rb") as fh:
        try:
            version = np.lib.format.read_magic(fh)
            if version == (1, 0):
                shape, _, dtype = np.lib.format.read_array_header_1_0(fh)
            else:
                shape, _, dtype = np.lib.format.read_array_header_2_0(fh)
        except Exception as exc:  # noqa: BLE001 - numpy raises many kinds on a damaged header
            raise FormatError(f"not a plain .npy array ({' '.join(str(exc).split())})", where) from None
        offset = fh.tell()
        voxels = math.prod(shape) if shape else 1
        itemsize = max(1, dtype.itemsize)


    def body():
        have = max(0, path.stat().st_size - offset)
        if have < voxels * itemsize:
            raise _short(have, voxels * itemsize, "bytes of data", where)

    return voxels, itemsize, body


def _nrrd(path: Path):
    where = str(path)
    header = read_nrrd_header(path)
    fields = header.fields
    if "sizes" not in fields or "type" not in fields:
        return None  # the loader's own header check names what is missing
    try:
        sizes = [int(v) for v in fields["sizes"][0].split()]
    except ValueError:
        raise FormatError("NRRD 'sizes' must be integers", where, fields["sizes"][1], 1) from None
    voxels = _product(sizes, where, fields["sizes"][1])
    itemsize = NRRD_TYPE_BYTES.get(fields["type"][0].lower())
    if itemsize is None:
        return None
    encoding = fields.get("encoding", ("raw", 0))[0].lower()
    offset = header.data_offset
    need = voxels * itemsize

    def body():
        if "data file" in fields or "datafile" in fields:
            return  # refused by the loader's check
        if encoding == "raw":
            have = max(0, path.stat().st_size - offset)
            if have < need:
                raise _short(have, need, "bytes of data", where)
        elif encoding in ("gzip", "gz"):
            have = _inflated_bytes(_file_chunks(path, offset), need, where, "gzip", 16 + zlib.MAX_WBITS)
            if have < need:
                raise _short(have, need, "bytes of data (inflated)", where)
        elif encoding in ("ascii", "txt", "text"):
            have = _count_numbers(_file_chunks(path, offset), voxels)
            if have < voxels:
                raise _short(have, voxels, "numbers", where)

    return voxels, itemsize, body


def _metaimage(path: Path):
    where = str(path)
    header = read_metaimage_header(path)
    if header.data_offset is None:
        return None  # the loader's check says the ElementDataFile line is missing
    fields, offset = header.fields, header.data_offset
    if "DimSize" not in fields or "ElementType" not in fields:
        return None
    try:
        sizes = [int(v) for v in fields["DimSize"][0].split()]
        channels = int(fields.get("ElementNumberOfChannels", ("1", 0))[0])
    except ValueError:
        raise FormatError("MetaImage DimSize must be integers", where, fields["DimSize"][1], 1) from None
    voxels = _product(sizes, where, fields["DimSize"][1])
    itemsize = MET_TYPE_BYTES.get(fields["ElementType"][0])
    if itemsize is None:
        return None
    itemsize *= max(1, channels)
    need = voxels * itemsize
    compressed = fields.get("CompressedData", ("False", 0))[0].lower() == "true"
    data_file = fields["ElementDataFile"][0]

    def body():
        if data_file == "LOCAL":
            source, start = path, offset
        else:
            source, start = path.parent / data_file, 0
            if not source.is_file():
                return  # the loader's check names the missing data file
        if compressed:
            have = _inflated_bytes(_file_chunks(source, start), need, where, "zlib", zlib.MAX_WBITS)
            if have < need:
                raise _short(have, need, "bytes of data (inflated)", where)
        else:
            have = max(0, source.stat().st_size - start)
            if have < need:
                raise _short(have, need, "bytes of data", where)

    return voxels, itemsize, body


_ATTR = re.compile(rb'([A-Za-z_]+)\s*=\s*"([^"]*)"')


def _vti(path: Path):
    """Header of a VTK XML image: WholeExtent, the point arrays, their format and compression."""
    where = str(path)
    size = path.stat().st_size
    with open(path, "rb") as fh:
        head = fh.read(min(size, 1 << 20))
    appended_at = head.find(b"<AppendedData")
    text = head if appended_at < 0 else head[:appended_at]
    vtkfile = re.search(rb"<VTKFile\b([^>]*)>", text)
    image = re.search(rb"<ImageData\b([^>]*)>", text)
    if vtkfile is None or image is None:
        return None  # declares no size: the reader's own parse error is the message
    attrs = dict(_ATTR.findall(vtkfile.group(1)))
    if attrs.get(b"type", b"ImageData") != b"ImageData":
        raise FormatError(f"VTK XML file of type {attrs[b'type'].decode('latin-1')!r}, not ImageData", where)
    compressed = b"compressor" in attrs and attrs[b"compressor"].strip() != b""
    header_bytes = 8 if attrs.get(b"header_type", b"UInt32") == b"UInt64" else 4
    extent_text = dict(_ATTR.findall(image.group(1))).get(b"WholeExtent", b"")
    line = text.count(b"\n", 0, image.start()) + 1
    try:
        e = [int(v) for v in extent_text.split()]
    except ValueError:
        e = []
    if len(e) != 6:
        raise FormatError(f"<ImageData> WholeExtent must be 6 integers, got {extent_text.decode('latin-1')!r}",
                          where, line, 1)
    sizes = [e[1] - e[0] + 1, e[3] - e[2] + 1, e[5] - e[4] + 1]
    voxels = _product(sizes, where, line)
    arrays = []
    for match in re.finditer(rb"<DataArray\b([^>]*)>", text):
        a = dict(_ATTR.findall(match.group(1)))
        arrays.append((a, match.end(), text.count(b"\n", 0, match.start()) + 1))
    if not arrays:
        return voxels, 8, lambda: None  # nothing to read: the reader reports "no point data"
    itemsize = max(_VTK_BYTES.get(a.get(b"type", b"float64").decode("latin-1").lower(), 8)
                   * max(1, int(a.get(b"NumberOfComponents", b"1") or 1)) for a, _, _ in arrays)

    def body():
        data = None
        for a, start, line in arrays:
            kind = _VTK_BYTES.get(a.get(b"type", b"float64").decode("latin-1").lower(), 8)
            comps = max(1, int(a.get(b"NumberOfComponents", b"1") or 1))
            n = voxels * comps
            fmt = a.get(b"format", b"ascii")
            if fmt == b"ascii":
                stop = head.find(b"</DataArray>", start)
                chunks = [head[start:stop]] if stop >= 0 else _file_chunks(path, start)
                have = _count_numbers(chunks, n)
                if have < n:
                    raise FormatError(f"the header declares {voxels:,} points ({n:,} numbers) but the array "
                                      f"holds only {have:,}", where, line, 1)
            elif fmt == b"binary":
                stop = head.find(b"<", start)
                if stop < 0 and len(head) < size:
                    return  # a body longer than the header window: large enough to be real
                encoded = head[start:stop if stop >= 0 else len(head)].strip()
                _check_binary(encoded, n * kind, compressed, header_bytes, where, line)
            elif fmt == b"appended":
                if appended_at < 0:
                    raise FormatError("an appended DataArray but no <AppendedData> section", where, line, 1)
                if data is None:
                    data = _appended(path, head, appended_at, where)
                offset = int(a.get(b"offset", b"0") or 0)
                _check_appended(data, offset, n * kind, compressed, header_bytes, where, line)

    return voxels, itemsize, body


def _appended(path: Path, head: bytes, at: int, where: str):
    tag_end = head.find(b">", at)
    marker = head.find(b"_", tag_end)
    if tag_end < 0 or marker < 0:
        raise FormatError("truncated <AppendedData> section", where)
    encoding = dict(_ATTR.findall(head[at:tag_end])).get(b"encoding", b"raw")
    return path, marker + 1, encoding


def _read_at(path: Path, offset: int, length: int) -> bytes:
    with open(path, "rb") as fh:
        fh.seek(offset)
        return fh.read(length)


def _block_header(raw: bytes, header_bytes: int, where: str, line: int):
    code = "<Q" if header_bytes == 8 else "<I"
    if len(raw) < 3 * header_bytes:
        raise FormatError("truncated compressed-block header", where, line, 1)
    nblocks, block, last = (struct.unpack_from(code, raw, k * header_bytes)[0] for k in range(3))
    return nblocks, block, last


def _check_binary(encoded: bytes, need: int, compressed: bool, header_bytes: int, where: str, line: int):
    """Inline base64 data: its length (uncompressed) or its block header (zlib, which VTK encodes
    as a base64 block of its own, 4 characters per 3 bytes: the first ``4 * header_bytes``
    characters hold the three counts)."""
    if not compressed:
        have = max(0, len(encoded.rstrip(b"=")) * 3 // 4 - header_bytes)
        if have < need:
            raise FormatError(f"the header declares {need:,} bytes of data but the array holds {have:,}",
                              where, line, 1)
        return
    try:
        head = base64.b64decode(encoded[:4 * header_bytes])
    except ValueError as exc:  # binascii.Error is a ValueError
        raise FormatError(f"damaged base64 data ({exc})", where, line, 1) from None
    nblocks, block, last = _block_header(head, header_bytes, where, line)
    _check_blocks(nblocks, block, last, need, where, line)
    _check_packed_base64(encoded, nblocks, header_bytes, where, line)


def _check_packed_base64(encoded: bytes, nblocks: int, header_bytes: int, where: str, line: int):
    """zlib blocks in base64: the block table's compressed sizes against the characters present."""
    if nblocks >= 1 << 24:
        raise FormatError(f"implausible compressed-block count {nblocks:,}", where, line, 1)
    table_chars = 4 * math.ceil((3 + nblocks) * header_bytes / 3)
    try:
        table = base64.b64decode(encoded[:table_chars])
    except ValueError as exc:
        raise FormatError(f"damaged base64 data ({exc})", where, line, 1) from None
    if len(table) < (3 + nblocks) * header_bytes:
        raise FormatError("truncated compressed-block table", where, line, 1)
    code = "<Q" if header_bytes == 8 else "<I"
    packed = sum(struct.unpack_from(code, table, (3 + k) * header_bytes)[0] for k in range(nblocks))
    have = len(encoded[table_chars:].split(b"<")[0].strip().rstrip(b"=")) * 3 // 4
    if have < packed:
        raise FormatError(f"the compressed blocks declare {packed:,} bytes but the file holds about {have:,}",
                          where, line, 1)


def _check_blocks(nblocks, block, last, need, where, line):
    total = (nblocks - 1) * block + (last or block) if nblocks else 0
    if total < need:
        raise FormatError(f"the header declares {need:,} bytes of data but its compressed blocks hold "
                          f"{total:,}", where, line, 1)


def _check_appended(data, offset: int, need: int, compressed: bool, header_bytes: int, where: str, line: int):
    path, start, encoding = data
    size = path.stat().st_size
    if encoding == b"raw":
        raw = _read_at(path, start + offset, 3 * header_bytes)
        if compressed:
            nblocks, block, last = _block_header(raw, header_bytes, where, line)
            _check_blocks(nblocks, block, last, need, where, line)
            sizes_at = start + offset + 3 * header_bytes
            table = _read_at(path, sizes_at, nblocks * header_bytes) if nblocks < 1 << 24 else b""
            if len(table) < nblocks * header_bytes:
                raise FormatError("truncated compressed-block table", where, line, 1)
            code = "<Q" if header_bytes == 8 else "<I"
            packed = sum(struct.unpack_from(code, table, k * header_bytes)[0] for k in range(nblocks))
            have = size - sizes_at - nblocks * header_bytes
            if have < packed:
                raise FormatError(f"the compressed blocks declare {packed:,} bytes but the file holds {have:,}",
                                  where, line, 1)
        else:
            have = max(0, size - (start + offset) - header_bytes)
            if have < need:
                raise FormatError(f"the header declares {need:,} bytes of data but the file holds {have:,}",
                                  where, line, 1)
        return
    # base64 appended data: 4 characters per 3 bytes
    if compressed:
        encoded = _read_at(path, start + offset, 4 * header_bytes)
        try:
            nblocks, block, last = _block_header(base64.b64decode(encoded), header_bytes, where, line)
        except ValueError as exc:
            raise FormatError(f"damaged base64 data ({exc})", where, line, 1) from None
        _check_blocks(nblocks, block, last, need, where, line)
        table_chars = 4 * math.ceil((3 + min(nblocks, 1 << 24)) * header_bytes / 3)
        length = min(size - start - offset, table_chars + 4 * math.ceil(need / 3) + 64)
        _check_packed_base64(_read_at(path, start + offset, length), nblocks, header_bytes, where, line)
        return
    have = max(0, (size - start - offset) * 3 // 4 - header_bytes)
    if have < need:
        raise FormatError(f"the header declares {need:,} bytes of data but the file holds about {have:,}",
                          where, line, 1)


def _legacy(path: Path):
    where = str(path)
    with open(path, "rb") as fh:
        head = fh.read(1 << 16)
    dims = re.search(rb"^DIMENSIONS\s+(-?\d+)\s+(-?\d+)\s+(-?\d+)", head, re.MULTILINE | re.IGNORECASE)
    scalars = re.search(rb"^SCALARS\s+\S+\s+(\S+)(?:\s+(\d+))?", head, re.MULTILINE | re.IGNORECASE)
    if dims is None:
        return None
    sizes = [int(v) for v in dims.groups()]
    voxels = _product(sizes, where, head.count(b"\n", 0, dims.start()) + 1)
    itemsize = 8
    if scalars is not None:
        itemsize = _VTK_BYTES.get(scalars.group(1).decode("latin-1").lower(), 8) * int(scalars.group(2) or 1)
    ascii_file = b"\nASCII" in head[:256].upper()
    lookup = re.search(rb"^LOOKUP_TABLE[^\n]*\n", head, re.MULTILINE | re.IGNORECASE)

    def body():
        if ascii_file and lookup is not None:
            have = _count_numbers(_file_chunks(path, lookup.end()), voxels)
            if have < voxels:
                raise _short(have, voxels, "numbers", where)
        # binary: the loader's own check compares the bytes with POINT_DATA

    return voxels, itemsize, body


def _nifti(path: Path, ext: str):
    where = str(path)
    try:
        if ext == ".nii.gz":
            with gzip.open(path, "rb") as fh:
                head = fh.read(352)
        else:
            with open(path, "rb") as fh:
                head = fh.read(352)
    except (OSError, EOFError, zlib.error) as exc:
        raise FormatError(f"damaged gzip stream ({exc})", where) from None
    if len(head) < 348:
        raise FormatError(f"truncated NIfTI header ({len(head)} of 348 bytes)", where)
    for order in ("<", ">"):
        if struct.unpack_from(order + "i", head, 0)[0] == 348:
            break
    else:
        return None  # the reader says what it is not
    dim = struct.unpack_from(order + "8h", head, 40)
    datatype = struct.unpack_from(order + "h", head, 70)[0]
    vox_offset = int(struct.unpack_from(order + "f", head, 108)[0])
    ndim = max(1, min(7, dim[0]))
    sizes = [max(1, d) for d in dim[1:1 + ndim]]
    voxels = math.prod(sizes)
    itemsize = _NIFTI_BYTES.get(datatype, 8)
    need = voxels * itemsize

    def body():
        if ext == ".nii.gz":
            have = max(0, _inflated_bytes(_file_chunks(path, 0), need + vox_offset, where, "gzip",
                                          16 + zlib.MAX_WBITS) - vox_offset)
        else:
            have = max(0, path.stat().st_size - vox_offset)
        if have < need:
            raise _short(have, need, "bytes of data", where)

    return voxels, itemsize, body
