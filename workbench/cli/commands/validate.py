"""``workbench validate SOURCE -o DIR`` – DSR held against two VTK renderers.

Writes ``DIR/validate.png`` (DSR | VTK contour | VTK volume mapper, then difference maps with
colour bars and the metrics in the captions), ``DIR/report.json`` and ``DIR/report.md``.
Exit status 0 when every threshold holds, 1 when agreement falls below one, 2 on bad input.
"""

from __future__ import annotations

import argparse

from workbench.cli.options import add_method_option, grid_shape, image_size, positive_int

_HELP = "render one surface by DSR and by VTK (contour, volume mapper) and compare"

_EPILOG = """\
SOURCE is a library surface name (torus, heart, ...), an equation-renderer or breeder file
(equation --index, default 1), or a volume file (.vti .vtk .nrrd .mha .mhd .nii .nii.gz .npy)
with --iso.

thresholds (defaults measured on the library surfaces, 20^3 to 120^3; see workbench.vtk.validate):
  --min-iou 0.98  --max-depth-mean 0.25  --max-depth-p95 1.0  --max-normal-mean 6  --min-ssim 0.9
applied to DSR vs the VTK contour and DSR vs the VTK volume mapper; exit 1 if any fails.

examples:
  workbench validate torus -o out/torus
  workbench validate heart --grid 20 --size 200 -o out/heart
  workbench validate anatomical.nii --iso 3000 -o out/mri
  workbench validate torus --dsr-iso-offset 10000 -o out/wrong     # must exit 1
"""


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "validate", help=_HELP, description=__doc__.replace("``", ""), epilog=_EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("source", metavar="SOURCE", help="library name, equation file or volume file")
    p.add_argument("-o", "--output", required=True, metavar="DIR", help="directory for the PNG and reports")
    p.add_argument("--index", type=positive_int, default=1, help="equation of a file, 1-based (default 1)")
    from workbench.cli.commands.parse import add_numbering_argument

    add_numbering_argument(p)
    p.add_argument("--iso", type=float, default=None, help="iso value τ (required for volume files)")
    p.add_argument("--grid", type=grid_shape(1024), default=None, help="voxel grid for equations, N or NX,NY,NZ (default: file's, else 60)")
    p.add_argument("--size", type=image_size(8, 4096), default=(500, 500), help="image size N or WxH (default 500)")
    add_method_option(p)
    p.add_argument("--sample-distance", type=float, default=None,
                   help="VTK volume mapper ray step, world units (default 0.1 h)")
    g = p.add_argument_group("thresholds")
    g.add_argument("--min-iou", type=float, default=0.98, help="silhouette IoU at least (default 0.98)")
    g.add_argument("--max-depth-mean", type=float, default=0.25, help="mean |depth difference| in h at most (default 0.25)")
    g.add_argument("--max-depth-p95", type=float, default=1.0, help="95th percentile depth difference in h at most (default 1.0)")
    g.add_argument("--max-normal-mean", type=float, default=6.0, help="mean normal angle in degrees at most (default 6)")
    g.add_argument("--min-ssim", type=float, default=0.90, help="SSIM of the shaded images at least (default 0.9)")
    from workbench.cli.options import add_memory_option

    add_memory_option(p)
    p.add_argument("--dsr-iso-offset", type=float, default=0.0,
                   help="debugging: shift DSR's τ by this much (VTK keeps τ) to see validation fail")
    p.set_defaults(func=run)


def run(args) -> int:
    import sys

    from workbench.vtk.validate import Thresholds, resolve_source, validate, write_outputs

    thresholds = Thresholds(
        min_iou=args.min_iou, max_depth_mean_h=args.max_depth_mean, max_depth_p95_h=args.max_depth_p95,
        max_normal_mean_deg=args.max_normal_mean, min_ssim=args.min_ssim,
    )
    from workbench.errors import WorkbenchError

    from workbench.cli.options import check_source_memory

    check_source_memory(args)
    source = resolve_source(args.source, grid=args.grid, iso=args.iso, index=args.index,
                            numbering=args.numbering)

    try:
        result = validate(
            source, size=args.size, method=args.method, thresholds=thresholds,
            dsr_iso_offset=args.dsr_iso_offset, sample_distance=args.sample_distance,
        )
    except ValueError as exc:
        raise WorkbenchError(str(exc)) from None
    paths = write_outputs(result, args.output)
    m = result.metrics["dsr_vs_contour"]
    v = result.metrics["dsr_vs_volume_mapper"]
    print(f"{source.label}: DSR vs contour IoU {m['iou']:.4f}, depth {m['depth_mean_h']:.3f} h, "
          f"normals {m['normal_mean_deg']:.2f} deg, SSIM {m['ssim']:.4f}; "
          f"vs volume mapper IoU {v['iou']:.4f}, depth {v['depth_mean_h']:.3f} h")
    print(f"wrote {paths['png']}, {paths['json']}, {paths['md']}")
    if not result.passed:
        for failure in result.failures:
            print(f"workbench validate: below threshold: {failure}", file=sys.stderr)
        return 1
    return 0
