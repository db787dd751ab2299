"""VTK and PyVista: the bridge, VTK renderers, volume file I/O, validation, the inspector.

The front door for PyVista users (imported on first use, so that ``workbench.vtk.volume_io``
still loads ``.npy`` volumes without importing VTK):

- :func:`add_dsr` – a live DSR view in a ``pyvista.Plotter``, depth-composited with its actors
  (:mod:`workbench.vtk.plotting`);
- :func:`as_volume` – a ``dsr.Volume`` from a ``pyvista.ImageData`` (world coordinates kept);
- :func:`export_mesh` – a closed, printable mesh of a surface (:mod:`workbench.vtk.export`).
"""

import importlib as _importlib

__all__ = ["add_dsr", "as_volume", "export_mesh"]

_HOME = {"add_dsr": "plotting", "as_volume": "bridge", "export_mesh": "export"}


def __getattr__(name):
    if name in _HOME:
        return getattr(_importlib.import_module(f"{__name__}.{_HOME[name]}"), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
