"""The workbench: wires ``ga`` and ``dsr`` together, validates against VTK, GUI and CLI."""

import os as _os

__version__ = "0.1.0"
__all__ = ["__version__"]

# Without a display VTK first tries X, prints "bad X server connection" and only then falls back
# to EGL.  Ask for EGL directly (before anything imports VTK); with a display, VTK's choice stands.
if not _os.environ.get("DISPLAY"):
    _os.environ.setdefault("VTK_DEFAULT_OPENGL_WINDOW", "vtkEGLRenderWindow")
