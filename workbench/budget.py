"""One memory budget, checked from the request alone before any work starts.

Every command that renders, voxelises or breeds estimates the peak memory of what it was asked
for (image × samples × buffers, voxel grids, contact sheets, populations) with the functions
below and calls :meth:`Budget.check` *before allocating anything*: a request too large for the
machine is refused in well under a second with one line naming the figure and the limit, instead
of being OOM-killed minutes later.

The limit is ``--max-memory SIZE`` (``2G``, ``512M``, ``1.5GiB``, a byte count) or, by default,
:data:`DEFAULT_SHARE` of the memory the machine has available when the command starts.

The estimates are deliberately an upper bound of what the code allocates (measured as the peak
RSS, ``VmHWM``, of a child process; see the constants), not of the interpreter, which is not
counted: a request that passes the check fits in ``limit`` plus :data:`BASELINE_BYTES`, what
Python, NumPy and numba with its loaded kernels take.  Commands that use VTK count
:data:`VTK_BYTES` for its libraries and render window in their estimate.

Examples
--------
>>> parse_size("512M"), parse_size("2G"), parse_size("1.5GiB"), parse_size("4096")
(536870912, 2147483648, 1610612736, 4096)
>>> format_size(15.3 * 2**30)
'15.3 GiB'
>>> Budget(2**30, "--max-memory 1G").check(2**31, "the sheet", "ask for a smaller --size")
Traceback (most recent call last):
...
workbench.errors.WorkbenchError: the sheet needs 2.0 GiB, over the memory limit of 1.0 GiB (--max-memory 1G); ask for a smaller --size or raise --max-memory
"""

from __future__ import annotations

import math
import os
import re
from dataclasses import dataclass

from workbench.errors import WorkbenchError

__all__ = [
    "DEFAULT_SHARE",
    "BASELINE_BYTES",
    "VTK_BYTES",
    "Budget",
    "parse_size",
    "format_size",
    "available_memory",
    "voxel_bytes",
    "tile_bytes",
    "sheet_bytes",
    "equation_render_bytes",
    "volume_render_bytes",
    "mesh_bytes",
    "population_bytes",
]

#: Share of the available memory a command may plan to use when ``--max-memory`` is not given
#: (the rest is the interpreter, the page cache and whatever else runs on the machine).
DEFAULT_SHARE = 0.5

#: Bytes per voxel of a voxelised equation: the float32 grid, its float64 evaluation chunks
#: and the occupancy tables of the kernel (measured 4.4 B at 400³; 8 leaves a margin).
VOXEL_BYTES = 8
#: Bytes the chunked evaluator may hold besides the grid (``ga.evaluate.BUFFER_BUDGET``).
EVALUATOR_BYTES = 32 * 2**20
#: Bytes per pixel of one rendered image at one sample: RGBA, depth, hit mask, normals, spans
#: and the PNG encoder's filtered copy (measured 50 B at 2000²).
PIXEL_BYTES = 64
#: Bytes per extra colour sample and pixel: the jitter offsets (2 float64) and the weights and
#: per-sample colours (measured 31 B at 400² × 64 and 800² × 16).
SAMPLE_BYTES = 40
#: Bytes per sheet pixel: the RGBA sheet, its RGB composite and the PNG encoder's copies.
SHEET_PIXEL_BYTES = 12
#: Bytes per voxel of a VTK iso-surface (validate, inspect): the vtkImageData copy of the
#: volume, the float64 array, flying-edges scratch and a mesh of a few triangles per surface cell.
MESH_VOXEL_BYTES = 40
#: Bytes per node of a bred tree held in memory (a Node tuple, its list slot and postfix text).
NODE_BYTES = 160
#: Bytes of the interpreter that no estimate counts: Python, NumPy, the workbench's modules and
#: numba with LLVM and the kernels it loads from its cache (peak RSS of a 600² render measured
#: 186 MB, of which 40 MB before the first kernel).
BASELINE_BYTES = 256 * 2**20
#: Bytes VTK takes before any data: its libraries (151–188 MB imported) and an off-screen render
#: window with Mesa's llvmpipe (a 64² validate of a 24³ grid peaked at 308 MB above the
#: interpreter in a long-used environment).  A freshly installed environment – CI's, a user's
#: first run – maps ~100 MB more of the same libraries (their files are all in the page cache,
#: so the kernel's fault-around maps every neighbouring page: ``import vtk`` 188 against 151 MB,
#: ``import numba`` 128 against 66 MB), so the figure is the fresh one's.  Counted by the
#: commands that use VTK (validate, inspect, demo, evolve, accuracy, export).
VTK_BYTES = 416 * 2**20

_UNITS = {"": 1, "b": 1, "k": 2**10, "m": 2**20, "g": 2**30, "t": 2**40, "p": 2**50}
_SIZE = re.compile(r"^\s*(\d+(?:\.\d*)?|\.\d+)\s*([kmgtp]?)(?:i?b)?\s*$", re.IGNORECASE)


def parse_size(text: str) -> int:
    """Bytes from ``"2G"``, ``"512M"``, ``"1.5GiB"``, ``"300k"`` or ``"4096"`` (powers of 1024).

    Raises
    ------
    ValueError
        For anything else, or a size of 0.
    """
    match = _SIZE.match(str(text))
    if not match:
        raise ValueError(f"expected a size such as 2G, 512M or 1.5GiB, got {text!r}")
    value = float(match.group(1)) * _UNITS[match.group(2).lower()]
    if not math.isfinite(value) or value < 1:
        raise ValueError(f"expected a size of at least 1 byte, got {text!r}")
    return int(value)


def format_size(n: float) -> str:
    """``"15.3 GiB"``, ``"512.0 MiB"``, ``"2.8 EiB"``: bytes for a message."""
    n = float(n)
    for unit in ("B", "KiB", "MiB", "GiB", "TiB", "PiB"):
        if abs(n) < 1024:
            return f"{n:.0f} {unit}" if unit == "B" else f"{n:.1f} {unit}"
        n /= 1024
    return f"{n:.1f} EiB"


def available_memory() -> int:
    """Bytes the machine can give a new allocation now (``MemAvailable`` of ``/proc/meminfo``).

    Where there is no ``/proc`` the physical memory is used.  A cgroup memory limit (a
    container) below that counts instead.
    """
    available = None
    try:
        with open("/proc/meminfo", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    available = int(line.split()[1]) * 1024
                    break
    except (OSError, ValueError, IndexError):
        pass
    if available is None:
        try:
            available = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
        except (ValueError, OSError, AttributeError):  # pragma: no cover - not POSIX
            available = 4 * 2**30
    for path in ("/sys/fs/cgroup/memory.max", "/sys/fs/cgroup/memory/memory.limit_in_bytes"):
        try:
            with open(path, encoding="ascii") as fh:
                text = fh.read().strip()
            if text.isdigit():
                available = min(available, int(text))
        except OSError:
            continue
    return int(available)


@dataclass(frozen=True)
class Budget:
    """A memory limit and where it came from.

    Attributes
    ----------
    limit : int
        Bytes a request may plan to use.
    origin : str
        How the limit was set, for messages: ``"--max-memory 2G"`` or
        ``"half of the 20.1 GiB available"``.
    """

    limit: int
    origin: str

    @classmethod
    def from_option(cls, text: str | int | None) -> "Budget":
        """The budget of ``--max-memory TEXT`` (bytes if an int); ``None``: the default share."""
        if text is None:
            available = available_memory()
            share = "half" if DEFAULT_SHARE == 0.5 else f"{DEFAULT_SHARE:.0%}"
            return cls(int(available * DEFAULT_SHARE), f"{share} of the {format_size(available)} available; "
                                                        "--max-memory changes it")
        if isinstance(text, int):
            return cls(text, f"--max-memory {text}")
        try:
            return cls(parse_size(text), f"--max-memory {text}")
        except ValueError as exc:
            raise WorkbenchError(f"--max-memory: {exc}") from None

    @classmethod
    def from_args(cls, args) -> "Budget":
        """The budget of a parsed command line (its ``max_memory`` attribute, if any)."""
        return cls.from_option(getattr(args, "max_memory", None))

    def check(self, need: float, what: str, advice: str) -> None:
        """Refuse (:class:`WorkbenchError`, one line) if ``need`` bytes exceed the limit.

        Parameters
        ----------
        need : float
            Estimated peak bytes of the request (may be astronomically large: it is never
            allocated).
        what : str
            The request, e.g. ``"a 2000x2000 image at 256 samples per pixel"``.
        advice : str
            What to change, e.g. ``"ask for a smaller --size or fewer --samples"``.
        """
        if need > self.limit:
            raise WorkbenchError(f"{what} needs {format_size(need)}, over the memory limit of "
                                 f"{format_size(self.limit)} ({self.origin}); {advice} or raise --max-memory")


# =============================================================================================
# Estimates (bytes, from the request alone)
# =============================================================================================
def _cells(shape) -> int:
    if isinstance(shape, (int, float)):
        return int(shape) ** 3
    return math.prod(int(n) for n in shape)


def voxel_bytes(grid) -> int:
    """Peak bytes of voxelising one equation on ``grid`` (N or (nx, ny, nz))."""
    return _cells(grid) * VOXEL_BYTES + EVALUATOR_BYTES


def tile_bytes(width: int, height: int, samples: int = 1) -> int:
    """Peak bytes of rendering one ``width × height`` image at ``samples`` per pixel."""
    extra = SAMPLE_BYTES * int(samples) if int(samples) > 1 else 0
    return int(width) * int(height) * (PIXEL_BYTES + extra)


def sheet_bytes(rows: int, cols: int, width: int, height: int) -> int:
    """Peak bytes of composing and encoding a ``rows × cols`` sheet of ``width × height`` tiles."""
    return int(rows) * int(cols) * int(width) * int(height) * SHEET_PIXEL_BYTES


def equation_render_bytes(tiles: int, width: int, height: int, samples: int, grid, workers: int,
                          rows: int = 1, cols: int = 1) -> int:
    """Peak bytes of rendering ``tiles`` equations onto one sheet with ``workers`` at a time.

    Each worker holds one voxel grid and one image; the tiles wait (PNG-encoded, at most one
    RGBA image each) for the sheet.
    """
    concurrent = max(1, min(int(workers), int(tiles)))
    per_tile = voxel_bytes(grid) + tile_bytes(width, height, samples)
    return concurrent * per_tile + int(tiles) * int(width) * int(height) * 4 + sheet_bytes(rows, cols, width, height)


def volume_render_bytes(voxels: int, itemsize: int, width: int, height: int, samples: int) -> int:
    """Peak bytes of rendering one ``width × height`` image of a volume of ``voxels`` samples.

    The volume is held as read (``itemsize`` bytes per sample) and once more as the renderer's
    float array; the image's bands share it.
    """
    return int(voxels) * (int(itemsize) + 8) + tile_bytes(width, height, samples)


def mesh_bytes(grid) -> int:
    """Peak bytes of a VTK iso-surface of a ``grid`` volume (the VTK side of validate, inspect)."""
    return _cells(grid) * MESH_VOXEL_BYTES


def population_bytes(population: int, max_size: int) -> int:
    """Peak bytes of ``population`` trees of at most ``max_size`` nodes each."""
    return int(population) * int(max_size) * NODE_BYTES
