"""``workbench stress`` – random bred trees never break the renderer.

Breeds ``--count`` trees (default 10,000) the way a long session would – random trees, the
classic library rescaled into one box, and mutations, crossovers and blends of whatever was bred
before – voxelises each on a small grid, renders it with DSR ``linear`` and ``exact`` (every 10th tree
also with a shadow-casting light and 4 jittered samples per pixel, every ``--analytic-every``-th
with the analytic renderer) and checks every result:

* no exception anywhere (voxelise, render);
* no NaN or inf where a pixel is hit (depth, normals), NaN depth and normals exactly where none is;
* unit normals; ``hit_mask`` agrees with ``counters["hits"]``;
* counters within bounds: ``rays >= pixels``, ``transverse_cells <= cells_visited <=
  rays · (nx + ny + nz)`` (a ray crosses at most that many cells; shadow rays count as rays of
  their own), ``normals_evaluated <= rays``; the analytic search ends (``unresolved`` is
  reported).

Poles (issue 13): every tree's pole mask (:mod:`ga.poles`) is computed as the workbench does,
both methods are rendered with it too (and checked), and the summary gives the pole pixels
(hits where ``|f| > 1000 ×`` f's median ``|f|`` on the grid and no root within ``±1e-4 h`` along the
ray: :func:`pole_pixels`, :func:`ga.poles.pole_hits`) of ``linear`` without and with the
mask, the true-root pixels the mask lost against the analytic renderer (on the analytic trees'
rays: hits of both the analytic renderer and the unmasked DSR within 2 h that the masked DSR
no longer has – of the analytic hits that are roots by :func:`ga.poles.ray_hit_kinds`, the others
counted apart by the reason, as ``bench.poles`` counts them), and the mask's cost against voxelise + render (CPU time of the thread, so that
a busy machine does not distort the ratio), for trees with and without denominators; and the
same pole and lost-root figures for ``linear`` rendered as ``render_equation_task`` renders it
(every hit near a pole verified on the tree: ``workbench.render.pole_render_keywords``), with
the verified render's time against voxelise + render.  Before the clock starts one tree
(100/x − y) runs every path once, so that the times are of compiled kernels, not of numba
compiling or loading them.

Exit status 0 when every tree passed, 1 otherwise; the failing trees are printed as postfix (and
written to ``--failures FILE``) so that each one is a reproducible test case.  The same
``--seed`` breeds the same trees.
"""

from __future__ import annotations

import argparse
import sys
import time

_HELP = "render thousands of random bred trees and check that nothing breaks"

_EPILOG = """\
Ctrl-C stops early: the trees checked so far are summarised (and their failures written to
--failures FILE) before the exit status 130.

examples:
  workbench stress --count 1000                     a quick check (about 10 s)
  workbench stress --seed 7 --failures fails.txt    10,000 trees; failing trees kept as test cases
  workbench stress --count 200 --grid 32 --size 64 --analytic-every 0
"""

__all__ = ["breed_stream", "check_render", "pole_pixels", "pole_summary", "register", "run", "POLE_STATS", "PER_TREE"]


def breed_stream(rng, count: int, *, pool_size: int = 60):
    """Yield ``count`` bred trees: a pool seeded with the library, grown by the genetic operators.

    Each tree is, with equal probability, a new random tree, a mutation (1–4 times) of a pool
    member, the first offspring of a crossover of two members, or a blend of two with a random
    weight.  Every tree joins the pool (the oldest non-classic leaves when it is full), so later
    trees descend from many generations.
    """
    from ga.breed import blend, crossover, library_population, mutate, random_expr

    classics = library_population(12, rng)
    pool = list(classics)
    exponents = (2.0, 3.0, 0.5, 1.0 / 3.0, -1.0)
    for _ in range(count):
        kind = int(rng.integers(4))
        a = pool[int(rng.integers(len(pool)))]
        b = pool[int(rng.integers(len(pool)))]
        if kind == 0:
            tree = random_expr(rng, max_height=int(rng.integers(2, 8)), power_probability=0.2, exponents=exponents)
        elif kind == 1:
            tree = a
            for _ in range(int(rng.integers(1, 5))):
                tree = mutate(tree, rng)
        elif kind == 2:
            tree = crossover(a, b, rng)[0]
        else:
            tree = blend(a, b, float(rng.uniform(0.0, 1.0)))
        pool.append(tree)
        if len(pool) > pool_size:
            del pool[len(classics)]
        yield tree


def check_render(res, camera, shape=None) -> list[str]:
    """Problems with one render result (empty list: none).  See the module notes for the rules."""
    import numpy as np

    problems = []
    h, w = camera.height, camera.width
    hit = np.asarray(res.hit_mask)
    if hit.shape != (h, w) or hit.dtype != bool:
        return [f"hit_mask has shape {hit.shape} dtype {hit.dtype}"]
    rgba = np.asarray(res.rgba)
    if rgba.shape != (h, w, 4) or rgba.dtype != np.uint8:
        problems.append(f"rgba has shape {rgba.shape} dtype {rgba.dtype}")
    depth = np.asarray(res.depth, dtype=np.float64)
    if not np.isfinite(depth[hit]).all():
        problems.append(f"{int((~np.isfinite(depth[hit])).sum())} hit pixels with non-finite depth")
    if not np.isnan(depth[~hit]).all():
        problems.append("depth defined where nothing was hit")
    normals = getattr(res, "normals", None)
    if normals is not None:
        n = np.asarray(normals, dtype=np.float64)
        if not np.isfinite(n[hit]).all():
            problems.append(f"{int((~np.isfinite(n[hit]).all(-1)).sum())} hit pixels with non-finite normals")
        elif hit.any() and np.abs(np.linalg.norm(n[hit], axis=-1) - 1.0).max() > 1e-3:
            problems.append("normals not of unit length")
    c = res.counters
    if c.get("hits") != int(hit.sum()):
        problems.append(f"counters['hits'] = {c.get('hits')} but {int(hit.sum())} pixels hit")
    if c.get("rays", 0) < h * w:
        problems.append(f"counters['rays'] = {c.get('rays')} < {h * w} pixels")
    if any((isinstance(v, (int, float)) and v < 0) for v in c.values()):
        problems.append(f"negative counter in {c}")
    if shape is not None:
        cells_bound = (c.get("rays", 0) + c.get("shadow_rays", 0)) * sum(shape)
        if not c.get("transverse_cells", 0) <= c.get("cells_visited", 0) <= cells_bound:
            problems.append(
                f"cells: transverse {c.get('transverse_cells')} visited {c.get('cells_visited')} bound {cells_bound}"
            )
        if c.get("normals_evaluated", 0) > c.get("rays", 0):
            problems.append(f"normals_evaluated {c.get('normals_evaluated')} > rays {c.get('rays')}")
    return problems


def register(subparsers) -> None:
    p = subparsers.add_parser("stress", help=_HELP, description=__doc__.replace("``", ""),
                              epilog=_EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--count", type=int, default=10_000, help="trees to breed and render (default 10000)")
    p.add_argument("--seed", type=int, default=0, help="seed of the breeding (default 0)")
    p.add_argument("--grid", type=int, default=16, help="voxel grid n³ (default 16)")
    p.add_argument("--size", type=int, default=32, help="image width and height (default 32)")
    p.add_argument("--analytic-every", type=int, default=20, metavar="K",
                   help="also render every K-th tree analytically at 16×16 (0: never; default 20)")
    p.add_argument("--failures", metavar="FILE", help="write the failing trees (postfix + constants) here")
    p.add_argument("--only", metavar="LIST", type=_index_list,
                   help="check only these trees of the stream (indices from 0, e.g. 1320,5380 or 5000-5100; "
                        "the trees before them are bred, not rendered)")
    p.add_argument("--per-tree", metavar="FILE",
                   help="write each tree's verified pole pixels and lost root pixels (those with any) here, "
                        "tab-separated with its postfix")
    from workbench.cli.options import add_memory_option

    add_memory_option(p)
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=run)


def run(args) -> int:
    import numpy as np
    from tqdm.auto import tqdm

    import dsr
    from ga.evaluate import compile_expr
    from ga.postfix import to_postfix
    from workbench.studies.analytic import render_analytic
    from workbench.errors import WorkbenchError
    from workbench.cli.options import check_bounds

    from workbench import budget as _budget
    from workbench.cli.options import MAX_COUNT

    check_bounds(args, count=(1, None), grid=(2, None), size=(1, None), analytic_every=(0, None))
    check_bounds(args, count=(None, MAX_COUNT), grid=(None, 2048), size=(None, 16384))
    # One tree at a time: its grid, its image, the analytic reference's image; the failures kept.
    need = (_budget.voxel_bytes(args.grid) + 2 * _budget.tile_bytes(args.size, args.size)
            + _budget.population_bytes(args.count, 64))
    _budget.Budget.from_args(args).check(
        need, f"{args.count} trees rendered at {args.size}x{args.size} from a {args.grid}^3 grid",
        "ask for a smaller --grid, --size or --count")
    if args.failures:
        # Found out now, not after an hour of trees: the failures must have somewhere to go.
        import os

        directory = os.path.dirname(os.path.abspath(args.failures))
        if os.path.isdir(args.failures):
            raise WorkbenchError(f"--failures {args.failures} is a directory")
        if not os.path.isdir(directory):
            raise WorkbenchError(f"--failures {args.failures}: directory {directory} does not exist")
        if not os.access(directory, os.W_OK):
            raise WorkbenchError(f"--failures {args.failures}: directory {directory} is not writable")
    rng = np.random.default_rng(args.seed)
    domain = dsr.DEFAULT_DOMAIN
    failures: list[tuple[int, str, str]] = []
    stats = {"trees": 0, "with_surface": 0, "hit_pixels": 0, "analytic": 0, "unresolved_rays": 0,
             "max_nodes": 0, "linear_misses_exact_hits": 0, **{k: 0 for k in POLE_STATS}}
    started = time.perf_counter()
    interrupted = False
    try:
        _check_trees(args, rng, domain, failures, stats, tqdm, dsr, compile_expr, to_postfix, render_analytic)
    except KeyboardInterrupt:
        # Ctrl-C: the trees checked so far are still a result; report them, keep their failures.
        interrupted = True
        print(file=sys.stderr)
    elapsed = max(time.perf_counter() - started, 1e-9)
    if interrupted and stats["trees"] == 0:
        raise KeyboardInterrupt
    print(
        f"stress: {stats['trees']} trees{' (interrupted)' if interrupted else ''} "
        f"(seed {args.seed}, {args.grid}³ grid, {args.size}² image) in "
        f"{elapsed:.1f} s ({stats['trees'] / elapsed:.0f} trees/s); {stats['with_surface']} with a surface "
        f"({100.0 * stats['with_surface'] / stats['trees']:.0f} %), largest {stats['max_nodes']} nodes; "
        f"exact found {stats['linear_misses_exact_hits']} pixels linear missed; "
        f"analytic: {stats['analytic']} trees, {stats['unresolved_rays']} rays out of budget; "
        f"failures: {len(failures)}"
    )
    print(pole_summary(stats))
    for index, problem, text in failures[:20]:
        print(f"  tree {index}: {problem}\n    {text}")
    if args.failures:
        from ga.atomic import atomic_write_text

        atomic_write_text(args.failures, "".join(f"# tree {i}: {p}\n{t}\n" for i, p, t in failures))
    sys.stdout.flush()
    if interrupted:
        print("workbench stress: interrupted", file=sys.stderr)
        return 130
    return 1 if failures else 0


#: The tree the figures' warm-up runs through every path of :func:`_check_tree` before the
#: clock starts: f = 100/x − y, a root (the hyperbola's branches) beside a pole plane (x = 0)
#: that changes f's sign across nearly the whole box, so that the pole mask finds pole cells
#: and the masked, verified, shadowed and analytic renders all run once.
WARM_UP_TREE = "a1x/y-"
WARM_UP_CONSTANTS = {"a1": 100.0}


def warm_up(args, domain, failures, dsr, to_postfix, render_analytic) -> dict:
    """Run one tree through every path before the clock starts; its figures are not counted.

    The first call of each numba kernel in a process compiles it, or loads it from numba's
    cache (0.1–0.5 s a kernel, minutes cold): counted in the first trees' thread CPU time, that
    is seconds against a whole run's few seconds of mask and verification – the pole cost
    figures read 350–540 % instead of ~20–80 %.  The figures are of the steady state (a kernel
    path that only a later tree takes still compiles in the run, once).  A problem
    with the warm-up tree itself is still a failure, reported as the warm-up's.

    Returns
    -------
    dict
        The warm-up tree's own figures (the keys of the run's ``stats``), for tests.
    """
    from ga.postfix import parse_postfix

    stats = {k: 0 for k in POLE_STATS} | {"max_nodes": 0, "with_surface": 0, "hit_pixels": 0, "analytic": 0,
                                             "unresolved_rays": 0, "linear_misses_exact_hits": 0}
    problems: list[tuple[int, str, str]] = []
    _check_tree(args, 0, parse_postfix(WARM_UP_TREE, WARM_UP_CONSTANTS), domain, problems, stats, dsr, to_postfix, render_analytic,
                analytic_every=1)
    failures.extend((0, f"warm-up tree {WARM_UP_TREE!r}: {problem}", text) for _, problem, text in problems)
    return stats


#: The per-tree figures ``--per-tree FILE`` lists (deltas of the run's sums).
PER_TREE = ("pole_hits_verified", "roots_lost_verified", "roots_seen", "truth_grows", "truth_no_sign_change",
            "hits_verified")


def _index_list(text: str) -> frozenset:
    """``--only``'s tree indices: comma-separated integers and ranges ``a-b`` (inclusive)."""
    out = set()
    for part in text.split(","):
        part = part.strip()
        try:
            if "-" in part[1:]:
                a, b = part.split("-", 1)
                out.update(range(int(a), int(b) + 1))
            elif part:
                out.add(int(part))
        except ValueError:
            raise argparse.ArgumentTypeError(f"not a tree index or range: {part!r}") from None
    if not out or min(out) < 0:
        raise argparse.ArgumentTypeError(f"--only needs tree indices >= 0, got {text!r}")
    return frozenset(out)


def _check_trees(args, rng, domain, failures, stats, tqdm, dsr, compile_expr, to_postfix, render_analytic):
    warm_up(args, domain, failures, dsr, to_postfix, render_analytic)
    only = getattr(args, "only", None)
    rows = [] if getattr(args, "per_tree", None) else None
    try:
        for index, tree in enumerate(tqdm(breed_stream(rng, args.count), total=args.count, desc="stress",
                                          unit="tree", disable=args.quiet)):
            if only is not None and index not in only:
                continue  # bred (the stream's later trees descend from it), not rendered
            before = {k: stats[k] for k in PER_TREE}
            _check_tree(args, index, tree, domain, failures, stats, dsr, to_postfix, render_analytic,
                        analytic_every=args.analytic_every)
            stats["trees"] += 1  # counted once checked: Ctrl-C mid-tree does not count it
            if rows is not None:
                delta = [stats[k] - before[k] for k in PER_TREE]
                if delta[0] or delta[1]:
                    rows.append(f"{index}\t" + "\t".join(str(v) for v in delta) + f"\t{_postfix(tree, to_postfix)}\n")
    finally:
        if rows is not None:
            from ga.atomic import atomic_write_text

            atomic_write_text(args.per_tree, "# tree\t" + "\t".join(PER_TREE) + "\tpostfix\n" + "".join(rows))


def _check_tree(args, index, tree, domain, failures, stats, dsr, to_postfix, render_analytic, *, analytic_every):
    """Voxelise, mask, render and check one tree; its figures added to ``stats``, its problems to ``failures``."""
    import numpy as np

    from ga.poles import HIT_GROWS, HIT_NO_SIGN_CHANGE, HIT_ROOT, MEASURE_STEP, field_scale, ray_hit_kinds
    from workbench.render import pole_render_keywords, volume_pole_kinds, voxelise_expr

    stats["max_nodes"] = max(stats["max_nodes"], tree.size)
    try:
        t0 = time.thread_time()
        volume = voxelise_expr(tree, args.grid, domain)
        t1 = time.thread_time()
        poles: dict = {}
        kinds, program = volume_pole_kinds(tree, volume, 0.0, poles)
        mask = None if kinds is None else kinds == dsr.poles.POLE  # volume_pole_mask's cells
        t2 = time.thread_time()
        camera = dsr.auto_camera(volume, 0.0, width=args.size, height=args.size)
        results = {}
        for method in ("linear", "exact"):
            res = dsr.render(volume, camera, iso=0.0, method=method)
            results[method] = res
            for problem in check_render(res, camera, volume.shape):
                failures.append((index, f"dsr-{method}: {problem}", _postfix(tree, to_postfix)))
        t3 = time.thread_time()
        masked = results["linear"]
        if mask is not None:
            for method in ("linear", "exact"):
                t3 = time.thread_time()
                res = dsr.render(volume, camera, iso=0.0, method=method, cell_mask=mask)
                if method == "linear":
                    # t3 is reset for "exact" next: the linear render's own start is kept.
                    masked, t4, t3_linear = res, time.thread_time(), t3
                for problem in check_render(res, camera, volume.shape):
                    failures.append((index, f"dsr-{method}+poles: {problem}", _postfix(tree, to_postfix)))
        else:
            t4 = t3_linear = t3
        scale = None if mask is None else field_scale(tree, *volume.axes())  # float64: the samples clamp
        _pole_stats(stats, tree, volume, results["linear"], masked, mask, t1 - t0, t2 - t1,
                    (t4 - t3_linear) if mask is not None else 0.0, scale)
        keywords = pole_render_keywords(kinds, program, "linear", volume)
        if keywords:
            # As render_equation_task renders it: every hit near a pole verified on the tree.
            t5 = time.thread_time()
            res = dsr.render(volume, camera, iso=0.0, method="linear", **keywords)
            stats["verify_s_with"] += time.thread_time() - t5
            stats["render_s_with"] += t4 - t3_linear  # the masked linear render's
            for problem in check_render(res, camera, volume.shape):
                failures.append((index, f"dsr-linear+verify: {problem}", _postfix(tree, to_postfix)))
            _verified_stats(stats, tree, volume, res, scale)
        if index % 10 == 0:
            # Every 10th tree also with everything a scene can ask for: shadow rays and
            # jittered supersampling.
            res = dsr.render(volume, camera, _full_scene(), iso=0.0, method="exact")
            for problem in check_render(res, camera, volume.shape):
                failures.append((index, f"dsr-exact+shadows+4spp: {problem}", _postfix(tree, to_postfix)))
        if results["linear"].hit_mask.any() or results["exact"].hit_mask.any():
            stats["with_surface"] += 1
        stats["hit_pixels"] += int(results["exact"].hit_mask.sum())
        stats["linear_misses_exact_hits"] += int((results["exact"].hit_mask & ~results["linear"].hit_mask).sum())
        if analytic_every and index % analytic_every == 0:
            small = camera.with_size(16, 16)
            res = render_analytic(tree, small, 0.0, domain=domain, max_steps=2000)
            stats["analytic"] += 1
            stats["unresolved_rays"] += res.counters["unresolved"]
            for problem in check_render(res, small):
                failures.append((index, f"analytic: {problem}", _postfix(tree, to_postfix)))
            if mask is not None:
                # True-root pixels lost to the mask, on the analytic renderer's own rays.
                h = volume.min_spacing
                before = dsr.render(volume, small, iso=0.0, method="linear", outputs=("depth", "hit_mask"))
                after = dsr.render(volume, small, iso=0.0, method="linear", outputs=("depth", "hit_mask"),
                                   cell_mask=mask)
                seen = res.hit_mask & before.hit_mask & (np.abs(before.depth - res.depth) <= 2 * h)
                # Only the analytic hits that are roots by the measure count (ga.poles.ray_hit_kinds,
                # as bench.poles): the others are counted apart, by the reason.
                origins, directions = small.rays()
                judged = ray_hit_kinds(tree, origins, directions, small.frame()[0], res.depth, seen,
                                       MEASURE_STEP * h)
                stats["truth_grows"] += int(np.count_nonzero(judged == HIT_GROWS))
                stats["truth_no_sign_change"] += int(np.count_nonzero(judged == HIT_NO_SIGN_CHANGE))
                seen &= judged == HIT_ROOT
                kept = after.hit_mask & (np.abs(after.depth - res.depth) <= 2 * h)
                stats["roots_lost"] += int((seen & ~kept).sum())
                stats["roots_seen"] += int(seen.sum())
                verified = dsr.render(volume, small, iso=0.0, method="linear", outputs=("depth", "hit_mask"),
                                      **keywords)
                kept = verified.hit_mask & (np.abs(verified.depth - res.depth) <= 2 * h)
                stats["roots_lost_verified"] += int((seen & ~kept).sum())
    except Exception as exc:  # the point of the command: report, do not stop
        failures.append((index, f"{type(exc).__name__}: {exc}", _postfix(tree, to_postfix)))


#: The pole figures ``workbench stress`` sums (see :func:`pole_summary`).
POLE_STATS = ("pole_trees", "pole_cells", "pole_hits_before", "pole_hits_after", "hits_before", "hits_after",
              "roots_lost", "roots_seen", "mask_s_with", "base_s_with", "mask_s_without", "trees_without",
              "points_without", "pole_hits_verified", "hits_verified", "roots_lost_verified", "verify_s_with",
              "render_s_with", "truth_grows", "truth_no_sign_change")


def pole_pixels(tree, res, volume, scale: float):
    """The measure's pole pixels of a render, (H, W) bool: hits with ``|f| > 1000 ×`` the scale and
    no root within ``±ga.poles.MEASURE_STEP`` cells along the ray (:func:`ga.poles.pole_hits`);
    ``bench.poles`` counts them so too."""
    import numpy as np

    from ga.poles import MEASURE_STEP, pole_hits

    hit = np.asarray(res.hit_mask)
    out = np.zeros(hit.shape, dtype=bool)
    if not hit.any():
        return out
    directions = res.camera.rays()[1]
    if res.rows is not None:
        directions = directions[res.rows[0]:res.rows[1]]
    out[hit] = pole_hits(tree, res.world_points()[hit], directions[hit], scale, MEASURE_STEP * volume.min_spacing)
    return out


def _pole_stats(stats, tree, volume, before, after, mask, voxelise_s, mask_s, render_s, scale):
    import numpy as np

    if mask is None:
        stats["trees_without"] += 1
        stats["mask_s_without"] += mask_s
        return
    stats["pole_trees"] += 1
    stats["pole_cells"] += int(np.count_nonzero(mask))
    for key, res in (("before", before), ("after", after)):
        stats[f"hits_{key}"] += int(res.hit_mask.sum())
        stats[f"pole_hits_{key}"] += int(pole_pixels(tree, res, volume, scale).sum())
    stats["mask_s_with"] += mask_s
    stats["base_s_with"] += voxelise_s + render_s


def _verified_stats(stats, tree, volume, res, scale):
    """The pole pixels of the render with per-hit verification (``pole_render_keywords``)."""
    stats["hits_verified"] += int(res.hit_mask.sum())
    stats["pole_hits_verified"] += int(pole_pixels(tree, res, volume, scale).sum())


def pole_summary(stats: dict) -> str:
    """One paragraph of pole figures from the sums of :func:`_check_trees`."""
    n_with, n_without = stats["pole_trees"], stats["trees_without"]
    lines = [
        f"poles: {n_with} trees with denominators ({stats['pole_cells']} pole cells); pole pixels of linear "
        f"before {stats['pole_hits_before']} of {stats['hits_before']} hits, after {stats['pole_hits_after']} "
        f"of {stats['hits_after']}; true-root pixels lost against the analytic renderer {stats['roots_lost']} "
        f"of {stats['roots_seen']} (analytic hits that are no root, not counted: {stats['truth_grows']} where |f| "
        f"grows towards the sign change – a pole –, {stats['truth_no_sign_change']} with no sign change within "
        f"±1e-4 h – tangent, or an isolated 0/0)",
        f"poles: mask cost {1e3 * stats['mask_s_with']:.0f} ms against voxelise + render "
        f"{1e3 * stats['base_s_with']:.0f} ms "
        f"({100.0 * stats['mask_s_with'] / max(stats['base_s_with'], 1e-12):.1f} %) for trees with denominators; "
        f"{1e6 * stats['mask_s_without'] / max(n_without, 1):.0f} µs per tree without ({n_without} trees)",
        f"poles, verified per hit (render_equation_task's linear): pole pixels {stats['pole_hits_verified']} of "
        f"{stats['hits_verified']} hits; true-root pixels lost {stats['roots_lost_verified']} of "
        f"{stats['roots_seen']}; the verified render {1e3 * stats['verify_s_with']:.0f} ms against the masked one "
        f"{1e3 * stats['render_s_with']:.0f} ms: "
        f"{100.0 * (stats['verify_s_with'] - stats['render_s_with']) / max(stats['base_s_with'], 1e-12):.1f} % "
        f"of voxelise + render",
    ]
    return "\n".join(lines)


def _full_scene():
    import dsr

    lights = (dsr.Light.directional((0.3, 0.2, -1.0), casts_shadows=True), dsr.Light.headlight())
    return dsr.Scene(lights=lights, samples=4)


def _postfix(tree, to_postfix) -> str:
    constants = tree.constants if tree.has_consistent_constants() else {}
    values = " ".join(f"{k}={v!r}" for k, v in constants.items())
    try:
        return f"{to_postfix(tree)}    {values}"
    except ValueError:
        return repr(tree)

