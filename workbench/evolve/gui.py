"""``workbench evolve``: breed surfaces in a PyVista grid of subplots.

Every subplot shows one surface of the current generation – its DSR image as the renderer's
textured background, or (toggle ``t``) an interactive mesh, the contour of the same volume seen
through the same camera.  Turning one subplot turns all of them (each keeps its own framing); in
DSR view the DSR images follow the mouse at reduced resolution while it drags or the wheel turns
(:meth:`EvolveApp.preview_dsr`, the resolution adapting to a frame budget) and are re-rendered at
full resolution when it is released – never a stale image of a previous view.

A click (press and release without moving) chooses a surface; the order of the clicks is the
ranking, shown as a badge inside the tile and a border round it; a second click unchooses.
Tiles are numbered from 1 on screen; :attr:`EvolveApp.selection` and the session hold 0-based
indices.  The subplot under the mouse is computed
from the pixel position and the grid shape (:func:`workbench.evolve.selection.subplot_at`), not by
VTK's picking, so it is right in every subplot of a 10×10 grid.

The window is a thin layer over :class:`workbench.evolve.session.Session` and
:class:`workbench.evolve.selection.Selection`; every action is a method (``app.breed()``…) bound to a
key, and the session is autosaved after every ranking and every generation.

Keys
----
See :data:`KEYS` (also shown on screen by ``h``).
"""

from __future__ import annotations

import os
import subprocess
import sys
import time
from typing import Sequence

import numpy as np

from workbench.imaging.text import font_path
from workbench.render.generation import BACKGROUND, composite, render_generation, tile_note, write_contact_sheet
from workbench.evolve.selection import Selection, grid_shape, subplot_at
from workbench.render.viability import tile_badge
from workbench.evolve.session import Session

__all__ = ["EvolveApp", "KEYS", "contact_sheet_path", "export_individual", "key_help"]

#: Key bindings: keysym → (method name, help text); the one table of the window's keys (the
#: help overlay, the README and `workbench evolve --help` list it).  One meaning per key across
#: the workbench's windows: ``h`` help, ``q`` quit and ``p`` screenshot mean the same in
#: ``workbench inspect``; ``i`` is the inspector's view key there, so the inspector opens with ``v``
#: here.  ``+``/``=``, ``-``, ``c`` and ``o`` are left to the breeding controls (more different /
#: more similar children, prefer closed surfaces).
KEYS = {
    "n": ("breed", "breed the next generation from the ranking"),
    "Return": ("breed", None),
    "b": ("back", "back to the previous generation"),
    "BackSpace": ("back", None),
    "f": ("forward", "forward to the newest generation bred from this one"),
    "s": ("save", "save the session (it also autosaves)"),
    "x": ("export_chosen", "export the chosen surfaces (mesh .ply + volume .vti)"),
    "v": ("inspect", "view the first chosen surface in `workbench inspect`"),
    "t": ("toggle_view", "toggle DSR image / interactive mesh"),
    "l": ("toggle_lineage", "show / hide the lineage of the first chosen surface"),
    "m": ("toggle_favourite", "mark / unmark the first chosen surface as a favourite"),
    "u": ("clear", "unchoose all"),
    "r": ("reset_cameras", "reset the cameras"),
    "p": ("save_screenshot", "save a screenshot into the session's screenshots/"),
    "plus": ("more_different", "more different children (mutation spread, crossovers, newcomers)"),
    "equal": ("more_different", None),
    "minus": ("more_similar", "more similar children"),
    "o": ("toggle_prefer_closed", "prefer closed surfaces (re-draw children cut by the box)"),
    "d": ("cycle_method", "next render method: linear, exact, refine (DSR), analytic (on the tree)"),
    "h": ("toggle_help", "show / hide this help"),
    "question": ("toggle_help", None),
    "q": ("quit", "save and quit"),
}

_CACHED_GENERATIONS = 8  # generations whose tiles (and volumes) stay in memory
_CLICK_SLOP = 4  # pixels a press may move and still count as a click, not a drag
_BADGE_COLOUR = (0.95, 0.62, 0.08)  # = #f29e14, also the web page's
_BORDER_PX = 3  # width of the border around a chosen tile
#: While the mouse drags, the DSR images are re-rendered at 1/scale of the tile size, the scale
#: chosen so that a frame of the whole grid stays within this many seconds (20 frames/s).
_PREVIEW_BUDGET = 0.05
_PREVIEW_SCALES = (2, 3, 4, 6, 8)
_LABEL_COLOUR = (1.0, 1.0, 1.0)


def contact_sheet_path(session: Session, gen: int) -> str:
    """Where the contact sheet of generation ``gen`` lives in the session directory."""
    return os.path.join(session.directory, "generations", f"gen-{gen:04d}.png")


_KEY_NAMES = {"Return": "Enter", "BackSpace": "Backspace", "question": "?"}


def key_help(keys: dict, mouse: Sequence[str] = ()) -> str:
    """The help overlay's text: mouse actions, then each action once with all of its keys.

    ``keys`` maps keysym → (method, text or None); a None text is another key for the action
    named by the first key bound to the same method (``n`` and ``Enter`` both breed).
    """
    names: dict[str, list[str]] = {}
    texts: dict[str, str] = {}
    for key, (method, text) in keys.items():
        names.setdefault(method, []).append(_KEY_NAMES.get(key, key))
        if text:
            texts.setdefault(method, text)
    lines = list(mouse)
    for method, text in texts.items():
        lines.append(f"{', '.join(names[method])}: {text}")
    return "\n".join(lines)


def _help_text() -> str:
    return key_help(KEYS, ["click: choose / unchoose (click order = ranking, badges 1, 2, 3 ...)",
                           "drag: turn all views (DSR follows at reduced resolution)",
                           "wheel: zoom all views", ""])


def _mesh_of(volume, iso: float):
    import pyvista as pv

    from workbench.vtk.bridge import volume_to_imagedata

    grid = volume_to_imagedata(volume)
    if not (np.nanmin(volume.values) <= iso <= np.nanmax(volume.values)):
        return pv.PolyData()
    return grid.contour([iso], scalars="f", method="flying_edges", compute_normals=True)


def export_individual(session: Session, gen: int, index: int, directory: str | None = None,
                      grid: int | None = None) -> dict:
    """Write one individual's mesh (``.ply``), volume (``.vti``) and equation file (``.txt``).

    The equation file is an equation-renderer file (``ga.files``) with the individual's domain,
    so ``workbench inspect``, ``render`` and ``validate`` take it directly.

    Returns ``{"mesh": path, "volume": path, "equation": path}``.  Files are written atomically.
    """
    from ga.atomic import atomic_path, atomic_write_text
    from workbench.render.generation import voxelise_individual
    from workbench.vtk.bridge import volume_to_imagedata

    ind = session.individual(gen, index)
    directory = directory or os.path.join(session.directory or ".", "exports")
    os.makedirs(directory, exist_ok=True)
    stem = os.path.join(directory, f"gen-{gen:04d}-{index + 1:03d}")
    volume = voxelise_individual(ind, grid or session.params.grid)
    mesh = _mesh_of(volume, ind.iso)
    paths = {"mesh": stem + ".ply", "volume": stem + ".vti", "equation": stem + ".txt"}
    for key, obj in (("mesh", mesh), ("volume", volume_to_imagedata(volume))):
        with atomic_path(paths[key]) as tmp:
            obj.save(tmp)
    from ga.files import format_equation_file

    from workbench.evolve.session import zero_level

    # An equation-renderer file (the paper's format plus our domain line): `workbench render`,
    # `workbench inspect` and `workbench validate` read it as it is.
    atomic_write_text(paths["equation"], format_equation_file(
        [zero_level(ind)], grid=grid or session.params.grid, layout=(1, 1), domain=ind.domain))
    return paths


class EvolveApp:
    """The ``evolve`` window over a :class:`Session`.

    Parameters
    ----------
    session : Session
        The session shown (and autosaved, if it has a directory).
    window_size : (width, height), optional
        Default: ``cols × tile`` by ``rows × tile`` pixels, at most 1400 × 1000.
    off_screen : bool, default: False
        Render without a window (tests, benchmarks).
    workers : int, optional
        Threads for rendering a generation (default: all cores); ignored with ``executor``.
    executor : workbench.render.executors.Executor, optional
        Where generations render (e.g. a ``DaskExecutor``); left open.  Default: local threads.
    progress : bool, default: True
        A tqdm progress bar on stderr while a generation renders.

    Attributes
    ----------
    plotter : pyvista.Plotter
    selection : Selection
        The ranking of the current generation, in click order.
    mode : {"dsr", "mesh"}
    """

    def __init__(self, session: Session, *, window_size: Sequence[int] | None = None,
                 off_screen: bool = False, workers: int | None = None, progress: bool = True,
                 title: str = "workbench evolve", executor=None):
        import pyvista as pv

        self.session = session
        self._title = title
        self.workers = workers
        self.executor = executor
        self.progress = progress
        self.mode = "dsr"
        self.shape = grid_shape(max([session.params.population] + [len(g) for g in session.generations]))
        rows, cols = self.shape
        if window_size is None:
            tile = min(session.params.tile, 1400 // cols, 1000 // rows)
            window_size = (cols * tile, rows * tile)
        self.plotter = pv.Plotter(shape=self.shape, window_size=list(window_size), off_screen=off_screen,
                                  border=False, title=title)
        self.plotter.disable_anti_aliasing()
        self.plotter.set_background(tuple(c / 255 for c in BACKGROUND))
        self.renderers = [self.plotter.renderers[i] for i in range(rows * cols)]
        self.tiles: dict[int, list] = {}  # generation id → tiles (a cache: back is instant)
        self._meshes: dict[tuple[int, int], object] = {}
        self._mesh_actors: list = [None] * len(self.renderers)
        self._labels: list = []
        self._badges: list = []
        self._notes: list = []  # "no surface" where a tile shows nothing
        self._borders: list = []  # around the chosen tiles
        self._interacting = False  # the views are turning: DSR previews at reduced resolution
        self._preview_scale = _PREVIEW_SCALES[1]
        self.preview_seconds: list[float] = []  # time of each preview frame (the benchmark reads it)
        self._press: tuple[int, int] | None = None
        self._dragging = False
        self._base: list = [None] * len(self.renderers)  # per subplot (focal, distance) of the fit
        self._syncing = False
        self._states: dict[int, tuple] = {}
        self.lineage_shown = False
        self.help_shown = False
        self.messages: list[str] = []
        self.closed = False
        self._writer = None  # background writer of contact sheets
        self._resize_timer = None
        self._drawn_tile_size = None  # subplot size the DSR images were rendered at
        self._pending: list = []
        self._build_overlay()
        self._build_labels()
        self._bind_events()
        self.selection = Selection(len(session.current), session.current.ranking)
        self.show_generation()

    # -- construction -----------------------------------------------------------------------
    def _build_overlay(self):
        import vtk

        win = self.plotter.render_window
        layers = win.GetNumberOfLayers()
        win.SetNumberOfLayers(layers + 2)
        # Lightbox (lineage picture) over the grid, then the text (status, help) over that.
        self._lightbox = vtk.vtkRenderer()
        self._lightbox.SetLayer(layers)
        self._lightbox.SetViewport(0, 0, 1, 1)
        self._lightbox.InteractiveOff()
        self._lightbox.SetPreserveColorBuffer(0)
        self._lightbox.DrawOff()
        self._overlay = vtk.vtkRenderer()
        self._overlay.SetLayer(layers + 1)
        self._overlay.SetViewport(0, 0, 1, 1)
        self._overlay.InteractiveOff()
        win.AddRenderer(self._lightbox)
        win.AddRenderer(self._overlay)
        self._status = self._text_actor(self._overlay, "", (0.005, 0.005), 12, justify="left", vjustify="bottom",
                                        background=(0, 0, 0), opacity=0.6)
        self._help = self._text_actor(self._overlay, _help_text(), (0.5, 0.5), 14, justify="left",
                                      vjustify="center", background=(0.05, 0.05, 0.1), opacity=0.85)
        self._help.GetPositionCoordinate().SetValue(0.25, 0.5)
        self._help.VisibilityOff()

    @staticmethod
    def _text_actor(renderer, text, position, size, *, justify="left", vjustify="top", colour=_LABEL_COLOUR,
                    bold=False, background=None, opacity=0.0):
        import vtk

        actor = vtk.vtkTextActor()
        actor.SetInput(text)
        prop = actor.GetTextProperty()
        prop.SetFontFamily(vtk.VTK_FONT_FILE)  # the contact sheets' typeface
        prop.SetFontFile(font_path(bold))
        prop.SetFontSize(int(size))
        prop.SetColor(*colour)
        prop.SetBold(bold)
        prop.SetShadow(background is None)
        {"left": prop.SetJustificationToLeft, "right": prop.SetJustificationToRight,
         "center": prop.SetJustificationToCentered}[justify]()
        {"top": prop.SetVerticalJustificationToTop, "bottom": prop.SetVerticalJustificationToBottom,
         "center": prop.SetVerticalJustificationToCentered}[vjustify]()
        if background is not None:
            prop.SetBackgroundColor(*background)
            prop.SetBackgroundOpacity(opacity)
        coord = actor.GetPositionCoordinate()
        coord.SetCoordinateSystemToNormalizedViewport()
        coord.SetValue(*position)
        renderer.AddViewProp(actor)
        return actor

    @staticmethod
    def _border_actor(renderer, tile_size: tuple[int, int]):
        """A frame ``_BORDER_PX`` wide just inside ``renderer``'s viewport.

        Four filled quads in normalized viewport coordinates, not wide lines: OpenGL draws wide
        lines slowly in software (a 10 × 10 grid of framed tiles lagged behind the clicks).
        """
        import vtk

        w, h = tile_size
        ex, ey = 1.0 / w, 1.0 / h  # one pixel of margin
        bx, by = _BORDER_PX / w, _BORDER_PX / h
        quads = [(ex, ey, 1 - ex, ey + by), (ex, 1 - ey - by, 1 - ex, 1 - ey),  # bottom, top
                 (ex, ey, ex + bx, 1 - ey), (1 - ex - bx, ey, 1 - ex, 1 - ey)]  # left, right
        points = vtk.vtkPoints()
        polys = vtk.vtkCellArray()
        for x0, y0, x1, y1 in quads:
            polys.InsertNextCell(4)
            for x, y in ((x0, y0), (x1, y0), (x1, y1), (x0, y1)):
                polys.InsertCellPoint(points.InsertNextPoint(x, y, 0.0))
        poly = vtk.vtkPolyData()
        poly.SetPoints(points)
        poly.SetPolys(polys)
        coordinate = vtk.vtkCoordinate()
        coordinate.SetCoordinateSystemToNormalizedViewport()
        mapper = vtk.vtkPolyDataMapper2D()
        mapper.SetInputData(poly)
        mapper.SetTransformCoordinate(coordinate)
        actor = vtk.vtkActor2D()
        actor.SetMapper(mapper)
        actor.GetProperty().SetColor(*_BADGE_COLOUR)
        actor.VisibilityOff()
        renderer.AddViewProp(actor)
        return actor

    def _build_labels(self):
        rows, cols = self.shape
        size = max(9, int(min(self.window_size[0] / cols, self.window_size[1] / rows) / 11))
        for i, ren in enumerate(self.renderers):
            self._labels.append(self._text_actor(ren, str(i + 1), (0.04, 0.96), size))
            # The rank badge sits inside its own tile's border, clear of the next tile's number
            # (a badge on the edge read as "1 8" with the number beside it).
            badge = self._text_actor(ren, "", (0.93, 0.93), int(size * 1.3), justify="right", colour=(0, 0, 0),
                                     bold=True, background=_BADGE_COLOUR, opacity=1.0)
            badge.GetTextProperty().SetFrame(True)
            badge.GetTextProperty().SetFrameColor(0, 0, 0)
            badge.VisibilityOff()
            self._badges.append(badge)
            note = self._text_actor(ren, "", (0.5, 0.5), max(8, size - 2), justify="center", vjustify="center",
                                    colour=(0.6, 0.6, 0.65))
            note.VisibilityOff()
            self._notes.append(note)
            self._borders.append(self._border_actor(ren, self.tile_size()))

    def _bind_events(self):
        iren = self.plotter.iren
        iren.clear_key_event_callbacks()
        for key, (method, _) in KEYS.items():
            iren.add_key_event(key, getattr(self, method))
        # VTK's default key handling ('e' exits, 'w' wireframe, '3' stereo…) would fight ours:
        # an observer on the style's CharEvent replaces its OnChar.
        style = iren.interactor.GetInteractorStyle()
        if style is not None:
            style.AddObserver("CharEvent", lambda *_: None)
        inter = iren.interactor
        inter.AddObserver("LeftButtonPressEvent", self._on_press, 10.0)
        # Once a button is down the camera style grabs the interactor's focus and the mouse-move
        # and release events go to the style alone: follow the drag through the style's
        # InteractionEvent and the release through the style's observers (pyvista#4976).
        inter.AddObserver("MouseMoveEvent", self._on_move, 10.0)
        inter.AddObserver("LeftButtonReleaseEvent", self._on_release, 10.0)
        if style is not None:
            style.AddObserver("InteractionEvent", self._on_move, 10.0)
            style.AddObserver("LeftButtonReleaseEvent", self._on_release, 10.0)
        self.plotter.render_window.AddObserver("StartEvent", self._sync_cameras)
        # A resized window stretches the DSR images: re-render them at the new subplot size
        # once the resizing has stopped for a moment (a one-shot timer, restarted by each event).
        self.plotter.render_window.AddObserver("WindowResizeEvent", self._on_resize)
        inter.AddObserver("TimerEvent", self._on_timer)
        # The wheel zooms without a release event: re-render the DSR images the same way.
        for event in ("MouseWheelForwardEvent", "MouseWheelBackwardEvent"):
            inter.AddObserver(event, self._on_wheel, 10.0)  # before the style zooms and draws

    # -- properties -------------------------------------------------------------------------
    @property
    def window_size(self) -> tuple[int, int]:
        return tuple(int(v) for v in self.plotter.window_size)  # type: ignore[return-value]

    @property
    def generation(self):
        return self.session.current

    def tile_size(self) -> tuple[int, int]:
        """Pixel size ``(width, height)`` of one subplot."""
        rows, cols = self.shape
        w, h = self.window_size
        return max(8, w // cols), max(8, h // rows)

    # -- drawing ----------------------------------------------------------------------------
    def show_generation(self):
        """Draw the current generation (rendering it first if it is not cached)."""
        gen = self.session.current
        self.selection = Selection(len(gen), gen.ranking)
        for note in self._notes:
            note.VisibilityOff()
        for i, ren in enumerate(self.renderers):
            if self._mesh_actors[i] is not None:
                ren.RemoveActor(self._mesh_actors[i])
                self._mesh_actors[i] = None
            ren.TexturedBackgroundOff()
            self._labels[i].SetVisibility(i < len(gen))
        if gen.id not in self.tiles:
            self._render_tiles()
        else:
            self.tiles[gen.id] = self.tiles.pop(gen.id)  # most recently used last
            for tile in self.tiles[gen.id]:
                self._set_tile_image(tile)
                self._set_camera(tile.index, tile.camera)
        if self.mode == "mesh":
            self._show_meshes(True)
        self._update_badges()
        self._update_status()
        self.plotter.render()

    def _render_tiles(self, cameras=None, volumes=None):
        gen = self.session.current
        w, h = self.tile_size()
        last = [time.perf_counter(), 0.0]  # time of the last redraw, its cost

        def on_tile(tile):
            self._set_tile_image(tile)
            if cameras is None:
                self._set_camera(tile.index, tile.camera)
            # The grid fills in as tiles finish, but a redraw of a 10 x 10 window costs tens of
            # milliseconds in software OpenGL: redraw only after 3x its cost has passed, so
            # that at most a quarter of the time goes to showing progress.
            now = time.perf_counter()
            if now - last[0] > max(0.05, 3.0 * last[1]):
                self.plotter.render()
                last[0] = time.perf_counter()
                last[1] = last[0] - now

        self._drawn_tile_size = (w, h)
        tiles = render_generation(
            gen.individuals, grid=self.session.params.grid, size=(w, h), cameras=cameras, volumes=volumes,
            workers=self.workers, executor=self.executor, on_tile=on_tile, progress=self.progress, desc=f"generation {gen.id}",
            method=self.session.params.method,
        )
        self.tiles.pop(gen.id, None)
        self.tiles[gen.id] = tiles
        # A bounded cache: volumes are 4·grid³ bytes per surface.  Going back further re-renders.
        while len(self.tiles) > _CACHED_GENERATIONS:
            old = next(iter(self.tiles))
            del self.tiles[old]
            for key in [k for k in self._meshes if k[0] == old]:
                del self._meshes[key]
        for message in {t.error for t in tiles if t.error}:
            self.messages.append(message)
        return tiles

    def _set_tile_image(self, tile):
        ren = self.renderers[tile.index]
        note = tile_note(tile) or tile_badge(tile)  # "closed" / "cut" (issue 12)
        self._notes[tile.index].SetInput(note)
        self._notes[tile.index].SetVisibility(bool(note))
        self._set_texture(tile.index, tile.rgba)
        ren.SetTexturedBackground(self.mode == "dsr")

    def _set_texture(self, index: int, rgba: np.ndarray):
        """Show ``rgba`` (any size: it is stretched over the tile) as subplot ``index``'s image."""
        import pyvista as pv

        ren = self.renderers[index]
        texture = pv.Texture(np.ascontiguousarray(composite(rgba)))
        w, h = self.tile_size()
        texture.SetInterpolate(rgba.shape[1] < w or rgba.shape[0] < h)  # a preview: smooth, not blocks
        ren.SetBackgroundTexture(texture)
        ren._dsr_texture = texture  # noqa: SLF001 - keep the texture alive with the renderer

    def _set_camera(self, index: int, camera):
        if camera is None:
            return
        ren = self.renderers[index]
        # PyVista resets an "unset" camera to its default view the first time a mesh is added:
        # mark ours as set.
        ren.camera_set = True
        cam = ren.GetActiveCamera()
        cam.SetPosition(*camera.position)
        cam.SetFocalPoint(*camera.focal_point)
        cam.SetViewUp(*camera.view_up)
        cam.SetViewAngle(camera.view_angle)
        cam.SetParallelProjection(camera.parallel_projection)
        cam.SetParallelScale(camera.parallel_scale)
        self._base[index] = (np.array(camera.focal_point), float(camera.distance))
        ren.ResetCameraClippingRange()
        self._states[index] = self._camera_state(cam)

    def _mesh(self, index: int):
        gen = self.session.current
        key = (gen.id, index)
        if key not in self._meshes:
            tile = self.tiles[gen.id][index]
            self._meshes[key] = _mesh_of(tile.volume, gen.individuals[index].iso) if tile.volume is not None else None
        return self._meshes[key]

    def _show_meshes(self, visible: bool):
        gen = self.session.current
        for i in range(len(gen)):
            ren = self.renderers[i]
            if visible and self._mesh_actors[i] is None:
                mesh = self._mesh(i)
                if mesh is None or mesh.n_points == 0:
                    continue
                self.plotter.subplot(*divmod(i, self.shape[1]))
                self._mesh_actors[i] = self.plotter.add_mesh(mesh, color=(0.85, 0.82, 0.75), smooth_shading=True,
                                                             reset_camera=False, name=f"mesh-{i}")
            if self._mesh_actors[i] is not None:
                self._mesh_actors[i].SetVisibility(visible)
            ren.SetTexturedBackground(not visible and i < len(self.tiles.get(gen.id, [])))
            ren.ResetCameraClippingRange()

    def _update_badges(self):
        badges = self.selection.badges()
        gen = self.session.current
        for i, badge in enumerate(self._badges):
            rank = badges.get(i)
            self._borders[i].SetVisibility(rank is not None)
            fav = (gen.id, i) in self.session.favourites
            if rank is None and not fav:
                badge.VisibilityOff()
            else:
                badge.SetInput((f" {rank} " if rank is not None else "") + ("*" if fav else ""))
                badge.VisibilityOn()

    def _update_status(self):
        gen = self.session.current
        origin = "first generation" if gen.parent is None else f"bred from generation {gen.parent}"
        chosen = ", ".join(str(i + 1) for i in self.selection.ranking) or "none"
        self._status.SetInput(f"generation {gen.id} ({origin}, {len(self.session.generations)} in session) | "
                              f"view: {self.mode} ({self.session.params.method}) | chosen: {chosen} | h: help")
        self.plotter.render_window.SetWindowName(f"{self._title} - generation {gen.id}")

    # -- mouse ------------------------------------------------------------------------------
    def _on_press(self, obj, _event):
        self._press = tuple(obj.GetEventPosition())
        self._dragging = False

    def _on_move(self, obj, _event):
        if self._press is None or self._dragging:
            return
        x, y = self.plotter.iren.interactor.GetEventPosition()
        if abs(x - self._press[0]) > _CLICK_SLOP or abs(y - self._press[1]) > _CLICK_SLOP:
            self._dragging = True
            # The DSR images follow the views at reduced resolution while the mouse drags
            # (see _sync_cameras), full resolution on release.
            self._interacting = self.mode == "dsr"

    def _on_release(self, obj, _event):
        if self._press is None:
            return  # the second of the interactor's and the style's release observers
        press, self._press = self._press, None
        if self._dragging:
            self._dragging = False
            if self.mode == "dsr":
                self.rerender_dsr()  # full resolution for the view where the mouse let go
            return
        self.click(*press)

    def click(self, x: float, y: float) -> int | None:
        """A click at display position ``(x, y)`` (VTK coordinates, y up): choose / unchoose.

        Returns the individual's index, or None if the click hit no surface.
        """
        if self.lineage_shown:
            self.toggle_lineage()
            return None
        hit = subplot_at(x, y, self.window_size, self.shape)
        if hit is None:
            return None
        index = hit[0] * self.shape[1] + hit[1]
        if index >= len(self.session.current):
            return None
        self.selection.toggle(index)
        self.session.set_ranking(self.selection.ranking)
        self._autosave()
        self._update_badges()
        self._update_status()
        self.plotter.render()
        return index

    # -- window size ------------------------------------------------------------------------
    def _on_wheel(self, *_):
        # Previews while the wheel turns (its zoom renders follow), full resolution once still.
        self._interacting = self.mode == "dsr"
        self._schedule_rerender()

    def _on_resize(self, *_):
        if self.tile_size() != self._drawn_tile_size:
            self._schedule_rerender()

    def _schedule_rerender(self, delay_ms: int = 300):
        """Re-render the DSR images once the window has been still for ``delay_ms``."""
        if self.mode != "dsr" or self.closed:
            return
        inter = self.plotter.iren.interactor
        if self._resize_timer is not None:
            inter.DestroyTimer(self._resize_timer)
        self._resize_timer = inter.CreateOneShotTimer(delay_ms)

    def _on_timer(self, obj, _event):
        # (The timer id does not reach Python observers reliably – GetTimerEventId() is 0 on
        # X – but each event replaces the pending timer, so a timer event while one is pending
        # is that one.)
        if self._resize_timer is not None:
            self._resize_timer = None
            if self.tile_size() != self._drawn_tile_size:
                self.resized()
            elif self.mode == "dsr" and not self.closed:
                self.rerender_dsr()

    def resized(self):
        """Re-render the DSR images at the subplots' present pixel size (after a resize)."""
        if self.tile_size() == self._drawn_tile_size or self.closed:
            return
        if self.mode == "dsr":
            self.rerender_dsr()
            self._say("re-rendered the images at {}x{} pixels".format(*self.tile_size()))
        # In mesh view nothing is stretched; the DSR images are re-rendered on the way back.

    # -- cameras ----------------------------------------------------------------------------
    @staticmethod
    def _camera_state(cam) -> tuple:
        return (*cam.GetPosition(), *cam.GetFocalPoint(), *cam.GetViewUp(), cam.GetViewAngle())

    def _sync_cameras(self, *_):
        """Before each render: copy the orientation and zoom of a camera that moved to the others.

        The camera that moved is found by value (VTK bumps every camera's modification time
        whenever it resets a clipping range, so times say nothing).
        """
        if self._syncing:
            return
        n = len(self.session.current)
        cams = [self.renderers[i].GetActiveCamera() for i in range(n)]
        moved = [i for i, c in enumerate(cams)
                 if self._base[i] is not None and self._states.get(i) != self._camera_state(c)]
        if not moved:
            return
        self._syncing = True
        try:
            src_index = moved[0]
            src = cams[src_index]
            _, base_dist = self._base[src_index]
            dop = np.subtract(src.GetFocalPoint(), src.GetPosition())
            zoom = np.linalg.norm(dop) / base_dist
            dop = dop / np.linalg.norm(dop)
            for i, cam in enumerate(cams):
                if i != src_index and self._base[i] is not None:
                    focal, dist = self._base[i]
                    cam.SetFocalPoint(*focal)
                    cam.SetPosition(*(focal - dop * dist * zoom))
                    cam.SetViewUp(*src.GetViewUp())
                    cam.SetViewAngle(src.GetViewAngle())
                    self.renderers[i].ResetCameraClippingRange()
            self._states = {i: self._camera_state(c) for i, c in enumerate(cams)}
            if self._interacting and self.mode == "dsr":
                # Here, before the frame is drawn: the frame shows the previews, never the
                # images of the previous view (one render per mouse move, not two).
                self.preview_dsr()
        finally:
            self._syncing = False

    def preview_dsr(self) -> float:
        """Re-render every DSR image for the current cameras at reduced resolution.

        The scale (1/2 … 1/8 of the tile size) adapts so that the whole grid takes about
        ``_PREVIEW_BUDGET`` seconds; the images are stretched over their tiles until the full
        resolution ones replace them (:meth:`rerender_dsr`).  Returns the seconds it took.
        """
        from workbench.render.generation import render_individual
        from workbench.vtk.bridge import camera_from_vtk

        gen = self.session.current
        tiles = self.tiles.get(gen.id)
        if not tiles:
            return 0.0
        start = time.perf_counter()
        w, h = self.tile_size()
        scale = self._preview_scale
        pw, ph = max(8, w // scale), max(8, h // scale)
        for tile in tiles:
            if tile.error:
                continue  # a blank with its note: nothing to turn
            camera = camera_from_vtk(self.renderers[tile.index].GetActiveCamera(), pw, ph)
            small = render_individual(gen.individuals[tile.index], tile.index, grid=self.session.params.grid,
                                      camera=camera, volume=tile.volume, method=self.session.params.method)
            self._set_texture(tile.index, small.rgba)
        seconds = time.perf_counter() - start
        self.preview_seconds.append(seconds)
        k = _PREVIEW_SCALES.index(scale)
        if seconds > _PREVIEW_BUDGET and k + 1 < len(_PREVIEW_SCALES):
            self._preview_scale = _PREVIEW_SCALES[k + 1]
        elif seconds < _PREVIEW_BUDGET / 3 and k > 0:
            self._preview_scale = _PREVIEW_SCALES[k - 1]
        return seconds

    def dsr_cameras(self) -> list:
        """The subplots' VTK cameras as ``dsr.Camera`` at the subplot's pixel size."""
        from workbench.vtk.bridge import camera_from_vtk

        w, h = self.tile_size()
        return [camera_from_vtk(self.renderers[i].GetActiveCamera(), w, h) for i in range(len(self.session.current))]

    def rerender_dsr(self):
        """Re-render the DSR images for the cameras as they are now (after the view turned)."""
        self._interacting = False
        self._sync_cameras()
        gen = self.session.current
        volumes = [t.voxelised for t in self.tiles[gen.id]]  # none from a cluster: workers voxelise
        self._render_tiles(cameras=self.dsr_cameras(), volumes=volumes)
        if self.mode == "dsr":
            self._show_meshes(False)
        self.plotter.render()

    def reset_cameras(self):
        """Back to each surface's own framing."""
        gen = self.session.current
        self.tiles.pop(gen.id, None)
        self.show_generation()

    # -- actions (keys) ---------------------------------------------------------------------
    def breed(self):
        """Breed the next generation from the ranking, render it and autosave."""
        if not self.selection.ranking:
            return self._say("choose at least one surface (click it) before breeding")
        parent = self.session.current.id
        self.session.set_ranking(self.selection.ranking)
        try:
            self.session.breed()
        except (ValueError, TypeError) as exc:  # a breeder that refuses must not kill the window
            return self._say(f"cannot breed: {exc}")
        self._write_sheet(parent)  # the parent's sheet, now with its ranking badges
        self.show_generation()
        self._write_sheet(self.session.current_id)
        self._autosave()
        return self.session.current

    # -- breeding controls (issue 12): diversity and closed surfaces ---------------------------
    def _set_breed_option(self, key, value):
        from dataclasses import replace

        options = dict(self.session.params.breed)
        options[key] = value
        self.session.params = replace(self.session.params, breed=options)
        self._autosave()

    def more_different(self):
        """One step towards more different children (``diversity`` + 1, see the session)."""
        return self._step_diversity(+1)

    def more_similar(self):
        """One step towards more similar children (``diversity`` - 1)."""
        return self._step_diversity(-1)

    def _step_diversity(self, step: int):
        from workbench.evolve.session import DIVERSITY_RANGE

        lo, hi = DIVERSITY_RANGE
        level = min(hi, max(lo, int(self.session.params.breed.get("diversity", 0)) + step))
        self._set_breed_option("diversity", level)
        self._say(f"diversity {level:+d} (from {lo} more similar to {hi} more different)")
        return level

    def toggle_prefer_closed(self):
        """Prefer closed surfaces: children cut by the box are drawn again."""
        viability = dict(self.session.params.breed.get("viability", {}) or {})
        viability["prefer_closed"] = not viability.get("prefer_closed", False)
        self._set_breed_option("viability", viability)
        self._say("prefer closed surfaces: " + ("on" if viability["prefer_closed"] else "off"))
        return viability["prefer_closed"]

    def cycle_method(self):
        """The next render method of the tiles (``SessionParams.method``: linear → exact → refine
        → analytic → linear), saved with the session; the generation on screen is re-rendered."""
        from dataclasses import replace

        from workbench.render import TASK_METHODS

        method = TASK_METHODS[(TASK_METHODS.index(self.session.params.method) + 1) % len(TASK_METHODS)]
        self.session.params = replace(self.session.params, method=method)
        self._autosave()
        current = self.session.current_id
        for gid in [g for g in self.tiles if g != current]:  # rendered by the old method
            del self.tiles[gid]
        if current in self.tiles and self.mode == "dsr":
            self.rerender_dsr()
        self._update_status()
        self._say(f"render method: {method}")
        return method

    def back(self):
        """Show the generation the current one was bred from."""
        if self.session.back():
            self.show_generation()
            self._autosave()
        else:
            self._say("this is the first generation")

    def forward(self):
        if self.session.forward():
            self.show_generation()
            self._autosave()
        else:
            self._say("no generation was bred from this one yet")

    def save(self):
        """Save the session and the contact sheet of the current generation."""
        if self.session.directory is None:
            return self._say("the session has no directory (start it with --session DIR)")
        path = self.session.save()
        self._write_sheet(self.session.current_id)
        self.flush()
        self._say(f"saved {path}")
        return path

    def export_chosen(self):
        """Export every chosen surface: mesh, volume and equation into ``SESSION/exports``."""
        if not self.selection.ranking:
            return self._say("choose the surfaces to export first")
        gen = self.session.current_id
        try:
            written = [export_individual(self.session, gen, i) for i in self.selection.ranking]
        except OSError as exc:
            return self._say(f"export failed: {exc}")
        self._say(f"exported {len(written)} surface(s) to {os.path.dirname(written[0]['mesh'])}")
        return written

    def inspect(self):
        """Open the first chosen surface's volume in ``workbench inspect`` (a new process)."""
        if not self.selection.ranking:
            return self._say("choose a surface to inspect first")
        paths = export_individual(self.session, self.session.current_id, self.selection.ranking[0])
        cmd = [sys.executable, "-m", "workbench.cli", "inspect", paths["equation"],
               "--grid", str(max(60, self.session.params.grid)), "--export-dir", os.path.dirname(paths["equation"])]
        self._say("opening " + " ".join(cmd[2:]))
        return subprocess.Popen(cmd)

    def toggle_view(self):
        """Switch between DSR images and interactive meshes."""
        self.mode = "mesh" if self.mode == "dsr" else "dsr"
        if self.mode == "dsr":
            self.rerender_dsr()
        else:
            self._show_meshes(True)
        self._update_status()
        self.plotter.render()

    def toggle_help(self):
        self.help_shown = not self.help_shown
        self._help.SetVisibility(self.help_shown)
        self.plotter.render()

    def toggle_favourite(self):
        if not self.selection.ranking:
            return self._say("choose the surface to mark first")
        self.session.toggle_favourite(self.selection.ranking[0])
        self._autosave()
        self._update_badges()
        self.plotter.render()

    def toggle_lineage(self):
        """Show (or hide) the lineage picture of the first chosen surface over the grid."""
        import pyvista as pv

        if self.lineage_shown:
            self.lineage_shown = False
            self._lightbox.DrawOff()
            self.plotter.render()
            return None
        if not self.selection.ranking:
            return self._say("choose a surface to see its lineage")
        from workbench.evolve.lineage import lineage_image, write_lineage

        gen, index = self.session.current_id, self.selection.ranking[0]
        image = lineage_image(self.session, gen, index, tiles=self.tiles)
        if self.session.directory is not None:
            write_lineage(os.path.join(self.session.directory, "lineage", f"gen-{gen:04d}-{index + 1:03d}.png"),
                          image)
        self._lineage_texture = pv.Texture(np.ascontiguousarray(image[..., :3]))
        self._lightbox.SetBackgroundTexture(self._lineage_texture)
        self._lightbox.TexturedBackgroundOn()
        self._lightbox.DrawOn()
        self.lineage_shown = True
        self.plotter.render()
        return image

    def clear(self):
        self.selection.clear()
        self.session.set_ranking([])
        self._autosave()
        self._update_badges()
        self._update_status()
        self.plotter.render()

    def quit(self):
        self.close()

    def close(self):
        """Autosave, finish writing the contact sheets and close the window."""
        self._autosave()
        self.flush()
        if self._writer is not None:
            self._writer.shutdown(wait=True)
            self._writer = None
        if not self.closed:
            self.closed = True
            self.plotter.close()

    # -- helpers ----------------------------------------------------------------------------
    def _say(self, message: str):
        self.messages.append(message)
        print(f"evolve: {message}", file=sys.stderr)
        self._status.SetInput(message)
        if not self.closed:
            self.plotter.render()
        return None

    def _autosave(self):
        if self.session.directory is not None:
            self.session.autosave()

    def _write_sheet(self, gen: int):
        """Write generation ``gen``'s contact sheet in the background (see :meth:`flush`)."""
        if self.session.directory is None or gen not in self.tiles:
            return None
        g = self.session.generations[gen]
        path = contact_sheet_path(self.session, gen)
        os.makedirs(os.path.dirname(path), exist_ok=True)
        badges = {i: r + 1 for r, i in enumerate(g.ranking)}
        favs = [i for (fg, i) in self.session.favourites if fg == gen]
        title = f"generation {gen}" + (f" (bred from {g.parent})" if g.parent is not None else "")
        # Encoding a 1000 x 800 PNG takes a noticeable fraction of the breed key's time; the
        # window need not wait for it.  One writer thread keeps the sheets in order.
        if self._writer is None:
            from concurrent.futures import ThreadPoolExecutor

            self._writer = ThreadPoolExecutor(max_workers=1, thread_name_prefix="sheets")
        future = self._writer.submit(write_contact_sheet, path, list(self.tiles[gen]), badges=badges,
                                     favourites=favs, title=title)
        self._pending.append(future)
        return path

    def flush(self) -> list[str]:
        """Wait for the contact sheets being written; returns their paths (errors are reported)."""
        done, self._pending = self._pending, []
        paths = []
        for future in done:
            try:
                paths.append(future.result())
            except OSError as exc:
                self._say(f"contact sheet not written: {exc}")
        return paths

    def save_screenshot(self) -> str | None:
        """Write the window to ``SESSION/screenshots/evolve-NNN.png``; returns the path."""
        if self.session.directory is None:
            return self._say("the session has no directory")
        directory = os.path.join(self.session.directory, "screenshots")
        os.makedirs(directory, exist_ok=True)
        n = len([f for f in os.listdir(directory) if f.startswith("evolve-")])
        path = os.path.join(directory, f"evolve-{n:03d}.png")
        from workbench.render.generation import write_png

        write_png(path, self.screenshot())
        self._say(f"screenshot {path}")
        return path

    def screenshot(self, path: str | None = None) -> np.ndarray:
        """The window as an (H, W, 3) uint8 image (also written to ``path`` if given)."""
        self.plotter.render()
        image = self.plotter.screenshot(path, return_img=True)
        return image

    def key(self, keysym: str):
        """Simulate a key press (as a test or script would type it)."""
        inter = self.plotter.iren.interactor
        inter.Enable()  # an off-screen interactor ignores events until enabled
        inter.SetKeySym(keysym)
        inter.SetKeyCode(keysym if len(keysym) == 1 else "\0")
        inter.KeyPressEvent()
        inter.CharEvent()
        inter.KeyReleaseEvent()

    def mouse_click(self, x: int, y: int):
        """Simulate a left click at display position ``(x, y)`` through the interactor."""
        inter = self.plotter.iren.interactor
        inter.Enable()  # an off-screen interactor ignores events until enabled
        inter.SetEventInformation(int(x), int(y), 0, 0, "\0", 0, None)
        inter.MouseMoveEvent()
        inter.LeftButtonPressEvent()
        inter.LeftButtonReleaseEvent()

    def mouse_drag(self, start, end, steps: int = 5, *, release: bool = True):
        """Simulate a left-button drag from ``start`` to ``end`` (display coordinates).

        ``release=False`` keeps the button down (a drag in progress) and returns the interactor,
        whose ``LeftButtonReleaseEvent()`` ends it.
        """
        inter = self.plotter.iren.interactor
        inter.Enable()  # an off-screen interactor ignores events until enabled
        inter.SetEventInformation(int(start[0]), int(start[1]), 0, 0, "\0", 0, None)
        inter.MouseMoveEvent()
        inter.LeftButtonPressEvent()
        for k in range(1, steps + 1):
            x = start[0] + (end[0] - start[0]) * k / steps
            y = start[1] + (end[1] - start[1]) * k / steps
            inter.SetEventInformation(int(x), int(y), 0, 0, "\0", 0, None)
            inter.MouseMoveEvent()
        if release:
            inter.LeftButtonReleaseEvent()
        return inter

    def centre_of(self, index: int) -> tuple[int, int]:
        """Display position (VTK, y up) of the centre of subplot ``index``."""
        from workbench.evolve.selection import subplot_rect

        x0, y0, x1, y1 = subplot_rect(*divmod(index, self.shape[1]), self.window_size, self.shape)
        return int((x0 + x1) / 2), int((y0 + y1) / 2)

    def show(self, **kwargs):
        """Open the window and run its event loop until it is closed."""
        try:
            self.plotter.show(**kwargs)
        finally:
            self.close()
