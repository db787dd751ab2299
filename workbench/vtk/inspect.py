"""Interactive 3-D inspection of one surface: live DSR, the VTK contour mesh, picking, exports.

:class:`InspectState` holds everything that is not a window (the volume, the contour mesh, the
current view, the last pick, exports) so that tests drive it directly; :class:`Inspector` wires
it to a PyVista plotter.

The window opens on the **live DSR view**: the surface is rendered by ``dsr.render`` for every
camera move (:class:`workbench.vtk.plotting.DsrView`) – at half resolution while the mouse
drags, at full resolution on release – and composited by depth with the picked point.

Keys (shown in the window)
--------------------------
=========  ===================================================================================
``i``      cycle the view: live DSR → 3-D VTK contour mesh → VTK contour image → VTK
           volume-mapper image (the images are of the *current* camera, redone on release; the
           volume mapper takes seconds and says so in the status line while it works)
right-click  pick a point of the surface (the DSR hit under the mouse, or the mesh): its
           coordinates and f there (trilinear from the volume, and exact from the equation)
``x``      export a watertight, printable STL in millimetres (:mod:`workbench.vtk.export`)
``F2``     export the contour mesh as STL   ``F3``  … as PLY      ``F4``  … as OBJ
``F5``     export the mesh as VTP        ``F6``  export the volume as VTI
``h``      show / hide the help (these keys)
``q``      quit
=========  ===================================================================================

Exports are written into ``export_dir`` as ``<label>.<ext>`` (``<label>-print.stl`` for ``x``),
atomically by the project's one recipe (:func:`ga.atomic.atomic_path`): a temporary file in the
same directory, then renamed; a new file gets the usual permissions (0644 under umask 022).
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ga.atomic import atomic_path
from workbench.imaging.text import font_path
from workbench.render import analytic_keywords, dsr_method_keywords

__all__ = ["InspectState", "Inspector", "PickInfo", "VIEWS", "EXPORT_KEYS", "VIEW_KEY",
           "PRINT_KEY", "PRINT_SIZE_MM"]

#: The views ``i`` cycles through, in order; the window opens on the first.
VIEWS = ("dsr", "mesh", "vtk-contour", "vtk-volume")
VIEW_KEY = "i"
#: Key → export format.
EXPORT_KEYS = {"F2": "stl", "F3": "ply", "F4": "obj", "F5": "vtp", "F6": "vti"}
#: Key of the printable (watertight, millimetre) STL, and its largest extent.
PRINT_KEY = "x"
PRINT_SIZE_MM = 50.0
_VIEW_TITLES = {
    "dsr": "live DSR, follows the camera (right-click picks)",
    "mesh": "3-D: VTK flying-edges contour (rotate / zoom; right-click picks)",
    "vtk-contour": "image: VTK contour, current camera (redone on release)",
    "vtk-volume": "image: VTK GPU volume mapper (iso-surface), current camera (redone on release)",
}


@dataclass(frozen=True)
class PickInfo:
    """A picked point: world coordinates and the field there."""

    point: tuple[float, float, float]
    f_volume: float
    f_exact: float | None

    def text(self) -> str:
        x, y, z = self.point
        s = f"picked ({x:.4g}, {y:.4g}, {z:.4g}): f = {self.f_volume:.6g} (trilinear)"
        if self.f_exact is not None:
            s += f", {self.f_exact:.6g} (equation)"
        return s


def _trilinear(volume, point) -> float:
    from scipy.ndimage import map_coordinates

    idx = (np.asarray(point, float) - np.asarray(volume.origin)) / np.asarray(volume.spacing)
    return float(map_coordinates(np.asarray(volume.values, np.float64), idx.reshape(3, 1),
                                 order=1, mode="nearest")[0])


class InspectState:
    """The inspector's state, independent of any window.

    Parameters
    ----------
    source : workbench.vtk.validate.Source
        Volume, iso value, and the equation when there is one.
    export_dir : path, default: "."
    scene : dsr.Scene, optional
        Lights and material of the image views.
    method : one of ``workbench.render.TASK_METHODS``, default: "linear"
        How the live DSR view renders: ``dsr.render``'s linear, exact or refine from the
        volume, or ``analytic`` – the equation on its tree (``dsr.render_analytic``, no grid).
        The mesh and VTK views are the volume's whatever the method.

    Raises
    ------
    ValueError
        ``refine`` or ``analytic`` of a volume file (it has no equation), or an unknown method.
    """

    def __init__(self, source, *, export_dir=".", scene=None, method: str = "linear"):
        from workbench.render import volume_pole_mask
        from workbench.vtk.renderers import contour_mesh

        self.source = source
        self.volume = source.volume
        self.iso = float(source.iso)
        self.scene = scene
        self.method = method
        # dsr.render's method keywords, or analytic's programs: built once (ValueError for
        # refine or analytic of a volume file: it has no equation)
        self.analytic = (analytic_keywords(source.expr, source.domain or self.volume.bounds)
                         if method == "analytic" else None)
        self.refine = dsr_method_keywords(method, source.expr) if self.analytic is None else None
        self.export_dir = Path(export_dir)
        # The pole cells of a tree (issue 13): no view draws a sheet where f jumps through
        # infinity; None for a volume file or a tree without denominators.  resolve_source has
        # them already; a Source built by hand gets them here.
        self.cell_mask = getattr(source, "cell_mask", None)
        if self.cell_mask is None and source.expr is not None:
            self.cell_mask = volume_pole_mask(source.expr, self.volume, self.iso)
        self.mesh = contour_mesh(self.volume, self.iso, cell_mask=self.cell_mask)
        self.view_index = 0
        self.last_pick: PickInfo | None = None
        self.exported: list[Path] = []
        self.print_report = None
        self._f = None
        if source.expr is not None:
            from ga import compile_expr

            self._f = compile_expr(source.expr)

    @property
    def view(self) -> str:
        return VIEWS[self.view_index]

    @property
    def label(self) -> str:
        safe = "".join(c if c.isalnum() or c in "-_." else "_" for c in self.source.label)
        return safe or "surface"

    @property
    def infix(self) -> str:
        return self.source.infix or f"volume {self.source.label}, iso = {self.iso:g}"  # VTK's font has no τ

    @property
    def constants_text(self) -> str:
        """``a1 = 12, a2 = 5, …`` for the equation's constants ('' for a volume file)."""
        if self.source.expr is None:
            return ""
        consts = self.source.expr.constants
        return ", ".join(f"{name} = {value:g}" for name, value in consts.items())

    def next_view(self) -> str:
        self.view_index = (self.view_index + 1) % len(VIEWS)
        return self.view

    def pick(self, point) -> PickInfo:
        """Record a picked world point and the field value there."""
        p = tuple(float(v) for v in np.asarray(point, float).reshape(3))
        exact = None
        if self._f is not None:
            exact = float(np.asarray(self._f(*(np.array([v]) for v in p))).reshape(-1)[0])
        self.last_pick = PickInfo(p, _trilinear(self.volume, p), exact)
        return self.last_pick

    def image(self, view: str, camera) -> np.ndarray:
        """(H, W, 4) uint8 rendering of ``view`` for ``camera``."""
        import dsr

        from workbench.vtk.renderers import render_contour, render_volume_mapper

        if view == "dsr" and self.analytic is not None:
            kw = self.analytic
            return dsr.render_analytic(kw["tape"], camera, self.scene, iso=self.iso, domain=kw["domain"],
                                       gradient=kw["gradient"], outputs=("rgba",)).rgba
        if view == "dsr":
            return dsr.render(self.volume, camera, self.scene, iso=self.iso, outputs=("rgba",),
                              cell_mask=self.cell_mask, **self.refine).rgba
        if view == "vtk-contour":
            return render_contour(self.volume, camera, self.iso, self.scene, normals=False,
                                  cell_mask=self.cell_mask).rgba
        if view == "vtk-volume":
            return render_volume_mapper(self.volume, camera, self.iso, self.scene).rgba
        raise ValueError(f"no image for view {view!r}; expected one of {VIEWS[1:]}")

    def export(self, fmt: str) -> Path:
        """Write the mesh (stl, ply, obj, vtp), the volume (vti) or, for ``"print"``, the
        watertight millimetre STL of :func:`workbench.vtk.export.export_mesh`; returns the path."""
        fmt = fmt.lower().lstrip(".")
        if fmt == "print":
            from workbench.vtk.export import export_mesh

            self.export_dir.mkdir(parents=True, exist_ok=True)
            path, self.print_report = export_mesh(self.volume, self.export_dir / f"{self.label}-print.stl",
                                                  iso=self.iso, size_mm=PRINT_SIZE_MM)
            self.exported.append(path)
            return path
        if fmt not in EXPORT_KEYS.values():
            raise ValueError(f"unknown export format {fmt!r}; expected stl, ply, obj, vtp, vti or print")
        path = self.export_dir / f"{self.label}.{fmt}"
        path.parent.mkdir(parents=True, exist_ok=True)
        # Every writer here needs a file name: each writes a temporary one that replaces `path`.
        if fmt in ("stl", "ply", "vtp"):
            with atomic_path(path) as tmp:
                self.mesh.save(tmp)
        elif fmt == "obj":
            import vtk

            writer = vtk.vtkOBJWriter()
            writer.SetInputData(self.mesh)
            with atomic_path(path) as tmp:
                writer.SetFileName(tmp)
                if not writer.Write():
                    raise OSError(f"could not write {path}")
        else:
            from workbench.vtk.bridge import volume_to_imagedata

            with atomic_path(path) as tmp:
                volume_to_imagedata(self.volume).save(tmp)
        self.exported.append(path)
        return path


class Inspector:
    """A PyVista window on an :class:`InspectState`.

    Parameters
    ----------
    state : InspectState
    off_screen : bool, default: False
    window_size : (width, height), default: (800, 800)
    interactive_scale : float, default: 0.5
        Resolution of the live DSR view while the mouse drags, relative to the window.

    Attributes
    ----------
    dsr_view : workbench.vtk.plotting.DsrView
        The live DSR surface (visible in the ``dsr`` view).
    """

    def __init__(self, state: InspectState, *, off_screen: bool = False, window_size=(800, 800),
                 interactive_scale: float = 0.5):
        import pyvista as pv
        import vtk

        import dsr

        from workbench.vtk.bridge import apply_camera
        from workbench.vtk.plotting import DsrView
        from workbench.vtk.renderers import scene_params

        self.state = state
        params = scene_params(state.scene)
        if off_screen:
            pv.global_theme.multi_samples = 0
        self.plotter = pl = pv.Plotter(off_screen=off_screen, window_size=tuple(window_size))
        if off_screen:
            pl.disable_anti_aliasing()
        pl.set_background(params.background)
        w, h = pl.window_size
        self.mesh_actor = None
        if state.mesh.n_points:
            self.mesh_actor = pl.add_mesh(state.mesh, color=params.colour, smooth_shading=True,
                                          show_scalar_bar=False, name="surface", scalars=None)
        self.dsr_view = DsrView(pl.renderer, state.volume, state.iso, state.scene,
                                method=state.method, interactive_scale=interactive_scale,
                                method_keywords=state.refine, cell_mask=state.cell_mask,
                                analytic_keywords=state.analytic)
        apply_camera(dsr.auto_camera(state.volume, state.iso, width=w, height=h), pl,
                     bounds=state.volume.bounds)
        # font_size 8 is about 5.6 px a character: wrap to the window, or a small window (or a
        # --screenshot of --size 300) cuts the equation off at its right edge.
        self._columns = columns = max(16, int((w - 10) / 5.6))
        text = state.infix if len(state.infix) <= 400 else state.infix[:397] + "..."
        text = _wrap(text, columns) + ("\n" + _wrap(state.constants_text, columns) if state.constants_text else "")
        ink = "black" if np.mean(params.background) > 0.5 else "white"
        self.equation_text = pl.add_text(text, position="upper_left", font_size=8,
                                         name="equation", color=ink, font_file=font_path())
        self.status_text = pl.add_text(self._status(), position="lower_left", font_size=8,
                                       name="status", color=ink, font_file=font_path())
        self.pick_text = pl.add_text("", position="upper_right", font_size=8, name="pick",
                                     color=ink, font_file=font_path())
        # Images are shown on a second layer with a pixel-exact parallel camera, so that the
        # 3-D camera they were rendered for stays untouched underneath.
        pl.ren_win.SetNumberOfLayers(2)
        self.image_renderer = vtk.vtkRenderer()
        self.image_renderer.SetLayer(1)
        self.image_renderer.InteractiveOff()
        self.image_actor = vtk.vtkImageActor()
        self.image_actor.InterpolateOff()
        placeholder = vtk.vtkImageData()  # an input from the start: VTK errors on none
        placeholder.SetDimensions(1, 1, 1)
        placeholder.AllocateScalars(vtk.VTK_UNSIGNED_CHAR, 4)
        self.image_actor.SetInputData(placeholder)
        self.image_actor.VisibilityOff()
        self.image_renderer.AddActor(self.image_actor)
        pl.ren_win.AddRenderer(self.image_renderer)
        # `h`: the keys, over the 3-D view and the images alike (on the image layer).
        self.help_text = pl.add_text("\n".join(f"{key}: {text}" for key, text in HELP_KEYS),
                                     position=(0.2 * w, 0.35 * h), font_size=10, name="help", color="white")
        self.help_text.GetTextProperty().SetBackgroundColor(0.05, 0.05, 0.1)
        self.help_text.GetTextProperty().SetBackgroundOpacity(0.85)
        self.help_text.VisibilityOff()
        pl.renderer.RemoveActor(self.help_text)
        self.image_renderer.AddActor(self.help_text)
        pl.add_key_event("h", self.on_help_key)
        for annotation in (self.equation_text, self.status_text, self.pick_text):
            pl.renderer.RemoveActor(annotation)  # on top of images too
            self.image_renderer.AddActor(annotation)
        self.current_image: np.ndarray | None = None
        self.pick_actor = None
        self._show_view()

        pl.add_key_event(VIEW_KEY, self.on_view_key)
        for key, fmt in EXPORT_KEYS.items():
            pl.add_key_event(key, lambda fmt=fmt: self.on_export_key(fmt))
        pl.add_key_event(PRINT_KEY, lambda: self.on_export_key("print"))
        iren = pl.iren.interactor if pl.iren is not None else None
        if iren is not None:
            iren.AddObserver("StartInteractionEvent", self.on_drag_start)
            iren.AddObserver("EndInteractionEvent", self.on_drag_end)
            iren.AddObserver("RightButtonPressEvent", self.on_right_click, 1.0)
        if self.mesh_actor is not None:
            pl.enable_point_picking(callback=self.on_pick, picker="cell", show_message=False,
                                    show_point=False)

    # -- events ------------------------------------------------------------------------------
    def _status(self, note: str = "") -> str:
        columns = getattr(self, "_columns", 1000)
        first = f"view: {_VIEW_TITLES[self.state.view]}"
        if self.state.view == "dsr" and self.state.method != "linear":
            first += f" – method {self.state.method}"
        return (_wrap(note or first, columns) + "\n"
                + _wrap(f"[{VIEW_KEY}] view  [{PRINT_KEY}] print STL  [F2-F4] STL/PLY/OBJ  [F5] VTP  "
                        "[F6] VTI  [q] quit", columns))

    def _say(self, note: str = "") -> None:
        self.status_text.set_text("lower_left", self._status(note))

    def current_camera(self):
        from workbench.vtk.bridge import camera_from_vtk

        w, h = self.plotter.window_size
        return camera_from_vtk(self.plotter.renderer.GetActiveCamera(), w, h)

    def _show_view(self) -> None:
        """Show the state's view: the live DSR actor, the mesh actor, or an image of it."""
        view = self.state.view
        live = view in ("dsr", "mesh")
        self.dsr_view.actor.SetVisibility(view == "dsr")
        if self.mesh_actor is not None:
            self.mesh_actor.SetVisibility(view == "mesh")
        if live:
            self.image_actor.VisibilityOff()
            self.current_image = None
            self._say()
        else:
            self._render_image()

    def _render_image(self) -> None:
        view = self.state.view
        if view == "vtk-volume":
            # Seconds of work on a software GL: say so first (one frame with the note), so the
            # window is never frozen without a word.
            self._say(f"working: VTK GPU volume mapper at {self.plotter.window_size[0]}×"
                      f"{self.plotter.window_size[1]} … (this takes seconds)")
            self.plotter.render()
        started = time.perf_counter()
        self.show_image(self.state.image(view, self.current_camera()))
        self._say(f"view: {_VIEW_TITLES[view]} – rendered in {time.perf_counter() - started:.2f} s")

    def on_view_key(self) -> None:
        self.state.next_view()
        self._show_view()
        self.plotter.render()

    def on_drag_start(self, *_) -> None:
        self.dsr_view.interacting = True

    def on_drag_end(self, *_) -> None:
        self.dsr_view.interacting = False
        if self.state.view in ("vtk-contour", "vtk-volume"):
            self._render_image()  # an image of the camera the drag left
        self.plotter.render()  # DSR: the full-resolution frame on release

    def show_image(self, rgba: np.ndarray) -> None:
        """Show an (H, W, 4) image pixel for pixel over the 3-D view."""
        import pyvista as pv

        h, w = rgba.shape[:2]
        img = pv.ImageData(dimensions=(w, h, 1))
        img.point_data["rgba"] = np.ascontiguousarray(rgba[::-1]).reshape(-1, 4)  # VTK: bottom row first
        img.point_data.active_scalars_name = "rgba"
        self._image_data = img
        self.image_actor.SetInputData(img)
        self.image_actor.VisibilityOn()
        self.dsr_view.actor.SetVisibility(False)
        if self.mesh_actor is not None:
            self.mesh_actor.SetVisibility(False)
        cam = self.image_renderer.GetActiveCamera()
        cam.ParallelProjectionOn()
        cx, cy = (w - 1) / 2.0, (h - 1) / 2.0
        cam.SetFocalPoint(cx, cy, 0.0)
        cam.SetPosition(cx, cy, 1000.0)
        cam.SetViewUp(0.0, 1.0, 0.0)
        cam.SetParallelScale(h / 2.0)
        cam.SetClippingRange(1.0, 2000.0)
        self.current_image = rgba

    def on_export_key(self, fmt: str) -> None:
        try:
            path = self.state.export(fmt)
        except ValueError as exc:  # e.g. no solid to print at this iso value
            self.pick_text.set_text("upper_right", f"not written: {exc}")
        else:
            note = f"wrote {path}"
            if fmt == "print" and self.state.print_report is not None:
                r = self.state.print_report
                note += f" ({r.triangles} triangles, watertight, {max(r.extent):.0f} mm)"
            self.pick_text.set_text("upper_right", _wrap(note, max(16, self._columns // 2)))
        self.plotter.render()

    def pick_pixel(self, x: int, y: int):
        """Pick the DSR hit under display pixel ``(x, y)`` (VTK's: y from the bottom).

        Returns the :class:`PickInfo`, or None when the ray there missed the surface.
        """
        point = self.dsr_view.world_point(x, y)
        if point is None:
            return None
        self.on_pick(point)
        return self.state.last_pick

    def on_right_click(self, *_) -> None:
        if self.state.view != "dsr":
            return  # the mesh view picks with VTK's cell picker
        x, y = self.plotter.iren.interactor.GetEventPosition()
        self.pick_pixel(x, y)

    def on_pick(self, point) -> None:
        if point is None:
            return
        import pyvista as pv

        info = self.state.pick(point)
        self.pick_text.set_text("upper_right", info.text())
        radius = 0.012 * max(hi - lo for lo, hi in self.state.volume.bounds)
        marker = pv.Sphere(radius=radius, center=info.point)
        # A real sphere in the scene: in front of or behind the DSR surface as it should be.
        self.pick_actor = self.plotter.add_mesh(marker, color="red", name="pick-marker",
                                                pickable=False, reset_camera=False)
        self.plotter.render()

    # -- running ----------------------------------------------------------------------------
    def show(self) -> None:
        self.plotter.show(title=f"workbench inspect {self.state.source.label}")

    def on_help_key(self) -> None:
        """Show or hide the list of keys (``h``, as in every workbench window)."""
        self.help_text.SetVisibility(not self.help_text.GetVisibility())
        self.plotter.render()

    def screenshot(self, path) -> Path:
        """Render one frame and write it as PNG (atomically)."""
        import io

        from PIL import Image

        from ga.atomic import atomic_write_bytes

        self.plotter.ren_win.Render()
        img = self.plotter.screenshot(return_img=True)
        buf = io.BytesIO()
        Image.fromarray(np.asarray(img)).save(buf, format="PNG")
        path = Path(path)
        atomic_write_bytes(path, buf.getvalue())
        return path

    def close(self) -> None:
        self.dsr_view.remove()
        self.plotter.close()


def _wrap(text: str, width: int) -> str:
    lines, line = [], ""
    words = []
    for word in text.split(" "):
        # A word wider than the line (a long product without spaces) is cut, not left to overflow.
        words.extend(word[i:i + width] for i in range(0, max(len(word), 1), width))
    for word in words:
        if line and len(line) + 1 + len(word) > width:
            lines.append(line)
            line = word
        else:
            line = f"{line} {word}" if line else word
    lines.append(line)
    return "\n".join(lines)


#: (key, what it does) as the ``h`` overlay lists them; keys the evolve window has too mean the
#: same there (``h`` help, ``q`` quit).
HELP_KEYS = (
    ("i", "next view: DSR, mesh, VTK contour, VTK volume mapper"),
    ("right-click", "pick a point: coordinates and f there"),
    ("drag / wheel", "turn / zoom"),
    ("F2 F3 F4", "export the mesh as STL / PLY / OBJ"),
    ("F5 F6", "export the mesh as VTP / the volume as VTI"),
    ("x", "write a watertight, printable STL in millimetres"),
    ("h", "show / hide this help"),
    ("q", "quit"),
)
__all__.append("HELP_KEYS")
