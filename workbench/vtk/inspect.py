"""Interactive 3-D inspection of one surface: the VTK contour mesh, picking, DSR / VTK images.

:class:`InspectState` holds everything that is not a window (the volume, the contour mesh, the
current view, the last pick, exports) so that tests drive it directly; :class:`Inspector` wires
it to a PyVista plotter.

Keys (shown in the window)
--------------------------
=========  ===================================================================================
``i``      cycle the view: 3-D mesh → DSR image → VTK contour image → VTK volume-mapper image,
           each image rendered for the *current* camera at the window's size
right-click  pick a point of the mesh: its coordinates and f there (trilinear from the volume,
           and exact from the equation when there is one)
``F2``     export the mesh as STL        ``F3``  … as PLY      ``F4``  … as OBJ
``F5``     export the mesh as VTP        ``F6``  export the volume as VTI
``h``      show / hide the help (these keys)
``q``      quit
=========  ===================================================================================

Exports are written into ``export_dir`` as ``<label>.<ext>`` (atomically: a temporary file in
the same directory, then renamed).
"""

from __future__ import annotations

import os
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

__all__ = ["InspectState", "Inspector", "PickInfo", "VIEWS", "EXPORT_KEYS", "VIEW_KEY"]

#: The views ``i`` cycles through, in order.
VIEWS = ("mesh", "dsr", "vtk-contour", "vtk-volume")
VIEW_KEY = "i"
#: Key → export format.
EXPORT_KEYS = {"F2": "stl", "F3": "ply", "F4": "obj", "F5": "vtp", "F6": "vti"}
_VIEW_TITLES = {
    "mesh": "3-D: VTK flying-edges contour (rotate / zoom; right-click picks)",
    "dsr": "image: DSR (dsr.render) of the current camera",
    "vtk-contour": "image: VTK contour, current camera",
    "vtk-volume": "image: VTK GPU volume mapper (iso-surface), current camera",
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


def _atomic_save(save, path: Path) -> None:
    """Call ``save(tmp_path)`` for a temporary file beside ``path`` and rename it over ``path``."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.stem}.", suffix=path.suffix, dir=path.parent)
    os.close(fd)
    try:
        save(tmp)
        with open(tmp, "rb+") as fh:
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


class InspectState:
    """The inspector's state, independent of any window.

    Parameters
    ----------
    source : workbench.vtk.validate.Source
        Volume, iso value, and the equation when there is one.
    export_dir : path, default: "."
    scene : dsr.Scene, optional
        Lights and material of the image views.
    """

    def __init__(self, source, *, export_dir=".", scene=None, method: str = "linear"):
        from workbench.vtk.renderers import contour_mesh

        self.source = source
        self.volume = source.volume
        self.iso = float(source.iso)
        self.scene = scene
        self.method = method
        self.export_dir = Path(export_dir)
        self.mesh = contour_mesh(self.volume, self.iso)
        self.view_index = 0
        self.last_pick: PickInfo | None = None
        self.exported: list[Path] = []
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

        if view == "dsr":
            return dsr.render(self.volume, camera, self.scene, iso=self.iso, method=self.method,
                              outputs=("rgba",)).rgba
        if view == "vtk-contour":
            return render_contour(self.volume, camera, self.iso, self.scene, normals=False).rgba
        if view == "vtk-volume":
            return render_volume_mapper(self.volume, camera, self.iso, self.scene).rgba
        raise ValueError(f"no image for view {view!r}; expected one of {VIEWS[1:]}")

    def export(self, fmt: str) -> Path:
        """Write the mesh (stl, ply, obj, vtp) or the volume (vti); returns the path."""
        fmt = fmt.lower().lstrip(".")
        path = self.export_dir / f"{self.label}.{fmt}"
        if fmt in ("stl", "ply", "vtp"):
            _atomic_save(lambda tmp: self.mesh.save(tmp), path)
        elif fmt == "obj":
            import vtk

            def save_obj(tmp):
                writer = vtk.vtkOBJWriter()
                writer.SetInputData(self.mesh)
                writer.SetFileName(tmp)
                if not writer.Write():
                    raise OSError(f"could not write {path}")

            _atomic_save(save_obj, path)
        elif fmt == "vti":
            from workbench.vtk.bridge import volume_to_imagedata

            _atomic_save(lambda tmp: volume_to_imagedata(self.volume).save(tmp), path)
        else:
            raise ValueError(f"unknown export format {fmt!r}; expected stl, ply, obj, vtp or vti")
        self.exported.append(path)
        return path


class Inspector:
    """A PyVista window on an :class:`InspectState`.

    Parameters
    ----------
    state : InspectState
    off_screen : bool, default: False
    window_size : (width, height), default: (800, 800)
    """

    def __init__(self, state: InspectState, *, off_screen: bool = False, window_size=(800, 800)):
        import pyvista as pv
        import vtk

        import dsr

        from workbench.vtk.bridge import apply_camera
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
        apply_camera(dsr.auto_camera(state.volume, state.iso, width=w, height=h), pl,
                     bounds=state.volume.bounds)
        # font_size 8 is about 5.6 px a character: wrap to the window, or a small window (or a
        # --screenshot of --size 300) cuts the equation off at its right edge.
        self._columns = columns = max(16, int((w - 10) / 5.6))
        text = state.infix if len(state.infix) <= 400 else state.infix[:397] + "..."
        text = _wrap(text, columns) + ("\n" + _wrap(state.constants_text, columns) if state.constants_text else "")
        ink = "black" if np.mean(params.background) > 0.5 else "white"
        self.equation_text = pl.add_text(text, position="upper_left", font_size=8,
                                         name="equation", color=ink)
        self.status_text = pl.add_text(self._status(), position="lower_left", font_size=8,
                                       name="status", color=ink)
        self.pick_text = pl.add_text("", position="upper_right", font_size=8, name="pick",
                                     color=ink)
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

        pl.add_key_event(VIEW_KEY, self.on_view_key)
        for key, fmt in EXPORT_KEYS.items():
            pl.add_key_event(key, lambda fmt=fmt: self.on_export_key(fmt))
        if self.mesh_actor is not None:
            pl.enable_point_picking(callback=self.on_pick, picker="cell", show_message=False,
                                    show_point=True, color="red", point_size=12)

    # -- events ------------------------------------------------------------------------------
    def _status(self) -> str:
        columns = getattr(self, "_columns", 1000)
        return (_wrap(f"view: {_VIEW_TITLES[self.state.view]}", columns) + "\n"
                + _wrap(f"[{VIEW_KEY}] next view   [F2] STL  [F3] PLY  [F4] OBJ  [F5] VTP  [F6] volume VTI   [q] quit",
                        columns))

    def current_camera(self):
        from workbench.vtk.bridge import camera_from_vtk

        w, h = self.plotter.window_size
        return camera_from_vtk(self.plotter.renderer.GetActiveCamera(), w, h)

    def on_view_key(self) -> None:
        view = self.state.next_view()
        if view == "mesh":
            self.image_actor.VisibilityOff()
            if self.mesh_actor is not None:
                self.mesh_actor.SetVisibility(True)
            self.current_image = None
        else:
            self.show_image(self.state.image(view, self.current_camera()))
        self.status_text.set_text("lower_left", self._status())
        self.plotter.render()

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
        path = self.state.export(fmt)
        self.pick_text.set_text("upper_right", f"wrote {path}")
        self.plotter.render()

    def on_pick(self, point) -> None:
        if point is None:
            return
        info = self.state.pick(point)
        self.pick_text.set_text("upper_right", info.text())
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
    ("i", "next view: mesh, DSR, VTK contour, VTK volume mapper"),
    ("right-click", "pick a point: coordinates and f there"),
    ("drag / wheel", "turn / zoom"),
    ("F2 F3 F4", "export the mesh as STL / PLY / OBJ"),
    ("F5 F6", "export the mesh as VTP / the volume as VTI"),
    ("h", "show / hide this help"),
    ("q", "quit"),
)
__all__.append("HELP_KEYS")
