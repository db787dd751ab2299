"""Hold DSR against VTK for one surface, from Python rather than the CLI.

Renders the paper's torus (60³) by DSR, by VTK's flying-edges contour and by VTK's GPU volume
mapper through one camera, prints the agreement figures and writes the side-by-side PNG and
reports into ``validate_torus/``.  The same as ``workbench validate torus -o validate_torus``.

Run: ``python examples/validate_against_vtk.py [OUT_DIR]``
"""

import sys

import pyvista as pv

from workbench.vtk.validate import resolve_source, validate, write_outputs

pv.OFF_SCREEN = True
pv.global_theme.multi_samples = 0

out = sys.argv[1] if len(sys.argv) > 1 else "validate_torus"
result = validate(resolve_source("torus", grid=60), size=(500, 500))
for pair, m in result.metrics.items():
    print(f"{pair:26s} IoU {m['iou']:.4f}  depth mean {m['depth_mean_h']:.3f} h  "
          f"p95 {m['depth_p95_h']:.3f} h  normals {m['normal_mean_deg']:.2f}°  SSIM {m['ssim']:.4f}")
paths = write_outputs(result, out)
print("PASS" if result.passed else "FAIL", "->", paths["png"])
sys.exit(0 if result.passed else 1)
