"""argparse value types, option groups and bound checks shared by the subcommands.

Only the command line knows argparse: these turn option text into values (an
``argparse.ArgumentTypeError`` names the bad text) and :class:`~workbench.errors.WorkbenchError`
names the option whose value is out of bounds.  Building a parser imports nothing heavy (``ga``
at most), so that ``workbench --help`` stays fast.
"""

from __future__ import annotations

import argparse
import math

from workbench.errors import WorkbenchError

__all__ = [
    "METHODS",
    "TASK_METHODS",
    "add_method_option",
    "add_ranking_options",
    "check_bounds",
    "finite_float",
    "grid_shape",
    "image_size",
    "non_negative_int",
    "positive_int",
    "random_seed",
    "ranking_list",
    "ranking_params",
    "samples_per_pixel",
]


#: The ``--method`` choices: ``workbench.render.METHODS`` (= ``dsr.METHODS``) spelled out, so that
#: building the parser imports no NumPy (``workbench --help`` stays fast); a test checks they agree.
METHODS = ("linear", "exact", "refine")
#: ``workbench.render.TASK_METHODS``: the DSR methods and ``analytic`` (equations only, no voxels),
#: for the commands that render equations through ``render_equation_task``.
TASK_METHODS = METHODS + ("analytic",)

_METHOD_HELP = ("DSR hit method: linear (the paper's), exact (trilinear root), refine (linear's hit finished "
                "on the equation itself: depth to ~1e-6 cells, normals from its symbolic gradient)")


def add_method_option(parser, help: str | None = None, *, analytic: bool = False) -> None:
    """``--method {linear,exact,refine}`` (default linear), the same on every subcommand;
    ``analytic=True`` adds ``analytic`` where the command renders equations on their trees."""
    extra = ("; analytic: the equation rendered on its tree by interval arithmetic, no voxels"
             if analytic else "")
    parser.add_argument("--method", choices=TASK_METHODS if analytic else METHODS, default="linear",
                        help=(help or _METHOD_HELP) + extra + " (default linear)")


def positive_int(text: str) -> int:
    """An integer >= 1, else an ``argparse`` error naming the text."""
    return _int_at_least(text, 1, "a positive integer")


def samples_per_pixel(text: str) -> int:
    """Samples per pixel: 1 to ``dsr.MAX_SAMPLES`` (256), else an ``argparse`` error."""
    value = _int_at_least(text, 1, "a positive integer")
    if value > 256:  # dsr.scene.MAX_SAMPLES, without importing dsr at parser build time
        raise argparse.ArgumentTypeError(f"at most 256 samples per pixel, got {text!r}")
    return value


def non_negative_int(text: str) -> int:
    """An integer >= 0 (seeds, generation numbers), else an ``argparse`` error."""
    return _int_at_least(text, 0, "a non-negative integer")


def random_seed(text: str) -> int:
    """A seed for ``numpy.random.default_rng``: an integer >= 0, else an ``argparse`` error."""
    try:
        value = int(text)
    except ValueError:
        value = None
    if value is None or value < 0:
        raise argparse.ArgumentTypeError(f"seed must be a non-negative integer, got {text!r}")
    return value


def finite_float(text: str) -> float:
    """A finite number (``inf`` and ``nan`` refused), else an ``argparse`` error."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"expected a finite number, got {text!r}")
    return value


def ranking_list(text: str) -> list[int]:
    """Equation numbers, best first, as ``7,3,12`` → ``[7, 3, 12]`` (range checked by the command)."""
    parts = text.replace(" ", "").split(",")
    if parts == [""]:
        raise argparse.ArgumentTypeError("ranking is empty")
    try:
        # No empty parts: "1,,2" is a typo (a number left out?), not the ranking 1,2.
        values = [int(p) for p in parts]
    except ValueError:
        raise argparse.ArgumentTypeError(f"ranking must be equation numbers like 7,3,12, got {text!r}") from None
    return values


def add_ranking_options(p) -> None:
    """The options of :class:`ga.ranking.RankingParams` (``workbench breed`` and ``select``)."""
    from ga.ranking import RankingParams  # light (NumPy); keeps building the parser cheap

    d = RankingParams()
    g = p.add_argument_group("ranking → description (see ga.ranking)")
    g.add_argument("--mutation", type=finite_float, default=d.mutation, metavar="SHARE",
                   help=f"share of mutations (default {d.mutation})")
    g.add_argument("--crossover", type=finite_float, default=d.crossover, metavar="SHARE",
                   help=f"share of crossovers (default {d.crossover})")
    g.add_argument("--blend", type=finite_float, default=d.blend, metavar="SHARE",
                   help=f"share of blends (default {d.blend})")
    g.add_argument("--newcomer", type=finite_float, default=d.newcomer, metavar="SHARE",
                   help=f"share of new random equations (default {d.newcomer})")
    g.add_argument("--steepness", type=finite_float, default=d.steepness, metavar="S",
                   help=f"rank r weighs r^-S as a parent (default {d.steepness}; 0: all equal)")
    g.add_argument("--elites", type=int, default=d.elites, metavar="K",
                   help=f"keep the best K unchanged (default {d.elites})")


def ranking_params(args):
    """The :class:`ga.ranking.RankingParams` of the options :func:`add_ranking_options` added."""
    from ga.ranking import RankingParams

    try:
        return RankingParams(mutation=args.mutation, crossover=args.crossover, blend=args.blend,
                             newcomer=args.newcomer, steepness=args.steepness, elites=args.elites)
    except ValueError as exc:
        raise WorkbenchError(str(exc)) from None


def _int_at_least(text: str, low: int, what: str) -> int:
    try:
        value = int(text)
    except ValueError:
        value = None
    if value is None or value < low:
        raise argparse.ArgumentTypeError(f"expected {what}, got {text!r}")
    return value


def _ints(text: str, count: int, separators: str, what: str, low: int, high: int) -> tuple[int, ...]:
    parts = text.lower().replace("×", "x")
    for sep in separators[1:]:
        parts = parts.replace(sep, separators[0])
    try:
        values = [int(p) for p in parts.split(separators[0])]
    except ValueError:
        raise argparse.ArgumentTypeError(f"{what}, got {text!r}") from None
    if len(values) == 1:
        values = values * count
    if len(values) != count or min(values) < low or max(values) > high:
        raise argparse.ArgumentTypeError(f"{what} with {low} <= N <= {high}, got {text!r}")
    return tuple(values)


def image_size(low: int = 1, high: int = 16384):
    """An argparse type for ``N`` or ``WxH`` (pixels, each in ``[low, high]``) → ``(W, H)``."""

    def parse(text: str) -> tuple[int, int]:
        return _ints(text, 2, "x", "size must be N or WxH", low, high)  # type: ignore[return-value]

    return parse


def grid_shape(high: int = 2048):
    """An argparse type for ``N`` or ``NX,NY,NZ`` (voxels, each in ``[2, high]``) → a 3-tuple."""

    def parse(text: str) -> tuple[int, int, int]:
        return _ints(text, 3, ",x", "grid must be N or NX,NY,NZ", 2, high)  # type: ignore[return-value]

    return parse


def check_bounds(args, **bounds) -> None:
    """Raise :class:`WorkbenchError` naming the first option of ``args`` outside its bounds.

    ``bounds`` maps an attribute of ``args`` to ``(low, high)`` (``None``: unbounded), e.g.
    ``check_bounds(args, count=(1, None), grid=(2, 2048))``; the message is
    "--grid must be >= 2, got 1", so the user knows which option to change.
    """
    for name, (low, high) in bounds.items():
        value = getattr(args, name)
        if (low is not None and value < low) or (high is not None and value > high):
            option = "--" + name.replace("_", "-")
            if low is not None and high is not None:
                rule = f"between {low} and {high}"
            elif low is not None:
                rule = f">= {low}"
            else:
                rule = f"<= {high}"
            raise WorkbenchError(f"{option} must be {rule}, got {value}")


# The variable of workbench.render.executors.ENV_SCHEDULER, spelled here so that building the
# parsers (`workbench --help`) imports nothing of the render layer.
_ENV_SCHEDULER = "WORKBENCH_SCHEDULER"


def add_executor_arguments(parser) -> None:
    """Add ``--scheduler ADDRESS`` and ``--workers N`` to an argparse parser.

    Every command that renders in bulk calls this so that the options read the same everywhere;
    :func:`executor_from_args` turns the parsed values into an executor.
    """
    parser.add_argument(
        "--scheduler", default=None, metavar="ADDRESS",
        help=f"Dask scheduler address, e.g. tcp://scheduler-host:8786 (default: ${_ENV_SCHEDULER}, "
             "else local threads). Dask exchanges pickles: the scheduler and its workers are trusted "
             "with running code here, so name only a cluster you control",
    )
    parser.add_argument(
        "--scheduler-timeout", type=float, default=5.0, metavar="SECONDS",
        help="seconds to wait for the scheduler to answer (default 5)",
    )
    parser.add_argument(
        "--workers", type=int, default=None, metavar="N",
        help="local threads (default 2); ignored with a scheduler",
    )


def executor_from_args(args):
    """The :class:`workbench.render.Executor` named by :func:`add_executor_arguments`' options.

    Raises
    ------
    WorkbenchError
        One line, when the scheduler cannot be reached or ``--workers`` is not positive.
    """
    from workbench.render.executors import get_executor

    workers = getattr(args, "workers", None)
    if workers is not None and workers < 1:
        raise WorkbenchError(f"--workers must be >= 1, got {workers}")
    try:
        return get_executor(getattr(args, "scheduler", None), max_workers=workers,
                            timeout=5.0 if getattr(args, "scheduler_timeout", None) is None else args.scheduler_timeout)
    except (ConnectionError, RuntimeError) as exc:
        raise WorkbenchError(str(exc)) from None


def memory_size(text: str) -> str:
    """An argparse type for ``--max-memory``: ``2G``, ``512M``, ``1.5GiB`` or bytes (kept as text,
    so that messages quote what the user typed; :class:`workbench.budget.Budget` reads it)."""
    from workbench.budget import parse_size

    try:
        parse_size(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None
    return text


def add_memory_option(parser) -> None:
    """Add ``--max-memory SIZE`` (every command that renders, voxelises or breeds has it)."""
    parser.add_argument("--max-memory", type=memory_size, default=None, metavar="SIZE",
                        help="refuse a request whose estimated peak memory exceeds SIZE, e.g. 2G or "
                             "512M (default: half of the memory available); checked before any work")


#: Largest count of variants, trees or individuals a command accepts (six-digit tile numbers).
MAX_COUNT = 999_999


def check_source_memory(args) -> None:
    """Refuse before any work a ``validate`` or ``inspect`` of ``args.source`` that the memory
    budget (``--max-memory``) cannot hold: a volume file by its header, an equation by its grid."""
    import os

    from workbench import budget as _budget
    from workbench.vtk.volume_io import is_volume_path

    limit = _budget.Budget.from_args(args)
    w, h = args.size
    if is_volume_path(args.source) and os.path.isfile(args.source):
        from workbench.vtk.volume_headers import check_volume_file

        declared = check_volume_file(args.source, limit)
        voxels = declared[0] if declared else 0
        evaluator = 0
    else:
        grid = args.grid or (60, 60, 60)
        voxels = grid[0] * grid[1] * grid[2]
        evaluator = _budget.EVALUATOR_BYTES  # an equation is voxelised in chunks
    # The volume (voxelised or read), VTK's copy and iso-surface, DSR's and VTK's images, and
    # VTK itself with its render window.
    need = (voxels * (_budget.VOXEL_BYTES + _budget.MESH_VOXEL_BYTES) + evaluator + 3 * _budget.tile_bytes(w, h)
            + _budget.VTK_BYTES)
    limit.check(need, f"a {w}x{h} comparison of a {voxels:,}-voxel volume", "ask for a smaller --grid or --size")
