"""The workbench: wires ``ga`` and ``dsr`` together, validates against VTK, GUI and CLI.

Layers
------
A sub-package imports only its own layer and the layers below it – never one above, also not
inside a function (``tests/test_layering.py`` checks both, and that there are no import cycles)::

    cli                   the ``workbench`` command: argparse, one-line errors, exit codes
     |
    evolve   studies      siblings, never importing each other: the breeding session and its
     |          |         GUI / the accuracy study, analytic ground truth, atlas
    vtk                   VTK and PyVista: bridge, renderers, volume files, validation, inspector
     |
    render                tasks, executors (threads or Dask), generations and contact sheets
     |
    imaging               images without VTK: PNG, text, metrics
     |
    errors                WorkbenchError, the one user-facing error
     |
    ga    dsr             expression trees (NumPy only) and the ray caster (NumPy + numba);
                          they import neither each other nor VTK, PyVista or ``workbench``

``render`` uses ``imaging`` (it encodes tiles as PNG and draws the sheets' text), not the other
way round.  ``cli`` is the only layer that knows argparse; its command modules import heavy
modules (VTK, PyVista, numba) inside ``run``, so that ``workbench --help`` stays fast.
"""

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
