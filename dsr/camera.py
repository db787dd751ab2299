"""A pinhole / orthographic camera with exactly the meaning of VTK's ``vtkCamera``.

Conventions (the same as VTK, so that one camera gives the same view in both renderers):

* ``position`` is the eye, ``focal_point`` the point looked at; the direction of projection is
  ``normalize(focal_point - position)``.
* ``view_up`` is orthogonalised against the direction of projection (VTK's
  ``OrthogonalizeViewUp``); image "up" is that vector, image "right" is ``dop × up``.
* ``view_angle`` is the **vertical** full field of view in degrees (VTK's default,
  ``UseHorizontalViewAngle`` off); the horizontal extent follows from the aspect ``width/height``.
* With ``parallel_projection`` the rays are parallel to the direction of projection and
  ``parallel_scale`` is half the image height in world units (VTK's ``ParallelScale``).
* Pixel ``(row, col)`` has its centre at ``(col + 0.5, row + 0.5)`` in image coordinates, row 0 at
  the **top** of the image (the order of a PNG; VTK's read-back is bottom-up and is flipped).
* Depth is the eye-space distance along the direction of projection (``dot(p - position, dop)``),
  the quantity VTK's depth buffer encodes.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

__all__ = ["Camera"]


def _vec3(value, name: str) -> tuple[float, float, float]:
    arr = np.asarray(value, dtype=float)
    if arr.shape != (3,) or not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be three finite numbers, got {value!r}")
    return (float(arr[0]), float(arr[1]), float(arr[2]))


def _cross(a, b) -> np.ndarray:
    # np.cross's products and differences in its order (the same bits), without its ~15 µs of
    # axis handling: every render builds its camera frame.
    a0, a1, a2 = float(a[0]), float(a[1]), float(a[2])
    b0, b1, b2 = float(b[0]), float(b[1]), float(b[2])
    return np.array([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0])


@dataclass(frozen=True)
class Camera:
    """A camera as VTK defines one.

    Parameters
    ----------
    position : (3,) float
        Eye position, world units.
    focal_point : (3,) float
        Point looked at; must differ from ``position``.
    view_up : (3,) float, default: (0, 0, 1)
        Approximate up direction; must not be parallel to the direction of projection.
    view_angle : float, default: 30.0
        Vertical field of view in degrees, 0 < angle < 180 (ignored for parallel projection).
    width, height : int, default: 500
        Image size in pixels.
    parallel_projection : bool, default: False
        Orthographic rays when True.
    parallel_scale : float, default: 1.0
        Half the image height in world units, for parallel projection.

    References
    ----------
    .. [1] Kitware, ``vtkCamera`` class reference (position, focal point, view up, view angle,
       parallel scale), https://vtk.org/doc/nightly/html/classvtkCamera.html
    """

    position: tuple[float, float, float]
    focal_point: tuple[float, float, float]
    view_up: tuple[float, float, float] = (0.0, 0.0, 1.0)
    view_angle: float = 30.0
    width: int = 500
    height: int = 500
    parallel_projection: bool = False
    parallel_scale: float = 1.0

    def __post_init__(self):
        set_ = object.__setattr__
        set_(self, "position", _vec3(self.position, "position"))
        set_(self, "focal_point", _vec3(self.focal_point, "focal_point"))
        set_(self, "view_up", _vec3(self.view_up, "view_up"))
        set_(self, "width", int(self.width))
        set_(self, "height", int(self.height))
        set_(self, "view_angle", float(self.view_angle))
        set_(self, "parallel_scale", float(self.parallel_scale))
        set_(self, "parallel_projection", bool(self.parallel_projection))
        if self.width < 1 or self.height < 1:
            raise ValueError(f"image size must be at least 1x1, got {self.width}x{self.height}")
        if not 0.0 < self.view_angle < 180.0:
            raise ValueError(f"view_angle must be in (0, 180) degrees, got {self.view_angle}")
        if not (math.isfinite(self.parallel_scale) and self.parallel_scale > 0):
            raise ValueError(f"parallel_scale must be > 0, got {self.parallel_scale}")
        dop = np.subtract(self.focal_point, self.position)
        if not np.linalg.norm(dop) > 0:
            raise ValueError("focal_point must differ from position")
        right = np.cross(dop, self.view_up)
        if not np.linalg.norm(right) > 1e-12 * np.linalg.norm(dop) * max(np.linalg.norm(self.view_up), 1e-300):
            raise ValueError("view_up must not be parallel to the direction of projection")

    # -- derived frame ---------------------------------------------------------------------------
    @property
    def distance(self) -> float:
        """Distance from position to focal point."""
        return float(np.linalg.norm(np.subtract(self.focal_point, self.position)))

    @property
    def aspect(self) -> float:
        """Width over height."""
        return self.width / self.height

    def frame(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Orthonormal ``(forward, right, up)``: direction of projection, image right, image up."""
        forward = np.subtract(self.focal_point, self.position)
        forward = forward / np.linalg.norm(forward)
        right = _cross(forward, self.view_up)
        right /= np.linalg.norm(right)
        up = _cross(right, forward)
        up /= np.linalg.norm(up)
        return forward, right, up

    def image_plane(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Everything a ray generator needs, as float64 arrays of shape (3,).

        Returns
        -------
        eye, forward, half_right, half_up : ndarray
            For perspective, the ray through normalised image coordinates ``(u, v)`` in
            ``[-1, 1]²`` (u right, v up) starts at ``eye`` with direction
            ``forward + u * half_right + v * half_up``.  For parallel projection it starts at
            ``eye + u * half_right + v * half_up`` with direction ``forward``.
        """
        forward, right, up = self.frame()
        if self.parallel_projection:
            half_h = self.parallel_scale
        else:
            half_h = math.tan(math.radians(self.view_angle) / 2.0)
        half_w = half_h * self.aspect
        return np.asarray(self.position, float), forward, right * half_w, up * half_h

    def pixel_coordinates(self) -> tuple[np.ndarray, np.ndarray]:
        """Normalised image coordinates ``(u, v)`` of pixel centres, each of shape (height, width).

        ``u`` grows to the right, ``v`` grows upwards, row 0 is the top row.
        """
        u = (np.arange(self.width) + 0.5) * (2.0 / self.width) - 1.0
        v = 1.0 - (np.arange(self.height) + 0.5) * (2.0 / self.height)
        return np.broadcast_to(u[None, :], (self.height, self.width)), np.broadcast_to(
            v[:, None], (self.height, self.width)
        )

    def rays(self) -> tuple[np.ndarray, np.ndarray]:
        """Ray origins and unit directions for every pixel centre, each (height, width, 3)."""
        eye, forward, half_right, half_up = self.image_plane()
        u, v = self.pixel_coordinates()
        offset = u[..., None] * half_right + v[..., None] * half_up
        if self.parallel_projection:
            origins = eye + offset
            directions = np.broadcast_to(forward, origins.shape).copy()
        else:
            directions = forward + offset
            directions /= np.linalg.norm(directions, axis=-1, keepdims=True)
            origins = np.broadcast_to(eye, directions.shape).copy()
        return origins, directions

    def depth_of(self, points: np.ndarray) -> np.ndarray:
        """Eye-space depth ``dot(p - position, forward)`` of world points, shape (..., 3) → (...)."""
        forward, _, _ = self.frame()
        return (np.asarray(points, float) - np.asarray(self.position)) @ forward

    # -- construction helpers ----------------------------------------------------------------------
    def with_size(self, width: int, height: int) -> "Camera":
        """The same camera with another image size."""
        return replace(self, width=width, height=height)

    @classmethod
    def fit(
        cls,
        bounds,
        width: int = 500,
        height: int = 500,
        *,
        direction=(1.0, -1.4, 0.9),
        view_up=(0.0, 0.0, 1.0),
        view_angle: float = 30.0,
        parallel_projection: bool = False,
        margin: float = 1.05,
    ) -> "Camera":
        """A camera looking at the centre of ``bounds`` from ``direction`` that frames it.

        The box's bounding sphere fits the smaller of the vertical and horizontal fields of view
        (VTK's ``ResetCamera`` rule), times ``margin``.

        Parameters
        ----------
        bounds : ((xmin, xmax), (ymin, ymax), (zmin, zmax))
            World box to frame – for a surface, that of its transverse cells
            (``dsr.transverse_bounds``), not the whole grid.
        direction : (3,) float
            Direction *from* the centre *towards* the eye.
        """
        box = np.asarray(bounds, dtype=float).reshape(3, 2)
        if not np.all(np.isfinite(box)) or np.any(box[:, 1] < box[:, 0]):
            raise ValueError(f"bounds must be finite with min <= max, got {box.tolist()}")
        centre = box.mean(axis=1)
        radius = 0.5 * float(np.linalg.norm(box[:, 1] - box[:, 0]))
        radius = max(radius, 1e-12 * max(1.0, float(np.abs(box).max())))
        radius *= margin
        d = np.asarray(direction, dtype=float)
        d = d / np.linalg.norm(d)
        half_v = math.radians(view_angle) / 2.0
        half_h = math.atan(math.tan(half_v) * width / height)
        half = min(half_v, half_h)
        if parallel_projection:
            dist = 3.0 * radius
            scale = radius * max(1.0, height / width)
        else:
            dist = radius / math.sin(half)
            scale = 1.0
        return cls(
            position=tuple(centre + dist * d),
            focal_point=tuple(centre),
            view_up=view_up,
            view_angle=view_angle,
            width=width,
            height=height,
            parallel_projection=parallel_projection,
            parallel_scale=scale,
        )
