"""Direct Surface Rendering of scalar volumes (M. W. Jones, section 2).

NumPy + numba only: this package never imports ``ga``, VTK or PyVista, and importing it stays fast
(numba kernels are compiled – or loaded from the cache – on first use, not at import).
"""

from .camera import Camera
from .volume import DEFAULT_DOMAIN, Volume, voxelise

__all__ = ["Camera", "DEFAULT_DOMAIN", "Volume", "voxelise"]
