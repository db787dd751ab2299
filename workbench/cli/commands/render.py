"""``workbench render FILE -o OUT.png`` – the paper's equation renderer, by DSR.

An equation-renderer file (grid line, layout line, equations with their constants) becomes one
contact sheet in the file's layout, each tile numbered; a volume file (``.npy``, or any format
``workbench.vtk.volume_io.load_volume`` reads) becomes one image of its iso-surface.

Rendering an equation file imports neither VTK nor PyVista (only reading a VTK-format volume
may), which is what keeps it quick to start.
"""

from __future__ import annotations

import argparse
import os
import sys

from workbench.cli.options import (add_executor_arguments, add_memory_option, add_method_option, executor_from_args,
                                    grid_shape,
                                    image_size, positive_int, samples_per_pixel)
from workbench.cli.sources import library_or_file

#: Largest sheet or image `render` makes (bytes, jitter included): checked before any rendering.
MAX_SHEET_BYTES = 2**31

_HELP = "render every equation of an equation-renderer file (or a volume) to a PNG by DSR"

_EPILOG = """\
examples:
  workbench render examples/data/paper_renderer.txt -o sheet.png
  workbench render torus -o torus.png --size 500
  workbench render gen3.txt -o gen3.png --size 150 --grid 40 --samples 4
  workbench render head.npy --iso 80 -o head.png --size 800x600 --shadows
  workbench render gen3.txt -o gen3.png --scheduler tcp://scheduler-host:8786

The executor is local threads unless --scheduler (or WORKBENCH_SCHEDULER) names a Dask scheduler.
"""






def register(subparsers) -> None:
    p = subparsers.add_parser(
        "render",
        help=_HELP,
        description=_HELP + ".",
        epilog=_EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("file", metavar="FILE",
                   help="equation-renderer file, a library name (torus; `workbench library` lists them), "
                        "or a volume (.npy, .vti, .vtk, .nrrd, .mha, .nii, ...)")
    p.add_argument("-o", "--output", required=True, metavar="OUT.png", help="PNG to write (atomically)")
    p.add_argument("--size", type=image_size(1, 16384), default=None, metavar="N|WxH",
                   help="tile size for equation files (default 200), image size for volumes (default 500)")
    p.add_argument("--grid", type=grid_shape(2048), default=None, metavar="N|NX,NY,NZ",
                   help="voxel grid, overriding the file's grid line")
    add_method_option(p, analytic=True)
    p.add_argument("--samples", type=samples_per_pixel, default=1, metavar="N", help="samples per pixel, 1 to 256 (default 1)")
    p.add_argument("--shadows", action="store_true",
                   help="light by a key light above the viewer that casts shadows (instead of the headlight)")
    p.add_argument("--domain", type=float, nargs=6, default=None,
                   metavar=("XMIN", "XMAX", "YMIN", "YMAX", "ZMIN", "ZMAX"),
                   help="voxelisation box, overriding the file's domain line (default ±29.5 on each axis)")
    p.add_argument("--iso", type=float, default=0.0, help="iso-value tau of the surface (default 0)")
    p.add_argument("--parallel", action="store_true",
                   help="orthographic camera instead of a perspective one")
    add_executor_arguments(p)
    add_memory_option(p)
    p.add_argument("--no-numbers", dest="numbers", action="store_false", help="do not number the tiles")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress bar")
    from workbench.cli.commands.parse import add_numbering_argument

    add_numbering_argument(p)
    p.set_defaults(func=run)


def _is_volume(path: str) -> bool:
    # Volume formats by extension (workbench.vtk.volume_io); everything else is an equation file.
    from workbench.vtk.volume_io import is_volume_path

    return is_volume_path(path)


def _load_volume(path: str, limit):
    from workbench.vtk.volume_io import load_volume  # VTK only for VTK-family formats

    return load_volume(path, max_bytes=limit)


def run(args) -> int:
    from dataclasses import replace

    from tqdm import tqdm

    from ga.atomic import atomic_write_bytes
    from workbench import budget as _budget
    from workbench.errors import WorkbenchError
    from workbench.imaging.png import encode_png
    from workbench.render import (RenderSettings, TaskError, equation_file_tasks, fit_camera, fitted_layout,
                                  load_equation_file, render_equations_sheet)

    out = args.output
    out_dir = os.path.dirname(os.path.abspath(out))
    if not os.path.isdir(out_dir):
        raise WorkbenchError(f"output directory {out_dir} does not exist")
    volume_mode = os.path.exists(args.file) and _is_volume(args.file)
    if volume_mode and args.method == "refine":
        raise WorkbenchError(f"{args.file}: --method refine needs the surface's equation; a volume file has none "
                             "(use linear or exact)")
    if volume_mode and args.method == "analytic":
        raise WorkbenchError(f"{args.file}: --method analytic renders equations; a volume has no tree")
    try:
        settings = RenderSettings(
            size=args.size or ((500, 500) if volume_mode else (200, 200)),
            iso=args.iso,
            method=args.method,
            samples=args.samples,
            shadows=args.shadows,
            parallel_projection=args.parallel,
        )
    except ValueError as exc:
        raise WorkbenchError(str(exc)) from None

    limit = _budget.Budget.from_args(args)
    workers = getattr(args, "workers", None) or 2
    if volume_mode:
        # The image alone first: a request too large is refused before the file is read.
        limit.check(_budget.tile_bytes(settings.width, settings.height, settings.samples),
                    f"a {settings.width}x{settings.height} image at {settings.samples} samples per pixel",
                    "ask for a smaller --size or fewer --samples")
        volume = _load_volume(args.file, limit)
        jobs = None
    else:
        # A file, else a library name (one surface, 60³, its own domain).
        eqfile = (load_equation_file(args.file, getattr(args, "numbering", "auto")) if os.path.exists(args.file)
                  else library_or_file(args.file))
        try:
            settings = replace(settings, grid=args.grid or eqfile.grid)
            jobs = equation_file_tasks(eqfile, args.domain)
        except ValueError as exc:
            raise WorkbenchError(str(exc)) from None
        rows, cols = fitted_layout(eqfile.layout, len(jobs))
        sheet_bytes = rows * cols * settings.width * settings.height * 4
        if sheet_bytes > MAX_SHEET_BYTES:
            raise WorkbenchError(f"a {rows}x{cols} sheet of {settings.width}x{settings.height} tiles needs "
                           f"{sheet_bytes / 2**30:.1f} GiB; ask for a smaller --size")
        nx, ny, nz = settings.grid if not isinstance(settings.grid, int) else (settings.grid,) * 3
        limit.check(_budget.equation_render_bytes(len(jobs), settings.width, settings.height, settings.samples,
                                                  (nx, ny, nz), workers, rows, cols),
                    f"{len(jobs)} tile(s) of {settings.width}x{settings.height} at {settings.samples} samples "
                    f"per pixel from a {nx}x{ny}x{nz} grid", "ask for a smaller --size, --grid or fewer --samples")

    if volume_mode:
        # The image (RGBA) and, with several samples, 16 bytes of jitter per sample and pixel.
        jitter = 16 * settings.samples if settings.samples > 1 else 0
        image_bytes = settings.width * settings.height * (4 + jitter)
        if image_bytes > MAX_SHEET_BYTES:
            raise WorkbenchError(f"a {settings.width}x{settings.height} image at {settings.samples} samples per "
                           f"pixel needs {image_bytes / 2**30:.1f} GiB; ask for a smaller --size or fewer --samples")
        values = volume.values
        limit.check(_budget.volume_render_bytes(values.size, values.itemsize, settings.width, settings.height,
                                                settings.samples),
                    f"a {settings.width}x{settings.height} image at {settings.samples} samples per pixel of a "
                    f"{'x'.join(map(str, values.shape))} volume", "ask for a smaller --size or fewer --samples")

    executor = executor_from_args(args)

    total = 1 if volume_mode else len(jobs)
    with executor, tqdm(total=total, file=sys.stderr, unit="surface" if not volume_mode else "image",
                        desc="render", disable=args.quiet, leave=False) as bar:
        if volume_mode:
            # One large image as bands of rows, so that every worker shares it.
            camera = fit_camera(volume, settings)
            bands = min(camera.height, 4 * executor.slots)
            bar.unit = "band"
            bar.reset(total=bands)
            try:
                image, counters = executor.render_large(volume, camera, settings, bands=bands, progress=bar,
                                                        return_counters=True)
            except RuntimeError as exc:
                raise WorkbenchError(f"{args.file}: {exc}") from None
            results = []
        else:
            sheet = render_equations_sheet(jobs, settings, eqfile.layout, executor=executor, progress=bar,
                                           numbers=args.numbers)
            results = sheet.tiles

    errors = [r for r in results if isinstance(r, TaskError)]
    for err in errors:
        print(f"workbench render: {err}", file=sys.stderr)
    if volume_mode:
        if counters.get("hits", 0) == 0:
            print(f"workbench render: warning: no surface at iso {settings.iso:g} in {args.file}", file=sys.stderr)
    else:
        image = sheet.image
    atomic_write_bytes(out, encode_png(image))
    if not args.quiet:
        h, w = image.shape[:2]
        print(f"wrote {out} ({w}x{h}, {total - len(errors)} of {total} rendered)", file=sys.stderr)
    return 1 if errors else 0
