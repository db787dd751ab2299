"""The workbench: wires ``ga`` and ``dsr`` together, validates against VTK, GUI and CLI."""

import os as _os

__version__ = "0.1.0"
__all__ = ["__version__"]

# Without a display VTK first tries X, prints "bad X server connection" and only then falls back
# to EGL.  Ask for EGL directly (before anything imports VTK).  With a display VTK's own choice
# stands – also in a child process (e.g. under Xvfb) that inherited our choice from a parent that
# had no display, hence the marker.
_MARKER = "_WORKBENCH_CHOSE_EGL"
if not _os.environ.get("DISPLAY"):
    if "VTK_DEFAULT_OPENGL_WINDOW" not in _os.environ:
        _os.environ["VTK_DEFAULT_OPENGL_WINDOW"] = "vtkEGLRenderWindow"
        _os.environ[_MARKER] = "1"
elif _os.environ.pop(_MARKER, None):
    _os.environ.pop("VTK_DEFAULT_OPENGL_WINDOW", None)
