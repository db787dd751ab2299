"""The breeding grid as a web page (``workbench serve``), also usable in a Jupyter cell.

A thin layer over :class:`workbench.evolve.session.Session`, as the ``evolve`` window is: a
click on a tile chooses it (the order of the clicks is the ranking, shown as a badge inside the
tile and a border around it), *breed* makes the next generation, *back* / *forward* walk the
session, *save* writes ``session.json`` (it also autosaves after every click and every
generation), *3-D* opens the first chosen surface in an interactive view rendered on the server.

Built on trame (PyVista's web stack): the page is Vue/Vuetify, the state lives in Python, and
the 3-D view is a ``trame-vtk`` remote view of an off-screen PyVista plotter – nothing but a
browser is needed on the other side.

Examples
--------
In a script (blocks until the server stops)::

    app = WebApp(Session.from_library(population=12, directory="s"))
    app.start(port=8080)

In a Jupyter cell (the server runs in the kernel's event loop, the page in an iframe)::

    app = WebApp(session)
    await app.ui.ready
    app.ui
"""

from __future__ import annotations

import argparse
import base64
import io
import os
import sys
from typing import Callable

import numpy as np

from workbench.evolve.selection import Selection, grid_shape
from workbench.evolve.session import Session
from workbench.render.generation import composite, render_generation, tile_note

__all__ = ["WebApp", "tile_png_uri"]

_CACHED_VOLUMES = 8  # generations whose volumes stay in memory (4·grid³ bytes per surface)
_CHOSEN_COLOUR = "#f29e14"  # the badge and border colour of the evolve window
_PAGE_CSS = """
.v-application, .v-main { background: #26282f !important; color: #e8e8ec; }
.wb-grid { display: grid; gap: 6px; padding: 6px; background: #26282f; }
.wb-tile { position: relative; cursor: pointer; border: 4px solid transparent; border-radius: 4px;
           line-height: 0; }
.wb-tile.wb-chosen { border-color: %(c)s; }
.wb-tile img { width: 100%%; height: auto; display: block; image-rendering: auto; }
.wb-number { position: absolute; left: 6px; top: 6px; line-height: 1.2; color: #fff;
             font: 600 14px sans-serif; text-shadow: 0 0 3px #000; }
.wb-badge { position: absolute; right: 6px; top: 6px; line-height: 1.2; min-width: 1.6em;
            text-align: center; padding: 1px 5px; border-radius: 4px; background: %(c)s;
            color: #000; font: 700 15px sans-serif; border: 1px solid #000; }
.wb-note { position: absolute; left: 0; right: 0; top: 45%%; line-height: 1.2; text-align: center;
           color: #9a9aa6; font: 12px sans-serif; }
""" % {"c": _CHOSEN_COLOUR}


_HELP_LINES = (
    "click a tile: choose it; the order of the clicks is the ranking (badge 1 = best)",
    "click a chosen tile again: unchoose it",
    "breed: the next generation from the ranking (the first choice parents the most children)",
    "back / forward: the parent generation / the newest one bred from this one",
    "clear: unchoose all    save: write session.json (it also autosaves after every click)",
    "3-D: the first chosen surface in a view you can turn (drag) and zoom (wheel)",
    "Tiles are numbered from 1, as in the evolve window and on the contact sheets.",
)


def _no_result(method):
    """``method`` for a page event: trame sends a handler's result back, and ours are objects."""

    def handler(*args):
        method(*args)

    handler.__doc__ = method.__doc__
    return handler


def tile_png_uri(rgba: np.ndarray) -> str:
    """A tile image as a ``data:image/png;base64,…`` URI (composited over the grid background).

    Parameters
    ----------
    rgba : (H, W, 4) uint8 array
    """
    from PIL import Image

    buf = io.BytesIO()
    Image.fromarray(np.ascontiguousarray(composite(rgba))).save(buf, format="PNG")
    return "data:image/png;base64," + base64.b64encode(buf.getvalue()).decode("ascii")


class WebApp:
    """A web page over a :class:`Session`: click to rank, breed, back, save, open in 3-D.

    Parameters
    ----------
    session : Session
        The session shown (autosaved after every click and generation if it has a directory).
    name : str, optional
        Name of the trame server (one server per name and process); default: unique per app.
    tile : int, optional
        Tile size in pixels; default the session's ``params.tile``.
    workers : int, optional
        Threads rendering a generation (default: all cores).
    progress : bool, default: False
        A tqdm bar on stderr while a generation renders.

    Attributes
    ----------
    server : trame_server.Server
    ui : the page (a trame layout: ``await app.ui.ready; app.ui`` shows it in a notebook)
    selection : Selection
        The current generation's ranking, 0-based indices in click order; every page shows
        it 1-based (tile numbers and badges).
    """

    _count = 0

    def __init__(self, session: Session, *, name: str | None = None, tile: int | None = None,
                 workers: int | None = None, progress: bool = False):
        from trame.app import get_server

        WebApp._count += 1
        self.session = session
        self.tile = int(tile or session.params.tile)
        self.workers = workers
        self.progress = progress
        self.server = get_server(name or f"workbench-web-{os.getpid()}-{WebApp._count}", client_type="vue3")
        self.state, self.ctrl = self.server.state, self.server.controller
        # trame reads its own options from sys.argv when it starts; ours were parsed already
        # (and pytest's or a Jupyter kernel's are not trame's), so it reads none.
        cli = self.server.cli
        cli.parse_known_args = lambda *_a, **_k: argparse.ArgumentParser.parse_known_args(cli, [])
        self._images: dict[int, list[str]] = {}   # generation id -> tile data URIs
        self._notes: dict[int, list[str]] = {}
        self._tiles: dict[int, list] = {}         # generation id -> Tile (volumes for the 3-D view)
        self.messages: list[str] = []
        self._plotter = None
        self._host = "127.0.0.1"
        self.selection = Selection(len(session.current), session.current.ranking)
        self._build_ui()
        self.refresh()

    # -- page -------------------------------------------------------------------------------
    def _build_ui(self):
        from trame.ui.vuetify3 import VAppLayout
        from trame.widgets import client, html
        from trame.widgets import vtk as vtk_widgets
        from trame.widgets import vuetify3 as v3

        self.state.update({"tiles": [], "columns": 5, "rows": 4, "title": "", "status": "", "chosen": "none",
                           "show3d": False, "label3d": "", "show_help": False, "can_back": False, "can_forward": False,
                           "busy": False, "generations": 1})
        with VAppLayout(self.server, full_height=True) as layout:
            self.ui = layout
            client.Style(_PAGE_CSS)
            with v3.VAppBar(density="compact", color="#1b1c22"):
                v3.VToolbarTitle("{{ title }}", id="wb-title")
                v3.VBtn("breed", id="wb-breed", click=_no_result(self.breed), disabled=("busy",), color=_CHOSEN_COLOUR,
                        variant="flat", classes="mx-1")
                v3.VBtn("back", id="wb-back", click=_no_result(self.back), disabled=("!can_back || busy",), classes="mx-1")
                v3.VBtn("forward", id="wb-forward", click=_no_result(self.forward),
                        disabled=("!can_forward || busy",), classes="mx-1")
                v3.VBtn("clear", id="wb-clear", click=_no_result(self.clear), classes="mx-1")
                v3.VBtn("save", id="wb-save", click=_no_result(self.save), classes="mx-1")
                v3.VBtn("3-D", id="wb-3d", click=_no_result(self.open_3d), classes="mx-1")
                v3.VBtn("help", id="wb-help", click="show_help = !show_help", classes="mx-1")
            with v3.VMain():
                html.Div("chosen (best first): {{ chosen }} | {{ generations }} generations in the session"
                         " | {{ status }}", id="wb-status",
                         style="padding: 4px 10px; font: 13px sans-serif;")
                # The whole grid fits the window's height: a person compares tiles side by side.
                with html.Div(classes="wb-grid",
                              style=("`grid-template-columns: repeat(${columns}, minmax(0, 1fr)); "
                                     "max-width: calc((100vh - 110px) * ${columns} / ${rows});`",)):
                    with html.Div(v_for="t in tiles", key="t.index",
                                  classes=("t.rank ? 'wb-tile wb-chosen' : 'wb-tile'",),
                                  click=(self.choose, "[t.index]"),
                                  __properties=[("data_index", "data-index")], data_index=("t.index",)):
                        html.Img(src=("t.src",), draggable="false")
                        html.Span("{{ t.index + 1 }}", classes="wb-number")
                        html.Span("{{ t.rank }}{{ t.favourite ? ' *' : '' }}", classes="wb-badge",
                                  v_if="t.rank || t.favourite")
                        html.Span("{{ t.note }}", classes="wb-note", v_if="t.note")
            with v3.VDialog(v_model=("show_help",), width="36em"):
                with v3.VCard(id="wb-helptext"):
                    v3.VCardTitle("How to breed")
                    with v3.VCardText():
                        for line in _HELP_LINES:
                            html.Div(line, style="margin: 2px 0;")
                    with v3.VCardActions():
                        v3.VBtn("close", click="show_help = false")
            with v3.VDialog(v_model=("show3d",), width="70vw"):
                with v3.VCard(id="wb-view3d"):
                    v3.VCardTitle("{{ label3d }} (drag to turn, wheel to zoom)")
                    with html.Div(style="height: 60vh; position: relative;"):
                        # The view's client module must be on the page when it loads: the
                        # (off-screen, empty) plotter behind it is made with the page.
                        view = vtk_widgets.VtkRemoteView(self._view_plotter().render_window,
                                                         interactive_ratio=0.5, still_quality=90)
                        self.ctrl.view_update = view.update
                    with v3.VCardActions():
                        v3.VBtn("close", id="wb-close3d", click=_no_result(self.close_3d))

    def refresh(self):
        """Push the current generation, its ranking and the status to the page."""
        gen = self.session.current
        if gen.id not in self._images:
            self._render(gen)
        badges = self.selection.badges()
        favourites = {i for (g, i) in self.session.favourites if g == gen.id}
        self.state.tiles = [
            {"index": i, "src": src, "rank": badges.get(i, 0), "favourite": i in favourites,
             "note": self._notes[gen.id][i]}
            for i, src in enumerate(self._images[gen.id])
        ]
        self.state.rows, self.state.columns = grid_shape(len(gen))
        # Short: the toolbar's buttons share its line.
        origin = "first" if gen.parent is None else f"bred from {gen.parent}"
        self.state.title = f"generation {gen.id} ({origin})"
        self.state.generations = len(self.session.generations)
        self.state.chosen = ", ".join(str(i + 1) for i in self.selection.ranking) or "none"
        self.state.can_back = gen.parent is not None
        self.state.can_forward = any(g.parent == gen.id for g in self.session.generations)

    def _render(self, gen):
        tiles = render_generation(gen.individuals, grid=self.session.params.grid, size=(self.tile, self.tile),
                                  workers=self.workers, progress=self.progress, desc=f"generation {gen.id}",
                                  method=self.session.params.method)
        self._images[gen.id] = [tile_png_uri(t.rgba) for t in tiles]
        self._notes[gen.id] = [tile_note(t) for t in tiles]
        self._tiles[gen.id] = tiles
        # The pictures stay (a few kB each: back is instant), the volumes of old generations go.
        while len(self._tiles) > _CACHED_VOLUMES:
            del self._tiles[next(iter(self._tiles))]

    def _say(self, message: str) -> None:
        self.messages.append(message)
        self.state.status = message

    def _autosave(self):
        if self.session.directory is not None:
            self.session.autosave()

    # -- actions ----------------------------------------------------------------------------
    def choose(self, index: int) -> None:
        """Choose (or unchoose) tile ``index`` (0-based); the click order is the ranking."""
        index = int(index)
        if not 0 <= index < len(self.session.current):
            return
        self.selection.toggle(index)
        self.session.set_ranking(self.selection.ranking)
        self._autosave()
        self.refresh()

    def clear(self) -> None:
        self.selection.clear()
        self.session.set_ranking([])
        self._autosave()
        self.refresh()

    def breed(self):
        """Breed the next generation from the ranking, show it and autosave."""
        if not self.selection.ranking:
            return self._say("choose at least one surface (click it) before breeding")
        self.session.set_ranking(self.selection.ranking)
        try:
            self.session.breed()
        except (ValueError, TypeError) as exc:  # a breeder that refuses must not stop the server
            return self._say(f"cannot breed: {exc}")
        self._show_current()
        self._say(f"bred generation {self.session.current_id}")
        return self.session.current

    def back(self) -> None:
        if self.session.back():
            self._show_current()
        else:
            self._say("this is the first generation")

    def forward(self) -> None:
        if self.session.forward():
            self._show_current()
        else:
            self._say("no generation was bred from this one yet")

    def save(self):
        if self.session.directory is None:
            return self._say("the session has no directory (start it with --session DIR)")
        path = self.session.save()
        self._say(f"saved {path}")
        return path

    def _show_current(self):
        self.selection = Selection(len(self.session.current), self.session.current.ranking)
        self._autosave()
        self.refresh()

    def open_3d(self, index: int | None = None):
        """Show surface ``index`` (0-based; default the first chosen) in the interactive 3-D view."""
        if index is None:
            if not self.selection.ranking:
                return self._say("choose a surface to open in 3-D first")
            index = self.selection.ranking[0]
        gen = self.session.current
        if gen.id in self._tiles:
            volume = self._tiles[gen.id][index].volume
        else:
            from workbench.render.generation import voxelise_individual

            volume = voxelise_individual(gen.individuals[index], self.session.params.grid)
        from workbench.vtk.renderers import contour_mesh

        mesh = contour_mesh(volume, gen.individuals[index].iso)
        if mesh.n_points == 0:
            return self._say(f"surface {index + 1} has no surface in its box")
        plotter = self._view_plotter()
        plotter.clear_actors()
        plotter.add_mesh(mesh, color=(0.85, 0.62, 0.25), smooth_shading=True, name="surface")
        plotter.reset_camera()
        self.state.label3d = f"generation {gen.id}, surface {index + 1}"
        self.state.show3d = True
        self.ctrl.view_update()
        return mesh

    def close_3d(self) -> None:
        self.state.show3d = False

    def _view_plotter(self):
        """The off-screen plotter behind the 3-D view (made once)."""
        if self._plotter is None:
            import pyvista as pv

            self._plotter = pv.Plotter(off_screen=True, window_size=(800, 600))
            self._plotter.set_background((0.15, 0.16, 0.19))
        return self._plotter

    # -- serving ----------------------------------------------------------------------------
    def start(self, port: int = 8080, host: str = "127.0.0.1", *, exec_mode: str = "main",
              on_ready: Callable[[str], None] | None = None, timeout: float | None = None):
        """Serve the page on ``http://host:port/`` (blocking for ``exec_mode="main"``).

        Parameters
        ----------
        port : int, default: 8080
            0 lets the system choose a free port (``on_ready`` is told the URL).
        host : str, default: "127.0.0.1"
            The address bound: this machine only unless told otherwise.
        on_ready : callable, optional
            Called with the page's URL once the server listens.
        timeout : float, optional
            Stop the server after this many seconds (tests, demos); default: never.
        """
        self._host = host

        @self.ctrl.add("on_server_ready")
        def _ready(**_):
            if timeout is not None:
                import asyncio

                loop = asyncio.get_event_loop()
                loop.call_later(float(timeout), lambda: asyncio.ensure_future(self.server.stop()))
            if on_ready is not None:
                on_ready(self.url)

        return self.server.start(port=int(port), host=host, open_browser=False, show_connection_info=False,
                                 disable_logging=True, exec_mode=exec_mode, timeout=0)

    @property
    def url(self) -> str:
        """The page's address once the server listens."""
        from urllib.parse import urlencode

        query = urlencode(getattr(self.server, "url_query_params", {}) or {})
        return f"http://{self._host}:{self.server.port}/" + (f"?{query}" if query else "")

    async def stop(self) -> None:
        """Stop the server (a coroutine: ``await app.stop()`` in a notebook)."""
        await self.server.stop()
        if self._plotter is not None:
            self._plotter.close()
            self._plotter = None

