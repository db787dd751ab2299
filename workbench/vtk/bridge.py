"""Conversions between ``dsr`` objects and their VTK / PyVista counterparts.

``dsr.Volume`` ↔ ``pyvista.ImageData``
    ``Volume.values`` is ``(nx, ny, nz)`` Fortran-ordered, i.e. x runs fastest – exactly VTK's
    point order – so the conversion in either direction is a view of the same buffer, not a copy
    (``values.ravel(order="F")`` and ``array.reshape(dims, order="F")``).

``dsr.Camera`` ↔ ``vtkCamera``
    ``dsr.Camera`` is defined with vtkCamera's meaning (position, focal point, view up, vertical
    view angle, parallel scale), so the conversion is a copy of fields.  The only things a
    ``vtkCamera`` has that a ``dsr.Camera`` does not are the clipping range (chosen here, from the
    bounds of what is rendered, for depth precision) and the image size (which lives in the
    render window).

Nothing in this module opens a window; it imports PyVista but no OpenGL is touched.
"""

from __future__ import annotations

import numpy as np
import pyvista as pv
import vtk

from dsr import Camera, Volume

__all__ = [
    "as_volume",
    "volume_to_imagedata",
    "imagedata_to_volume",
    "apply_camera",
    "camera_from_vtk",
    "clipping_range",
    "projection_matrix",
    "zbuffer_to_depth",
]

#: Name of the point array holding the samples in grids made by :func:`volume_to_imagedata`.
SCALARS_NAME = "f"


def volume_to_imagedata(volume: Volume, name: str = SCALARS_NAME) -> pv.ImageData:
    """Wrap a :class:`dsr.Volume` as a :class:`pyvista.ImageData` without copying the samples.

    Parameters
    ----------
    volume : dsr.Volume
        Samples ``values[i, j, k]`` at ``origin + (i, j, k) * spacing``.
    name : str, default: "f"
        Name of the point-data array; it is made the active scalars.

    Returns
    -------
    pyvista.ImageData
        ``dimensions == volume.shape``, same origin and spacing, identity direction matrix.  The
        point array shares memory with ``volume.values`` (VTK runs x fastest, so does the Fortran
        order of ``values``); keep ``volume`` alive while the grid is used.
    """
    if not isinstance(volume, Volume):
        raise TypeError(f"expected a dsr.Volume, got {type(volume).__name__}")
    grid = pv.ImageData(dimensions=volume.shape, spacing=volume.spacing, origin=volume.origin)
    flat = volume.values.ravel(order="F")  # a view: values is Fortran-contiguous
    grid.point_data.set_array(flat, name, deep_copy=False)
    grid.point_data.active_scalars_name = name
    return grid


def imagedata_to_volume(grid, array_name: str | None = None) -> Volume:
    """A :class:`dsr.Volume` viewing the point scalars of a VTK image.

    Parameters
    ----------
    grid : pyvista.ImageData or vtkImageData
        A regular grid with an identity direction matrix (an oblique image cannot be a
        ``dsr.Volume``; resample it first).
    array_name : str, optional
        Point-data array to use; by default the active scalars, else the only point array.

    Returns
    -------
    dsr.Volume
        ``values`` of shape ``grid.dimensions``, a view of the VTK array when it is float32 or
        float64 (other real types are converted, as :class:`dsr.Volume` does).  Its ``origin``
        is the world position of the grid's *first* point, ``origin + extent_min * spacing``
        in VTK's terms: an image whose extent does not start at 0 (``pyvista.Wavelet()``,
        extent −10…10) keeps its world coordinates.

    Raises
    ------
    ValueError
        No point array (cell data only), an array with more than one component, a grid thinner
        than 2 samples along an axis, or a non-identity direction matrix.
    """
    if not isinstance(grid, pv.ImageData):
        if not isinstance(grid, vtk.vtkImageData):
            raise TypeError(f"expected pyvista.ImageData or vtkImageData, got {type(grid).__name__}")
        grid = pv.wrap(grid)
    direction = np.asarray(grid.direction_matrix, float)
    if not np.allclose(direction, np.eye(3), rtol=0.0, atol=1e-12):
        raise ValueError("image has an oblique direction matrix; resample it to axis-aligned first")
    names = list(grid.point_data.keys())
    if array_name is None:
        array_name = grid.point_data.active_scalars_name
        if array_name is None:
            if len(names) != 1:
                if not names and grid.cell_data.keys():
                    raise ValueError("image has only cell data; a volume needs point samples")
                raise ValueError(
                    f"image has {len(names)} point arrays and none is active; choose one of {names}"
                )
            array_name = names[0]
    if array_name not in names:
        raise ValueError(f"no point array {array_name!r}; the image has {names}")
    flat = np.asarray(grid.point_data[array_name])
    if flat.ndim != 1:
        raise ValueError(
            f"point array {array_name!r} has {flat.shape[1]} components; a volume needs scalars"
        )
    dims = tuple(int(n) for n in grid.dimensions)
    values = flat.reshape(dims, order="F")
    # VTK's origin is the position of index (0, 0, 0), which need not be a point of the grid:
    # the points are indices extent[0]…extent[1] (and so on), so the first sample sits at
    # origin + extent_min · spacing (the direction matrix is the identity here).
    spacing = np.asarray(grid.spacing, float)
    first = np.asarray(grid.GetExtent()[::2], float)
    origin = np.asarray(grid.origin, float) + first * spacing
    return Volume(values, origin=tuple(origin), spacing=tuple(spacing))


def as_volume(source, array_name: str | None = None) -> Volume:
    """A :class:`dsr.Volume` from anything the workbench accepts as a volume.

    Parameters
    ----------
    source : dsr.Volume, pyvista.ImageData or vtkImageData
        A volume is returned as it is; an image is viewed through :func:`imagedata_to_volume`
        (no copy for float32/float64 scalars, world coordinates kept).
    array_name : str, optional
        Point array of an image (default its active scalars, else its only point array).

    Raises
    ------
    TypeError
        For anything else (a mesh, an array: give an array to ``dsr.Volume`` first).
    ValueError
        An image that cannot be a volume (see :func:`imagedata_to_volume`).
    """
    if isinstance(source, Volume):
        return source
    if isinstance(source, vtk.vtkImageData):  # pyvista.ImageData is one too
        return imagedata_to_volume(source, array_name)
    raise TypeError(
        f"expected a dsr.Volume, pyvista.ImageData or vtkImageData, got {type(source).__name__}"
    )


# -- cameras -----------------------------------------------------------------------------------
def _vtk_camera(target) -> vtk.vtkCamera:
    if isinstance(target, vtk.vtkCamera):
        return target
    renderer = getattr(target, "renderer", target)  # pv.Plotter → its renderer
    if isinstance(renderer, vtk.vtkRenderer):
        return renderer.GetActiveCamera()
    raise TypeError(f"expected a vtkCamera, vtkRenderer or pyvista.Plotter, got {type(target).__name__}")


def clipping_range(camera: Camera, bounds, *, pad: float = 1e-3) -> tuple[float, float]:
    """A tight ``(near, far)`` eye-space range that contains ``bounds``.

    The depth buffer stores ``z`` in 24 bits with a resolution that, for perspective, grows as
    ``depth² · (far - near) / (far · near)``; a tight range around what is drawn keeps the
    read-back depth error far below 10⁻³ h for our volumes.

    Parameters
    ----------
    camera : dsr.Camera
    bounds : ((xmin, xmax), (ymin, ymax), (zmin, zmax))
        World box of everything rendered (for a volume, its ``bounds``).
    pad : float, default: 1e-3
        Relative margin added on both sides so that surfaces on the box faces are not clipped.

    Returns
    -------
    near, far : float
        ``0 < near < far`` (near is kept at least ``1e-3 · far`` when the eye is inside the box).
    """
    box = np.asarray(bounds, float).reshape(3, 2)
    corners = np.array(np.meshgrid(*box, indexing="ij")).reshape(3, -1).T
    depths = camera.depth_of(corners)
    lo, hi = float(depths.min()), float(depths.max())
    span = max(hi - lo, 1e-9 * max(1.0, abs(hi)))
    far = hi + pad * span
    near = lo - pad * span
    if camera.parallel_projection:
        return near, far  # orthographic depth is linear: any range is as precise as any other
    return max(near, 1e-3 * far), far


def apply_camera(camera: Camera, target, *, bounds=None) -> vtk.vtkCamera:
    """Set a VTK camera to exactly ``camera``.

    Parameters
    ----------
    camera : dsr.Camera
    target : vtkCamera, vtkRenderer or pyvista.Plotter
        For a plotter its ``camera_set`` flag is raised so that PyVista does not reset the camera
        on the first render.
    bounds : box, optional
        When given, the clipping range is set tight around it (:func:`clipping_range`);
        otherwise to the range of a box of radius ``distance`` about the focal point.

    Returns
    -------
    vtkCamera
        The camera that was set.

    Notes
    -----
    ``vtkCamera.SetViewUp`` normalises the vector it is given, so a non-unit ``view_up`` comes
    back unit-length from :func:`camera_from_vtk`, and even a unit one may move by an ulp
    (renormalising is not idempotent in floating point).  Position, focal point, view angle,
    projection and parallel scale round-trip bit for bit; the frame and rays to ~1e-16.  The image size is not part of a vtkCamera: size the render window
    ``camera.width × camera.height``.
    """
    vcam = _vtk_camera(target)
    vcam.SetPosition(*camera.position)
    vcam.SetFocalPoint(*camera.focal_point)
    vcam.SetViewUp(*camera.view_up)
    vcam.SetViewAngle(camera.view_angle)
    vcam.SetUseHorizontalViewAngle(False)
    vcam.SetWindowCenter(0.0, 0.0)
    vcam.SetViewShear(0.0, 0.0, 1.0)
    vcam.SetParallelProjection(camera.parallel_projection)
    vcam.SetParallelScale(camera.parallel_scale)
    if bounds is None:
        r = camera.distance
        c = np.asarray(camera.focal_point)
        bounds = np.stack([c - r, c + r], axis=1)
    vcam.SetClippingRange(*clipping_range(camera, bounds))
    if hasattr(target, "camera_set"):
        target.camera_set = True
    return vcam


def camera_from_vtk(vtk_camera, width: int, height: int) -> Camera:
    """The :class:`dsr.Camera` equivalent to a VTK camera seen in a ``width × height`` window.

    Parameters
    ----------
    vtk_camera : vtkCamera, vtkRenderer or pyvista.Plotter
    width, height : int
        Image size in pixels.

    Raises
    ------
    ValueError
        For camera settings a ``dsr.Camera`` cannot express: a horizontal view angle, an
        off-centre window, a view shear.
    """
    vcam = _vtk_camera(vtk_camera)
    if vcam.GetUseHorizontalViewAngle():
        raise ValueError("vtkCamera uses a horizontal view angle; dsr.Camera's is vertical")
    if any(abs(c) > 0 for c in vcam.GetWindowCenter()):
        raise ValueError("vtkCamera has an off-centre window; dsr.Camera cannot express it")
    if tuple(vcam.GetViewShear()) != (0.0, 0.0, 1.0):
        raise ValueError("vtkCamera has a view shear; dsr.Camera cannot express it")
    return Camera(
        position=vcam.GetPosition(),
        focal_point=vcam.GetFocalPoint(),
        view_up=vcam.GetViewUp(),
        view_angle=vcam.GetViewAngle(),
        width=width,
        height=height,
        parallel_projection=bool(vcam.GetParallelProjection()),
        parallel_scale=vcam.GetParallelScale(),
    )


def projection_matrix(vtk_camera, aspect: float) -> np.ndarray:
    """VTK's eye → clip matrix (4, 4) for depths mapped to ``[-1, 1]``, as OpenGL renders it."""
    m = _vtk_camera(vtk_camera).GetProjectionTransformMatrix(aspect, -1.0, 1.0)
    return np.array([[m.GetElement(i, j) for j in range(4)] for i in range(4)])


def zbuffer_to_depth(zbuffer: np.ndarray, vtk_camera, aspect: float) -> np.ndarray:
    """Convert window depth values in ``[0, 1]`` to eye-space distance along the view direction.

    Parameters
    ----------
    zbuffer : ndarray, (H, W) float
        Depth-buffer values; 1.0 (the far plane) means "nothing drawn".
    vtk_camera : vtkCamera
        The camera the buffer was rendered with (its clipping range matters).
    aspect : float
        Width over height of the image.

    Returns
    -------
    ndarray, (H, W) float64
        ``dot(p - position, forward)`` of the drawn point, NaN where nothing was drawn – the
        quantity ``dsr.RenderResult.depth`` holds.

    Notes
    -----
    With ``P`` the projection matrix and eye-space ``z = -e``, NDC depth is
    ``z_n = (P22·z + P23) / (P32·z + P33)`` and window depth is ``(z_n + 1) / 2``.  Solving for
    ``e`` gives ``e = (z_n·P33 - P23) / (z_n·P32 - P22)`` – valid for perspective and parallel
    projection alike.
    """
    p = projection_matrix(vtk_camera, aspect)
    zb = np.asarray(zbuffer, dtype=np.float64)
    zn = 2.0 * zb - 1.0
    with np.errstate(divide="ignore", invalid="ignore"):
        depth = (zn * p[3, 3] - p[2, 3]) / (zn * p[3, 2] - p[2, 2])
    depth[~(zb < 1.0)] = np.nan
    return depth

