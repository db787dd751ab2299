"""``python -m bench.breeding``: a scripted user breeds, and we count the wasted tiles (issue 12).

For each mode (the default breeder, and ``--paper``: the paper's system exactly), each start (the
classic library, and ``--random``), each scripted ranking (the first three tiles, or three drawn
at random) and each seed, a session breeds ``generations`` generations of ``population`` tiles
at ``grid``³ and ``size``² – exactly what the ``evolve`` window does on the breed key – and every
generation's rendered tiles are judged:

=============  ==================================================================================
empty          no pixel of the tile hits a surface
pole-only      the pole rule's hook (``workbench.render.viability.pole_only_surface``) says so
planes         independent of the screen's measure: at 90 % of the tile's own 200² hits (up to
               1024 of them, on its 40³ lattice and camera) the surface is flat – curvature
               times the box's side below 0.25 (``ViabilityParams.plane_curvature``), from the
               *symbolic* gradient and Hessian (``ga.derivative``; finite differences only for
               a tree it cannot differentiate), where the screen uses finite differences at
               the 32² fingerprint's hits; hits where Newton's residual grows (a drawn pole
               sheet, no surface point) are left out, as the screen leaves them out
debris         independent of the screen's rule (e) (fragments next to pole cells, in 3-D): the
               tile's own 200² picture has 3 or more *specks* – separate pieces of its
               silhouette each smaller than 0.5 % of its hit pixels (debris that overlaps the
               shape in the picture is not counted: a lower bound)
cut            the surface's transverse cells reach the domain's faces (``surface_kind``)
repeats (fp)   tiles whose fingerprint is at least 0.9 similar to an earlier tile of the grid
repeats (IoU)  independent measure: silhouette IoU > 0.9 of the rendered tiles with an earlier one
distinct       tiles that are no repeat (IoU) of an earlier tile
re-draws       draws the viability screen refused while breeding the generation
tile planes    of them, draws refused by the plane rule on the child's own tile (``"plane
               (render)"``, ``ViabilityParams.tile_planes``)
seconds        breed key -> full grid: ``Session.breed`` plus rendering the grid, wall time
cpu            the same, CPU seconds of the process (all threads)
breed_cpu      CPU seconds of ``Session.breed`` alone (one thread: the screen and the breeder)
render_cpu     CPU seconds of rendering the grid (both kernel threads)
idle           the figure for an idle 2-core machine: ``breed_cpu + render_cpu / 2`` (breeding
               runs in one thread, the tiles on both cores); the table shows medians over
               generations
=============  ==================================================================================

The default rows alone, side by side (what ``bench/results/breeding.txt`` holds for the default
breeder; ~8 min on an idle machine)::

    python -m bench.breeding --modes default --starts library --part default-library &
    python -m bench.breeding --modes default --starts random --part default-random; wait
    python -m bench.breeding --combine bench/results/breeding-default-library.csv \
        bench/results/breeding-default-random.csv bench/results/breeding-paper-library.csv \
        bench/results/breeding-paper-random.csv

Writes ``bench/results/breeding.txt`` (the table), ``breeding.csv`` (one row per generation) and a
contact sheet per mode and start of the last generation (first-three ranking, first seed), e.g.
``breeding_default_library.png``.  The targets for the default: 0 empty, 0 pole-only, 0 planes,
<= 1 near-repeat per 20 tiles, <= 1 s to the full grid.

Side by side on a loaded machine: ``--modes default --starts library --part a`` etc. write only
their rows (``breeding-a.csv``), ``--combine bench/results/breeding-*.csv`` makes the table.

One session alone (e.g. the known case of a plane, random start, random three, seed 4):
``--modes default --starts random --rankings random3 --seed-list 4 --part one --out /tmp/b``.  ``--viability
'{"tile_planes": false}'`` sets the screen's parameters (an A/B of a rule).

Options: ``--quick`` (2 seeds, 3 generations), ``--seeds N``, ``--generations N``,
``--allow-power`` (also a default run with the paper's disallowed operations enabled:
mutation into ``^``, mutation inside exponents, crossover into exponents), ``--out DIR``.
"""

from __future__ import annotations

import argparse
import csv
import io
import itertools
import json
import os
import platform
import statistics
import sys
import time
from dataclasses import dataclass

import numpy as np

COLUMNS = ("empty", "poles", "planes", "debris", "cut", "repeats_fp", "repeats_iou", "distinct", "redraws",
           "tile_planes", "breed_cpu", "render_cpu", "idle", "cpu", "seconds")
#: Columns that are timings (the rest are counts per generation).
TIMES = ("breed_cpu", "render_cpu", "idle", "cpu", "seconds")
TARGETS = {"empty": 0, "poles": 0, "planes": 0, "repeats_iou": 1, "idle": 1.0}
#: A tile shows debris when its picture has this many specks or more: separate pieces of its
#: silhouette (8-connected) each smaller than SPECK_SHARE of its hit pixels.
SPECKS = 3
SPECK_SHARE = 0.005


@dataclass(frozen=True)
class Config:
    mode: str          # "default", "paper" or "power"
    start: str         # "library" or "random"
    ranking: str       # "first3" or "random3"
    seed: int
    viability: tuple = ()  # (name, value) pairs of ViabilityParams (not in paper mode)

    def params(self, population: int, grid: int, tile: int):
        from workbench.evolve.session import SessionParams

        breed = {"paper": True} if self.mode == "paper" else {}
        if self.mode == "power":
            breed = {"to_power": True, "in_exponents": True, "into_exponents": True}
        if self.viability and self.mode != "paper":
            breed["viability"] = dict(self.viability)
        return SessionParams(population=population, grid=grid, tile=tile, breed=breed)


def tile_is_planes(tile, ind, most: int = 1024) -> bool:
    """The benchmark's own plane measure (see the module notes): flat at the tile's hits."""
    import dsr
    from ga.derivative import derivative, gradient
    from ga.evaluate import evaluate
    from workbench.render.viability import hit_curvatures, is_flat

    r = dsr.render(tile.volume, tile.camera, iso=ind.iso, outputs=("depth", "hit_mask"))
    points = r.world_points()[np.asarray(r.hit_mask, bool)]
    points = points[np.unique(np.linspace(0, len(points) - 1, min(most, len(points))).round().astype(int))]
    sides = [float(hi) - float(lo) for lo, hi in ind.domain]
    try:
        grad = gradient(ind.expr)
        hess = [[derivative(grad[i], v) for v in "xyz"] for i in range(3)]
    except ValueError:  # a variable in an exponent, or a derivative too large to write
        return is_flat(hit_curvatures(ind.expr, points, ind.domain, ind.iso)[1])

    def at(e, p):
        return np.asarray(evaluate(e, p[:, 0], p[:, 1], p[:, 2]), float)

    p = points
    with np.errstate(all="ignore"):
        residual = None
        for _ in range(3):  # onto the surface (a hit interpolates between samples)
            g = np.column_stack([at(t, p) for t in grad])
            v = at(ind.expr, p) - ind.iso
            if residual is None:
                residual = np.abs(v) / np.linalg.norm(g, axis=1)
            p = p - (v / np.einsum("ij,ij->i", g, g))[:, None] * g
        g = np.column_stack([at(t, p) for t in grad])
        h = np.stack([np.column_stack([at(t, p) for t in row]) for row in hess], axis=1)
        length = np.linalg.norm(g, axis=1)
        n = g / length[:, None]
        proj = np.eye(3)[None] - n[:, :, None] * n[:, None, :]
        curv = np.linalg.norm((proj @ h @ proj).reshape(-1, 9), axis=1) / length * max(sides)
        near = np.linalg.norm(p - points, axis=1) <= 0.05 * min(sides)
        # A hit on a drawn pole sheet is no surface point: Newton's residual grows there.
        left = np.abs(at(ind.expr, p) - ind.iso) / length
        near &= (left < residual) | (left <= 1e-8 * min(sides))
    return is_flat(np.where(near, curv, np.nan))


def tile_specks(hit_mask) -> int:
    """Specks of a tile's picture (see the module notes): small separate pieces of its silhouette."""
    from scipy import ndimage

    hit = np.asarray(hit_mask, bool)
    labels, n = ndimage.label(hit, structure=np.ones((3, 3), bool))
    sizes = np.bincount(labels.ravel(), minlength=n + 1)[1:]
    return int(np.count_nonzero(sizes < SPECK_SHARE * int(np.count_nonzero(hit))))


def judge(tiles, individuals) -> dict:
    """The waste counts of one rendered generation (see the module notes)."""
    from workbench.render.viability import fingerprint, pole_only_surface, silhouette_iou, similarity, surface_kind

    counts = dict.fromkeys([c for c in COLUMNS if c not in TIMES], 0)
    masks = []
    # The repeat counts compare the screen's fingerprints and, independently, the tiles' own
    # silhouettes; the plane count reads the tiles' own hits.
    fps = [fingerprint(ind.expr, ind.domain, ind.iso, curvatures=False) for ind in individuals]
    for tile, ind, fp in zip(tiles, individuals, fps):
        hit = np.asarray(tile.hit_mask, bool) if tile.hit_mask is not None else np.zeros((1, 1), bool)
        masks.append(hit)
        if not hit.any():
            counts["empty"] += 1
            continue
        if pole_only_surface(ind.expr, ind.domain, ind.iso):
            counts["poles"] += 1
        if tile_is_planes(tile, ind):
            counts["planes"] += 1
        if tile_specks(hit) >= SPECKS:
            counts["debris"] += 1
        if surface_kind(tile.volume.values, ind.iso) == "cut":
            counts["cut"] += 1
    for k in range(1, len(individuals)):
        if any(similarity(fps[k], fps[j]) >= 0.9 for j in range(k)):
            counts["repeats_fp"] += 1
        if masks[k].any() and any(masks[j].any() and silhouette_iou(masks[k], masks[j]) > 0.9 for j in range(k)):
            counts["repeats_iou"] += 1
    counts["distinct"] = len(individuals) - counts["repeats_iou"] - counts["empty"]
    return counts


def run_config(cfg: Config, *, generations: int, population: int, grid: int, size: int,
               executor, sheet: str | None = None) -> list[dict]:
    """Breed one session as the scripted user does; one row of counts per generation."""
    from workbench.evolve.session import Session
    from workbench.render.generation import render_generation

    params = cfg.params(population, grid, size)
    if cfg.start == "library":
        session = Session.from_library(seed=cfg.seed, params=params)
    else:
        session = Session.from_random(seed=cfg.seed, params=params)
    render = dict(grid=grid, size=size, executor=executor, progress=False)
    render_generation(session.current.individuals, **render)  # the first grid (kernels loaded)
    picker = np.random.default_rng(np.random.SeedSequence(cfg.seed, spawn_key=(99,)))
    rows = []
    tiles = None
    for g in range(1, generations + 1):
        n = len(session.current)
        ranking = [0, 1, 2] if cfg.ranking == "first3" else [int(v) for v in picker.choice(n, 3, replace=False)]
        session.set_ranking(ranking)
        start, cpu, thread = time.perf_counter(), time.process_time(), time.thread_time()
        gen = session.breed()
        breed_cpu, mid = time.thread_time() - thread, time.process_time()
        tiles = render_generation(gen.individuals, **render)
        seconds, cpu = time.perf_counter() - start, time.process_time() - cpu
        render_cpu = time.process_time() - mid
        row = judge(tiles, gen.individuals)
        refused = session.last_screen.counters if session.last_screen is not None else {}
        row.update(redraws=gen.redraws, tile_planes=int(refused.get("plane_render", 0)), seconds=seconds, cpu=cpu, breed_cpu=breed_cpu, render_cpu=render_cpu,
                   idle=breed_cpu + render_cpu / 2, generation=g,
                   **{k: v for k, v in cfg.__dict__.items() if k != "viability"})
        rows.append(row)
    if sheet is not None and tiles is not None:
        write_sheet(sheet, tiles, gen.individuals,
                            title=f"{cfg.mode} breeder, {cfg.start} start, generation {generations} "
                                  f"(seed {cfg.seed}, first three ranked each time)")
    return rows


def write_sheet(path: str, tiles, individuals, title: str) -> str:
    """A contact sheet with each tile's kind (closed / cut) and re-draws in its bottom line."""
    from workbench.imaging.text import draw_text, text_size
    from workbench.render.generation import composite, tile_note, write_contact_sheet
    from workbench.render.viability import tile_badge

    images = []
    for tile, ind in zip(tiles, individuals):
        rgb = np.ascontiguousarray(composite(tile.rgba))
        label = (tile_badge(tile) + (f" r{ind.retries}" if ind.retries else "")).strip()
        if label:
            h, w = text_size(label, 11)
            draw_text(rgb, label, (rgb.shape[0] - h - 3, rgb.shape[1] - w - 3), size=11,
                      color=(255, 255, 255), outline=(0, 0, 0))
        images.append(rgb)
    notes = {i: tile_note(t) for i, t in enumerate(tiles) if tile_note(t)}
    return write_contact_sheet(path, images, notes=notes, title=title)


def summarise(rows: list[dict]) -> list[dict]:
    """Per (mode, start, ranking): the mean count per generation, the median seconds."""
    out = []
    key = lambda r: (r["mode"], r["start"], r["ranking"])  # noqa: E731
    for (mode, start, ranking), group in itertools.groupby(sorted(rows, key=key), key=key):
        group = list(group)
        s = {"mode": mode, "start": start, "ranking": ranking, "generations": len(group)}
        for c in COLUMNS:
            if c in TIMES:
                s[c] = statistics.median(r[c] for r in group)
            else:  # a column missing from an older CSV: NaN
                s[c] = statistics.fmean(r.get(c, float("nan")) for r in group)
        s["seconds_max"] = max(r["seconds"] for r in group)
        s["max_repeats_iou"] = max(r["repeats_iou"] for r in group)
        out.append(s)
    return out


def format_table(summary: list[dict], population: int, grid: int, size: int, header: str) -> str:
    buf = io.StringIO()
    print(header, file=buf)
    print(f"mean per generation of {population} tiles ({grid}³, {size}² tiles); timings, breed key to the "
          "full grid, median over generations: breed_cpu (Session.breed, one thread), render_cpu (the "
          "grid, both threads), idle = breed_cpu + render_cpu/2 (the figure on an idle 2-core machine), "
          "cpu (process), seconds: wall (max)", file=buf)
    names = ("empty", "poles", "planes", "debris", "cut", "repeats_fp", "repeats_iou", "distinct", "redraws",
             "tile_planes", "breed_cpu", "render_cpu", "idle", "cpu")
    print(f"{'mode':8s} {'start':8s} {'ranking':8s} " + " ".join(f"{n:>11s}" for n in names)
          + f" {'seconds':>14s}", file=buf)
    for s in summary:
        print(f"{s['mode']:8s} {s['start']:8s} {s['ranking']:8s} "
              + " ".join(f"{s.get(n, float('nan')):11.2f}" for n in names)
              + f" {s['seconds']:6.2f} ({s['seconds_max']:.2f})", file=buf)
    print("", file=buf)
    print("targets for the default: " + ", ".join(f"{k} <= {v}" for k, v in TARGETS.items())
          + " (per 20 tiles; repeats by silhouette IoU > 0.9)", file=buf)
    for s in summary:
        if s["mode"] != "default":
            continue
        met = [s["empty"] <= 0, s["poles"] <= 0, s["planes"] <= 0, s["repeats_iou"] <= 1.0,
               s.get("idle", float("inf")) <= 1.0]
        print(f"  {s['start']:8s} {s['ranking']:8s}: "
              + ("all met" if all(met) else "NOT met: " + ", ".join(
                  n for n, ok in zip(("empty", "poles", "planes", "repeats", "idle"), met) if not ok)),
              file=buf)
    return buf.getvalue()


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="2 seeds x 3 generations")
    parser.add_argument("--seeds", type=int, default=5)
    parser.add_argument("--generations", type=int, default=8)
    parser.add_argument("--population", type=int, default=20)
    parser.add_argument("--grid", type=int, default=40)
    parser.add_argument("--size", type=int, default=200)
    parser.add_argument("--modes", default="default,paper")
    parser.add_argument("--starts", default="library,random")
    parser.add_argument("--rankings", default="first3,random3")
    parser.add_argument("--seed-list", default=None, metavar="N,N,...",
                        help="these seeds instead of 0 .. --seeds - 1")
    parser.add_argument("--viability", default="{}", metavar="JSON",
                        help="ViabilityParams fields of the default breeder, e.g. '{\"tile_planes\": false}'")
    parser.add_argument("--allow-power", action="store_true",
                        help="also the default breeder with the paper's disallowed operations")
    parser.add_argument("--out", default=os.path.join(os.path.dirname(__file__), "results"))
    parser.add_argument("--part", default=None, metavar="NAME",
                        help="write only the rows, as breeding-NAME.csv (run parts side by side)")
    parser.add_argument("--combine", nargs="+", default=None, metavar="CSV",
                        help="no breeding: the table of the rows in these CSV files")
    args = parser.parse_args(argv)
    if args.combine:
        os.makedirs(args.out, exist_ok=True)
        rows = []
        for path in args.combine:
            with open(path, newline="") as handle:
                for r in csv.DictReader(handle):
                    rows.append({k: (v if k in ("mode", "start", "ranking") else float(v)) for k, v in r.items()})
        return _write(rows, args, argv, started=None)
    if args.quick:
        args.seeds, args.generations = 2, 3
    from workbench.render import LocalExecutor

    modes = args.modes.split(",") + (["power"] if args.allow_power else [])
    seeds = range(args.seeds) if args.seed_list is None else [int(v) for v in args.seed_list.split(",")]
    viability = tuple(sorted(json.loads(args.viability).items()))
    os.makedirs(args.out, exist_ok=True)
    rows: list[dict] = []
    started = time.time()
    with LocalExecutor() as executor:
        for mode in modes:
            for start in args.starts.split(","):
                for ranking in args.rankings.split(","):
                    for seed in seeds:
                        cfg = Config(mode, start, ranking, seed, viability)
                        sheet = (os.path.join(args.out, f"breeding_{mode}_{start}.png")
                                 if ranking == "first3" and seed == 0 else None)
                        rows += run_config(cfg, generations=args.generations, population=args.population,
                                           grid=args.grid, size=args.size, executor=executor, sheet=sheet)
                        last = rows[-1]
                        print(f"[breeding] {mode} {start} {ranking} seed {seed}: last generation "
                              + ", ".join(f"{c} {last[c]:.2f}" if c in TIMES else f"{c} {last[c]}"
                                          for c in COLUMNS), file=sys.stderr)
    return _write(rows, args, argv, started)


def _write(rows, args, argv, started) -> int:
    from ga.atomic import atomic_write_text

    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    took = "" if started is None else f"{time.time() - started:.0f} s, "
    seeds = len({r["seed"] for r in rows})
    gens = len({r["generation"] for r in rows})
    header = (f"python -m bench.breeding {' '.join(argv if argv is not None else sys.argv[1:])}".rstrip()
              + f"\n{time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}, {platform.node()}, "
              f"{os.cpu_count()} cores, load {load:.2f}, {took}"
              f"{seeds} seeds x {gens} generations")
    if args.part is None:
        table = format_table(summarise(rows), args.population, args.grid, args.size, header)
        print(table)
        atomic_write_text(os.path.join(args.out, "breeding.txt"), table)
    buf = io.StringIO()
    fields = ["mode", "start", "ranking", "seed", "generation", *COLUMNS]
    writer = csv.DictWriter(buf, fieldnames=fields, extrasaction="ignore", lineterminator="\n")
    writer.writeheader()
    for r in rows:
        writer.writerow({**r, "seed": int(r["seed"]), "generation": int(r["generation"]),
                         **{c: f"{r[c]:.3f}" for c in TIMES},
                         # a count missing from an older CSV (NaN) stays empty
                         **{c: int(r[c]) if r.get(c, float("nan")) == r.get(c, float("nan")) else ""
                            for c in COLUMNS if c not in TIMES}})
    name = "breeding.csv" if args.part is None else f"breeding-{args.part}.csv"
    atomic_write_text(os.path.join(args.out, name), buf.getvalue())
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
