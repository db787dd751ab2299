"""``workbench export SOURCE -o FILE.stl`` – a closed mesh of one surface, ready to print.

The mesh is the boundary of the solid {f < τ} cut by the sampling box: where the box cuts the
surface the cut is closed by flat caps on the box faces, so the mesh is watertight, manifold and
wound outward (checked before writing, and printed).  It is scaled so that its largest extent is
--size-mm millimetres and placed at positive coordinates.  Formats by extension: .stl (binary),
.ply (binary), .obj, .3mf (unit millimetre).
"""

from __future__ import annotations

import argparse

from workbench.cli.options import add_memory_option, grid_shape, positive_int

_HELP = "write a watertight, printable mesh (STL, PLY, OBJ) of one surface, in millimetres"

_EPILOG = """\
SOURCE is a library surface name, an equation file (--index), or a volume file with --iso.

examples:
  workbench export torus -o torus.stl
  workbench export gen3.txt --index 4 --size-mm 80 --grid 120 -o gen3-4.stl
  workbench export heart -o heart.ply --inside above     # the solid f > tau instead
"""


def _positive_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not (value > 0 and value < float("inf")):
        raise argparse.ArgumentTypeError(f"must be a positive number, got {text}")
    return value


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "export", help=_HELP, description=__doc__.replace("``", ""), epilog=_EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("source", metavar="SOURCE", help="library name, equation file or volume file")
    p.add_argument("-o", "--output", required=True, metavar="FILE", help="FILE.stl, FILE.ply, FILE.obj or FILE.3mf")
    p.add_argument("--index", type=positive_int, default=1, help="equation of a file, 1-based (default 1)")
    from workbench.cli.commands.parse import add_numbering_argument

    add_numbering_argument(p)
    p.add_argument("--iso", type=float, default=None, help="iso value τ (required for volume files)")
    p.add_argument("--grid", type=grid_shape(512), default=None,
                   help="voxel grid for equations, N or NX,NY,NZ (default: file's, else 60)")
    p.add_argument("--size-mm", type=_positive_float, default=50.0,
                   help="largest extent of the mesh in millimetres (default 50)")
    p.add_argument("--inside", choices=("below", "above"), default="below",
                   help="which side of τ is solid: f < τ (default) or f > τ")
    add_memory_option(p)
    p.set_defaults(func=run)


#: Bytes per voxel of the export's working arrays beyond the volume and the mesh: the field,
#: its neighbour spread and the padded grid in float64, and NumPy's temporaries.
EXPORT_VOXEL_BYTES = 40


def _check_memory(args) -> None:
    """Refuse before any work an export the memory budget (``--max-memory``) cannot hold."""
    import os

    from workbench import budget
    from workbench.vtk.volume_io import is_volume_path

    limit = budget.Budget.from_args(args)
    if is_volume_path(args.source) and os.path.isfile(args.source):
        from workbench.vtk.volume_headers import check_volume_file

        declared = check_volume_file(args.source, limit)
        voxels = declared[0] if declared else 0
    else:
        grid = args.grid or (60, 60, 60)
        voxels = grid[0] * grid[1] * grid[2]
    need = voxels * (budget.VOXEL_BYTES + budget.MESH_VOXEL_BYTES + EXPORT_VOXEL_BYTES) + budget.VTK_BYTES
    limit.check(need, f"a printable mesh of a {voxels:,}-voxel volume", "ask for a smaller --grid")


def run(args) -> int:
    from pathlib import Path

    from workbench.errors import WorkbenchError
    from workbench.vtk.export import EXPORT_FORMATS, export_mesh
    from workbench.vtk.validate import resolve_source

    fmt = Path(args.output).suffix.lower().lstrip(".")
    if fmt not in EXPORT_FORMATS:
        raise WorkbenchError(f"-o {args.output}: unknown mesh format; use one of "
                             f"{', '.join('.' + f for f in EXPORT_FORMATS)}")
    _check_memory(args)
    source = resolve_source(args.source, grid=args.grid, iso=args.iso, index=args.index,
                            numbering=args.numbering)
    try:
        path, report = export_mesh(source.volume, args.output, iso=source.iso,
                                   size_mm=args.size_mm, inside=args.inside)
    except ValueError as exc:
        raise WorkbenchError(f"{source.label}: {exc}") from None
    print(f"wrote {path}: {report.text('mm')}")
    return 0
