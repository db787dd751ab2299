"""``workbench accuracy -o DIR`` – what accuracy costs in time.

Renders each surface with every method (each DSR method, VTK contour, VTK volume mapper at
several sample distances, the compiled analytic renderer) at each grid size, times each twice –
a new view of an existing volume, and a new surface (voxelise + pole mask + render, what
breeding pays) – and measures their error against the voxel-free analytic ground truth; writes
``accuracy.csv``, ``accuracy.md`` and ``accuracy.png`` (new-view and new-surface panels side by
side) into DIR.  See :mod:`workbench.studies.accuracy`.

By default the measurements run one after the other in this process.  With ``--scheduler``
(or ``$WORKBENCH_SCHEDULER``) each (surface, grid, method) measurement is a task on the Dask
cluster and its times are those of the worker that ran it; the error figures are the same.
"""

from __future__ import annotations

import argparse
import sys

from workbench.cli.options import add_executor_arguments, executor_from_args, positive_int

_HELP = "time every renderer and measure its error against the analytic ground truth"

_EPILOG = """\
methods: dsr-<m> (one per DSR method: linear, exact, ...), vtk-contour,
         vtk-volume@<s>h (one per --sample-distances),
         analytic@<L> (one per --levels; the reference itself, error 0 – its time; no grid)

examples:
  workbench accuracy -o out/accuracy                       torus and heart, grids 20..240
  workbench accuracy -o out/acc --surfaces torus --grids 20,40,60 --size 150 --repeats 5
  workbench accuracy -o out/acc --no-vtk                   DSR and analytic only
  workbench accuracy -o out/acc --replot                   redraw the figure from the CSV
  workbench accuracy -o out/acc --scheduler tcp://scheduler-host:8786
                                     measurements spread over a cluster (times: the workers')
"""


def _int_list(text: str) -> list[int]:
    try:
        values = [int(p) for p in text.replace(" ", "").split(",") if p]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected integers like 20,40,60, got {text!r}") from None
    if not values or min(values) < 2:
        raise argparse.ArgumentTypeError(f"grid sizes must be integers >= 2, got {text!r}")
    return values


def _float_list(text: str) -> list[float]:
    try:
        values = [float(p) for p in text.replace(" ", "").split(",") if p]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected numbers like 0.5,0.25, got {text!r}") from None
    if not values or min(values) <= 0:
        raise argparse.ArgumentTypeError(f"sample distances must be > 0, got {text!r}")
    return values


def _names(text: str) -> list[str]:
    names = [p for p in text.replace(" ", "").split(",") if p]
    if not names:
        raise argparse.ArgumentTypeError("no surface named")
    return names


def register(subparsers) -> None:
    p = subparsers.add_parser("accuracy", help=_HELP, description=__doc__, epilog=_EPILOG,
                              formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("-o", "--output", required=True, metavar="DIR", help="directory for the CSV, table and figure")
    p.add_argument("--surfaces", type=_names, default=None, metavar="A,B",
                   help="library surfaces (default: torus,heart)")
    p.add_argument("--grids", type=_int_list, default=[20, 40, 60, 120, 240], metavar="N,N",
                   help="grid sizes (default: 20,40,60,120,240)")
    p.add_argument("--size", type=positive_int, default=200, metavar="PX", help="image width and height (default 200)")
    p.add_argument("--repeats", type=positive_int, default=3, help="timed calls per measurement, median reported (default 3)")
    p.add_argument("--warmup", type=int, default=1, help="untimed calls first (default 1)")
    p.add_argument("--sample-distances", type=_float_list, default=[0.5, 0.25, 0.1], metavar="S,S",
                   help="VTK volume mapper steps in units of h (default 0.5,0.25,0.1)")
    p.add_argument("--levels", type=_int_list, default=[4, 6, 8], metavar="L,L",
                   help="analytic search levels to time (default 4,6,8)")
    p.add_argument("--no-vtk", action="store_true", help="leave out the VTK methods")
    p.add_argument("--replot", action="store_true", help="only redraw accuracy.png and accuracy.md from DIR/accuracy.csv")
    from workbench.cli.options import add_memory_option

    add_memory_option(p)
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    add_executor_arguments(p)
    p.set_defaults(func=run)


def run(args) -> int:
    import os

    import workbench.studies.accuracy as acc
    from workbench.errors import WorkbenchError

    if args.replot:
        path = os.path.join(args.output, "accuracy.csv")
        if not os.path.exists(path):
            raise WorkbenchError(f"--replot needs {path}")
        rows = acc.read_csv(path)
        acc.write_markdown(rows, os.path.join(args.output, "accuracy.md"))
        acc.plot_accuracy(rows, os.path.join(args.output, "accuracy.png"))
        print(os.path.join(args.output, "accuracy.png"))
        return 0
    if args.warmup < 0:
        raise WorkbenchError("--warmup must be >= 0")
    from workbench import budget as _budget

    # The largest grid's volume twice (the kept one and a new surface's), VTK's copy and
    # iso-surface, the images of each method, VTK.
    grid = max(args.grids)
    _budget.Budget.from_args(args).check(
        2 * _budget.voxel_bytes(grid) + _budget.mesh_bytes(grid) + 4 * _budget.tile_bytes(args.size, args.size)
        + (0 if args.no_vtk else _budget.VTK_BYTES),
        f"a {grid}^3 grid at {args.size}x{args.size}", "ask for smaller --grids or --size")
    surfaces = args.surfaces or list(acc.default_surfaces())
    for name in surfaces:
        try:
            acc.surface_case(name)
        except KeyError as exc:
            raise WorkbenchError(str(exc).strip("'\"")) from None
    if not args.no_vtk:
        import vtk

        vtk.vtkObject.GlobalWarningDisplayOff()  # "bad X server connection" on headless machines
    methods = acc.default_methods(args.sample_distances, args.levels, vtk=not args.no_vtk)
    from workbench.render import ENV_SCHEDULER

    # By default one measurement at a time in this process, so that no timing shares the cores.
    # With a scheduler (or --workers N) every (surface, grid, method) is a task: its times are
    # those of the worker that ran it.
    named = (args.scheduler or os.environ.get(ENV_SCHEDULER, "")).strip().lower() not in ("", "local")
    executor = executor_from_args(args) if named or args.workers is not None else None
    try:
        rows = acc.run_accuracy(surfaces, args.grids, args.size, methods, repeats=args.repeats,
                                warmup=args.warmup, progress=not args.quiet, executor=executor)
    finally:
        if executor is not None:
            executor.close()
    paths = acc.write_outputs(rows, args.output)
    for key in ("csv", "markdown", "figure"):
        print(paths[key])
    sys.stdout.flush()
    return 0
