"""Measurement: poles and discontinuities before and after the pole mask (issue 13, part 4).

Run on demand (not in CI)::

    python -m bench.poles                      # 200 trees, random_population(200, default_rng(5))
    python -m bench.poles --trees 50 --grid 32 --size 64
    python -m bench.poles --trees 100 --worst 15  # the figures of docs/poles.md's per-hit rule
    python -m bench.poles --trees 100 --worst 15 --pictures /tmp/poles  # and each worst tree's PNG

For each tree: voxelise it as the workbench does (``voxelise_task``, 40³ over the default box),
compute its pole mask (:func:`workbench.render.volume_pole_mask`), frame the camera
on the unmasked surface (so that both renders cast the same rays), render DSR ``linear``
without and with the mask, and the analytic renderer on the same camera.  Printed:

pole pixels      hit pixels whose point has ``|f| > 1000 ×`` f's median ``|f|`` on the grid and no
                 root within ``±1e-4 h`` along the ray (``workbench stress``'s criterion, one
                 copy: :func:`workbench.cli.commands.stress.pole_pixels`, :func:`ga.poles.pole_hits`),
                 before and after; trees with more than 5 % of their hits on poles
true-root lost   pixels where the analytic renderer and the unmasked DSR agree on a hit (depth
                 within 2 h) that the masked DSR no longer has there (target 0) – of the analytic
                 hits that are roots by :func:`ga.poles.ray_hit_kinds` (the stress's criterion); the
                 others are counted apart: where ``|f|`` grows towards the sign change (a pole:
                 the protected division's root inside a guard band, e.g. ``x / x²`` at ``x = 0``)
                 and where there is no sign change within ``±1e-4 h`` (an isolated protected
                 ``0/0``, e.g. ``y/(x y)`` at ``y = 0``, a tangent root); split into
                 those whose unmasked hit was itself a pole pixel (a pole sheet near a root
                 the grid does not resolve) and the rest
verified         the same figures for the render with per-hit verification (``dsr.render(verify=
                 ...)`` with :func:`workbench.render.pole_render_keywords`, as render_equation_task;
                 ``--verify kinds|mixed`` compares other choices of cells), its cost (the verified
                 render's time less the plain render's, against voxelise + render), and with
                 ``--worst N`` the trees with most pole or lost pixels left (``--pictures DIR``:
                 each one's :func:`picture` – unmasked | verified, pole pixels magenta, lost
                 pixels red | the analytic hits)
cost             pole-mask time plus what recording the denominators' classes adds to voxelising
                 (the same voxelisation timed without them), against voxelise + render, for
                 trees with denominators (sum of times, and the median and 90th percentile of
                 the per-tree ratio; target ≤ 10 %), and for trees without (its counters:
                 nothing evaluated; target 0)

Timings are CPU time of the measuring thread (``time.thread_time``; numba on one thread), so
that a busy machine does not distort them; ratios of times measured in the same loop, not
absolute figures, are the result.
"""

from __future__ import annotations

import argparse
import time

import numpy as np


def measure_tree(expr, *, grid: int = 40, size: int = 100, domain=None, analytic: bool = True,
                 verify: str = "all", method: str = "linear", order: int = 0, keep: bool = False) -> dict:
    """The figures of one tree (see the module notes); a dict of counts and seconds.

    ``keep``: also return the pictures (``"pictures"``: the unmasked and the verified render's
    rgba, and the pixels the verified render has on poles and has lost) for :func:`picture`.

    ``verify``: which cells' hits the verified render checks – ``"all"`` (pole and mixed cells,
    the pipeline's choice) or ``"mixed"`` (pole cells masked, mixed cells verified).  ``order``
    alternates which of the two voxelisations is timed first.
    """
    import dsr
    from ga.evaluate import compile_expr
    from ga.poles import HIT_GROWS, HIT_NO_SIGN_CHANGE, HIT_ROOT, MEASURE_STEP, field_scale, has_denominators, \
        ray_hit_kinds
    from workbench.cli.commands.stress import pole_pixels

    from workbench.render import (EquationTask, RenderSettings, fit_camera, pole_render_keywords,
                                  volume_pole_kinds, voxelise_task)
    from workbench.studies.analytic import render_analytic

    domain = dsr.DEFAULT_DOMAIN if domain is None else domain
    settings = RenderSettings(size=(size, size), grid=(grid,) * 3, domain=domain)
    task = EquationTask.from_expr(expr)
    # CPU time of this thread, not wall time: the figures are ratios, and a busy machine
    # stretches wall time of many small NumPy calls more than that of a few large ones.
    clock = time.thread_time
    # The voxeliser records the denominators' classes for the mask: what that adds is the mask's
    # cost too, so the same voxelisation is also timed without them (the order alternates).
    def plain():
        p0 = clock()
        dsr.voxelise(compile_expr(task.expr()), settings.grid, domain, np.dtype(settings.dtype))
        return clock() - p0
    plain_s = plain() if order % 2 == 0 else 0.0
    t0 = clock()
    volume = voxelise_task(task, settings)
    t1 = clock()
    plain_s = plain_s if order % 2 == 0 else plain()
    t1b = clock()
    counters: dict = {}
    kinds, program = volume_pole_kinds(expr, volume, 0.0, counters)
    mask = None if kinds is None else kinds == dsr.poles.POLE
    t2 = clock()
    camera = fit_camera(volume, settings)
    before = dsr.render(volume, camera, iso=0.0, method=method, threads=1)
    t3 = clock()
    after = (dsr.render(volume, camera, iso=0.0, method=method, cell_mask=mask, threads=1)
             if mask is not None else before)
    t4 = clock()
    verified, t4v, t5 = after, t4, t4
    if kinds is not None:
        t4v = clock()  # the suspect cells of pole_render_keywords count as verification
        if verify == "all":
            keywords = pole_render_keywords(kinds, program, method, volume)
        elif verify == "kinds":
            keywords = {"verify": (program, kinds)}
        else:
            keywords = {"cell_mask": mask, "verify": (program, kinds == dsr.poles.MIXED)}
        verified = dsr.render(volume, camera, iso=0.0, method=method, threads=1, **keywords)
        t5 = clock()
    scale = field_scale(expr, *volume.axes())  # f's median magnitude in float64 (the samples clamp)
    out = {
        "denominators": has_denominators(expr),
        "hits_before": int(before.hit_mask.sum()),
        "hits_after": int(after.hit_mask.sum()),
        "pole_before": int(pole_pixels(expr, before, volume, scale).sum()),
        "pole_after": int(pole_pixels(expr, after, volume, scale).sum()),
        "pole_cells": int(counters["pole_cells"]),
        "points_evaluated": int(counters["points_evaluated"]),
        "voxelise_s": plain_s,
        "classes_s": (t1 - t0) - plain_s,
        "mask_s": t2 - t1b,
        "render_s": (t4 - t3) if mask is not None else (t3 - t2),
        "plain_render_s": t3 - t2,
        "verified_render_s": (t5 - t4v) if kinds is not None else (t3 - t2),
        "hits_verified": int(verified.hit_mask.sum()),
        "pole_verified": int(pole_pixels(expr, verified, volume, scale).sum()),
        "verify_pixels": int(verified.counters["verify_pixels"]),
        "verify_tested": int(verified.counters["verify_tested"]),
        "lost_verified": 0,
        "lost": 0,
        "lost_on_poles": 0,
        "truth_hits": 0,
        "unresolved": 0,
        "truth_poles": 0,
        "truth_grows": 0,
        "truth_no_sign_change": 0,
        "lost_verified_truth_poles": 0,
    }
    if analytic:
        truth = render_analytic(expr, camera, 0.0, domain=domain, max_steps=2000, outputs=("depth",))
        h = volume.min_spacing
        seen = truth.hit_mask & before.hit_mask & (np.abs(before.depth - truth.depth) <= 2 * h)
        # The analytic renderer's hits that are no roots by the measure (the stress's criterion,
        # ga.poles.ray_hit_kinds): where a denominator vanishes without changing sign but f's
        # numerator does (15.1 x / x²), the protected division is continuous inside its guard
        # band and has a root there, which the analytic renderer keeps – by the rule a
        # pole, and losing it is right; and hits with no sign change of f within ±1e-4 h.
        origins, directions = camera.rays()
        judged = ray_hit_kinds(expr, origins, directions, camera.frame()[0], truth.depth, seen, MEASURE_STEP * h)
        on_truth_pole = seen & (judged != HIT_ROOT)
        out["truth_poles"] = int(on_truth_pole.sum())
        out["truth_grows"] = int(np.count_nonzero(judged == HIT_GROWS))
        out["truth_no_sign_change"] = int(np.count_nonzero(judged == HIT_NO_SIGN_CHANGE))
        seen_all = seen
        seen = seen & ~on_truth_pole
        kept = after.hit_mask & (np.abs(after.depth - truth.depth) <= 2 * h)
        lost = seen & ~kept
        out["lost"] = int(lost.sum())
        kept_v = verified.hit_mask & (np.abs(verified.depth - truth.depth) <= 2 * h)
        out["lost_verified"] = int((seen & ~kept_v).sum())
        out["lost_verified_truth_poles"] = int((seen_all & on_truth_pole & ~kept_v).sum())
        out["lost_verified_pixels"] = np.argwhere(seen & ~kept_v)
        if keep:
            on_pole_v = pole_pixels(expr, verified, volume, scale)
            out["pictures"] = (before.rgba, verified.rgba, on_pole_v, seen & ~kept_v, truth.hit_mask)
        # Of those, the pixels whose unmasked hit was itself on a pole (|f| > 1000 × median):
        # a pole sheet that happens to lie within 2 h of a root the grid does not resolve – the
        # unmasked render never drew that root either.
        on_pole = pole_pixels(expr, before, volume, scale)
        out["lost_on_poles"] = int((lost & on_pole).sum())
        out["truth_hits"] = int(truth.hit_mask.sum())
        out["unresolved"] = int(truth.counters["unresolved"])
    return out


def picture(pictures, zoom: int = 3) -> np.ndarray:
    """One diagnostic image of a tree (``measure_tree(..., keep=True)["pictures"]``), zoomed:
    the unmasked render | the verified render with its pole pixels magenta and its lost root
    pixels red | the analytic renderer's hits (white) with the same marks."""
    before, verified, on_pole, lost, truth = pictures
    marked = verified[..., :3].copy()
    marked[on_pole] = (255, 0, 255)
    marked[lost] = (255, 0, 0)
    reference = np.where(truth[..., None], np.uint8(200), np.uint8(40)).repeat(3, axis=-1)
    reference[on_pole] = (255, 0, 255)
    reference[lost] = (255, 0, 0)
    gap = np.full((before.shape[0], 2, 3), 128, np.uint8)
    row = np.concatenate([before[..., :3], gap, marked, gap, reference], axis=1)
    return row.repeat(zoom, axis=0).repeat(zoom, axis=1)


def summarise(rows: list[dict]) -> list[str]:
    """Printable lines of the figures over many trees."""
    hb = sum(r["hits_before"] for r in rows)
    ha = sum(r["hits_after"] for r in rows)
    pb = sum(r["pole_before"] for r in rows)
    pa = sum(r["pole_after"] for r in rows)
    over_b = sum(r["pole_before"] > 0.05 * r["hits_before"] and r["hits_before"] > 0 for r in rows)
    over_a = sum(r["pole_after"] > 0.05 * r["hits_after"] and r["hits_after"] > 0 for r in rows)
    with_d = [r for r in rows if r["denominators"]]
    without = [r for r in rows if not r["denominators"]]
    lines = [
        f"trees: {len(rows)} ({len(with_d)} with denominators)",
        f"pole pixels before: {pb} of {hb} hit pixels ({100.0 * pb / max(hb, 1):.2f} %), "
        f"{over_b} trees with > 5 % of their hits on poles",
        f"pole pixels after:  {pa} of {ha} hit pixels ({100.0 * pa / max(ha, 1):.2f} %), "
        f"{over_a} trees with > 5 % of their hits on poles",
        f"true-root pixels lost against the analytic renderer: {sum(r['lost'] for r in rows)} "
        f"(of {sum(r['truth_hits'] for r in rows)} analytic hits; {sum(r['unresolved'] for r in rows)} "
        f"analytic rays out of budget); {sum(r['lost_on_poles'] for r in rows)} of them were pole pixels "
        f"before (a pole sheet within 2 h of an unresolved root), "
        f"{sum(r['lost'] - r['lost_on_poles'] for r in rows)} were not",
    ]
    hv = sum(r["hits_verified"] for r in rows)
    pv = sum(r["pole_verified"] for r in rows)
    over_v = sum(r["pole_verified"] > 0.05 * r["hits_verified"] and r["hits_verified"] > 0 for r in rows)
    lines += [
        f"pole pixels verified: {pv} of {hv} hit pixels ({100.0 * pv / max(hv, 1):.3f} %), "
        f"{over_v} trees with > 5 % of their hits on poles",
        f"true-root pixels lost, verified: {sum(r['lost_verified'] for r in rows)} "
        f"(of {sum(r['truth_hits'] for r in rows)} analytic hits)",
        f"analytic hits that are no roots (ga.poles.ray_hit_kinds, as workbench stress: |f| grows towards the "
        f"sign change, {sum(r['truth_grows'] for r in rows)}, or no sign change within ±1e-4 h, "
        f"{sum(r['truth_no_sign_change'] for r in rows)}; not counted as roots above): "
        f"{sum(r['truth_poles'] for r in rows)} seen by the unmasked render, "
        f"{sum(r['lost_verified_truth_poles'] for r in rows)} of them dropped by the verified render",
    ]
    if with_d:
        plain = sum(r["plain_render_s"] for r in with_d)
        ver = sum(r["verified_render_s"] for r in with_d)
        base = sum(r["voxelise_s"] + r["plain_render_s"] for r in with_d)
        ratios = np.array([(r["verified_render_s"] - r["plain_render_s"]) / max(r["voxelise_s"] + r["plain_render_s"], 1e-12)
                           for r in with_d])
        lines.append(
            f"verification cost, trees with denominators: verified render {1e3 * ver:.1f} ms against the plain "
            f"render {1e3 * plain:.1f} ms: {1e3 * (ver - plain):.1f} ms = {100.0 * (ver - plain) / base:.1f} % of "
            f"voxelise + render {1e3 * base:.1f} ms (per tree: median {100.0 * np.median(ratios):.1f} %); "
            f"{sum(r['verify_pixels'] for r in with_d)} pixels re-cast, {sum(r['verify_tested'] for r in with_d)} "
            f"hits tested"
        )
    if with_d:
        mask_s = sum(r["mask_s"] for r in with_d)
        classes_s = sum(r["classes_s"] for r in with_d)
        base_s = sum(r["voxelise_s"] + r["render_s"] for r in with_d)
        ratios = np.array([(r["mask_s"] + r["classes_s"]) / max(r["voxelise_s"] + r["render_s"], 1e-12) for r in with_d])
        lines.append(
            f"mask cost, trees with denominators: {1e3 * mask_s:.1f} ms mask + {1e3 * classes_s:.1f} ms the voxeliser's "
            f"class recording against voxelise + render {1e3 * base_s:.1f} ms = {100.0 * (mask_s + classes_s) / base_s:.1f} % "
            f"(per tree: median {100.0 * np.median(ratios):.1f} %, 90th pct {100.0 * np.percentile(ratios, 90):.1f} %)"
        )
    if without:
        extra = sum(r["classes_s"] for r in without)
        lines.append(
            f"mask cost, trees without: {1e6 * sum(r['mask_s'] for r in without) / len(without):.1f} µs per tree "
            f"(a look-up), voxelise with − without the pole bookkeeping {1e6 * extra / len(without):+.1f} µs per tree "
            f"(noise: the same kernel, no class recorded), points evaluated "
            f"{sum(r['points_evaluated'] for r in without)}, pole cells {sum(r['pole_cells'] for r in without)}"
        )
    return lines


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m bench.poles", description=__doc__.split("\n\n")[0])
    parser.add_argument("--trees", type=int, default=200)
    parser.add_argument("--seed", type=int, default=5)
    parser.add_argument("--grid", type=int, default=40)
    parser.add_argument("--size", type=int, default=100)
    parser.add_argument("--no-analytic", dest="analytic", action="store_false")
    parser.add_argument("--progress", type=int, default=0, metavar="K", help="print the figures so far every K trees")
    parser.add_argument("--method", choices=("linear", "exact"), default="linear")
    parser.add_argument("--verify", choices=("all", "kinds", "mixed"), default="all",
                        help="cells whose hits are verified: pole, mixed and suspect cells (the pipeline's, "
                             "workbench.render.pole_render_keywords), pole and mixed cells only, or only mixed cells "
                             "with the pole cells masked")
    parser.add_argument("--worst", type=int, default=0, metavar="N",
                        help="list the N trees with most pole or lost pixels left after verification")
    parser.add_argument("--pictures", metavar="DIR",
                        help="with --worst: write each listed tree's diagnostic PNG (bench.poles.picture) here")
    args = parser.parse_args(argv)
    import numba

    from ga.breed import random_population

    # One kernel thread: thread CPU time then counts all of voxelise's and render's work (with
    # more, the pool's other threads would escape the clock and flatter the mask's ratio).
    numba.set_num_threads(1)

    trees = random_population(args.trees, np.random.default_rng(args.seed))
    from ga import X, Y, const

    # numba warm-up, not counted: a tree without and one with denominators (the verification).
    for t in (trees[0], const("a1", 1.0) / X - Y):
        measure_tree(t, grid=args.grid, size=args.size, analytic=False, verify=args.verify, method=args.method)
    started = time.perf_counter()
    rows = []
    for k, t in enumerate(trees, 1):
        rows.append(measure_tree(t, grid=args.grid, size=args.size, analytic=args.analytic, verify=args.verify,
                                 method=args.method, order=k))
        if args.progress and k % args.progress == 0 and k < len(trees):
            print(f"after {k} trees: " + "; ".join(summarise(rows)), flush=True)
    import os

    print(f"bench.poles: random_population({args.trees}, default_rng({args.seed})), {args.grid}³, "
          f"{args.size}², in {time.perf_counter() - started:.1f} s; load average {os.getloadavg()[0]:.1f}")
    print(f"  method {args.method}, verified cells: {args.verify}")
    for line in summarise(rows):
        print("  " + line)
    if args.worst:
        order = sorted(range(len(rows)), key=lambda k: -(rows[k]["pole_verified"] + rows[k]["lost_verified"]))
        for k in order[: args.worst]:
            r = rows[k]
            if r["pole_verified"] + r["lost_verified"] == 0:
                break
            print(f"  tree {k}: {r['pole_verified']} pole pixels, {r['lost_verified']} lost; {trees[k]}")
            if args.pictures:
                from pathlib import Path

                from workbench.imaging.png import write_png

                again = measure_tree(trees[k], grid=args.grid, size=args.size, verify=args.verify,
                                     method=args.method, keep=True)
                Path(args.pictures).mkdir(parents=True, exist_ok=True)
                write_png(Path(args.pictures) / f"tree{k:03d}.png", picture(again["pictures"]))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
