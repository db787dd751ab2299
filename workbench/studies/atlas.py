"""An atlas: thousands of variants of a few surfaces, rendered into numbered contact sheets.

Given some parent surfaces (a session's generation or the equations of a file), an atlas breeds
``count`` variants – mutations and crossovers of the parents by :func:`ga.breed.breed` – renders
each through an :class:`~workbench.render.executors.Executor` (local threads, or a Dask cluster) and
lays the tiles out on contact sheets of ``rows × cols`` (the paper's 10 × 10 by default).

Directory layout
----------------
::

    DIR/atlas.json        what the atlas is: the parents (numbered as in the index's breeder
                          lines), seed, render settings, sheet layout
    DIR/index.tsv         tile number → sheet, position, breeder line, postfix, constants, domain
    DIR/tiles/000001.png  one PNG per tile, written (by a rename: whole or not at all) as soon as
                          it is rendered
    DIR/tiles/000017.err  a tile whose surface failed on its input: the one-line reason
    DIR/sheet-0001.png    sheet 1: tiles 1..100, each numbered as in the index
    DIR/sheet-0001.txt    the sheet's equations as an equation-renderer file
                          (``workbench render DIR/sheet-0001.txt -o again.png`` renders it again)

Determinism and resumption
--------------------------
Variant ``i`` is bred with its own generator, ``SeedSequence(seed, spawn_key=(i,))``, so it is a
pure function of (parents, seed, i): the same whatever ``count`` is, whatever was rendered
before, on whichever executor (whose PNG bytes are identical everywhere).  Running the atlas
again into the same directory therefore renders only the tiles that are not there yet – after an
interruption, or with a larger ``count`` – and the result is byte for byte the atlas an
uninterrupted run writes.  Tiles that failed on their input are recorded (``.err``) and not
retried; tiles lost to dying workers are retried on the next run.

Breeding is lazy: a variant is bred in the batch that renders its tile (the first batches are
small, so the first tile appears after a few breedings, whatever ``count`` is), a sheet's
equations are collected when its last tile is in, and the index lines of tiles already on disk
are read back from ``index.tsv`` instead of being bred again.  Memory grows with the sheets in
progress, not with ``count``; ``index.tsv`` is written at the end of every run (an interrupted
one included) and lists the tiles on disk.

Examples
--------
>>> import tempfile
>>> from ga import library
>>> from workbench.studies.atlas import build_atlas
>>> from workbench.render import RenderSettings
>>> out = tempfile.mkdtemp()
>>> parents = [library.get("torus").expr]
>>> r = build_atlas(parents, 6, out, seed=1, settings=RenderSettings(size=32, grid=12),
...                 layout=(2, 2), domains=[library.get("torus").domain])
>>> r.rendered, r.skipped, len(r.sheets)
(6, 0, 2)
>>> build_atlas(parents, 6, out, seed=1, settings=RenderSettings(size=32, grid=12),
...             layout=(2, 2), domains=[library.get("torus").domain]).rendered
0
"""

from __future__ import annotations

import contextlib
import hashlib
import itertools
import json
import math
import os
import time
from dataclasses import asdict, dataclass, field
from typing import Sequence

import numpy as np

from dsr import Domain

__all__ = [
    "ATLAS_FILE",
    "INDEX_FILE",
    "Variant",
    "AtlasResult",
    "AtlasMismatch",
    "breed_variant",
    "breed_variants",
    "build_atlas",
    "tile_path",
    "sheet_path",
]

ATLAS_FILE = "atlas.json"
INDEX_FILE = "index.tsv"
_FORMAT = "dsr-workbench-atlas"
_VERSION = 1
_INDEX_COLUMNS = ("tile", "sheet", "row", "col", "op", "postfix", "constants", "domain")
# Keys of atlas.json that describe an atlas without deciding whether a rerun may resume it.
_DESCRIPTIVE = ("count", "source", "parent_equations")


class AtlasMismatch(ValueError):
    """The output directory holds an atlas made from other parents or settings."""


# =============================================================================================
# Variants
# =============================================================================================
@dataclass(frozen=True)
class Variant:
    """One tile of the atlas.

    Attributes
    ----------
    index : int
        0-based position in the atlas (the sheets number it ``index + 1``).
    expr : ga.Expr
        The surface ``f = 0``, constants named a1, a2, … by first use.
    domain : ((xmin, xmax), (ymin, ymax), (zmin, zmax))
        The box voxelised (the first parent's).
    line : str
        The breeder description line that made it, parents numbered from 1 as in the source
        (``"m3"``, ``"c1,4"``).
    tries : int
        Breedings drawn until one crossed zero in its box (at most ``max_tries``).
    """

    index: int
    expr: object
    domain: tuple
    line: str
    tries: int = 1


def _variant_rng(seed: int, index: int) -> np.random.Generator:
    # One stream per tile: tile i does not depend on how many tiles come before or after it.
    return np.random.default_rng(np.random.SeedSequence(int(seed), spawn_key=(int(index),)))


def breed_variant(parents: Sequence, domains: Sequence, index: int, seed: int, *,
                  crossover: float = 0.5, max_tries: int = 8) -> Variant:
    """Breed variant ``index`` of an atlas (a pure function of its arguments).

    Parameters
    ----------
    parents : sequence of ga.Expr
        The surfaces ``f = 0`` to vary (at least one).
    domains : sequence of box
        One voxelisation box per parent; a child takes its first parent's.
    index : int
        Position of the variant (0-based).
    seed : int
        Seed of the atlas.
    crossover : float, default: 0.5
        Probability that a variant is a crossover of two parents (``c<i>,<j>``, i ≠ j when there
        are two or more) rather than a mutation of one (``m<i>``).
    max_tries : int, default: 8
        Draws until a child crosses zero in its box (``ga.breed.crosses_level``, a coarse 12³
        test) – an empty tile shows nothing; after ``max_tries`` the last child is kept.
    """
    from ga.breed import breed, crosses_level

    if not parents:
        raise ValueError("an atlas needs at least one parent surface")
    if not 0.0 <= crossover <= 1.0:
        raise ValueError(f"crossover must be a probability in [0, 1], got {crossover}")
    rng = _variant_rng(seed, index)
    n = len(parents)
    child = line = None
    tries = 0
    for tries in range(1, max(1, int(max_tries)) + 1):
        i = int(rng.integers(n))
        if rng.random() < crossover:
            j = int(rng.integers(n - 1)) if n > 1 else 0
            j = j + (j >= i) if n > 1 else i  # a different parent when there is one
            line = f"c{i + 1},{j + 1}"
        else:
            line = f"m{i + 1}"
        (child,) = breed(parents, [line], rng)
        if crosses_level(child.expr, domains[i]):
            break
    return Variant(int(index), child.expr.renamed_constants(), domains[i], line, tries)


def breed_variants(parents: Sequence, domains: Sequence, count: int, seed: int, *,
                   crossover: float = 0.5, max_tries: int = 8) -> list[Variant]:
    """Variants ``0 .. count-1`` (see :func:`breed_variant`)."""
    return [breed_variant(parents, domains, i, seed, crossover=crossover, max_tries=max_tries)
            for i in range(int(count))]


# =============================================================================================
# Files
# =============================================================================================
def tile_path(directory: str, index: int, kind: str = "png") -> str:
    """``DIR/tiles/000001.png`` for tile ``index`` (0-based); ``kind`` ``"png"`` or ``"err"``."""
    return os.path.join(directory, "tiles", f"{index + 1:06d}.{kind}")


def sheet_path(directory: str, sheet: int, ext: str = "png") -> str:
    """``DIR/sheet-0001.png`` for sheet ``sheet`` (0-based)."""
    return os.path.join(directory, f"sheet-{sheet + 1:04d}.{ext}")


def _fmt(value: float) -> str:
    return repr(float(value))


def _domain_text(domain) -> str:
    return " ".join(_fmt(v) for pair in domain for v in pair)


def _index_row(v: Variant, layout: tuple[int, int]) -> str:
    from ga.postfix import to_postfix

    rows, cols = layout
    sheet, pos = divmod(v.index, rows * cols)
    r, c = divmod(pos, cols)
    consts = " ".join(f"{k}={_fmt(x)}" for k, x in v.expr.constants.items())
    return "\t".join([str(v.index + 1), str(sheet + 1), str(r + 1), str(c + 1), v.line,
                      to_postfix(v.expr), consts, _domain_text(v.domain)])


def _index_from_rows(rows: dict, count: int) -> bytes:
    lines = ["\t".join(_INDEX_COLUMNS)] + [rows[i] for i in sorted(rows) if i < count]
    return ("\n".join(lines) + "\n").encode()


def _read_index_rows(directory: str, count: int) -> dict:
    """``{tile index: index line}`` of an earlier run (same atlas: its identity was checked)."""
    rows = {}
    try:
        with open(os.path.join(directory, INDEX_FILE), encoding="utf-8") as fh:
            header = fh.readline().rstrip("\n")
            if header != "\t".join(_INDEX_COLUMNS):
                return {}
            for line in fh:
                line = line.rstrip("\n")
                first = line.split("\t", 1)[0]
                if line.count("\t") == len(_INDEX_COLUMNS) - 1 and first.isdigit() and 1 <= int(first) <= count:
                    rows[int(first) - 1] = line
    except (OSError, UnicodeDecodeError):
        return {}
    return rows


def _variant_from_row(index: int, row: str) -> Variant | None:
    """The variant an index line describes (None if the line cannot be read back exactly)."""
    from ga.postfix import parse_postfix

    try:
        _, _, _, _, line, postfix, consts, domain = row.split("\t")
        values = {k: float(x) for k, x in (item.split("=", 1) for item in consts.split())}
        expr = parse_postfix(postfix, values)
        box = [float(x) for x in domain.split()]
        return Variant(index, expr, ((box[0], box[1]), (box[2], box[3]), (box[4], box[5])), line)
    except (ValueError, IndexError):
        return None


def _printable(expr) -> bool:
    from ga.postfix import to_postfix

    try:
        to_postfix(expr)
    except ValueError:
        return False
    return True


def _parents_digest(parents, domains) -> str:
    from ga.postfix import to_postfix

    h = hashlib.sha256()
    for e, d in zip(parents, domains):
        h.update(to_postfix(e).encode())
        h.update(json.dumps({k: _fmt(v) for k, v in e.constants.items()}, sort_keys=True).encode())
        h.update(_domain_text(d).encode())
        h.update(b"\n")
    return h.hexdigest()


def _parent_records(parents, domains) -> list[dict]:
    # The parents that the index's breeder lines number 1, 2, ... (values as exact repr strings).
    from ga.postfix import to_postfix

    return [{"number": k + 1, "postfix": to_postfix(e), "constants": {n: _fmt(v) for n, v in e.constants.items()},
             "domain": _domain_text(d)} for k, (e, d) in enumerate(zip(parents, domains))]


def _identity(parents, domains, seed, crossover, max_tries, settings, layout) -> dict:
    s = asdict(settings)
    s.pop("domain", None)  # every task carries its own box
    if tuple(s.get("background", ())) == (0, 0, 0):
        s.pop("background")  # the default, as before the setting existed: older atlases resume
    return {
        "format": _FORMAT,
        "version": _VERSION,
        "parents": _parents_digest(parents, domains),
        "seed": int(seed),
        "crossover": float(crossover),
        "max_tries": int(max_tries),
        "settings": json.loads(json.dumps(s)),  # tuples → lists, as read back
        "layout": list(layout),
    }


def _check_identity(directory: str, identity: dict) -> None:
    path = os.path.join(directory, ATLAS_FILE)
    if not os.path.exists(path):
        return
    try:
        with open(path, encoding="utf-8") as fh:
            old = json.load(fh)
    except (OSError, ValueError) as exc:
        raise AtlasMismatch(f"{path}: not an atlas file ({exc})") from None
    if not isinstance(old, dict) or old.get("format") != _FORMAT:
        raise AtlasMismatch(f"{path}: not an atlas file")
    old = {k: v for k, v in old.items() if k not in _DESCRIPTIVE}
    if old != identity:
        diff = sorted(k for k in set(old) | set(identity) if old.get(k) != identity.get(k))
        raise AtlasMismatch(f"{directory} holds an atlas made with other {', '.join(diff)}; "
                            "choose another output directory")


def _write_if_changed(path: str, data: bytes) -> bool:
    from ga.atomic import atomic_write_bytes

    try:
        with open(path, "rb") as fh:
            if fh.read() == data:
                return False
    except OSError:
        pass
    atomic_write_bytes(path, data)
    return True


# =============================================================================================
# The atlas
# =============================================================================================
@dataclass
class AtlasResult:
    """What :func:`build_atlas` did.

    Attributes
    ----------
    directory : str
    count : int
        Tiles in the atlas.
    rendered : int
        Tiles rendered by this call.
    skipped : int
        Tiles already on disk (from an earlier, perhaps interrupted, run).
    errors : list of str
        One line per tile that failed on its input (this run or before), ``"tile 17 (...): why"``.
    missing : int
        Tiles still not on disk (a ``limit`` reached, or workers lost): run again to finish.
    sheets : list of str
        Sheet PNGs that are complete.
    seconds : float
        Wall time of the call.
    """

    directory: str
    count: int
    rendered: int = 0
    skipped: int = 0
    errors: list = field(default_factory=list)
    missing: int = 0
    sheets: list = field(default_factory=list)
    seconds: float = 0.0

    @property
    def complete(self) -> bool:
        return self.missing == 0


def _describe(progress, what: str) -> None:
    if progress is not None and hasattr(progress, "set_postfix_str"):
        progress.set_postfix_str(what)


#: The last 12 bytes of every PNG: an IEND chunk (length 0, type, CRC).
_PNG_END = b"\x00\x00\x00\x00IEND\xaeB`\x82"
_TMP_MARK = ".part-"
#: Tiles bred and sent to the executor at once: first, and at most (doubling in between).
_FIRST_BATCH = 16
_MAX_BATCH = 1024


def _tile_complete(path: str) -> bool:
    # A tile ends with IEND: one cut short (a power cut before the OS flushed it) is rendered again.
    try:
        with open(path, "rb") as fh:
            fh.seek(0, os.SEEK_END)
            if fh.tell() < 8 + 25 + 12:
                return False
            fh.seek(-12, os.SEEK_END)
            return fh.read(12) == _PNG_END
    except OSError:
        return False


def _write_tile(path: str, data: bytes) -> None:
    """Write a tile with a rename (all or nothing if the process dies) but no fsync.

    The durable recipe of :mod:`ga.atomic` (two fsyncs) costs about 5 ms here, more than
    rendering a 200² tile; a tile is a cache that the next run checks (:func:`_tile_complete`)
    and renders again if a power cut truncated it, so durability is not worth its price here.
    The atlas's own files (atlas.json, index, sheets) are written durably.
    """
    directory, name = os.path.split(path)
    tmp = os.path.join(directory, f".{name}{_TMP_MARK}{os.getpid()}")
    try:
        with open(tmp, "wb") as fh:
            fh.write(data)
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise


def _remove_stale_parts(directory: str) -> None:
    # Left by a process killed between write and rename (SIGKILL: no cleanup ran).
    tiles = os.path.join(directory, "tiles")
    for name in os.listdir(tiles):
        if name.startswith(".") and _TMP_MARK in name:
            with contextlib.suppress(OSError):
                os.unlink(os.path.join(tiles, name))


def _done_tiles(directory: str, count: int) -> set[int]:
    """Indices of the tiles on disk: complete PNGs and recorded failures (one directory scan)."""
    done = set()
    with os.scandir(os.path.join(directory, "tiles")) as entries:
        for entry in entries:
            stem, _, kind = entry.name.partition(".")
            if not stem.isdigit() or kind not in ("png", "err") or not 1 <= int(stem) <= count:
                continue
            if kind == "err" or _tile_complete(entry.path):
                done.add(int(stem) - 1)
    return done


def _compose_sheet(directory: str, sheet: int, count: int, layout, settings) -> bytes:
    from workbench.imaging import contact_sheet, decode_png, encode_png

    rows, cols = layout
    first = sheet * rows * cols
    tiles = []
    for i in range(first, min(count, first + rows * cols)):
        p = tile_path(directory, i)
        if os.path.exists(p):
            with open(p, "rb") as fh:
                tiles.append(decode_png(fh.read()))
        else:
            tiles.append(None)  # recorded failure: the sheet marks it ERR
    image = contact_sheet(tiles, (rows, cols), tile_size=settings.size, first_number=first + 1)
    return encode_png(image)


def build_atlas(
    parents: Sequence,
    count: int,
    directory: str | os.PathLike,
    *,
    seed: int = 0,
    settings=None,
    layout: tuple[int, int] = (10, 10),
    domains: Sequence | None = None,
    crossover: float = 0.5,
    max_tries: int = 8,
    executor=None,
    progress=None,
    limit: int | None = None,
    source: str = "",
) -> AtlasResult:
    """Breed ``count`` variants of ``parents``, render them and tile them into sheets in ``directory``.

    Resumable: tiles already in ``directory`` are not rendered again (see the module notes).

    Parameters
    ----------
    parents : sequence of ga.Expr
        Surfaces ``f = 0`` to vary.
    count : int
        Number of variants (tiles), at least 1.
    directory : path
        Output directory (created).  An atlas already there must have the same parents, seed
        and settings (else :class:`AtlasMismatch`); its ``count`` may differ.
    seed : int, default: 0
    settings : RenderSettings, optional
        Per tile (size, grid, method, samples, shadows, iso); default 200 × 200 from 40³.
    layout : (rows, cols), default: (10, 10)
        Tiles per sheet.
    domains : sequence of box, optional
        One per parent; default ``dsr.DEFAULT_DOMAIN`` for all.
    crossover, max_tries
        See :func:`breed_variant`.
    executor : Executor, optional
        Where to render; default a :class:`~workbench.render.executors.LocalExecutor` (closed after).
    progress : tqdm-like, optional
        Given ``total=count`` and advanced by the tiles already on disk, then once per tile.
    limit : int, optional
        Render at most this many new tiles in this call (a time-boxed run); run again to go on.
    source : str, default: ""
        Where the parents came from, recorded in ``atlas.json``.

    Returns
    -------
    AtlasResult
    """
    from ga.files import format_equation_file

    from ga.atomic import atomic_write_text
    from workbench.render import EquationTask, LocalExecutor, RenderSettings, TaskError, render_equation_task

    t0 = time.perf_counter()
    count = int(count)
    if count < 1:
        raise ValueError(f"count must be >= 1, got {count}")
    # Names such as "tau" (a surface f = tau moved to f - tau = 0) cannot be written in postfix.
    parents = [e if e.has_consistent_constants() and _printable(e) else e.renamed_constants() for e in parents]
    if not parents:
        raise ValueError("an atlas needs at least one parent surface")
    settings = settings or RenderSettings()
    rows, cols = (int(layout[0]), int(layout[1]))
    if rows < 1 or cols < 1:
        raise ValueError(f"layout must be at least 1x1, got {layout}")
    layout = (rows, cols)
    if domains is None:
        domains = [settings.domain] * len(parents)
    domains = [Domain(d) for d in domains]
    if len(domains) != len(parents):
        raise ValueError(f"need one domain per parent ({len(parents)}), got {len(domains)}")
    directory = os.fspath(directory)

    identity = _identity(parents, domains, seed, crossover, max_tries, settings, layout)
    _check_identity(directory, identity)
    os.makedirs(os.path.join(directory, "tiles"), exist_ok=True)
    _remove_stale_parts(directory)
    atomic_write_text(os.path.join(directory, ATLAS_FILE), json.dumps(
        dict(identity, count=count, source=str(source), parent_equations=_parent_records(parents, domains)),
        indent=1, sort_keys=True) + "\n")

    per_sheet = rows * cols
    n_sheets = math.ceil(count / per_sheet)
    result = AtlasResult(directory, count)
    done = _done_tiles(directory, count)
    result.skipped = len(done)
    if progress is not None:
        progress.total = count
        progress.update(result.skipped)
    # Breeding is lazy (issue 16): a variant is bred when its tile is rendered, or when a sheet
    # whose tiles are all in needs its equations; rows of the index an earlier run wrote are read
    # back, not bred again.  The first tile appears after one breeding, not after ``count``.
    known_rows = _read_index_rows(directory, count)
    bred: dict[int, Variant] = {}

    def variant(i: int) -> Variant:
        if i not in bred:
            row = known_rows.get(i)
            v = _variant_from_row(i, row) if row is not None else None
            bred[i] = v or breed_variant(parents, domains, i, seed, crossover=crossover, max_tries=max_tries)
        return bred[i]

    def sheet_range(s: int) -> range:
        return range(s * per_sheet, min(count, (s + 1) * per_sheet))

    sheet_left = [len(sheet_range(s)) for s in range(n_sheets)]  # tiles of each sheet not on disk yet
    for i in done:
        sheet_left[i // per_sheet] -= 1
    touched = set()
    written_sheets: set[int] = set()

    def finish_sheet(s: int) -> None:
        chunk = [variant(i) for i in sheet_range(s)]
        text = format_equation_file([v.expr for v in chunk], grid=settings.grid, layout=layout,
                                    domains=[v.domain for v in chunk], comments=False)
        _write_if_changed(sheet_path(directory, s, "txt"), text.encode())
        data = _compose_sheet(directory, s, count, layout, settings)
        _write_if_changed(sheet_path(directory, s), data)
        written_sheets.add(s)
        for i in sheet_range(s):  # memory in proportion to the sheets in progress, not to count
            bred.pop(i, None)

    left = count if limit is None else max(0, int(limit))
    todo = (i for i in range(count) if i not in done)
    batch = _FIRST_BATCH
    own = executor is None
    executor = executor or LocalExecutor()
    _describe(progress, "rendering")
    try:
        while left > 0:
            # Small first batches put the first tiles on disk after a few breedings; larger
            # ones later keep the executor's workers busy across the batch boundaries.
            pending = [variant(i) for i in itertools.islice(todo, min(batch, left))]
            if not pending:
                break
            left -= len(pending)
            batch = min(2 * batch, _MAX_BATCH)
            tasks = [EquationTask.from_expr(v.expr, label=f"atlas tile {v.index + 1}", domain=v.domain)
                     for v in pending]
            for k, tile in executor.map(render_equation_task, tasks, args=(settings,)):
                v = pending[k]
                if isinstance(tile, TaskError):
                    if tile.kind != "input":
                        continue  # a lost worker: leave the tile for the next run
                    atomic_write_text(tile_path(directory, v.index, "err"),
                                      f"tile {v.index + 1} ({tile.equation}): {tile.message}\n")
                else:
                    _write_tile(tile_path(directory, v.index), tile.png)
                done.add(v.index)
                if v.index not in known_rows:
                    known_rows[v.index] = _index_row(v, layout)
                result.rendered += 1
                s = v.index // per_sheet
                touched.add(s)
                sheet_left[s] -= 1
                if progress is not None:
                    progress.update(1)
                if sheet_left[s] == 0:
                    finish_sheet(s)  # a sheet appears as soon as its last tile is in
    finally:
        if own:
            executor.close()
        # Whatever happened, the index lists every tile on disk (an interrupted run's too).
        for i in done:
            if i not in known_rows:
                known_rows[i] = _index_row(variant(i), layout)
        _write_if_changed(os.path.join(directory, INDEX_FILE), _index_from_rows(known_rows, count))

    # Sheets completed by an earlier run but never written (or whose tile count changed).
    for s in range(n_sheets):
        if sheet_left[s] == 0 and s not in written_sheets:
            if (s in touched or s == n_sheets - 1 or not os.path.exists(sheet_path(directory, s))
                    or not os.path.exists(sheet_path(directory, s, "txt"))):
                finish_sheet(s)
    # Sheets of a larger earlier atlas are left alone; this atlas's sheets are listed.
    result.sheets = [sheet_path(directory, s) for s in range(n_sheets) if sheet_left[s] == 0]
    result.missing = sum(sheet_left)
    errors = sorted(i for i in done if os.path.exists(tile_path(directory, i, "err")))
    for i in errors:
        with open(tile_path(directory, i, "err"), encoding="utf-8") as fh:
            result.errors.append(fh.read().strip())
    result.seconds = time.perf_counter() - t0
    return result
