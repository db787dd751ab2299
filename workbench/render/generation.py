"""Render a generation: every surface of it through an :class:`~workbench.render.executor.Executor`.

The ``evolve`` window, the demo and the lineage pictures render generations here.  Each surface
travels as its postfix text (:class:`GenerationTask`); :func:`render_generation_task` voxelises
and renders it wherever the executor runs it:

* on a :class:`~workbench.render.executor.LocalExecutor` (the default: threads on this machine – the DSR
  kernel releases the GIL; the executor caps each task's numba threads and serialises kernel
  launches where numba's threading layer needs it) a :class:`Tile` comes back whole, with its
  volume and the full ``dsr.render`` result;
* on a :class:`~workbench.render.executor.DaskExecutor` (``--scheduler``) tiles come back as PNG bytes
  plus the hit mask and counters; the volume, which the GUI's mesh view needs, is voxelised here
  on demand the first time :attr:`Tile.volume` is read.

The pixels are the same either way (tested).  Tiles are handed to a callback in order of
completion (the GUI fills its grid that way) and a tqdm bar on stderr shows the progress.
Contact sheets are :func:`workbench.render.sheet.contact_sheet`'s.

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
import time
from dataclasses import dataclass
from typing import Callable, Sequence

import numpy as np

from workbench.render.sheet import composite as _composite
from workbench.render.sheet import write_png

__all__ = [
    "Tile",
    "RenderSummary",
    "GenerationTask",
    "GenerationSettings",
    "voxelise_individual",
    "frame_camera",
    "render_individual",
    "render_generation_task",
    "render_generation",
    "write_contact_sheet",
    "write_png",
    "composite",
    "tile_note",
    "BACKGROUND",
]

#: Colour behind the surfaces (where a ray hits nothing), RGB.
BACKGROUND = (38, 40, 48)


@dataclass(frozen=True, eq=False)
class RenderSummary:
    """What comes back from a remote render besides the image: the hit mask and the counters."""

    hit_mask: np.ndarray
    counters: dict


class Tile:
    """One rendered surface of a generation.

    Attributes
    ----------
    index : int
        Position in the generation (0-based).
    rgba : ndarray, shape (H, W, 4), uint8
        The DSR image, row 0 at the top.
    volume : dsr.Volume or None
        The voxelised function.  For a tile rendered on a cluster it is voxelised here the first
        time it is read (see :attr:`voxelised` to look without voxelising).
    camera : dsr.Camera
        The camera it was rendered with.
    result : RenderResult, RenderSummary or None
        What :func:`dsr.render` returned (depth, normals, counters) for a local render; the hit
        mask and counters (:class:`RenderSummary`) for a remote one; None if it failed.
    seconds : float
        Wall time of voxelising plus rendering (on the worker that did it).
    error : str
        Why the tile is blank, when it is (``""`` otherwise).
    """

    def __init__(self, index: int, rgba: np.ndarray, volume, camera, result, seconds: float,
                 error: str = "", *, source=None):
        self.index = int(index)
        self.rgba = rgba
        self._volume = volume
        self.camera = camera
        self.result = result
        self.seconds = float(seconds)
        self.error = error
        # (EquationTask, grid) to voxelise from when the volume was not brought back.
        self._source = source

    @property
    def volume(self):
        if self._volume is None and self._source is not None:
            task, grid = self._source
            self._volume = _voxelise(task, grid)
        return self._volume

    @property
    def voxelised(self):
        """The volume if it is here already, else None (never voxelises)."""
        return self._volume

    @property
    def hit_mask(self) -> np.ndarray | None:
        return getattr(self.result, "hit_mask", None)

    def __repr__(self):
        h, w = np.shape(self.rgba)[:2] if self.rgba is not None else (0, 0)
        return f"Tile(index={self.index}, {w}x{h}, seconds={self.seconds:.3f}, error={self.error!r})"


@dataclass(frozen=True)
class GenerationTask:
    """One surface of a generation in its wire form.

    Attributes
    ----------
    index : int
        Position in the generation.
    equation : EquationTask
        Postfix text, constants and the individual's domain.
    iso : float
        Iso-value of the surface.
    camera : dsr.Camera, optional
        Render from this camera (after the views turned) instead of framing the surface.
    volume : dsr.Volume, optional
        A volume voxelised before – only ever given to a local executor (shared memory);
        cluster workers voxelise themselves.
    """

    index: int
    equation: object
    iso: float = 0.0
    camera: object = None
    volume: object = None

    @classmethod
    def from_individual(cls, individual, index: int, camera=None, volume=None) -> "GenerationTask":
        from workbench.render.executor import EquationTask

        return cls(int(index), EquationTask.from_expr(individual.expr, label=f"#{index + 1}",
                                                      domain=individual.domain),
                   float(individual.iso), camera, volume)


@dataclass(frozen=True)
class GenerationSettings:
    """Shared by every tile of a generation: grid, tile size (width, height), and whether the
    worker sends the image back as PNG (remote workers) or the whole tile (local threads)."""

    grid: int = 40
    size: tuple[int, int] = (200, 200)
    png: bool = False


def _voxelise(task, grid: int):
    from workbench.render.executor import RenderSettings, voxelise_task

    grid = int(grid)
    if grid < 2:
        raise ValueError(f"grid must be at least 2, got {grid}")
    return voxelise_task(task, RenderSettings(grid=grid, dtype="float32"))


def voxelise_individual(individual, grid: int = 40):
    """Sample an individual's function on a ``grid³`` lattice over its domain.

    This is :func:`workbench.render.executor.voxelise_task` of the individual's postfix form – what a
    worker does – so a volume voxelised here for the mesh view is the one a worker rendered.
    The samples are those of ``dsr.voxelise(f, grid, domain)``, bit for bit (tested).

    Returns
    -------
    dsr.Volume
        float32 values of shape ``(grid, grid, grid)``.
    """
    from workbench.render.executor import EquationTask

    return _voxelise(EquationTask.from_expr(individual.expr, domain=individual.domain), grid)


def frame_camera(volume, iso: float, width: int, height: int | None = None, *, cell_mask=None, **fit_kwargs):
    """A camera framing the surface ``volume = iso`` (its transverse cells less the ``cell_mask``
    ones; the box if none)."""
    from dsr import Camera

    from workbench.render.executor import surface_bounds

    height = width if height is None else height
    bounds = surface_bounds(volume, iso, cell_mask)
    if bounds is None or not np.all(np.isfinite(np.asarray(bounds, float))):
        bounds = volume.bounds
    return Camera.fit(bounds, width, height, **fit_kwargs)


def _tile_scene():
    """dsr's default scene on the workbench's background colour (the GUI's, the sheets')."""
    from dataclasses import replace

    import dsr

    return replace(dsr.Scene(), background=tuple(c / 255 for c in BACKGROUND) + (1.0,))


def _to_rgba(result, height: int, width: int) -> np.ndarray:
    rgba = np.asarray(getattr(result, "rgba", result))
    if rgba.shape != (height, width, 4) or rgba.dtype != np.uint8:
        raise ValueError(f"renderer returned an image of shape {rgba.shape}, dtype {rgba.dtype}")
    return rgba


def _render_task(task: GenerationTask, settings: GenerationSettings) -> Tile:
    """Voxelise (unless given a volume) and DSR-render one surface; never raises for a bad one."""
    import dsr

    from workbench.render.executor import kernel_guard, volume_pole_mask

    start = time.perf_counter()
    w, h = settings.size
    volume, camera = task.volume, task.camera
    try:
        if volume is None:
            volume = _voxelise(task.equation, settings.grid)
        # Pole cells (ga.poles) are never hit; None for a tree without denominators.
        mask = None if task.equation is None else volume_pole_mask(task.equation.expr(), volume, task.iso)
        if camera is None:
            camera = frame_camera(volume, task.iso, w, h, cell_mask=mask)
        with kernel_guard():
            result = dsr.render(volume, camera, _tile_scene(), iso=task.iso, cell_mask=mask)
        rgba = _to_rgba(result, camera.height, camera.width)
        error = ""
    except Exception as exc:  # noqa: BLE001 - a surface the renderer cannot draw must not stop a generation
        if camera is not None:
            h, w = camera.height, camera.width
        rgba = np.zeros((h, w, 4), np.uint8)
        result, error = None, f"{type(exc).__name__}: {exc}"
    return Tile(task.index, rgba, volume, camera, result, time.perf_counter() - start, error)


def render_generation_task(task: GenerationTask, settings: GenerationSettings):
    """The worker side of :func:`render_generation` (module-level: workers import it by name).

    Returns the whole :class:`Tile` when ``settings.png`` is false (local threads); otherwise a
    light tile for the wire: the image as PNG bytes in ``rgba``, no volume, and a
    :class:`RenderSummary` (hit mask, counters) for a result.
    """
    tile = _render_task(task, settings)
    if not settings.png:
        return tile
    from workbench.render.sheet import encode_png

    summary = None
    if tile.result is not None:
        counters = {k: (int(v) if isinstance(v, (int, np.integer)) else v)
                    for k, v in dict(getattr(tile.result, "counters", {}) or {}).items()}
        summary = RenderSummary(np.asarray(tile.result.hit_mask, bool), counters)
    return Tile(tile.index, encode_png(tile.rgba), None, tile.camera, summary, tile.seconds, tile.error)


def render_individual(individual, index: int = 0, *, grid: int = 40, size: int = 200, camera=None,
                      volume=None) -> Tile:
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
        Default: :func:`frame_camera` of the surface.
    volume : dsr.Volume, optional
        Re-use a volume voxelised before (re-rendering after the camera turned).
    """
    task = GenerationTask.from_individual(individual, index, camera, volume)
    return _render_task(task, GenerationSettings(int(grid), _size(size)))


def _size(size) -> tuple[int, int]:
    return (int(size), int(size)) if np.isscalar(size) else (int(size[0]), int(size[1]))


def render_generation(
    individuals: Sequence,
    *,
    grid: int = 40,
    size: int = 200,
    cameras: Sequence | None = None,
    volumes: Sequence | None = None,
    workers: int | None = None,
    executor=None,
    on_tile: Callable[[Tile], None] | None = None,
    progress: bool = True,
    desc: str = "rendering",
) -> list[Tile]:
    """Render every individual of a generation through an executor.

    Parameters
    ----------
    individuals : sequence of Individual
    grid, size : int
        See :func:`render_individual`.
    cameras, volumes : sequence, optional
        One camera / volume per individual (None entries: the default).  Volumes are used by a
        local executor only; cluster workers voxelise from the equation (the same samples).
    workers : int, optional
        Threads of the local executor made when ``executor`` is not given; default
        ``min(len(individuals), os.cpu_count())``.  See :class:`~workbench.render.executor.LocalExecutor`
        for how the cores are shared.
    executor : Executor, optional
        Where to render (left open); default a :class:`~workbench.render.executor.LocalExecutor` with
        ``workers`` threads, closed afterwards.
    on_tile : callable, optional
        Called with each :class:`Tile` as soon as it is done, in the calling thread, in order of
        completion (so a GUI may draw it right away).
    progress : bool, default: True
        A tqdm bar on stderr.

    Returns
    -------
    list of Tile
        In generation order.
    """
    from tqdm import tqdm

    from workbench.render.executor import LocalExecutor, TaskError
    from workbench.render.sheet import decode_png

    n = len(individuals)
    cameras = list(cameras) if cameras is not None else [None] * n
    volumes = list(volumes) if volumes is not None else [None] * n
    if len(cameras) != n or len(volumes) != n:
        raise ValueError("need one camera and one volume (or None) per individual")
    if n == 0:
        return []
    own = executor is None
    if own:
        executor = LocalExecutor(max(1, min(n, workers or os.cpu_count() or 1)))
    local = isinstance(executor, LocalExecutor)
    settings = GenerationSettings(int(grid), _size(size), png=not local)
    tasks = [GenerationTask.from_individual(ind, i, cameras[i], volumes[i] if local else None)
             for i, ind in enumerate(individuals)]
    tiles: list[Tile | None] = [None] * n
    bar = tqdm(total=n, desc=desc, unit="surface", file=sys.stderr, disable=not progress, leave=False)
    try:
        for i, tile in executor.map(render_generation_task, tasks, args=(settings,), progress=bar):
            if isinstance(tile, TaskError):  # its worker kept dying: a blank tile that says so
                w, h = (cameras[i].width, cameras[i].height) if cameras[i] is not None else settings.size
                tile = Tile(i, np.zeros((h, w, 4), np.uint8), None, cameras[i], None, 0.0, tile.message)
            elif not local:
                if isinstance(tile.rgba, (bytes, bytearray)):
                    tile.rgba = decode_png(tile.rgba)
                # The mesh view voxelises here, when (if ever) it is asked for.
                tile._source = (tasks[i].equation, settings.grid)
            tiles[i] = tile
            if on_tile is not None:
                on_tile(tile)
    finally:
        bar.close()
        if own:
            executor.close()
    return tiles  # type: ignore[return-value]


def composite(rgba: np.ndarray, background=BACKGROUND) -> np.ndarray:
    """``rgba`` (H, W, 4) uint8 over an opaque background colour → (H, W, 3) uint8
    (:func:`workbench.render.sheet.composite` on the workbench's background)."""
    return _composite(rgba, background)


def write_contact_sheet(path, tiles: Sequence, shape=None, **kwargs) -> str:
    """The contact sheet of a generation, written to ``path`` as PNG, atomically.

    Parameters
    ----------
    path : str or path-like
    tiles : sequence of Tile or (H, W, 3|4) images
    shape : (rows, cols), optional
        Default :func:`workbench.evolve.selection.grid_shape` (20 → 4 × 5, the window's layout).
    **kwargs
        Passed to :func:`workbench.render.sheet.contact_sheet`: ``badges``, ``favourites``,
        ``title``, ``gap``, …  ``notes`` defaults to :func:`tile_note` of each tile.

    Returns
    -------
    str
        The path.
    """
    from workbench.render.sheet import contact_sheet
    from workbench.evolve.selection import grid_shape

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
    hit = getattr(getattr(tile, "result", None), "hit_mask", None)
    if hit is not None and not np.asarray(hit).any():
        return "no surface"
    return ""
