"""How rendering time grows with grid size and with image size – DSR and VTK's path, log–log.

Run on demand (not in CI)::

    python -m bench.scaling                        # torus, grids 20..240 at 500², images 100..1000 at 60³
    python -m bench.scaling --no-vtk --repeats 1   # DSR only, quicker

Two sweeps over one surface (the paper's torus by default):

grid   n = 20, 40, 60, 120, 240 voxels per axis at a fixed 500 × 500 image;
image  100², 200², 500², 1000² pixels from a fixed 60³ grid;
screen 1920 × 1080 (the live inspector on a full screen) from the fixed grid – one point of
       its own, outside the fitted slopes (``--screen ''`` leaves it out).

Each point times (medians of ``repeats``) the voxelisation (``dsr.voxelise`` of the compiled
tree), DSR's render (``dsr.render`` with one headlight, everything after voxelisation) and VTK's
path for a new surface (flying edges + off-screen render + read-back, ``bench.render.VtkPath``).
The camera is fitted to the transverse cells, as everywhere in the workbench.

Expectations: voxelisation grows as n³; DSR's render grows with the pixels and, through the cells
a ray crosses and its per-volume preparation (block min/max), somewhere between n and n³ – the
empty-space skipping keeps it well below n³; VTK's contour grows as n³ (it visits every cell)
and its render with the triangles (n²).  The fitted log–log slopes are reported.

Writes ``scaling.csv`` and ``scaling.png`` (``--out DIR``, default ``bench/results``).
"""

from __future__ import annotations

import argparse
import csv
import math
import os
import sys
import time

import numpy as np

from bench.render import VtkPath, _camera, _dsr, _median_time, _plain_scene, _surface, _voxelise

__all__ = ["COLUMNS", "measure_point", "sweep", "slopes", "write_csv", "read_csv", "plot", "main"]

RESULTS = os.path.join(os.path.dirname(os.path.abspath(__file__)), "results")

COLUMNS = ("sweep", "surface", "grid", "width", "height", "voxelise_s", "dsr_s", "vtk_s", "hits")


def measure_point(surface: str, grid: int, size, *, repeats: int = 3, vtk: VtkPath | None = None,
                  sweep_name: str = "") -> dict:
    """Time voxelisation, DSR and (optionally) VTK for one surface, grid and image.

    Parameters
    ----------
    surface : str
        A ``ga.library`` name (``bench.render._surface``).
    grid : int
        Voxels per axis.
    size : int or (int, int)
        Image width and height (a square), or ``(width, height)``, pixels.
    repeats : int, default: 3
        Timed calls per figure (median), after one warm-up call.
    vtk : bench.render.VtkPath, optional
        A VTK window of the image's size; None leaves VTK out (``vtk_s`` NaN).

    Returns
    -------
    dict
        The keys of :data:`COLUMNS`; times in seconds.
    """
    width, height = (size, size) if isinstance(size, int) else (int(size[0]), int(size[1]))
    expr, domain, iso = _surface(surface)
    volume = None

    def vox():
        nonlocal volume
        volume = _voxelise(expr, grid, domain)

    t_vox = _median_time(vox, repeats, warmup=0)
    cam = _camera(volume, iso, width, height)
    scene = _plain_scene()
    hits = int(_dsr(volume, cam, scene, iso, outputs=("rgba", "hit_mask")).hit_mask.sum())
    t_dsr = _median_time(lambda: _dsr(volume, cam, scene, iso), repeats)
    t_vtk = math.nan
    if vtk is not None:
        if (vtk.width, vtk.height) != (width, height):
            raise ValueError(f"the VTK window is {vtk.width}x{vtk.height}, not {width}x{height}")
        t_vtk = _median_time(lambda: vtk.new_surface(volume, cam, iso), repeats)
    return {"sweep": sweep_name, "surface": surface, "grid": int(grid), "width": width, "height": height,
            "voxelise_s": t_vox, "dsr_s": t_dsr, "vtk_s": t_vtk, "hits": hits}


def sweep(surface: str = "torus", grids=(20, 40, 60, 120, 240), sizes=(100, 200, 500, 1000), *,
          fixed_grid: int = 60, fixed_size: int = 500, repeats: int = 3, vtk: bool = True,
          echo=None, screens=()) -> list[dict]:
    """Both sweeps (grid at ``fixed_size``, image at ``fixed_grid``); one dict per point.

    ``screens`` adds points of non-square images ``(width, height)`` at ``fixed_grid`` (sweep
    ``"screen"``, not part of the fitted slopes).

    ``echo`` (e.g. ``print``) is called with one line per point as it is measured.
    """
    rows = []
    windows: dict[int, VtkPath] = {}

    def window(size):
        if not vtk:
            return None
        w, h = (size, size) if isinstance(size, int) else size
        if (w, h) not in windows:
            windows[(w, h)] = VtkPath(w, h)
        return windows[(w, h)]

    try:
        for name, points in (("grid", [(g, fixed_size) for g in grids]),
                             ("image", [(fixed_grid, s) for s in sizes]),
                             ("screen", [(fixed_grid, tuple(s)) for s in screens])):
            for g, s in points:
                row = measure_point(surface, g, s, repeats=repeats, vtk=window(s), sweep_name=name)
                rows.append(row)
                if echo:
                    image = f"{s:5d}²" if isinstance(s, int) else f"{s[0]}×{s[1]}"
                    echo(f"scaling {name:6s} {g:4d}³ {image:>9s}: voxelise {row['voxelise_s'] * 1e3:8.1f} ms  "
                         f"DSR {row['dsr_s'] * 1e3:8.1f} ms  VTK {row['vtk_s'] * 1e3:8.1f} ms  "
                         f"ratio {row['dsr_s'] / row['vtk_s']:5.2f}×")
    finally:
        for w in windows.values():
            w.close()
    return rows


def _fit(x, y) -> float:
    x, y = np.asarray(x, float), np.asarray(y, float)
    ok = np.isfinite(y) & (y > 0)
    if ok.sum() < 2:
        return math.nan
    return float(np.polyfit(np.log(x[ok]), np.log(y[ok]), 1)[0])


def slopes(rows: list[dict], tail: bool = False) -> dict:
    """Fitted log–log exponents: ``{("grid", "dsr_s"): k, ...}`` – time ∝ n^k (grid sweep) or
    ∝ side^k (image sweep; 2 means proportional to the pixel count).

    ``tail=True`` fits the two largest points only: the growth once fixed costs no longer count.
    """
    out = {}
    for name, key in (("grid", "grid"), ("image", "width")):
        pts = sorted((r for r in rows if r["sweep"] == name), key=lambda r: r[key])
        if tail:
            pts = pts[-2:]
        for col in ("voxelise_s", "dsr_s", "vtk_s"):
            out[(name, col)] = _fit([r[key] for r in pts], [r[col] for r in pts])
    return out


def write_csv(rows: list[dict], path: str) -> None:
    """The points as CSV (atomically), times with full precision."""
    import io

    from ga.atomic import atomic_write_text

    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=COLUMNS, lineterminator="\n")
    w.writeheader()
    for r in rows:
        w.writerow({k: (repr(float(r[k])) if k.endswith("_s") else r[k]) for k in COLUMNS})
    atomic_write_text(path, buf.getvalue())


def read_csv(path: str) -> list[dict]:
    with open(path, newline="") as fh:
        rows = list(csv.DictReader(fh))
    for r in rows:
        for k in ("grid", "width", "height", "hits"):
            r[k] = int(r[k])
        for k in ("voxelise_s", "dsr_s", "vtk_s"):
            r[k] = float(r[k])
    return rows


def plot(rows: list[dict], path: str, title: str = "") -> None:
    """Log–log figure: time against grid size (left) and image size (right), with slope guides."""
    import io

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import matplotlib.ticker

    from ga.atomic import atomic_write_bytes

    fig, axes = plt.subplots(1, 2, figsize=(11, 4.6), constrained_layout=True)
    styles = {"voxelise_s": ("voxelise", "tab:green", "s"), "dsr_s": ("DSR render", "tab:orange", "o"),
              "vtk_s": ("VTK contour + render", "tab:blue", "^")}
    fitted = slopes(rows)
    for ax, (name, key, label) in zip(axes, (("grid", "grid", "grid size n (n³ voxels)"),
                                             ("image", "width", "image side (pixels = side²)"))):
        pts = sorted((r for r in rows if r["sweep"] == name), key=lambda r: r[key])
        if not pts:
            ax.set_visible(False)
            continue
        x = np.array([r[key] for r in pts], float)
        for col, (text, colour, marker) in styles.items():
            y = np.array([r[col] for r in pts], float)
            if not np.isfinite(y).any():
                continue
            k = fitted[(name, col)]
            ax.loglog(x, y, marker=marker, color=colour, label=f"{text} (slope {k:.2f})")
        # Slope guides through the first DSR point.
        y0 = pts[0]["dsr_s"]
        var = "n" if name == "grid" else "side"
        for power, style in ((1, ":"), (2, "--"), (3, "-.")):
            if name == "image" and power == 3:
                continue
            ax.loglog(x, y0 * (x / x[0]) ** power, style, color="0.6", lw=0.8)
            ax.annotate(f"∝ {var}$^{power}$", (x[-1], y0 * (x[-1] / x[0]) ** power), fontsize=8, color="0.45",
                        xytext=(3, 0), textcoords="offset points", va="center")
        ax.set_xticks(x, [str(int(v)) for v in x])
        ax.xaxis.set_minor_locator(matplotlib.ticker.NullLocator())
        ax.set_xlim(x[0] / 1.15, x[-1] * 1.6)
        fixed = (f"{pts[0]['width']}×{pts[0]['height']} image" if name == "grid" else f"{pts[0]['grid']}³ grid")
        ax.set_title(f"{pts[0]['surface']}: time against {name} size ({fixed})", fontsize=10)
        ax.set_xlabel(label)
        ax.set_ylabel("seconds (median)")
        ax.grid(True, which="both", alpha=0.25)
        ax.legend(fontsize=8, loc="upper left")
    if title:
        fig.suptitle(title, fontsize=9)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110, metadata={"Software": None})
    plt.close(fig)
    atomic_write_bytes(path, buf.getvalue())


def _ints(text: str) -> list[int]:
    return [int(p) for p in text.split(",") if p.strip()]


def _screens(text: str) -> list[tuple[int, int]]:
    out = []
    for part in (p.strip() for p in text.split(",")):
        if part:
            w, _, h = part.partition("x")
            out.append((int(w), int(h)))
    return out


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m bench.scaling", description=__doc__.split("\n\n")[0])
    p.add_argument("--surface", default="torus")
    p.add_argument("--grids", type=_ints, default=[20, 40, 60, 120, 240])
    p.add_argument("--sizes", type=_ints, default=[100, 200, 500, 1000])
    p.add_argument("--fixed-grid", type=int, default=60)
    p.add_argument("--fixed-size", type=int, default=500)
    p.add_argument("--screens", type=_screens, default=[(1920, 1080)],
                   help="comma-separated WIDTHxHEIGHT images at the fixed grid ('' for none)")
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--no-vtk", action="store_true")
    p.add_argument("--out", default=RESULTS, help="directory for scaling.csv and scaling.png")
    args = p.parse_args(argv)
    t0 = time.perf_counter()
    rows = sweep(args.surface, args.grids, args.sizes, fixed_grid=args.fixed_grid, fixed_size=args.fixed_size,
                 repeats=args.repeats, vtk=not args.no_vtk, echo=lambda s: print(s, flush=True),
                 screens=args.screens)
    os.makedirs(args.out, exist_ok=True)
    write_csv(rows, os.path.join(args.out, "scaling.csv"))
    plot(rows, os.path.join(args.out, "scaling.png"))
    tail = slopes(rows, tail=True)
    for (name, col), k in slopes(rows).items():
        print(f"slope {name:5s} {col:10s} {k:5.2f} (two largest points {tail[(name, col)]:5.2f})")
    print(f"{os.path.join(args.out, 'scaling.png')}  [{time.perf_counter() - t0:.0f} s]")
    return 0


if __name__ == "__main__":
    sys.exit(main())
