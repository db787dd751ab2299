"""Direct Surface Rendering of scalar volumes (M. W. Jones, section 2).

NumPy + numba only: this package never imports ``ga``, VTK or PyVista, and importing it stays fast
(numba kernels are compiled – or loaded from the cache – on first use, not at import).

Public API
----------
Domain, DEFAULT_DOMAIN
    The box a field is sampled in, validated once, and the default box (``dsr.domain``).
Volume, voxelise
    Scalar fields on regular grids (``dsr.volume``).
Camera
    A camera with the meaning of VTK's ``vtkCamera`` (``dsr.camera``).
Scene, Light, Material
    What a render simulates (``dsr.scene``).
render, RenderResult, METHODS
    The ray caster (``dsr.rendering``) and its hit methods.
refine_hits
    Ray hits finished on a Tape's true field (``dsr.refine``, ``render(method="refine")``).
Tape, evaluate_tape
    Postfix programs evaluated in compiled code (``dsr.tape``); ``voxelise`` uses them.
first_roots, interval_tape, render_analytic
    Voxel-free rendering of a Tape: interval bounds over boxes, the first root along rays, and
    the image of those roots with :func:`render`'s outputs (``dsr.analytic``).
pole_cells
    The cells where a sign change of a sampled Tape is a pole, not a surface (``dsr.poles``).
transverse_cells, transverse_bounds, auto_camera
    Where the surface is, and cameras framed on it (``dsr.framing``).
"""

from .analytic import first_roots, interval_tape, render_analytic
from .camera import Camera
from .domain import DEFAULT_DOMAIN, Domain
from .framing import auto_camera, transverse_bounds, transverse_cells
from .poles import pole_cells
from .refine import refine_hits
from .rendering import METHODS, RenderResult, render
from .scene import MAX_SAMPLES, Light, Material, Scene
from .tape import Tape, evaluate_tape
from .volume import Volume, voxelise

__all__ = [
    "Camera",
    "DEFAULT_DOMAIN",
    "Domain",
    "Light",
    "MAX_SAMPLES",
    "METHODS",
    "Material",
    "RenderResult",
    "Scene",
    "Tape",
    "Volume",
    "auto_camera",
    "evaluate_tape",
    "first_roots",
    "interval_tape",
    "pole_cells",
    "refine_hits",
    "render",
    "render_analytic",
    "transverse_bounds",
    "transverse_cells",
    "voxelise",
]
