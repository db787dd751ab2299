"""The PyVista front door: a live DSR view inside any :class:`pyvista.Plotter`.

:func:`add_dsr` adds the Direct Surface Rendering of a volume, a ``pyvista.ImageData`` or an
equation to a plotter.  Before every frame the plotter draws, the surface is re-rendered by
:func:`dsr.render` for the plotter's current camera and viewport (only when the camera or the
size changed), and the picture is **composited by depth** with everything else in the scene:

How the depth gets in
---------------------
The DSR image is drawn by one screen-aligned quad, a :class:`vtkActor` whose polydata mapper
carries two textures – the DSR colours (RGBA, alpha 0 where the ray missed) and the DSR hit
depth, packed as a 24-bit window depth in the RGB bytes of a second texture.  A shader
replacement places the quad's corners by their texture coordinates (clip coordinates
``2·tcoord − 1``; the camera matrices are not used), so a quad with texture coordinates of the
hits' bounding rectangle covers exactly that rectangle of the viewport, and writes
``gl_FragDepth`` from the depth texture, discarding missed pixels.  The GPU's depth test then orders DSR pixels against
meshes, glyphs, axes and picked points exactly as it orders two meshes – which a background
image or a textured plane cannot do.

The window depth of a hit at eye-space depth ``e`` (what ``RenderResult.depth`` holds, the
distance along the view direction) is ``(z_n + 1) / 2`` with
``z_n = (P22·(-e) + P23) / (P32·(-e) + P33)`` for VTK's projection matrix ``P`` of the frame
being drawn – the inverse of :func:`workbench.vtk.bridge.zbuffer_to_depth`.  It is computed in
a render observer (``StartEvent`` of the renderer, before VTK sets up its camera), so the
clipping range VTK chose for the frame is the one used.  The quad's points are the corners of
the volume's box, so ``ResetCamera`` and the automatic clipping range include the surface.

While the mouse drags (between the interactor's ``StartInteractionEvent`` and
``EndInteractionEvent``) the surface is rendered at a reduced resolution and stretched over the
viewport; on release a full-resolution frame follows.  The reduced resolution starts at
``interactive_scale`` of the viewport's and adapts, frame by frame, so that a whole frame takes
``1 / interactive_fps`` seconds: the DSR render gets what the rest of the last frame (VTK's
drawing of everything, measured between the renderer's ``StartEvent`` and ``EndEvent``) left
of it – or a fixed ``interactive_budget`` – never below ``min_scale``.  A 256³ volume drags as
smoothly as a 60³ one, only coarser.
"""

from __future__ import annotations

import os
import time

import numpy as np
import pyvista as pv
import vtk
from vtk.util.numpy_support import numpy_to_vtk

import dsr

from workbench.render import TASK_METHODS, analytic_keywords, dsr_method_keywords
from workbench.vtk.bridge import as_volume, camera_from_vtk

__all__ = ["add_dsr", "DsrView", "resolve_volume", "window_depth"]

_DEPTH_LEVELS = float((1 << 24) - 1)

_VS_POSITION = """
  // The quad covers the viewport whatever the camera: clip coordinates from the tcoords.
  gl_Position = vec4(tcoord * 2.0 - 1.0, 0.0, 1.0);
"""

_FS_TCOORD = """
  vec4 dsrRGBA = texture(dsrcolour, tcoordVCVSOutput);
  if (dsrRGBA.a < 0.5) { discard; }
  vec3 dsrZ = texture(dsrdepth, tcoordVCVSOutput).rgb * 255.0;
  gl_FragDepth = (dsrZ.r * 65536.0 + dsrZ.g * 256.0 + dsrZ.b) / 16777215.0;
  gl_FragData[0] = vec4(dsrRGBA.rgb, 1.0);
"""


def window_depth(depth: np.ndarray, vtk_camera, aspect: float) -> np.ndarray:
    """Window depth values in ``[0, 1]`` of eye-space depths, for VTK's current projection.

    Parameters
    ----------
    depth : ndarray, (H, W) float
        Distance along the view direction (``dsr.RenderResult.depth``), NaN for no hit.
    vtk_camera : vtkCamera
        Its clipping range and projection as they will be used for the frame.
    aspect : float
        Width over height of the viewport.

    Returns
    -------
    ndarray, (H, W) float64
        ``(z_n + 1) / 2`` (see the module notes); NaN where ``depth`` is NaN, and values
        outside ``[0, 1]`` where the hit lies outside the clipping range.
    """
    from workbench.vtk.bridge import projection_matrix

    p = projection_matrix(vtk_camera, aspect)
    z = -np.asarray(depth, np.float64)
    zn = (p[2, 2] * z + p[2, 3]) / (p[3, 2] * z + p[3, 3])
    return 0.5 * (zn + 1.0)


def _pack_depth(zw: np.ndarray) -> np.ndarray:
    """(H, W, 3) uint8: ``round(zw · (2²⁴ - 1))`` split into bytes, high byte first."""
    q = np.rint(np.clip(np.nan_to_num(zw, nan=1.0), 0.0, 1.0) * _DEPTH_LEVELS).astype(np.uint32)
    return np.stack([(q >> 16) & 255, (q >> 8) & 255, q & 255], axis=-1).astype(np.uint8)


def resolve_volume(source, *, iso=None, grid=60, domain=None, array_name=None):
    """``(volume, iso, label)`` for anything :func:`add_dsr` accepts.

    Parameters
    ----------
    source : dsr.Volume, pyvista.ImageData, vtkImageData, ga.Expr or str
        A volume or image (``iso`` default 0); an expression tree (voxelised on ``grid`` over
        ``domain``, default :data:`dsr.DEFAULT_DOMAIN`); a string: a library name, an equation
        or volume file (as the command line's SOURCE), or a postfix equation.
    iso : float, optional
        Iso value; default the library's, else 0.
    grid : int or (3,) int, default: 60
    domain : box, optional
    array_name : str, optional
        Point array of an image.
    """
    volume, iso, label, _, _ = _resolve(source, iso=iso, grid=grid, domain=domain, array_name=array_name)
    return volume, iso, label


def _resolve(source, *, iso, grid, domain, array_name):
    """:func:`resolve_volume`'s ``(volume, iso, label)``, then the tree (None for a volume or an
    image) and the box it was voxelised over."""
    from ga import Expr, compile_expr, parse_postfix

    if isinstance(source, (dsr.Volume, vtk.vtkImageData)):
        return as_volume(source, array_name), 0.0 if iso is None else float(iso), "volume", None, None
    if isinstance(source, str):
        from ga import library

        from workbench.vtk.validate import resolve_source

        if os.path.exists(source) or source in library.LIBRARY:
            found = resolve_source(source, grid=grid, iso=iso)
            return found.volume, float(found.iso), found.label, found.expr, found.domain
        source = parse_postfix(source)
    if isinstance(source, Expr):
        box = domain or dsr.DEFAULT_DOMAIN
        volume = dsr.voxelise(compile_expr(source), grid, box)
        return volume, 0.0 if iso is None else float(iso), "equation", source, box
    raise TypeError("source must be a dsr.Volume, pyvista.ImageData, vtkImageData, ga.Expr or a "
                    f"string (library name, file or postfix equation), got {type(source).__name__}")


class DsrView:
    """A DSR surface drawn into a VTK renderer, re-rendered for its camera, depth-composited.

    Made by :func:`add_dsr` (and by ``workbench inspect`` for its live view); see the module
    notes for how.

    Parameters
    ----------
    renderer : vtkRenderer
    volume : dsr.Volume
    iso : float, default: 0.0
    scene : dsr.Scene, optional
    method : {"linear", "exact", "refine", "analytic"}, default: "linear"
        ``"refine"`` needs ``method_keywords``, ``"analytic"`` needs ``analytic_keywords``.
    method_keywords : dict, optional
        ``dsr.render``'s method keywords instead of ``method=method`` alone: refine's programs
        (``workbench.render.dsr_method_keywords``).
    analytic_keywords : dict, optional
        With ``method="analytic"``: the surface is rendered on its tree by
        :func:`dsr.render_analytic` with these keywords (``tape``, ``gradient``, ``domain``:
        ``workbench.render.analytic_keywords``), not from the volume (which then only gives the
        box and the clipping range).
    interactive_scale, min_scale : float
        Resolution while dragging, relative to the viewport's: at most ``interactive_scale``,
        at least ``min_scale``.
    interactive_fps : float, default: 20
        Frame rate aimed at while dragging (module notes).
    interactive_budget : float, optional
        A fixed time for one DSR render while dragging instead (seconds).
    threads : int, optional
        Passed to :func:`dsr.render`.
    cell_mask : ndarray of bool, shape (nx - 1, ny - 1, nz - 1), optional
        Cells never hit (the pole cells of ``workbench.render.volume_pole_mask``), passed to
        :func:`dsr.render`.

    Attributes
    ----------
    actor : vtkActor
        The viewport quad (not pickable).  ``actor.SetVisibility`` shows or hides the surface.
    result : dsr.RenderResult or None
        The last render.
    renders : int
        How many DSR renders were made (a frame with an unchanged camera and size makes none).
    interacting : bool
        True while the mouse drags: frames are rendered at ``scale``.
    scale : float
        Resolution of the frames drawn while dragging, relative to the viewport (adapted
        between ``min_scale`` and ``interactive_scale``).
    frame_seconds : float
        Wall time of the last frame the renderer drew (DSR included).
    last_render_seconds : float
        Wall time of the last DSR render and texture update.
    """

    def __init__(self, renderer, volume, iso=0.0, scene=None, *, method="linear",
                 interactive_scale=0.5, interactive_fps=20.0, interactive_budget=None,
                 min_scale=0.2, threads=None, method_keywords=None, cell_mask=None, analytic_keywords=None):
        if not 0.0 < float(interactive_scale) <= 1.0:
            raise ValueError(f"interactive_scale must be in (0, 1], got {interactive_scale}")
        if not 0.0 < float(min_scale) <= float(interactive_scale):
            raise ValueError(f"min_scale must be in (0, interactive_scale], got {min_scale}")
        if interactive_budget is not None and not float(interactive_budget) > 0.0:
            raise ValueError(f"interactive_budget must be positive, got {interactive_budget}")
        if not float(interactive_fps) > 0.0:
            raise ValueError(f"interactive_fps must be positive, got {interactive_fps}")
        self.interactive_budget = None if interactive_budget is None else float(interactive_budget)
        self.interactive_fps = float(interactive_fps)
        self.frame_seconds = 0.0
        self._frame_started = None
        self._frame_dsr = 0.0
        self.min_scale = float(min_scale)
        self.scale = float(interactive_scale)
        self.renderer = renderer
        self.volume = volume
        self.iso = float(iso)
        self.scene = scene
        self.method = method
        if (method == "analytic") != (analytic_keywords is not None):
            raise ValueError('method="analytic" needs analytic_keywords (the tree\'s program and box), and only it')
        self.analytic_keywords = None if analytic_keywords is None else dict(analytic_keywords)
        # dsr.render's method keywords (workbench.render.dsr_method_keywords: refine's programs)
        self.method_keywords = dict(method_keywords or {"method": method})
        self.interactive_scale = float(interactive_scale)
        self.threads = threads
        self.cell_mask = cell_mask
        self.interacting = False
        self.result = None
        self.renders = 0
        self.last_render_seconds = 0.0
        self._key = None

        (x0, x1), (y0, y1), (z0, z1) = volume.bounds
        quad = pv.PolyData(np.array([[x0, y0, z0], [x1, y1, z1], [x1, y1, z1], [x0, y0, z0]], float),
                           faces=np.array([4, 0, 1, 2, 3]))
        # Points: the volume's box (for bounds and the clipping range); tcoords: the viewport.
        quad.active_texture_coordinates = np.array([[0, 0], [1, 0], [1, 1], [0, 1]], float)
        self._quad = quad
        self._colour_image, self.colour_texture = self._texture(4)
        self._depth_image, self.depth_texture = self._texture(3)
        mapper = vtk.vtkPolyDataMapper()
        mapper.SetInputData(quad)
        self.actor = actor = vtk.vtkActor()
        actor.SetMapper(mapper)
        actor.PickableOff()
        prop = actor.GetProperty()
        prop.LightingOff()
        prop.SetTexture("dsrcolour", self.colour_texture)
        prop.SetTexture("dsrdepth", self.depth_texture)
        shaders = actor.GetShaderProperty()
        shaders.AddVertexShaderReplacement("//VTK::PositionVC::Impl", True, _VS_POSITION, False)
        shaders.AddFragmentShaderReplacement("//VTK::TCoord::Impl", True, _FS_TCOORD, False)
        renderer.AddActor(actor)
        self._observer = renderer.AddObserver("StartEvent", self._before_frame)
        self._end_observer = renderer.AddObserver("EndEvent", self._after_frame)

    @staticmethod
    def _texture(components: int):
        image = vtk.vtkImageData()
        image.SetDimensions(1, 1, 1)
        image.AllocateScalars(vtk.VTK_UNSIGNED_CHAR, components)
        image.GetPointData().GetScalars().Fill(0)
        texture = vtk.vtkTexture()
        texture.SetInputData(image)
        texture.InterpolateOff()
        texture.RepeatOff()
        texture.EdgeClampOn()
        texture.SetColorModeToDirectScalars()
        return image, texture

    def _size(self) -> tuple[int, int]:
        w, h = self.renderer.GetSize()
        if self.interacting and self.scale < 1.0:
            w = max(1, int(round(w * self.scale)))
            h = max(1, int(round(h * self.scale)))
        return int(w), int(h)

    def dsr_budget(self) -> float:
        """Seconds the next DSR render may take while dragging (module notes)."""
        if self.interactive_budget is not None:
            return self.interactive_budget
        rest = max(0.0, self.frame_seconds - self._frame_dsr)  # VTK's share of the last frame
        return max(0.004, 1.0 / self.interactive_fps - rest)

    def _after_frame(self, *_):
        if self._frame_started is not None:
            self.frame_seconds = time.perf_counter() - self._frame_started
            self._frame_started = None

    def _before_frame(self, *_):
        self._frame_started = time.perf_counter()
        self._frame_dsr = 0.0
        if not self.actor.GetVisibility():
            return
        vcam = self.renderer.GetActiveCamera()
        vw, vh = self.renderer.GetSize()
        if vw < 1 or vh < 1:
            return
        w, h = self._size()
        key = (vcam.GetPosition(), vcam.GetFocalPoint(), vcam.GetViewUp(), vcam.GetViewAngle(),
               vcam.GetParallelProjection(), vcam.GetParallelScale(), vcam.GetClippingRange(),
               w, h, vw, vh)
        if key == self._key:
            return
        self._key = key
        self.update(vcam, w, h, vw / vh)

    def update(self, vtk_camera=None, width=None, height=None, aspect=None) -> None:
        """Render the surface for the camera now and load the textures (frames do this)."""
        started = time.perf_counter()
        vcam = self.renderer.GetActiveCamera() if vtk_camera is None else vtk_camera
        if width is None:
            width, height = self._size()
            vw, vh = self.renderer.GetSize()
            aspect = vw / max(vh, 1)
        camera = camera_from_vtk(vcam, width, height)
        if self.analytic_keywords is not None:
            kw = self.analytic_keywords
            res = dsr.render_analytic(kw["tape"], camera, self.scene, iso=self.iso, domain=kw["domain"],
                                      gradient=kw["gradient"], outputs=("rgba", "depth"))
        else:
            res = dsr.render(self.volume, camera, self.scene, iso=self.iso, **self.method_keywords,
                             outputs=("rgba", "depth"), threads=self.threads, cell_mask=self.cell_mask)
        zw = window_depth(res.depth, vcam, aspect)
        hit = np.isfinite(zw) & (zw >= 0.0) & (zw <= 1.0)
        colour = res.rgba.copy()
        colour[..., 3] = np.where(hit, 255, 0)
        self._load(self._colour_image, colour)
        self._load(self._depth_image, _pack_depth(np.where(hit, zw, 1.0)))
        self._crop(hit)
        self.colour_texture.Modified()
        self.depth_texture.Modified()
        self.result = res
        self.renders += 1
        self.last_render_seconds = time.perf_counter() - started
        self._frame_dsr = self.last_render_seconds
        if self.interacting and self.last_render_seconds > 0.0:
            # Render, depth packing and texture load grow with the pixel count, i.e. with
            # scale²: aim the next frame at the budget (damped, so that one slow frame does not
            # halve the resolution).
            wanted = self.scale * (self.dsr_budget() / self.last_render_seconds) ** 0.5
            self.scale = float(np.clip(0.5 * (self.scale + wanted), self.min_scale,
                                       self.interactive_scale))

    def _crop(self, hit: np.ndarray) -> None:
        # The quad covers only the rectangle of the hits: every fragment costs (software GL
        # shades ~10⁶ of them per frame at 800²), and those outside it would be discarded.
        h, w = hit.shape
        rows, cols = np.any(hit, axis=1), np.any(hit, axis=0)
        if not rows.any():
            u0 = u1 = v0 = v1 = 0.0  # no hit: a quad of zero area
        else:
            r0, r1 = np.argmax(rows), h - np.argmax(rows[::-1])
            c0, c1 = np.argmax(cols), w - np.argmax(cols[::-1])
            u0, u1 = c0 / w, c1 / w
            v0, v1 = (h - r1) / h, (h - r0) / h  # texture rows run bottom-up
        tc = np.array([[u0, v0], [u1, v0], [u1, v1], [u0, v1]], float)
        self._quad.active_texture_coordinates = tc
        self._quad.Modified()

    @staticmethod
    def _load(image, pixels: np.ndarray) -> None:
        h, w, c = pixels.shape
        flat = np.ascontiguousarray(pixels[::-1]).reshape(-1, c)  # VTK: bottom row first
        array = numpy_to_vtk(flat, deep=True, array_type=vtk.VTK_UNSIGNED_CHAR)
        image.SetDimensions(w, h, 1)
        image.GetPointData().SetScalars(array)
        image.Modified()

    def world_point(self, x: int, y: int):
        """World position (3,) of the last render's hit under display pixel ``(x, y)`` of the
        window (VTK's convention: y from the bottom), or None where the ray missed."""
        res = self.result
        if res is None or res.depth is None:
            return None
        vw, vh = self.renderer.GetSize()
        ox, oy = self.renderer.GetOrigin()
        h, w = res.depth.shape
        col = int((x - ox) * w / max(vw, 1))
        row = h - 1 - int((y - oy) * h / max(vh, 1))
        if not (0 <= row < h and 0 <= col < w) or not np.isfinite(res.depth[row, col]):
            return None
        return res.world_points()[row, col]

    def remove(self) -> None:
        """Take the surface out of its renderer."""
        self.renderer.RemoveObserver(self._observer)
        self.renderer.RemoveObserver(self._end_observer)
        self.renderer.RemoveActor(self.actor)


def add_dsr(plotter, source, *, iso=None, scene=None, method="linear", grid=60, domain=None,
            array_name=None, interactive_scale=0.5, interactive_fps=20.0, interactive_budget=None,
            reset_camera=None) -> DsrView:
    """Add a live, depth-composited DSR view of a surface to a PyVista plotter.

    Parameters
    ----------
    plotter : pyvista.Plotter
        Its active renderer gets the view (for a subplot, select it with ``subplot`` first).
    source : dsr.Volume, pyvista.ImageData, vtkImageData, ga.Expr or str
        See :func:`resolve_volume`.
    iso : float, optional
        The iso-value τ (default: the library's, else 0).
    scene : dsr.Scene, optional
        Lights and material of the DSR render (default ``dsr.Scene()``, a headlight).
    method : {"linear", "exact", "refine", "analytic"}, default: "linear"
        ``refine`` (DSR's hits finished on the tree) and ``analytic`` (the tree rendered without
        voxels, :func:`dsr.render_analytic`) need an equation: a tree, a library name, an
        equation file or postfix text, not a volume.
    grid, domain, array_name
        For equations and images, see :func:`resolve_volume`.
    interactive_scale : float, default: 0.5
        Resolution, relative to the viewport, of frames drawn while the mouse drags (at most).
    interactive_fps : float, default: 20
        Frame rate aimed at while dragging: the resolution adapts to it.
    interactive_budget : float, optional
        A fixed time (seconds) for one DSR render while dragging instead.
    reset_camera : bool, optional
        Frame the surface (``plotter.reset_camera()``); by default when the plotter has no
        camera of its own yet.

    Returns
    -------
    DsrView
        Keeps the view; ``view.actor`` is the VTK actor, ``view.result`` the last render.

    Examples
    --------
    >>> import pyvista as pv
    >>> from workbench.vtk import add_dsr
    >>> pl = pv.Plotter(off_screen=True, window_size=(200, 200))
    >>> view = add_dsr(pl, pv.Wavelet(), iso=150.0)
    >>> _ = pl.add_mesh(pv.Sphere(radius=4.0), color="red")
    >>> img = pl.screenshot(return_img=True)
    >>> view.renders >= 1
    True
    """
    if method not in TASK_METHODS:
        raise ValueError(f"method must be one of {', '.join(TASK_METHODS)}, got {method!r}")
    volume, iso, _, expr, box = _resolve(source, iso=iso, grid=grid, domain=domain, array_name=array_name)
    # ValueError for refine / analytic of a volume: it has no tree
    analytic = analytic_keywords(expr, box) if method == "analytic" else None
    keywords = None if analytic else dsr_method_keywords(method, expr)
    view = DsrView(plotter.renderer, volume, iso, scene, method=method,
                   interactive_scale=interactive_scale, interactive_fps=interactive_fps,
                   interactive_budget=interactive_budget, method_keywords=keywords, analytic_keywords=analytic)
    iren = getattr(plotter, "iren", None)
    if iren is not None and getattr(iren, "interactor", None) is not None:
        def start(*_):
            view.interacting = True

        def end(*_):
            view.interacting = False
            plotter.render()  # the full-resolution frame on release

        iren.interactor.AddObserver("StartInteractionEvent", start)
        iren.interactor.AddObserver("EndInteractionEvent", end)
    if reset_camera or (reset_camera is None and not plotter.camera_set):
        plotter.reset_camera()
    return view
