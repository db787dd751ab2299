"""The benchmark suite: every benchmark of ``bench/`` in one run and one table.

Run on demand (``make bench`` or ``python -m bench``; not in CI)::

    python -m bench                 # everything, about ten minutes on two cores
    python -m bench --quick         # fewer repeats, smaller batches
    python -m bench --only paper,atlas,scaling

Sections (one table, in this order)
-----------------------------------
render      the renderer's cases of issue 3 (:mod:`bench.render`): DSR against VTK's own path
            (flying edges + off-screen render + read-back) measured in the same run, with the
            targets; scene effects; cold start; memory.
paper       the paper's figures beside ours: about 10 s to voxelise and render at 60³ → 500²,
            about 2 s at 20³ → 200² (233 MHz Pentium II), about 100 surfaces per generation
            (the paper's renderer at ~2 s each: ~200 s a generation).
generation  breed key → full grid (:mod:`bench.generation`): the GUI's 4×5 (target ≤ 1 s) and
            10×10, and headless with 1 and 2 threads.
atlas       ``workbench atlas`` throughput (:mod:`workbench.studies.atlas`): the same atlas with 1 and 2
            local threads and through a 2-worker Dask ``LocalCluster`` on loopback.
scaling     time against grid size and image size (:mod:`bench.scaling`), log–log slopes; every
            point in ``scaling.csv`` and the figure ``scaling.png``.
evaluate    a 199-node tree evaluated on a 256³ grid (:mod:`bench.evaluate`'s tree).
trees       how often random trees cross τ, bare and enveloped (:mod:`bench.random_trees`).

Columns: ``ours`` is our figure in seconds, ``reference`` the figure it is compared with (VTK in
the same run, the paper, or our own baseline – ``vs`` says which), ``ratio`` = ours / reference,
``load`` the 1-minute load average as the section ended (two cores: above 2, other work competed).

Output, in ``bench/results/`` (``--out``) so that runs can be compared:
``bench.csv`` (the table), ``bench.txt`` (the table as printed, with the machine),
``scaling.csv`` and ``scaling.png``.  To compare with the committed run::

    git show HEAD:bench/results/bench.csv > /tmp/before.csv
    python -m bench --compare /tmp/before.csv              # measure, then print before / now
"""

from __future__ import annotations

import argparse
import csv
import io
import math
import os
import platform
import statistics
import sys
import tempfile
import time
from dataclasses import dataclass, replace
from typing import Callable

os.environ.setdefault("PYVISTA_OFF_SCREEN", "true")

__all__ = ["Row", "Budget", "FULL", "QUICK", "TINY", "SECTIONS", "run_suite", "format_table",
           "write_results", "read_results", "compare", "main", "COLUMNS"]

RESULTS = os.path.join(os.path.dirname(os.path.abspath(__file__)), "results")

#: The paper's figures (section 5: "around 10 seconds on a 233MHz Pentium II processor to voxelise
#: and render", 60³ at 500²; "200 × 200 images voxelised on a 20 × 20 × 20 grid ... just a couple
#: of seconds"; "about 100 surfaces are presented to the user at each generation").
PAPER_60_500 = 10.0
PAPER_20_200 = 2.0
PAPER_GENERATION = 100


@dataclass
class Row:
    """One line of the table.

    Attributes
    ----------
    section : str
    what : str
    ours : float or None
        Seconds.
    reference : float or None
        Seconds of what ``ours`` is compared with.
    vs : str
        What the reference is: ``"VTK"``, ``"paper"``, ``"1 thread"``, ...
    target, met, note : str, bool or None, str
    load : float or None
        The machine's 1-minute load average when the section finished (2 cores: above 2, other
        work competed with the measurement).
    """

    section: str
    what: str
    ours: float | None = None
    reference: float | None = None
    vs: str = ""
    target: str = ""
    met: bool | None = None
    note: str = ""
    load: float | None = None

    @property
    def ratio(self) -> float | None:
        if self.ours is None or not self.reference or not math.isfinite(self.reference):
            return None
        return self.ours / self.reference


COLUMNS = ("section", "what", "ours_s", "vs", "reference_s", "ratio", "target", "met", "note", "load")


@dataclass(frozen=True)
class Budget:
    """How much each section measures (see :data:`FULL`, :data:`QUICK`, :data:`TINY`)."""

    name: str
    repeats: int
    render_cases: tuple[str, ...] = ("a", "b", "c", "effects", "cold", "memory")
    render_quick: bool = False
    paper_points: tuple[tuple[str, int, int, float], ...] = (
        ("torus", 60, 500, PAPER_60_500), ("heart", 60, 500, PAPER_60_500),
        ("torus", 20, 200, PAPER_20_200), ("heart", 20, 200, PAPER_20_200))
    generation_n: int = PAPER_GENERATION
    generation_size: int = 200
    generation_grid: int = 20
    gui: bool = True
    headless: tuple[tuple[int, int, int], ...] = ((20, 200, 2), (20, 200, 1), (100, 200, 2))
    atlas_count: int = 500
    atlas_size: int = 200
    atlas_grid: int = 40
    cluster: bool = True
    scaling_grids: tuple[int, ...] = (20, 40, 60, 120, 240)
    scaling_sizes: tuple[int, ...] = (100, 200, 500, 1000)
    scaling_fixed_grid: int = 60
    scaling_fixed_size: int = 500
    vtk: bool = True
    evaluate_n: int = 256
    trees: int = 1000


FULL = Budget("full", repeats=5)
QUICK = replace(FULL, name="quick", repeats=3, render_quick=True, render_cases=("a", "b", "c", "effects", "cold"),
                headless=((20, 200, 2), (100, 200, 2)), atlas_count=200, scaling_grids=(20, 40, 60, 120),
                scaling_sizes=(100, 200, 500), evaluate_n=128, trees=300)
#: A smoke run of the table code (seconds, tiny sizes): the figures mean nothing.
TINY = Budget("tiny", repeats=1, render_cases=("effects",), render_quick=True,
              paper_points=(("torus", 12, 48, PAPER_60_500), ("torus", 8, 32, PAPER_20_200)),
              generation_n=4, generation_size=24, generation_grid=8, gui=False, headless=((8, 24, 2),),
              atlas_count=4, atlas_size=24, atlas_grid=10, cluster=True,
              scaling_grids=(8, 12), scaling_sizes=(16, 24), scaling_fixed_grid=10, scaling_fixed_size=24,
              vtk=True, evaluate_n=16, trees=5)


# =============================================================================================
# Sections
# =============================================================================================
class Context:
    """What the sections share: the budget, the output directory, extra results (scaling rows)."""

    def __init__(self, budget: Budget, out: str, echo: Callable | None):
        self.budget = budget
        self.out = out
        self.echo = echo or (lambda *a, **k: None)
        self.scaling_rows: list[dict] = []


def _quiet_vtk() -> None:
    import vtk

    vtk.vtkObject.GlobalWarningDisplayOff()  # "bad X server connection" on headless machines


def section_render(ctx: Context) -> list[Row]:
    from bench import render

    _quiet_vtk()

    rows = render.run(list(ctx.budget.render_cases), ctx.budget.render_quick, echo=None)
    out = []
    for r in rows:
        section = "render" if r.case not in ("cold", "memory") else r.case
        what = f"({r.case}) {r.what}" if r.case in "abc" else r.what
        out.append(Row(section, what, r.dsr, r.vtk, "VTK" if r.vtk is not None else "", r.target, r.met, r.note))
    return out


def _atlas_parents(names=("torus", "heart", "goursat")):
    from ga import library

    surfaces = [library.get(n) for n in names]
    assert all(s.iso == 0.0 for s in surfaces)
    return [s.expr for s in surfaces], [s.domain for s in surfaces]


def atlas_time(count: int, size: int, grid: int, executor, *, seed: int = 0) -> tuple[float, int]:
    """Wall time of ``workbench atlas``'s work (breed, render, write tiles and sheets) into a fresh
    temporary directory; returns (seconds, tiles rendered)."""
    from workbench.studies.atlas import build_atlas
    from workbench.render import RenderSettings

    parents, domains = _atlas_parents()
    with tempfile.TemporaryDirectory(prefix="bench-atlas-") as tmp:
        t0 = time.perf_counter()
        result = build_atlas(parents, count, tmp, seed=seed, settings=RenderSettings(size=size, grid=grid),
                             domains=domains, executor=executor)
        seconds = time.perf_counter() - t0
    if not result.complete:
        raise RuntimeError(f"the benchmark atlas is incomplete: {result}")
    return seconds, result.rendered


def section_paper(ctx: Context) -> list[Row]:
    from bench.scaling import measure_point
    from workbench.render import LocalExecutor

    b = ctx.budget
    rows = []
    for surface, grid, size, paper in b.paper_points:
        p = measure_point(surface, grid, size, repeats=b.repeats)
        total = p["voxelise_s"] + p["dsr_s"]
        rows.append(Row("paper", f"{surface} {grid}³ → {size}²: voxelise + render", total, paper, "paper",
                        note=f"{paper / total:.0f}× faster; voxelise {p['voxelise_s'] * 1e3:.1f} ms + "
                             f"DSR {p['dsr_s'] * 1e3:.1f} ms"))
    n, size, grid = b.generation_n, b.generation_size, b.generation_grid
    with LocalExecutor(2) as ex:
        atlas_time(2, size, grid, ex)  # kernels loaded, caches warm
        t, _ = atlas_time(n, size, grid, ex, seed=1)
    rows.append(Row("paper", f"a generation: {n} bred surfaces {grid}³ → {size}², 2 threads", t,
                    n * PAPER_20_200, "paper",
                    note=f"{n * PAPER_20_200 / t:.0f}× faster; paper ≈ {n} × {PAPER_20_200:g} s one at a "
                         f"time; ours breed + voxelise + render + PNG + sheet, {n / t:.0f} surfaces/s"))
    return rows


def section_generation(ctx: Context) -> list[Row]:
    from bench.generation import bench_gui, bench_headless

    b = ctx.budget
    rows = []
    if b.gui:
        for n, window, label in ((20, (1000, 800), "4×5, 200² tiles"), (100, (1000, 1000), "10×10, 100² tiles")):
            times = bench_gui(n, window, b.repeats)
            t = statistics.median(times)
            target = "≤ 1 s" if n == 20 else ""
            rows.append(Row("generation", f"GUI breed key → full grid {label}, 40³", t, target=target,
                            met=(t <= 1.0) if target else None, note=f"min {min(times):.3f} s, max {max(times):.3f} s"))
    base = {}
    for n, size, workers in b.headless:
        times = bench_headless(n, size, workers, b.repeats)
        t = statistics.median(times)
        base.setdefault((n, size), {})[workers] = t
        rows.append(Row("generation", f"headless breed + render {n} × {size}², 40³, {workers} thread(s)", t,
                        note=f"min {min(times):.3f} s, max {max(times):.3f} s"))
    # Speed-up of 2 threads over 1 where both were measured.
    for r in rows:
        for (n, size), by in base.items():
            if r.what == f"headless breed + render {n} × {size}², 40³, 2 thread(s)" and 1 in by:
                r.reference, r.vs = by[1], "1 thread"
    return rows


def section_atlas(ctx: Context) -> list[Row]:
    from workbench.render import DaskExecutor, LocalExecutor

    b = ctx.budget
    n, size, grid = b.atlas_count, b.atlas_size, b.atlas_grid
    what = f"atlas of {n} variants {grid}³ → {size}²"
    rows = []
    times = {}
    for workers in (1, 2):
        with LocalExecutor(workers) as ex:
            atlas_time(2, size, grid, ex)  # warm: kernels loaded in this process
            t, count = atlas_time(n, size, grid, ex, seed=2)
        times[workers] = t
        rows.append(Row("atlas", f"{what}, {workers} local thread(s)", t, times.get(1) if workers > 1 else None,
                        "1 thread" if workers > 1 else "", note=f"{count / t:.1f} tiles/s"))
    if b.cluster:
        import distributed

        t0 = time.perf_counter()
        with distributed.LocalCluster(n_workers=2, processes=True, threads_per_worker=1, host="127.0.0.1",
                                         dashboard_address=None, silence_logs=40,
                                         # the scheduler's HTTP server on an ephemeral port: 8787 may be taken
                                         scheduler_kwargs={"dashboard_address": "127.0.0.1:0"}) as lc, \
                distributed.Client(lc, set_as_default=False) as client:
            client.wait_for_workers(2, timeout=120)
            started = time.perf_counter() - t0
            ex = DaskExecutor(client)
            atlas_time(8, size, grid, ex)  # warm: each worker process loads the kernels once
            t, count = atlas_time(n, size, grid, ex, seed=2)
        rows.append(Row("atlas", f"{what}, Dask LocalCluster 2 workers × 1 thread", t, times[1], "1 thread",
                        note=f"{count / t:.1f} tiles/s; cluster start {started:.1f} s not counted"))
    return rows


def section_scaling(ctx: Context) -> list[Row]:
    from bench import scaling

    b = ctx.budget
    if b.vtk:
        _quiet_vtk()
    pts = scaling.sweep("torus", b.scaling_grids, b.scaling_sizes, fixed_grid=b.scaling_fixed_grid,
                        fixed_size=b.scaling_fixed_size, repeats=b.repeats, vtk=b.vtk,
                        echo=lambda s: ctx.echo("  " + s))
    ctx.scaling_rows = pts
    k, k_tail = scaling.slopes(pts), scaling.slopes(pts, tail=True)
    rows = []
    for p in pts:
        label = (f"torus {p['grid']}³ → {p['width']}² ({'grid' if p['sweep'] == 'grid' else 'image'} sweep): DSR")
        rows.append(Row("scaling", label, p["dsr_s"], p["vtk_s"] if b.vtk else None, "VTK" if b.vtk else "",
                        note=f"voxelise {p['voxelise_s'] * 1e3:.1f} ms"))
    for name, var in (("grid", "n"), ("image", "image side")):
        parts = [f"{col.replace('_s', '')} {k[(name, col)]:.2f} ({k_tail[(name, col)]:.2f})"
                 for col in ("voxelise_s", "dsr_s", "vtk_s") if math.isfinite(k[(name, col)])]
        rows.append(Row("scaling", f"log–log slope of time against {var}: all points (two largest)",
                        note=", ".join(parts)))
    return rows


def _evaluate_adapter(n: int, repeats: int) -> tuple[float, int]:
    # bench.evaluate has no callable measurement (only main(), which prints): time its tree here.
    import numpy as np

    from bench.evaluate import random_tree
    from ga import compile_expr

    axis = np.linspace(-2.0, 2.0, n)
    x, y, z = axis[:, None, None], axis[None, :, None], axis[None, None, :]
    f = compile_expr(random_tree(199, seed=1))
    times = []
    for _ in range(max(1, repeats)):
        t0 = time.perf_counter()
        f(x, y, z)
        times.append(time.perf_counter() - t0)
    return statistics.median(times), f.chunk_size


def section_evaluate(ctx: Context) -> list[Row]:
    n = ctx.budget.evaluate_n
    t, chunk = _evaluate_adapter(n, min(3, ctx.budget.repeats))
    return [Row("evaluate", f"199-node random tree on a {n}³ grid (protected, chunked)", t,
                note=f"{n**3 / t / 1e6:.1f} Mpts/s, chunk {chunk}")]


def section_trees(ctx: Context) -> list[Row]:
    from bench.random_trees import measure

    rows = []
    for envelope in (False, True):
        r = measure(ctx.budget.trees, 0, envelope)
        rows.append(Row("trees", f"{ctx.budget.trees} random trees{' in an ellipsoid envelope' if envelope else ''}: "
                                 "per tree", r["ms_per_tree"] / 1e3,
                        note=f"cross τ {r['crossing']:.0%}, closed {r['closed']:.0%}, mean size {r['size']:.0f}"))
    return rows


SECTIONS: dict[str, Callable[[Context], list[Row]]] = {
    "render": section_render,
    "paper": section_paper,
    "generation": section_generation,
    "atlas": section_atlas,
    "scaling": section_scaling,
    "evaluate": section_evaluate,
    "trees": section_trees,
}


# =============================================================================================
# The table
# =============================================================================================
def _seconds(value: float | None) -> str:
    if value is None or not math.isfinite(value):
        return ""
    if value < 1.0:
        return f"{value * 1e3:.1f} ms"
    return f"{value:.2f} s"


def format_table(rows: list[Row]) -> str:
    """The rows as one fixed-width text table."""
    cells = [("section", "what", "ours", "vs", "reference", "ratio", "target", "met", "load", "note")]
    for r in rows:
        ratio = f"{r.ratio:.3g}×" if r.ratio is not None else ""
        met = "" if r.met is None else ("yes" if r.met else "NO")
        load = "" if r.load is None else f"{r.load:.1f}"
        cells.append((r.section, r.what, _seconds(r.ours), r.vs, _seconds(r.reference), ratio, r.target, met, load,
                      r.note))
    widths = [max(len(c[i]) for c in cells) for i in range(len(cells[0]) - 1)]
    right = {2, 4, 5, 8}
    lines = []
    for k, c in enumerate(cells):
        parts = [c[i].rjust(widths[i]) if i in right else c[i].ljust(widths[i]) for i in range(len(widths))]
        lines.append("  ".join(parts + [c[-1]]).rstrip())
        if k == 0:
            lines.append("-" * len(lines[0]))
    return "\n".join(lines)


def machine_line() -> str:
    import numba

    return (f"{time.strftime('%Y-%m-%d %H:%M:%S %Z')}  {platform.node()}  python {platform.python_version()}  "
            f"numba {numba.__version__}  cpus {os.cpu_count()}  load {os.getloadavg()[0]:.2f}")


def write_results(rows: list[Row], out: str, *, header: str = "", scaling_rows=None) -> dict[str, str]:
    """Write ``bench.csv``, ``bench.txt`` (and ``scaling.csv``/``scaling.png`` if given) into ``out``."""
    from ga.atomic import atomic_write_text

    os.makedirs(out, exist_ok=True)
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(COLUMNS)
    for r in rows:
        w.writerow([r.section, r.what, "" if r.ours is None else repr(float(r.ours)), r.vs,
                    "" if r.reference is None else repr(float(r.reference)),
                    "" if r.ratio is None else repr(r.ratio), r.target, "" if r.met is None else int(r.met), r.note,
                    "" if r.load is None else f"{r.load:.2f}"])
    paths = {"csv": os.path.join(out, "bench.csv"), "table": os.path.join(out, "bench.txt")}
    atomic_write_text(paths["csv"], buf.getvalue())
    atomic_write_text(paths["table"], (header + "\n\n" if header else "") + format_table(rows) + "\n")
    if scaling_rows:
        from bench import scaling

        paths["scaling_csv"] = os.path.join(out, "scaling.csv")
        paths["scaling_png"] = os.path.join(out, "scaling.png")
        scaling.write_csv(scaling_rows, paths["scaling_csv"])
        scaling.plot(scaling_rows, paths["scaling_png"], title=header)
    return paths


def read_results(path: str) -> list[Row]:
    """The rows of a ``bench.csv`` written by :func:`write_results`."""
    with open(path, newline="") as fh:
        reader = csv.reader(fh)
        header = tuple(next(reader, ()))
        if header not in (COLUMNS, COLUMNS[:-1]):  # (files before the load column)
            raise ValueError(f"{path}: not a bench.csv (header {header!r})")
        rows = []
        for line in reader:
            section, what, ours, vs, ref, _ratio, target, met, note = line[:9]
            load = line[9] if len(line) > 9 else ""
            rows.append(Row(section, what, float(ours) if ours else None, float(ref) if ref else None, vs, target,
                            None if met == "" else bool(int(met)), note, float(load) if load else None))
    return rows


def compare(old: list[Row], new: list[Row]) -> str:
    """A table of the rows present in both runs (matched by section and text): old, new, new / old."""
    before = {(r.section, r.what): r for r in old}
    cells = [("section", "what", "before", "now", "now/before")]
    for r in new:
        o = before.get((r.section, r.what))
        if o is None or o.ours is None or r.ours is None:
            continue
        cells.append((r.section, r.what, _seconds(o.ours), _seconds(r.ours), f"{r.ours / o.ours:.2f}×"))
    widths = [max(len(c[i]) for c in cells) for i in range(len(cells[0]))]
    lines = ["  ".join(c[i].rjust(widths[i]) if i >= 2 else c[i].ljust(widths[i]) for i in range(len(c))).rstrip()
             for c in cells]
    lines.insert(1, "-" * len(lines[0]))
    return "\n".join(lines)


def run_suite(budget: Budget = FULL, only=None, *, out: str | None = RESULTS, echo=None) -> list[Row]:
    """Run the sections (all, or the names in ``only``), write the results, return the rows.

    A section that fails is reported as one row (``what`` says why) and the others still run.
    """
    unknown = set(only or ()) - set(SECTIONS)
    if unknown:
        raise ValueError(f"unknown section(s) {sorted(unknown)}; choose from {', '.join(SECTIONS)}")
    ctx = Context(budget, out, echo)
    header = f"# python -m bench ({budget.name})  {machine_line()}"
    rows: list[Row] = []
    for name, fn in SECTIONS.items():
        if only and name not in only:
            continue
        t0 = time.perf_counter()
        ctx.echo(f"[{name}] ...", flush=True)
        try:
            new = fn(ctx)
        except Exception as exc:  # noqa: BLE001 - one broken benchmark must not lose the others
            new = [Row(name, f"FAILED: {type(exc).__name__}: {' '.join(str(exc).split())[:160]}")]
        load = os.getloadavg()[0]
        for r in new:
            r.load = load
        rows.extend(new)
        ctx.echo(format_table(new).split("\n", 2)[-1] + f"\n[{name}] {time.perf_counter() - t0:.0f} s", flush=True)
    if out:
        write_results(rows, out, header=header + f"  (load at the end {os.getloadavg()[0]:.2f})",
                      scaling_rows=ctx.scaling_rows)
    return rows


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m bench", description="Every benchmark of bench/ in one run "
                                "and one table; results in bench/results (CSV, text, PNG).")
    p.add_argument("--quick", action="store_true", help="fewer repeats, smaller batches")
    p.add_argument("--only", default="", help=f"comma-separated sections: {','.join(SECTIONS)}")
    p.add_argument("--out", default=RESULTS, help="results directory (default bench/results)")
    p.add_argument("--compare", metavar="OLD.csv",
                   help="also print each figure against an earlier bench.csv (e.g. from git show)")
    p.add_argument("--no-run", action="store_true",
                   help="with --compare: compare OUT/bench.csv with OLD.csv without measuring")
    args = p.parse_args(argv)
    if args.no_run:
        if not args.compare:
            p.error("--no-run needs --compare OLD.csv")
        print(compare(read_results(args.compare), read_results(os.path.join(args.out, "bench.csv"))))
        return 0
    only = [s.strip() for s in args.only.split(",") if s.strip()] or None
    budget = QUICK if args.quick else FULL
    print(f"# python -m bench ({budget.name})  {machine_line()}", flush=True)
    try:
        rows = run_suite(budget, only, out=args.out, echo=lambda *a, **k: print(*a, file=sys.stderr, **k))
    except ValueError as exc:
        p.error(str(exc))
    print()
    print(format_table(rows))
    load = os.getloadavg()[0]
    print(f"\n# load average at the end: {load:.2f}" + (
        "  (other work was running: timings are inflated, ratios less so)" if load > 1.0 else ""))
    print(f"# written to {args.out}: bench.csv, bench.txt, scaling.csv, scaling.png")
    if args.compare:
        print()
        print(compare(read_results(args.compare), rows))
    return 0
