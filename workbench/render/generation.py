"""Render a generation: every surface of it through the one render pipeline.

The ``evolve`` window, the demo and the lineage pictures render generations here.  Each
individual becomes an :class:`~workbench.render.tasks.EquationTask` (its postfix text, domain and
iso-value; the camera of a view the user turned; the volume voxelised before, which only ever
stays in this process) and :func:`~workbench.render.tasks.render_equation_task` renders it on
whatever :class:`~workbench.render.executors.Executor` is given – the same task, settings and
result as ``workbench render`` and ``workbench atlas``, on the window's background colour
(:data:`~workbench.imaging.sheets.TILE_BACKGROUND`).

Tiles are :class:`~workbench.render.tasks.TileResult` s, handed to a callback in order of
completion (the GUI fills its grid that way) while a tqdm bar on stderr shows the progress.  A
surface that fails comes back as a blank tile whose ``error`` says why
(:meth:`TileResult.failed <workbench.render.tasks.TileResult.failed>`).  Contact sheets are
:func:`workbench.imaging.sheets.contact_sheet`'s.

See Also
--------
workbench.render.tasks : the task, result and framing shared by every render.
workbench.evolve.gui : the window that shows these tiles.

Examples
--------
>>> from ga import X, Y, Z, const
>>> from workbench.evolve.session import Individual
>>> tiles = render_generation([Individual(X*X + Y*Y + Z*Z - const("a1", 400.0))], grid=16, size=32,
...                           progress=False)
>>> tiles[0].rgba.shape, tile_note(tiles[0])
((32, 32, 4), '')
"""

from __future__ import annotations

import os
import sys
from collections import OrderedDict
from typing import Callable, Sequence

import numpy as np

from workbench.imaging.png import write_png
from workbench.imaging.sheets import TILE_BACKGROUND, contact_sheet, grid_shape
from workbench.imaging.sheets import composite as _composite
from workbench.render.executors import LocalExecutor
from workbench.render.tasks import (EquationTask, RenderSettings, TaskError, TileResult, render_equation_task,
                                    voxelise_task)

__all__ = [
    "BACKGROUND",
    "generation_settings",
    "generation_tasks",
    "voxelise_individual",
    "offer_volume",
    "OFFERED_VOLUMES",
    "render_individual",
    "render_generation",
    "write_contact_sheet",
    "write_png",
    "composite",
    "tile_note",
]

#: Colour behind the surfaces (where a ray hits nothing), RGB: the window's background.
BACKGROUND = TILE_BACKGROUND


def _size(size) -> tuple[int, int]:
    return (int(size), int(size)) if np.isscalar(size) else (int(size[0]), int(size[1]))


def generation_settings(grid: int = 40, size=200, method: str = "linear") -> RenderSettings:
    """The :class:`~workbench.render.tasks.RenderSettings` of a generation's tiles.

    Parameters
    ----------
    grid : int, default: 40
        Voxels per axis.
    size : int or (width, height), default: 200
        Tile size, pixels.
    method : one of :data:`~workbench.render.tasks.TASK_METHODS`, default: "linear"
        ``RenderSettings.method`` (``analytic``: on the tree, no voxels).
    """
    grid = int(grid)
    if grid < 2:
        raise ValueError(f"grid must be at least 2, got {grid}")
    return RenderSettings(size=_size(size), grid=grid, dtype="float32", background=BACKGROUND, method=method)


def generation_tasks(individuals: Sequence, cameras: Sequence | None = None,
                     volumes: Sequence | None = None) -> list[EquationTask]:
    """One :class:`~workbench.render.tasks.EquationTask` per individual, labelled ``#1, #2, …``.

    Parameters
    ----------
    individuals : sequence of workbench.evolve.session.Individual
    cameras, volumes : sequence, optional
        One camera / volume (or ``None``) per individual; a volume never leaves this process.
    """
    n = len(individuals)
    cameras = list(cameras) if cameras is not None else [None] * n
    volumes = list(volumes) if volumes is not None else [None] * n
    if len(cameras) != n or len(volumes) != n:
        raise ValueError("need one camera and one volume (or None) per individual")
    return [EquationTask.from_expr(ind.expr, label=f"#{i + 1}", domain=ind.domain, iso=float(ind.iso),
                                   camera=cameras[i], volume=volumes[i])
            for i, ind in enumerate(individuals)]


#: How many volumes :func:`offer_volume` keeps (the latest): two generations of 20 tiles and their
#: re-draws, about 16 MB at 40³.
OFFERED_VOLUMES = 64

_OFFERED: "OrderedDict[tuple, object]" = OrderedDict()


def _offer_key(expr, domain, grid: int) -> tuple:
    # The tree itself (its hash is cached, equality compares the nodes), the box as floats.
    return expr, tuple((float(lo), float(hi)) for lo, hi in domain), int(grid)


def offer_volume(expr, domain, grid: int, volume) -> None:
    """Offer a volume voxelised from ``expr`` for the next render of that tree in that box.

    The breeder's viability screen renders each child on its tile's grid before the child takes
    its tile (:func:`workbench.render.viability.tile_hits`); :func:`render_generation` then renders
    the tile from that volume instead of voxelising the tree again.  Only exact matches are taken
    (the same nodes, constant names included, box and grid); the last :data:`OFFERED_VOLUMES`
    offers are kept, in this process only.

    Parameters
    ----------
    expr : ga.Expr
        The tree, as the individual holds it (canonical constant names).
    domain : ((xmin, xmax), (ymin, ymax), (zmin, zmax))
    grid : int
        Voxels per axis.
    volume : dsr.Volume
        ``workbench.render.tasks.voxelise_expr(expr, grid, domain)`` (float32), the samples a
        worker would make.
    """
    key = _offer_key(expr, domain, grid)
    _OFFERED[key] = volume
    _OFFERED.move_to_end(key)
    while len(_OFFERED) > OFFERED_VOLUMES:
        _OFFERED.popitem(last=False)


def _offered(individual, grid: int):
    try:
        return _OFFERED.get(_offer_key(individual.expr, individual.domain, grid))
    except TypeError:  # an unhashable tree (a NaN constant hashes, but never compares equal)
        return None


def voxelise_individual(individual, grid: int = 40):
    """Sample an individual's function on a ``grid³`` lattice over its domain.

    This is :func:`workbench.render.tasks.voxelise_task` of the individual's postfix form – what a
    worker does – so a volume voxelised here for the mesh view is the one a worker rendered.
    The samples are those of ``dsr.voxelise(f, grid, domain)``, bit for bit (tested).

    Returns
    -------
    dsr.Volume
        float32 values of shape ``(grid, grid, grid)``.
    """
    (task,) = generation_tasks([individual])
    return voxelise_task(task, generation_settings(grid))


def render_individual(individual, index: int = 0, *, grid: int = 40, size: int = 200, camera=None,
                      volume=None, method: str = "linear") -> TileResult:
    """Voxelise and DSR-render one individual here; never raises for a bad surface.

    Parameters
    ----------
    individual : workbench.evolve.session.Individual
    index : int
        Its position in the generation (copied into the tile).
    grid : int, default: 40
        Voxels per axis.
    size : int or (width, height), default: 200
        Tile size in pixels (ignored when ``camera`` is given).
    camera : dsr.Camera, optional
        Default: :func:`~workbench.render.tasks.fit_camera` of the surface.
    volume : dsr.Volume, optional
        Re-use a volume voxelised before (re-rendering after the camera turned).
    method : str, default: "linear"
        See :func:`generation_settings`.
    """
    with LocalExecutor(1) as executor:  # in this thread, through the one error-capture path
        (tile,) = _render(executor, [individual], [camera], [volume], grid, size, None, None, method)
    tile.index = int(index)
    return tile


def _render(executor, individuals, cameras, volumes, grid, size, on_tile, bar, method="linear") -> list[TileResult]:
    settings = generation_settings(grid, size, method)
    volumes = list(volumes) if volumes is not None else [None] * len(individuals)
    if len(volumes) == len(individuals):
        # A volume the viability screen voxelised for this tile (offer_volume): the same samples.
        volumes = [v if v is not None else _offered(ind, grid) for ind, v in zip(individuals, volumes)]
    tasks = generation_tasks(individuals, cameras, volumes)
    tiles: list = [None] * len(tasks)
    for i, tile in executor.map(render_equation_task, tasks, args=(settings, True), progress=bar):
        if isinstance(tile, TaskError):
            tile = TileResult.failed(tile, settings.width, settings.height, tasks[i].camera)
        tile.index = i
        tiles[i] = tile
        if on_tile is not None:
            on_tile(tile)
    return tiles


def render_generation(
    individuals: Sequence,
    *,
    grid: int = 40,
    size: int = 200,
    cameras: Sequence | None = None,
    volumes: Sequence | None = None,
    workers: int | None = None,
    executor=None,
    on_tile: Callable[[TileResult], None] | None = None,
    progress: bool = True,
    desc: str = "rendering",
    method: str = "linear",
) -> list[TileResult]:
    """Render every individual of a generation through an executor.

    Parameters
    ----------
    individuals : sequence of Individual
    grid, size : int
        See :func:`render_individual`.
    cameras, volumes : sequence, optional
        One camera / volume per individual (None entries: the default).  A volume is used where
        it is (threads of this process); a task sent to another process leaves it behind and
        the worker voxelises the equation – the same samples.
    workers : int, optional
        Threads of the local executor made when ``executor`` is not given; default
        ``min(len(individuals), os.cpu_count())``.  See :class:`~workbench.render.executors.LocalExecutor`
        for how the cores are shared.
    executor : Executor, optional
        Where to render (left open); default a :class:`~workbench.render.executors.LocalExecutor`
        with ``workers`` threads, closed afterwards.
    on_tile : callable, optional
        Called with each tile as soon as it is done, in the calling thread, in order of
        completion (so a GUI may draw it right away).
    progress : bool, default: True
        A tqdm bar on stderr.
    method : str, default: "linear"
        See :func:`generation_settings` (a session's ``SessionParams.method``).

    Returns
    -------
    list of TileResult
        In generation order; a failed surface is a blank tile whose ``error`` says why.
    """
    from tqdm import tqdm

    n = len(individuals)
    if n == 0:
        generation_tasks(individuals, cameras, volumes)  # the same argument checks
        return []
    own = executor is None
    if own:
        executor = LocalExecutor(max(1, min(n, workers or os.cpu_count() or 1)))
    bar = tqdm(total=n, desc=desc, unit="surface", file=sys.stderr, disable=not progress, leave=False)
    try:
        return _render(executor, individuals, cameras, volumes, grid, size, on_tile, bar, method)
    finally:
        bar.close()
        if own:
            executor.close()


def composite(rgba: np.ndarray, background=BACKGROUND) -> np.ndarray:
    """``rgba`` (H, W, 4) uint8 over an opaque background colour → (H, W, 3) uint8
    (:func:`workbench.imaging.sheets.composite` on the window's background)."""
    return _composite(rgba, background)


def write_contact_sheet(path, tiles: Sequence, shape=None, **kwargs) -> str:
    """The contact sheet of a generation, written to ``path`` as PNG, atomically.

    Parameters
    ----------
    path : str or path-like
    tiles : sequence of TileResult or (H, W, 3|4) images
    shape : (rows, cols), optional
        Default :func:`workbench.imaging.sheets.grid_shape` (20 → 4 × 5, the window's layout).
    **kwargs
        Passed to :func:`workbench.imaging.sheets.contact_sheet`: ``badges``, ``favourites``,
        ``title``, ``gap``, …  ``notes`` defaults to :func:`tile_note` of each tile.

    Returns
    -------
    str
        The path.
    """
    if not tiles:
        raise ValueError("no tiles for a contact sheet")
    images = [getattr(t, "rgba", t) for t in tiles]
    if "notes" not in kwargs:
        kwargs["notes"] = {i: tile_note(t) for i, t in enumerate(tiles) if tile_note(t)}
    return write_png(path, contact_sheet(images, shape or grid_shape(len(images)), **kwargs))


def tile_note(tile) -> str:
    """``"render failed"``, ``"no surface"`` (no pixel hit) or ``""`` for a tile."""
    if getattr(tile, "error", ""):
        return "render failed"
    hit = getattr(tile, "hit_mask", None)
    if hit is not None:
        return "" if np.asarray(hit).any() else "no surface"
    counters = getattr(tile, "counters", None)
    if counters and "hits" in counters and int(counters["hits"]) == 0:
        return "no surface"
    return ""
