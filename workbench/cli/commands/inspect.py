"""``workbench inspect SOURCE`` – look at one surface in 3-D, pick points, compare renderers.

Opens a PyVista window on the live DSR view of the surface: it is re-rendered for every camera
move (half resolution while the mouse drags, full on release).  Keys: ``i`` cycles live DSR →
3-D VTK contour mesh → VTK contour image → VTK volume-mapper image of the current camera;
right-click picks a point and shows its coordinates and f; ``x`` writes a watertight printable
STL in millimetres (as ``workbench export``); F2–F5 export the contour mesh as STL, PLY, OBJ,
VTP and F6 the volume as VTI (into --export-dir); ``q`` quits.  With ``--screenshot FILE`` nothing is shown:
one frame of ``--view`` is rendered off-screen and written as PNG.
"""

from __future__ import annotations

import argparse

from workbench.cli.options import add_method_option, grid_shape, image_size, positive_int

_HELP = "3-D inspection of one surface: live DSR, contour mesh, picking, VTK images, exports"

_EPILOG = """\
SOURCE is a library surface name, an equation file (--index), or a volume file with --iso.

examples:
  workbench inspect torus
  workbench inspect gen3.txt --index 4 --export-dir meshes/
  workbench inspect heart --screenshot heart.png --view dsr --size 400
  workbench inspect goursat --method analytic   the live view on the tree itself, no grid
"""

VIEW_CHOICES = ("dsr", "mesh", "vtk-contour", "vtk-volume")


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "inspect", help=_HELP, description=__doc__.replace("``", ""), epilog=_EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("source", metavar="SOURCE", help="library name, equation file or volume file")
    p.add_argument("--index", type=positive_int, default=1, help="equation of a file, 1-based (default 1)")
    from workbench.cli.commands.parse import add_numbering_argument

    add_numbering_argument(p)
    p.add_argument("--iso", type=float, default=None, help="iso value τ (required for volume files)")
    p.add_argument("--grid", type=grid_shape(1024), default=None, help="voxel grid for equations (default: file's, else 60)")
    p.add_argument("--size", type=image_size(8, 4096), default=(800, 800), help="window size N or WxH (default 800)")
    p.add_argument("--export-dir", default=".", metavar="DIR", help="where F2–F6 write (default .)")
    p.add_argument("--screenshot", metavar="FILE", default=None,
                   help="render one frame off-screen to FILE (PNG) instead of opening a window")
    from workbench.cli.options import add_memory_option

    add_memory_option(p)
    p.add_argument("--view", choices=VIEW_CHOICES, default="dsr", help="view of the screenshot (default dsr)")
    add_method_option(p, "how the live view renders: DSR's linear (the paper's), exact (trilinear root) or "
                         "refine (linear's hit finished on the equation) from the grid", analytic=True)
    p.set_defaults(func=run)


def run(args) -> int:
    from workbench.vtk.inspect import VIEWS, Inspector, InspectState
    from workbench.vtk.validate import resolve_source

    if args.screenshot is None:
        import os

        from workbench.errors import WorkbenchError
        from workbench.evolve.demo import has_display

        # Without a display VTK prints a warning, opens nothing and returns: a silent "success".
        if not has_display():
            where = os.environ.get("DISPLAY")
            why = f"cannot open display {where}" if where else "DISPLAY is not set"
            raise WorkbenchError(f"no display ({why}): --screenshot FILE renders one frame off-screen")
    from workbench.cli.options import check_source_memory

    check_source_memory(args)
    source = resolve_source(args.source, grid=args.grid, iso=args.iso, index=args.index,
                            numbering=args.numbering)
    try:
        state = InspectState(source, export_dir=args.export_dir, method=args.method)
    except ValueError as exc:  # --method refine / analytic of a volume file: no equation
        from workbench.errors import WorkbenchError

        raise WorkbenchError(f"{args.source}: {exc}") from None
    if not state.mesh.n_points:
        import sys

        import numpy as np

        values = np.asarray(state.volume.values)
        finite = values[np.isfinite(values)]
        span = f"[{finite.min():.4g}, {finite.max():.4g}]" if finite.size else "no finite values"
        # An empty picture with exit 0 looks like a bug; say why it is empty.
        print(f"workbench inspect: warning: no surface at iso {state.iso:g} in {args.source} "
              f"(values span {span}; try another --iso or a finer --grid)", file=sys.stderr)
    if args.screenshot is None:
        Inspector(state, window_size=args.size).show()
        return 0
    inspector = Inspector(state, off_screen=True, window_size=args.size)
    try:
        inspector.plotter.show(auto_close=False)
        while state.view != args.view:
            inspector.on_view_key()
        path = inspector.screenshot(args.screenshot)
    finally:
        inspector.close()
    print(f"wrote {path} ({args.view} view, {VIEWS.index(args.view) + 1} of {len(VIEWS)})")
    return 0
