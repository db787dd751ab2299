"""Render a generation: voxelise and DSR-render every surface in parallel, and contact sheets.

The numba kernels of :mod:`dsr` release the GIL (``nogil=True``) and NumPy releases it in its
large-array loops, so a :class:`~concurrent.futures.ThreadPoolExecutor` keeps both cores busy
without pickling volumes to other processes.  Tiles are handed to a callback as they finish (the
GUI fills its grid that way) and a tqdm bar on stderr shows the progress.

Examples
--------
>>> from ga import X, Y, Z, const                                     # doctest: +SKIP
>>> from workbench.session import Individual
>>> tiles = render_generation([Individual(X*X + Y*Y + Z*Z - const("a1", 400.0))], size=64)
>>> tiles[0].rgba.shape
(64, 64, 4)
"""

from __future__ import annotations

import contextlib
import os
import sys
import threading
import time
from concurrent.futures import ThreadPoolExecutor, as_completed
from dataclasses import dataclass
from typing import Callable, Sequence

import numpy as np

__all__ = [
    "Tile",
    "voxelise_individual",
    "frame_camera",
    "render_individual",
    "render_generation",
    "contact_sheet",
    "write_contact_sheet",
    "write_png",
    "composite",
    "tile_note",
    "BACKGROUND",
]

#: Colour behind the surfaces (where a ray hits nothing), RGB.
BACKGROUND = (38, 40, 48)


@dataclass
class Tile:
    """One rendered surface of a generation.

    Attributes
    ----------
    index : int
        Position in the generation (0-based).
    rgba : ndarray, shape (H, W, 4), uint8
        The DSR image, row 0 at the top.
    volume : dsr.Volume
        The voxelised function.
    camera : dsr.Camera
        The camera it was rendered with.
    result : RenderResult or None
        Everything :func:`dsr.render` returned (depth, normals, counters); None if it failed.
    seconds : float
        Wall time of voxelising plus rendering.
    error : str
        Why the tile is blank, when it is (``""`` otherwise).
    """

    index: int
    rgba: np.ndarray
    volume: object
    camera: object
    result: object
    seconds: float
    error: str = ""


def voxelise_individual(individual, grid: int = 40):
    """Sample an individual's function on a ``grid³`` lattice over its domain.

    Evaluates the compiled expression once on the whole lattice (rather than slab by slab, as
    :func:`dsr.voxelise` does to bound memory): at the GUI's grid sizes that is a few hundred
    NumPy calls on arrays large enough to release the GIL, instead of thousands of small ones.
    The samples are those of ``dsr.voxelise(f, grid, domain)``, bit for bit.

    Returns
    -------
    dsr.Volume
        float32 values of shape ``(grid, grid, grid)``.
    """
    from dsr import Volume
    from ga.evaluate import compile_expr

    grid = int(grid)
    if grid < 2:
        raise ValueError(f"grid must be at least 2, got {grid}")
    if grid > 128:  # the lattice evaluation holds several grid³ float64 arrays
        from dsr import voxelise

        return voxelise(compile_expr(individual.expr), grid, individual.domain)
    axes = [np.linspace(lo, hi, grid) for lo, hi in individual.domain]
    gx, gy, gz = np.meshgrid(*axes, indexing="ij")
    with np.errstate(all="ignore"):
        values = np.broadcast_to(np.asarray(compile_expr(individual.expr)(gx, gy, gz)), gx.shape)
    values = np.asfortranarray(values, dtype=np.float32)
    spacing = tuple((hi - lo) / (grid - 1) for lo, hi in individual.domain)
    return Volume(values, origin=tuple(lo for lo, _ in individual.domain), spacing=spacing)


_RENDER_LOCK = threading.Lock()


def _render_guard():
    """A lock around ``dsr.render`` when numba's threading layer cannot take concurrent launches.

    numba's ``workqueue`` layer (used when neither TBB nor OpenMP is available) aborts the process
    if two threads launch parallel kernels at once; ``omp`` and ``tbb`` are safe.  Which one is
    used is only known after the first parallel launch, so until then renders take turns.
    """
    try:
        import numba

        layer = numba.threading_layer()
    except (ImportError, ValueError):  # ValueError: no parallel kernel has run yet
        return _RENDER_LOCK
    return _RENDER_LOCK if layer == "workqueue" else contextlib.nullcontext()


def frame_camera(volume, iso: float, width: int, height: int | None = None, **fit_kwargs):
    """A camera framing the surface ``volume = iso`` (its transverse cells; the box if none)."""
    from dsr import Camera

    height = width if height is None else height
    bounds = None
    try:
        from dsr import transverse_bounds

        bounds = transverse_bounds(volume, iso)
    except ImportError:  # pragma: no cover - dsr-renderer not landed
        pass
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


def render_individual(individual, index: int = 0, *, grid: int = 40, size: int = 200, camera=None,
                      volume=None) -> Tile:
    """Voxelise and DSR-render one individual; never raises for a bad surface.

    Parameters
    ----------
    individual : workbench.session.Individual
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
    import dsr

    start = time.perf_counter()
    w, h = (int(size), int(size)) if np.isscalar(size) else (int(size[0]), int(size[1]))
    try:
        if volume is None:
            volume = voxelise_individual(individual, grid)
        if camera is None:
            camera = frame_camera(volume, individual.iso, w, h)
        with _render_guard():
            result = dsr.render(volume, camera, _tile_scene(), iso=individual.iso)
        rgba = _to_rgba(result, camera.height, camera.width)
        error = ""
    except Exception as exc:  # a surface the renderer cannot draw must not stop a generation
        if camera is not None:
            h, w = camera.height, camera.width
        rgba = np.zeros((h, w, 4), np.uint8)
        result, error = None, f"{type(exc).__name__}: {exc}"
    return Tile(index, rgba, volume, camera, result, time.perf_counter() - start, error)


def _cap_numba_threads(n: int) -> None:
    # numba.set_num_threads is thread-local: it caps the parallel regions this worker launches,
    # so that W workers x T numba threads never exceed the cores (no oversubscription).
    try:
        import numba

        numba.set_num_threads(max(1, min(int(n), numba.config.NUMBA_NUM_THREADS)))
    except Exception:  # pragma: no cover - an optimisation only
        pass


def render_generation(
    individuals: Sequence,
    *,
    grid: int = 40,
    size: int = 200,
    cameras: Sequence | None = None,
    volumes: Sequence | None = None,
    workers: int | None = None,
    on_tile: Callable[[Tile], None] | None = None,
    progress: bool = True,
    desc: str = "rendering",
) -> list[Tile]:
    """Render every individual of a generation in parallel.

    Parameters
    ----------
    individuals : sequence of Individual
    grid, size : int
        See :func:`render_individual`.
    cameras, volumes : sequence, optional
        One camera / volume per individual (None entries: the default).
    workers : int, optional
        Threads; default ``min(len(individuals), os.cpu_count())``.  Each caps the numba threads
        of its renders at ``cpu_count // workers``; with one worker the renderer's own parallel
        loops use all cores.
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

    n = len(individuals)
    cameras = list(cameras) if cameras is not None else [None] * n
    volumes = list(volumes) if volumes is not None else [None] * n
    if len(cameras) != n or len(volumes) != n:
        raise ValueError("need one camera and one volume (or None) per individual")
    tiles: list[Tile | None] = [None] * n
    if n == 0:
        return []
    workers = max(1, min(n, workers or os.cpu_count() or 1))
    bar = tqdm(total=n, desc=desc, unit="surface", file=sys.stderr, disable=not progress, leave=False)
    try:
        if workers == 1:
            for i, ind in enumerate(individuals):
                tiles[i] = render_individual(ind, i, grid=grid, size=size, camera=cameras[i], volume=volumes[i])
                bar.update(1)
                if on_tile is not None:
                    on_tile(tiles[i])
        else:
            cores = os.cpu_count() or 1
            with ThreadPoolExecutor(max_workers=workers, thread_name_prefix="dsr", initializer=_cap_numba_threads,
                                    initargs=(max(1, cores // workers),)) as pool:
                futures = [
                    pool.submit(render_individual, ind, i, grid=grid, size=size, camera=cameras[i],
                                volume=volumes[i])
                    for i, ind in enumerate(individuals)
                ]
                for future in as_completed(futures):
                    tile = future.result()
                    tiles[tile.index] = tile
                    bar.update(1)
                    if on_tile is not None:
                        on_tile(tile)
    finally:
        bar.close()
    return tiles  # type: ignore[return-value]


def composite(rgba: np.ndarray, background=BACKGROUND) -> np.ndarray:
    """``rgba`` (H, W, 4) uint8 over an opaque background colour → (H, W, 3) uint8."""
    rgba = np.asarray(rgba)
    alpha = rgba[..., 3:4].astype(np.float32) / 255.0
    out = rgba[..., :3].astype(np.float32) * alpha + np.asarray(background, np.float32) * (1.0 - alpha)
    return np.clip(np.rint(out), 0, 255).astype(np.uint8)


def _font(size: int):
    from PIL import ImageFont

    try:
        return ImageFont.load_default(size=size)
    except TypeError:  # pragma: no cover - Pillow < 10.1
        return ImageFont.load_default()


def label_tile(rgb: np.ndarray, number: int | None = None, badge: int | None = None,
               favourite: bool = False, note: str = "") -> np.ndarray:
    """Draw the tile number (top left), the rank badge (top right) and a note (centre)."""
    from PIL import Image, ImageDraw

    image = Image.fromarray(np.ascontiguousarray(rgb))
    draw = ImageDraw.Draw(image)
    h, w = rgb.shape[:2]
    fs = max(9, min(h, w) // 12)
    font = _font(fs)
    if number is not None:
        draw.text((4, 2), str(number), fill=(255, 255, 255), font=font, stroke_width=2, stroke_fill=(0, 0, 0))
    if badge is not None:
        r = fs * 0.8
        cx, cy = w - r - 4, r + 4
        draw.ellipse((cx - r, cy - r, cx + r, cy + r), fill=(230, 160, 20), outline=(0, 0, 0))
        draw.text((cx, cy), str(badge), fill=(0, 0, 0), font=font, anchor="mm")
    if favourite:  # a five-pointed star, bottom left (drawn: fonts may lack the glyph)
        r_out = fs * 0.7
        cx, cy = r_out + 4, h - r_out - 4
        angles = np.pi / 2 + np.arange(10) * np.pi / 5
        radii = np.where(np.arange(10) % 2 == 0, r_out, r_out * 0.42)
        points = [(cx + r * np.cos(a), cy - r * np.sin(a)) for r, a in zip(radii, angles)]
        draw.polygon(points, fill=(255, 215, 0), outline=(0, 0, 0))
    if note:
        draw.text((w / 2, h / 2), note, fill=(150, 150, 160), font=font, anchor="mm")
    return np.asarray(image)


def contact_sheet(
    images: Sequence[np.ndarray],
    shape: tuple[int, int] | None = None,
    *,
    badges: dict[int, int] | None = None,
    favourites: Sequence[int] = (),
    notes: dict[int, str] | None = None,
    title: str | None = None,
    gap: int = 2,
) -> np.ndarray:
    """Numbered tiles in a grid, one RGB image.

    Parameters
    ----------
    images : sequence of ndarray, each (h, w, 4) or (h, w, 3) uint8
        One per individual, all of one size.
    shape : (rows, cols), optional
        Default :func:`workbench.selection.grid_shape`.
    badges : dict, optional
        ``{index: rank}`` drawn as a badge on the chosen tiles.
    favourites : sequence of int
        Tiles marked with a star.
    notes : dict, optional
        ``{index: text}`` written in the middle of a tile (e.g. "no surface").
    title : str, optional
        A line of text above the grid.
    gap : int, default: 2
        Pixels between tiles.

    Returns
    -------
    ndarray, shape (H, W, 3), uint8
    """
    from .selection import grid_shape

    if not images:
        raise ValueError("no images for a contact sheet")
    h, w = images[0].shape[:2]
    rows, cols = shape or grid_shape(len(images))
    if rows * cols < len(images):
        raise ValueError(f"a {rows}x{cols} grid cannot hold {len(images)} tiles")
    top = 0
    if title:
        top = max(14, h // 8)
    sheet = np.full((top + rows * h + (rows + 1) * gap, cols * w + (cols + 1) * gap, 3), 12, np.uint8)
    badges = badges or {}
    for i, img in enumerate(images):
        if img.shape[:2] != (h, w):
            raise ValueError(f"tile {i} is {img.shape[:2]}, expected {(h, w)}")
        rgb = composite(img) if img.shape[2] == 4 else img
        rgb = label_tile(rgb, i + 1, badges.get(i), i in favourites, (notes or {}).get(i, ""))
        r, c = divmod(i, cols)
        y0, x0 = top + gap + r * (h + gap), gap + c * (w + gap)
        sheet[y0 : y0 + h, x0 : x0 + w] = rgb
    if title:
        from PIL import Image, ImageDraw

        image = Image.fromarray(sheet)
        ImageDraw.Draw(image).text((gap + 2, 1), title, fill=(230, 230, 230), font=_font(top - 4))
        sheet = np.asarray(image).copy()
    return sheet


def write_png(path, rgb: np.ndarray) -> str:
    """Write an (H, W, 3|4) uint8 image as PNG, atomically; returns the path."""
    import io

    from PIL import Image

    from .atomic import atomic_write_bytes

    buffer = io.BytesIO()
    Image.fromarray(np.ascontiguousarray(rgb)).save(buffer, format="PNG")
    atomic_write_bytes(path, buffer.getvalue())
    return os.fspath(path)


def write_contact_sheet(path, tiles: Sequence, shape=None, **kwargs) -> str:
    """:func:`contact_sheet` of tiles (or images) written to ``path`` as PNG, atomically."""
    images = [getattr(t, "rgba", t) for t in tiles]
    if "notes" not in kwargs:
        kwargs["notes"] = {i: tile_note(t) for i, t in enumerate(tiles) if tile_note(t)}
    return write_png(path, contact_sheet(images, shape, **kwargs))


def tile_note(tile) -> str:
    """``"render failed"``, ``"no surface"`` (no pixel hit) or ``""`` for a tile."""
    if getattr(tile, "error", ""):
        return "render failed"
    hit = getattr(getattr(tile, "result", None), "hit_mask", None)
    if hit is not None and not np.asarray(hit).any():
        return "no surface"
    return ""
