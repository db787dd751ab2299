"""VTK renderings of a ``dsr.Volume`` – the references DSR is validated against.

Two independent VTK paths render the iso-surface ``f = iso`` of the *same* volume, through the
*same* camera, at the *same* image size as ``dsr.render``:

* :func:`render_contour` – PyVista's flying-edges contour filter (``vtkFlyingEdges3D``) turns the
  volume into triangles, drawn with per-fragment (Phong) shading;
* :func:`render_volume_mapper` – ``vtkGPUVolumeRayCastMapper`` in iso-surface blend mode, a ray
  caster on the GPU like DSR itself, with shading on and an explicit sample distance.

Both return a :class:`VtkRenderResult` with the fields of ``dsr.RenderResult`` – colour, depth as
eye-space distance along the view direction (NaN where no hit), world normals, hit mask – so that
:func:`workbench.imaging.metrics.compare` treats every renderer alike.

Off-screen, through EGL/Mesa, multisampling and FXAA off (so software and hardware OpenGL agree
pixel for pixel on silhouettes).

Matching ``dsr.Scene``
----------------------
Lights become ``vtkLight`` scene lights (directional or positional, colour × intensity) or a
headlight; the material becomes the actor's / volume's ambient, diffuse, specular coefficients,
specular power and colour.  Where VTK cannot follow:

* **Shadows** – neither path casts them (``vtkShadowMapPass`` works on polygons only and with a
  different, map-based algorithm); comparisons are made with shadows off.
* **Specular highlight** – DSR uses the Blinn half vector; VTK's shaders shape their lobes
  differently away from the headlight case (measured with a directional light and specular 0.3
  on the torus: SSIM 0.991 against the contour, mean surface colour 3 grey levels apart, against
  SSIM 0.9998 with specular off).
* **Two-sided lighting in the GPU mapper** – DSR and VTK's polygon shader turn the normal
  towards the viewer and then take ``max(0, n·L)``.  The GPU volume mapper's image does not
  change when a light's direction is reversed (measured), i.e. it shades with ``|n·L|`` and a
  light behind the surface still lights it.  Only headlight scenes shade alike there (SSIM
  0.985 with the default headlight; 0.81 for a directional light from behind).
* **Two colours** – ``Material.back_colour`` is not reproduced (VTK's front/back follows the
  triangle winding, not the direction of the ray through the field); nor is a specular colour
  other than white, nor several samples per pixel.
* **Ambient** – VTK adds ``ambient · colour`` once (not per light).
* **Normals** – the contour's normals are the central-difference gradient interpolated along
  cube edges and then across triangles; DSR interpolates the same voxel gradients trilinearly
  inside the cube.  The GPU mapper differentiates the interpolated texture on the fly.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
import pyvista as pv
import vtk
from vtk.util.numpy_support import vtk_to_numpy

import dsr
from dsr import Camera, Volume
from workbench.vtk.bridge import SCALARS_NAME, apply_camera, as_volume, volume_to_imagedata, zbuffer_to_depth

__all__ = [
    "VtkRenderResult",
    "SceneParams",
    "scene_params",
    "contour_mesh",
    "hit_points",
    "pole_pixel_mask",
    "pole_pixels",
    "world_to_cells",
    "contour_plotter",
    "volume_mapper_plotter",
    "render_contour",
    "render_volume_mapper",
    "DEFAULT_SAMPLE_DISTANCE",
]

#: Default GPU ray-casting step, as a fraction of the smallest voxel spacing h.  VTK 9.7's
#: iso-surface mode takes the first sample past the crossing without refining between samples,
#: so the depth it reports is late by half a step on average: 0.1 h gives ≈0.05 h, below the
#: interpolation error of the surface itself, at ~0.6 s for 200×200 on llvmpipe.
DEFAULT_SAMPLE_DISTANCE = 0.1


@dataclass
class VtkRenderResult:
    """What a VTK rendering gives back; the same fields as ``dsr.RenderResult``.

    Attributes
    ----------
    rgba : ndarray, (H, W, 4) uint8
        Shaded colour, row 0 at the top; alpha 255 where the surface was hit, the background's
        alpha elsewhere.
    depth : ndarray, (H, W) float32
        Eye-space distance along the view direction (world units), NaN where no hit.
    normals : ndarray, (H, W, 3) float32
        Unit world-space normals oriented along +grad f, NaN where no hit.
    hit_mask : ndarray, (H, W) bool
    counters : dict
        ``method``, ``render_seconds``, and per method ``triangles`` or ``sample_distance``.
    """

    rgba: np.ndarray
    depth: np.ndarray
    normals: np.ndarray
    hit_mask: np.ndarray
    counters: dict = field(default_factory=dict)


# -- scene ---------------------------------------------------------------------------------------
@dataclass(frozen=True)
class LightParams:
    """One light: ``kind`` is "directional" (``vector`` = direction the light travels),
    "point" (``vector`` = position) or "headlight" (at the eye, shining along the view)."""

    kind: str = "headlight"
    vector: tuple[float, float, float] = (0.0, 0.0, -1.0)
    colour: tuple[float, float, float] = (1.0, 1.0, 1.0)
    intensity: float = 1.0


@dataclass(frozen=True)
class SceneParams:
    """The part of a ``dsr.Scene`` VTK reproduces (see the module notes for what it cannot)."""

    lights: tuple[LightParams, ...] = (LightParams(),)
    colour: tuple[float, float, float] = (0.9, 0.75, 0.5)
    ambient: float = 0.1
    diffuse: float = 0.8
    specular: float = 0.3
    specular_power: float = 30.0
    background: tuple[float, float, float] = (0.0, 0.0, 0.0)
    background_alpha: float = 1.0
    two_sided: bool = True


def scene_params(scene=None) -> SceneParams:
    """Translate a :class:`dsr.Scene` (default ``dsr.Scene()``) into :class:`SceneParams`.

    Shadows (``Light.casts_shadows``), a ``back_colour`` different from ``colour``, a specular
    colour other than white and several samples per pixel are not reproduced (module notes).
    """
    if isinstance(scene, SceneParams):
        return scene
    if scene is None:
        scene = dsr.Scene()
    if not isinstance(scene, dsr.Scene):
        raise TypeError(f"scene must be a dsr.Scene, got {type(scene).__name__}")
    lights = []
    for light in scene.lights:
        if light.kind == "directional":
            vector = light.direction
        elif light.kind == "point":
            vector = light.position
        else:
            vector = (0.0, 0.0, -1.0)
        lights.append(LightParams(light.kind, tuple(vector), tuple(light.colour), light.intensity))
    m = scene.material
    return SceneParams(
        lights=tuple(lights),
        colour=tuple(m.colour),
        ambient=m.ambient,
        diffuse=m.diffuse,
        specular=m.specular,
        specular_power=m.exponent,
        background=tuple(scene.background[:3]),
        background_alpha=float(scene.background[3]),
    )


def _vtk_lights(params: SceneParams, camera: Camera) -> list[vtk.vtkLight]:
    out = []
    for lp in params.lights:
        light = vtk.vtkLight()
        rgb = tuple(c * lp.intensity for c in lp.colour)
        light.SetIntensity(1.0)
        light.SetDiffuseColor(*rgb)
        light.SetSpecularColor(*rgb)
        light.SetAmbientColor(0.0, 0.0, 0.0)
        if lp.kind == "headlight":
            light.SetLightTypeToHeadlight()
        elif lp.kind == "point":
            light.SetLightTypeToSceneLight()
            light.SetPositional(True)
            light.SetConeAngle(180.0)  # ≥ 90: an omnidirectional point light
            light.SetPosition(*lp.vector)
            light.SetFocalPoint(*camera.focal_point)
            light.SetAttenuationValues(1.0, 0.0, 0.0)
        else:
            light.SetLightTypeToSceneLight()
            light.SetPositional(False)
            d = np.asarray(lp.vector, float)
            d = d / np.linalg.norm(d)
            light.SetFocalPoint(0.0, 0.0, 0.0)
            light.SetPosition(*(-d))  # VTK: light travels from position towards focal point
        out.append(light)
    return out


# -- plotters ------------------------------------------------------------------------------------
def _check(volume: Volume, camera: Camera, iso: float) -> float:
    if not isinstance(volume, Volume):
        raise TypeError(f"expected a dsr.Volume, got {type(volume).__name__}")
    if not isinstance(camera, Camera):
        raise TypeError(f"expected a dsr.Camera, got {type(camera).__name__}")
    iso = float(iso)
    if not np.isfinite(iso):
        raise ValueError(f"iso must be finite, got {iso}")
    return iso


def _plotter(camera: Camera, params: SceneParams, bounds) -> pv.Plotter:
    pv.global_theme.multi_samples = 0
    plotter = pv.Plotter(off_screen=True, window_size=(camera.width, camera.height), lighting="none")
    plotter.disable_anti_aliasing()
    plotter.set_background(params.background)
    plotter.renderer.SetTwoSidedLighting(params.two_sided)
    for light in _vtk_lights(params, camera):
        plotter.renderer.AddLight(light)
    apply_camera(camera, plotter, bounds=bounds)
    return plotter


def contour_mesh(volume: Volume, iso: float = 0.0, cell_mask=None) -> pv.PolyData:
    """Flying-edges triangles of ``f = iso`` with point normals ("Normals").

    ``vtkFlyingEdges3D`` computes normals as *minus* the central-difference gradient
    interpolated along each cut edge, and winds triangles consistently with them.  They are left
    that way for drawing (VTK's two-sided lighting flips normals by winding, so flipping only the
    normals would darken every front face); :func:`render_contour` reports them negated, along
    +grad f, like the other renderers.

    ``cell_mask`` (bool, shape ``(nx - 1, ny - 1, nz - 1)``, e.g. the pole cells of
    :func:`ga.poles.pole_mask`): the triangles of flagged cells are dropped, so that the contour
    shows what ``dsr.render(cell_mask=...)`` shows.  Each flying-edges triangle lies in one cell
    (its corners are on that cell's edges), found from the centre of its bounding box; a
    triangle on a cell face (the crossing at a sample, as next to a pole's ±1e12) belongs to
    both cells and goes if either is flagged.  ``mesh.field_data["triangles_dropped"]`` says
    how many went.
    """
    grid = volume_to_imagedata(as_volume(volume))
    mesh = grid.contour(
        [float(iso)], scalars=SCALARS_NAME, method="flying_edges", compute_normals=True,
        compute_scalars=True,
    )
    if cell_mask is None:
        return mesh
    cell_mask = np.asarray(cell_mask, dtype=bool)
    if cell_mask.shape != tuple(n - 1 for n in volume.shape):
        raise ValueError(f"cell_mask must have shape {tuple(n - 1 for n in volume.shape)}, got {cell_mask.shape}")
    dropped = 0
    if mesh.n_cells:
        drop = np.nonzero(_triangles_in(mesh, volume, cell_mask))[0]
        dropped = int(drop.size)
        if dropped:
            mesh = mesh.remove_cells(drop, inplace=False)
    mesh.field_data["triangles_dropped"] = np.array([dropped])
    return mesh


def _triangles_in(mesh: pv.PolyData, volume: Volume, cell_mask: np.ndarray) -> np.ndarray:
    """(n_triangles,) bool: the triangle touches a flagged cell (see :func:`contour_mesh`)."""
    faces = mesh.faces.reshape(-1, 4)[:, 1:]  # flying edges makes triangles only
    corners = np.asarray(mesh.points, dtype=np.float64)[faces]  # (n, 3, 3)
    origin, spacing = np.asarray(volume.origin), np.asarray(volume.spacing)
    lo = (corners.min(axis=1) - origin) / spacing
    hi = (corners.max(axis=1) - origin) / spacing
    mid = 0.5 * (lo + hi)
    last = np.asarray(volume.shape) - 2
    # Within 1e-3 of a cell face (float32 points), both cells beside it.
    a = np.clip(np.floor(mid - 1e-3), 0, last).astype(np.int64)
    b = np.clip(np.floor(mid + 1e-3), 0, last).astype(np.int64)
    out = np.zeros(faces.shape[0], dtype=bool)
    for i in (a[:, 0], b[:, 0]):
        for j in (a[:, 1], b[:, 1]):
            for k in (a[:, 2], b[:, 2]):
                out |= cell_mask[i, j, k]
    return out


def world_to_cells(volume: Volume, points: np.ndarray) -> np.ndarray:
    """Cell indices (n, 3) int of world points (n, 3) inside the grid (clipped to its cells)."""
    idx = np.floor((np.asarray(points, dtype=np.float64) - np.asarray(volume.origin)) / np.asarray(volume.spacing))
    return np.clip(idx, 0, np.asarray(volume.shape) - 2).astype(np.int64)


def pole_pixel_mask(result, camera: Camera, volume: Volume, cell_mask) -> np.ndarray:
    """(H, W) bool: hit pixels of a render (``dsr`` or VTK) whose hit point lies in a flagged
    cell.  The volume mapper cannot leave cells out; this marks what it drew there."""
    hit = np.asarray(result.hit_mask, dtype=bool)
    out = np.zeros(hit.shape, dtype=bool)
    if cell_mask is None or not hit.any():
        return out
    points = hit_points(result.depth, camera)
    hit = hit & np.all(np.isfinite(points), axis=-1)
    cells = world_to_cells(volume, points[hit])
    out[hit] = np.asarray(cell_mask)[cells[:, 0], cells[:, 1], cells[:, 2]]
    return out


def pole_pixels(result, camera: Camera, volume: Volume, cell_mask) -> int:
    """How many hit pixels of a render lie in flagged cells (:func:`pole_pixel_mask`); 0 without
    a mask."""
    return int(np.count_nonzero(pole_pixel_mask(result, camera, volume, cell_mask)))


def hit_points(depth: np.ndarray, camera: Camera) -> np.ndarray:
    """World points (H, W, 3) of hits from a depth image (``Camera.depth_of`` units), NaN where
    the depth is NaN."""
    origins, dirs = camera.rays()
    fwd = camera.frame()[0]
    with np.errstate(invalid="ignore"):
        t = (np.asarray(depth, dtype=np.float64) - camera.depth_of(origins)) / (dirs @ fwd)
    return origins + dirs * t[..., None]


def contour_plotter(volume: Volume, camera: Camera, iso: float = 0.0, scene=None, *, mesh=None, cell_mask=None):
    """A ready off-screen :class:`pyvista.Plotter` showing the flying-edges contour (without the
    triangles of ``cell_mask``'s cells, see :func:`contour_mesh`).

    Returns
    -------
    plotter : pyvista.Plotter
        Camera, lights and material set; call ``plotter.show()`` or :func:`render_contour`.
    mesh : pyvista.PolyData
    """
    volume = as_volume(volume)  # a pyvista.ImageData is a volume too
    iso = _check(volume, camera, iso)
    params = scene_params(scene)
    if mesh is None:
        mesh = contour_mesh(volume, iso, cell_mask)
    plotter = _plotter(camera, params, volume.bounds)
    if mesh.n_points:
        actor = plotter.add_mesh(
            mesh, color=params.colour, smooth_shading=True, scalars=None, show_scalar_bar=False,
            reset_camera=False,
        )
        prop = actor.GetProperty()
        prop.SetInterpolationToPhong()
        prop.SetAmbient(params.ambient)
        prop.SetDiffuse(params.diffuse)
        prop.SetSpecular(params.specular)
        prop.SetSpecularPower(params.specular_power)
        prop.SetSpecularColor(1.0, 1.0, 1.0)
        prop.SetAmbientColor(*params.colour)
        prop.SetDiffuseColor(*params.colour)
    apply_camera(camera, plotter, bounds=volume.bounds)  # add_mesh must not have moved it
    return plotter, mesh


def volume_mapper_plotter(
    volume: Volume, camera: Camera, iso: float = 0.0, scene=None, *, sample_distance=None
):
    """A ready off-screen plotter with ``vtkGPUVolumeRayCastMapper`` in iso-surface mode.

    Parameters
    ----------
    sample_distance : float, optional
        Ray step in world units; default ``DEFAULT_SAMPLE_DISTANCE · h`` (h the smallest voxel
        spacing).  Automatic adjustment of the step is switched off so that it is this value.

    Returns
    -------
    plotter : pyvista.Plotter
    mapper : vtkGPUVolumeRayCastMapper
    """
    volume = as_volume(volume)  # a pyvista.ImageData is a volume too
    iso = _check(volume, camera, iso)
    params = scene_params(scene)
    if sample_distance is None:
        sample_distance = DEFAULT_SAMPLE_DISTANCE * volume.min_spacing
    sample_distance = float(sample_distance)
    if not (np.isfinite(sample_distance) and sample_distance > 0):
        raise ValueError(f"sample_distance must be > 0, got {sample_distance}")
    grid = volume_to_imagedata(volume)
    mapper = vtk.vtkOpenGLGPUVolumeRayCastMapper()
    mapper.SetInputData(grid)
    mapper.SetBlendModeToIsoSurface()
    mapper.SetAutoAdjustSampleDistances(False)
    mapper.SetLockSampleDistanceToInputSpacing(False)
    mapper.SetSampleDistance(sample_distance)
    mapper.SetUseJittering(False)

    prop = vtk.vtkVolumeProperty()
    prop.GetIsoSurfaceValues().SetValue(0, iso)
    finite = volume.values[np.isfinite(volume.values)]
    lo, hi = (float(finite.min()), float(finite.max())) if finite.size else (iso, iso)
    lo, hi = min(lo, iso) - 1.0, max(hi, iso) + 1.0
    opacity = vtk.vtkPiecewiseFunction()  # opaque everywhere: the iso test alone decides a hit
    opacity.AddPoint(lo, 1.0)
    opacity.AddPoint(hi, 1.0)
    colour = vtk.vtkColorTransferFunction()
    colour.AddRGBPoint(lo, *params.colour)
    colour.AddRGBPoint(hi, *params.colour)
    prop.SetScalarOpacity(opacity)
    prop.SetColor(colour)
    prop.SetInterpolationTypeToLinear()
    prop.ShadeOn()
    prop.SetAmbient(params.ambient)
    prop.SetDiffuse(params.diffuse)
    prop.SetSpecular(params.specular)
    prop.SetSpecularPower(params.specular_power)
    actor = vtk.vtkVolume()
    actor.SetMapper(mapper)
    actor.SetProperty(prop)

    plotter = _plotter(camera, params, volume.bounds)
    plotter.renderer.AddVolume(actor)
    plotter._wb_keep = (grid, volume)  # the VTK array views volume.values: keep both alive
    apply_camera(camera, plotter, bounds=volume.bounds)
    return plotter, mapper


# -- read-back -----------------------------------------------------------------------------------
def _read_rgba(ren_win, width: int, height: int) -> np.ndarray:
    arr = vtk.vtkUnsignedCharArray()
    ren_win.GetRGBACharPixelData(0, 0, width - 1, height - 1, 0, arr)
    return vtk_to_numpy(arr).reshape(height, width, 4)[::-1].copy()


def _read_zbuffer(ren_win, width: int, height: int) -> np.ndarray:
    arr = vtk.vtkFloatArray()
    ren_win.GetZbufferData(0, 0, width - 1, height - 1, arr)
    return vtk_to_numpy(arr).reshape(height, width)[::-1].copy()


def _finish_rgba(rgba: np.ndarray, hit: np.ndarray, params: SceneParams) -> np.ndarray:
    # As dsr.RenderResult: alpha 255 on the surface, the background's alpha elsewhere.
    rgba = rgba.copy()
    rgba[..., 3] = np.where(hit, 255, int(round(255 * params.background_alpha))).astype(np.uint8)
    return rgba


def _normals_value_pass(mesh: pv.PolyData, camera: Camera, bounds) -> np.ndarray:
    """Interpolated point normals per pixel, in float, through ``vtkValuePass``.

    The value pass rasterises one component of a point array into a float framebuffer with the
    same interpolation as the shaded image, so these are the normals VTK shaded with – no 8-bit
    quantisation.  It needs a window of its own (a pass must be set before the mapper first
    renders).
    """
    h, w = camera.height, camera.width
    ren = vtk.vtkRenderer()
    win = vtk.vtkRenderWindow()
    win.SetOffScreenRendering(True)
    win.SetMultiSamples(0)
    win.SetSize(w, h)
    win.AddRenderer(ren)
    mapper = vtk.vtkPolyDataMapper()
    mapper.SetInputData(mesh)
    actor = vtk.vtkActor()
    actor.SetMapper(mapper)
    ren.AddActor(actor)
    apply_camera(camera, ren, bounds=bounds)
    value_pass = vtk.vtkValuePass()
    passes = vtk.vtkRenderPassCollection()
    passes.AddItem(value_pass)
    sequence = vtk.vtkSequencePass()
    sequence.SetPasses(passes)
    camera_pass = vtk.vtkCameraPass()
    camera_pass.SetDelegatePass(sequence)
    ren.SetPass(camera_pass)
    out = np.empty((h, w, 3), dtype=np.float32)
    for c in range(3):
        value_pass.SetInputArrayToProcess(vtk.VTK_SCALAR_MODE_USE_POINT_FIELD_DATA, "Normals")
        value_pass.SetInputComponentToProcess(c)
        win.Render()
        out[..., c] = vtk_to_numpy(value_pass.GetFloatImageDataArray(ren)).reshape(h, w)[::-1]
    win.Finalize()
    norm = np.linalg.norm(out, axis=-1, keepdims=True)
    with np.errstate(invalid="ignore", divide="ignore"):
        out = out / norm  # interpolated normals are shorter than 1 inside triangles
    return out


def render_contour(volume: Volume, camera: Camera, iso: float = 0.0, scene=None, *, normals=True, cell_mask=None):
    """Render ``f = iso`` as a flying-edges contour and read colour, depth and normals back.

    Parameters
    ----------
    volume : dsr.Volume
    camera : dsr.Camera
        Also fixes the image size ``(camera.height, camera.width)``.
    iso : float, default: 0.0
    scene : dsr.Scene or SceneParams, optional
        Lights and material (see the module notes for what VTK cannot match).
    normals : bool, default: True
        Also read back per-pixel normals (three extra float renders).
    cell_mask : ndarray of bool, shape (nx - 1, ny - 1, nz - 1), optional
        Cells whose triangles are dropped (the pole cells; see :func:`contour_mesh`).

    Returns
    -------
    VtkRenderResult
        ``counters["triangles_dropped"]`` counts the triangles of flagged cells.
    """
    t0 = time.perf_counter()
    volume = as_volume(volume)  # a pyvista.ImageData is a volume too
    plotter, mesh = contour_plotter(volume, camera, iso, scene, cell_mask=cell_mask)
    try:
        w, h = camera.width, camera.height
        plotter.ren_win.Render()
        rgba = _read_rgba(plotter.ren_win, w, h)
        zbuf = _read_zbuffer(plotter.ren_win, w, h)
        depth = zbuffer_to_depth(zbuf, plotter.renderer.GetActiveCamera(), camera.aspect)
    finally:
        plotter.close()
    hit = np.isfinite(depth)
    if normals and mesh.n_points:
        nrm = -_normals_value_pass(mesh, camera, volume.bounds)  # to +grad f
        nrm[~hit] = np.nan
    else:
        nrm = np.full((camera.height, camera.width, 3), np.nan, np.float32)
    return VtkRenderResult(
        rgba=_finish_rgba(rgba, hit, scene_params(scene)),
        depth=depth.astype(np.float32),
        normals=nrm,
        hit_mask=hit,
        counters={
            "method": "vtk-contour",
            "triangles": int(mesh.n_cells),
            "triangles_dropped": int(mesh.field_data["triangles_dropped"][0]) if "triangles_dropped" in mesh.field_data else 0,
            "render_seconds": time.perf_counter() - t0,
        },
    )


def _undo_texture_scaling(depth_q: np.ndarray, volume: Volume, camera: Camera) -> np.ndarray:
    """Correct the GPU mapper's depth image for its texture-coordinate scaling.

    VTK 9.7's ``RenderToImage`` depth is computed from the sample's *texture* coordinate mapped
    back to the volume's bounds without the half-texel adjustment, so for a hit at ``p`` it
    reports the depth of ``q = c + S (p - c)`` with ``c`` the volume's centre and
    ``S = diag((n - 1) / n)`` – a shrink by one voxel over the grid, measured here as a depth
    bias of ``r / n`` voxels on spheres of radius r (0.25 h for r = 15 on 60³), while the colour
    image is right.  ``p`` lies on the pixel's ray ``o + t d``, so ``depth(q)`` is linear in ``t``:
    solve it, then return ``depth(p)``.
    """
    origins, dirs = camera.rays()
    fwd = camera.frame()[0]
    eye = np.asarray(camera.position)
    n = np.asarray(volume.shape, float)
    s = (n - 1.0) / n
    c = np.asarray(volume.origin) + 0.5 * (n - 1.0) * np.asarray(volume.spacing)
    # depth(q) = (c + S (o + t d - c) - eye) · fwd = A + t B
    a = ((c - eye) @ fwd) + ((s * (origins - c)) @ fwd)
    b = (s * dirs) @ fwd
    t = (depth_q - a) / b
    return ((origins - eye) @ fwd) + t * (dirs @ fwd)


def _gradient_normals(volume: Volume, points: np.ndarray) -> np.ndarray:
    """+grad f at world points: central differences at the voxels, trilinearly interpolated."""
    from scipy.ndimage import map_coordinates

    vals = np.asarray(volume.values, np.float64)
    grads = np.gradient(vals, *volume.spacing)  # central inside, one-sided on the faces
    idx = (points - np.asarray(volume.origin)) / np.asarray(volume.spacing)
    coords = idx.reshape(-1, 3).T
    g = np.stack(
        [map_coordinates(gc, coords, order=1, mode="nearest") for gc in grads], axis=-1
    ).reshape(points.shape)
    with np.errstate(invalid="ignore", divide="ignore"):
        return g / np.linalg.norm(g, axis=-1, keepdims=True)


def render_volume_mapper(
    volume: Volume, camera: Camera, iso: float = 0.0, scene=None, *, sample_distance=None
):
    """Render ``f = iso`` with ``vtkGPUVolumeRayCastMapper`` (iso-surface blend mode).

    Parameters
    ----------
    volume, camera, iso, scene
        As :func:`render_contour`.
    sample_distance : float, optional
        Ray step, world units; default ``DEFAULT_SAMPLE_DISTANCE · h``.

    Returns
    -------
    VtkRenderResult
        Normals are +grad f (central differences, trilinear) at the hit points VTK reports – the
        mapper does not export its own.

    Notes
    -----
    The mapper does not write the window's depth buffer, so it renders in ``RenderToImage``
    mode, which yields a colour image (identical to the window's) and a depth image; the depth is
    corrected for the mapper's texture scaling (see ``_undo_texture_scaling``).
    """
    t0 = time.perf_counter()
    volume = as_volume(volume)  # a pyvista.ImageData is a volume too
    plotter, mapper = volume_mapper_plotter(volume, camera, iso, scene, sample_distance=sample_distance)
    try:
        w, h = camera.width, camera.height
        mapper.RenderToImageOn()  # one pass gives colour and depth images
        plotter.ren_win.Render()
        image = vtk.vtkImageData()
        mapper.GetColorImage(image)
        rgba = vtk_to_numpy(image.GetPointData().GetScalars()).reshape(h, w, 4)[::-1].copy()
        image = vtk.vtkImageData()
        mapper.GetDepthImage(image)
        zbuf = vtk_to_numpy(image.GetPointData().GetScalars()).reshape(h, w)[::-1].astype(np.float64)
        depth_q = zbuffer_to_depth(zbuf, plotter.renderer.GetActiveCamera(), camera.aspect)
        mapper.RenderToImageOff()
        used_step = mapper.GetSampleDistance()
    finally:
        plotter.close()
    depth = _undo_texture_scaling(depth_q, volume, camera)
    hit = np.isfinite(depth)
    params = scene_params(scene)
    rgba[~hit, :3] = np.round(np.asarray(params.background) * 255).astype(np.uint8)
    origins, dirs = camera.rays()
    fwd = camera.frame()[0]
    with np.errstate(invalid="ignore"):
        t = (depth - camera.depth_of(origins)) / (dirs @ fwd)
    points = origins + dirs * np.where(hit, t, 0.0)[..., None]
    nrm = _gradient_normals(volume, points).astype(np.float32)
    nrm[~hit] = np.nan
    return VtkRenderResult(
        rgba=_finish_rgba(rgba, hit, scene_params(scene)),
        depth=depth.astype(np.float32),
        normals=nrm,
        hit_mask=hit,
        counters={
            "method": "vtk-volume-mapper",
            "sample_distance": float(used_step),
            "render_seconds": time.perf_counter() - t0,
        },
    )
