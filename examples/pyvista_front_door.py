"""DSR inside an ordinary PyVista plotter, composited by depth with a mesh; then a print.

Adds the DSR view of ``pv.Wavelet()`` (a ``pyvista.ImageData``, world coordinates −10…10) at
iso 150 to a plotter with a rod that pierces the surface: the rod shows in front of the
surface where it is nearer the eye and behind it elsewhere, because the DSR depth goes into the
depth buffer.  Then writes a watertight STL of the library's torus in millimetres.

Run: ``python examples/pyvista_front_door.py [OUT_DIR]`` (off-screen; omit ``pv.OFF_SCREEN``
and call ``plotter.show()`` for a window that re-renders DSR as you turn it).
"""

import os
import sys

import numpy as np
import pyvista as pv

from workbench.vtk import add_dsr, export_mesh

pv.OFF_SCREEN = True
pv.global_theme.multi_samples = 0

out = sys.argv[1] if len(sys.argv) > 1 else "front_door"
os.makedirs(out, exist_ok=True)

plotter = pv.Plotter(window_size=(600, 600))
view = add_dsr(plotter, pv.Wavelet(), iso=150.0)
# A rod across the view that rises towards the eye: behind the surface at one end, in front of
# it at the other (the camera looks along -(1, 1, 1)).
across, towards = np.array([1.0, -1.0, 0.0]) / np.sqrt(2), np.ones(3) / np.sqrt(3)
rod = pv.Line(tuple(-15 * across - 14 * towards), tuple(15 * across + 14 * towards)).tube(radius=0.7)
plotter.add_mesh(rod, color="red")
plotter.add_axes()
plotter.camera_position = "iso"
plotter.screenshot(os.path.join(out, "wavelet_dsr.png"))
print(f"DSR rendered {view.renders} time(s); last frame {view.last_render_seconds * 1e3:.0f} ms; "
      f"{int(np.isfinite(view.result.depth).sum())} surface pixels")

path, report = export_mesh("torus", os.path.join(out, "torus.stl"), size_mm=50.0)
print(f"wrote {path}: {report.text('mm')}")
