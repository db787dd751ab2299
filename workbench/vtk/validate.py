"""Side-by-side validation of DSR against VTK: one surface, one camera, three renderers.

:func:`validate` renders the iso-surface with

1. ``dsr.render`` (the renderer under test),
2. VTK's flying-edges contour drawn as polygons (:func:`workbench.vtk.renderers.render_contour`),
3. VTK's GPU ray caster in iso-surface mode (:func:`workbench.vtk.renderers.render_volume_mapper`),

compares DSR with each reference (:func:`workbench.imaging.metrics.compare`), and checks the result
against :class:`Thresholds`.  :func:`write_outputs` writes the side-by-side PNG, ``report.json``
and ``report.md``.

Default thresholds
------------------
Measured with DSR ``linear`` and ``exact`` on the library's torus, heart, sphere and hyperboloid
and four seeded offspring of torus × heart, from 20³ to 120³ at 200×200 (and the torus and heart
at 500×500; ``tests/workbench/test_agreement.py`` keeps the figures), then loosened so that an
honest DSR passes everywhere and a wrong one does not:

============================  ========  ==================================================
measure                       default   worst honest value seen / what fails
============================  ========  ==================================================
silhouette IoU, at least      0.98      0.988 (a torus mutant at 20³); τ shifted ~1 h: 0.93
mean depth difference, ≤      0.25 h    0.13 h (same mutant; the heart at 20³: 0.09 h)
95th pct depth difference, ≤  1.0 h     0.38 h
mean normal angle, ≤          6°        4.4° (same mutant; the heart at 20³: 1.5°)
SSIM, at least                0.90      0.975
============================  ========  ==================================================

The same thresholds are applied to DSR vs the contour and DSR vs the volume mapper.
"""

from __future__ import annotations

import errno
import io
import json
import math
import os
import textwrap
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

import dsr
from ga import compile_expr, library, to_infix
from ga.atomic import atomic_write_bytes, atomic_write_text
from workbench.errors import WorkbenchError
from workbench.imaging.metrics import METRIC_KEYS, compare, difference_maps, shaded_rgb
from workbench.render import dsr_method_keywords, volume_pole_mask, voxelise_expr
from workbench.vtk.renderers import pole_pixel_mask, pole_pixels, render_contour, render_volume_mapper
from workbench.vtk.volume_io import is_volume_path, load_volume

__all__ = [
    "Thresholds",
    "Source",
    "ValidationResult",
    "resolve_source",
    "validate",
    "write_outputs",
    "side_by_side_figure",
]


@dataclass(frozen=True)
class Thresholds:
    """Pass/fail limits of one comparison (see the module table for how they were chosen)."""

    min_iou: float = 0.98
    max_depth_mean_h: float = 0.25
    max_depth_p95_h: float = 1.0
    max_normal_mean_deg: float = 6.0
    min_ssim: float = 0.90

    def failures(self, metrics: dict, label: str) -> list[str]:
        """Human-readable list of the limits ``metrics`` breaks (NaN counts as breaking)."""
        checks = [
            ("iou", ">=", self.min_iou),
            ("depth_mean_h", "<=", self.max_depth_mean_h),
            ("depth_p95_h", "<=", self.max_depth_p95_h),
            ("normal_mean_deg", "<=", self.max_normal_mean_deg),
            ("ssim", ">=", self.min_ssim),
        ]
        out = []
        for key, op, limit in checks:
            value = metrics.get(key, math.nan)
            ok = (value >= limit) if op == ">=" else (value <= limit)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and ok):
                out.append(f"{label}: {key} = {value:.4g}, needs {op} {limit:g}")
        return out


@dataclass
class Source:
    """What is validated: a volume, its iso value, and where it came from."""

    label: str
    volume: object
    iso: float
    expr: object | None = None
    infix: str | None = None
    domain: object | None = None
    #: Pole cells of ``volume`` (:func:`ga.poles.pole_mask`), None for a volume file or a tree
    #: without denominators.  DSR and the contour leave them out; the volume mapper cannot, and
    #: the report counts what it draws there.
    cell_mask: object | None = None


def _library(name: str):
    """``(expr, domain, iso)`` of a ``ga.library`` surface, or None for an unknown name."""
    try:
        surface = library.get(name)
    except LookupError:
        return None
    return surface.expr, surface.domain, float(surface.iso)


def resolve_source(source: str, *, grid=None, iso=None, index: int = 1, numbering: str = "auto") -> Source:
    """Turn a ``SOURCE`` argument into a :class:`Source`.

    Parameters
    ----------
    source : str
        A volume file (any :data:`workbench.vtk.volume_io.VOLUME_EXTENSIONS`; needs ``iso``), an
        equation-renderer or breeder file (equation ``index``, 1-based), or a library name.
    grid : int or (3,) int, optional
        Voxel grid for equations; default the file's grid line, else 60.
    iso : float, optional
        Iso value; default the library's (0 for files).  Required for a volume file.
    index : int, default: 1
    numbering : {"file", "equation", "auto"}, default: "auto"
        How an equation file's constant names are read (:data:`ga.files.NUMBERINGS`).

    Raises
    ------
    workbench.cli.WorkbenchError
        Unknown SOURCE, a volume without ``iso``, an index out of range.
    ga.errors.FormatError
        A malformed equation or volume file.
    """
    if iso is not None and not math.isfinite(float(iso)):
        raise WorkbenchError(f"--iso must be a finite number, got {iso}")
    path = Path(source)
    if path.exists():
        if is_volume_path(path):
            if iso is None:
                raise WorkbenchError(f"{source}: a volume file needs --iso (the surface's value)")
            volume = load_volume(path)
            return Source(label=path.name, volume=volume, iso=float(iso))
        from ga.files import read_file

        parsed = read_file(path, numbering=numbering)
        n = len(parsed.equations)
        if not 1 <= index <= n:
            raise WorkbenchError(f"{source}: --index {index} out of range; the file has {n} equations")
        expr = parsed.equations[index - 1]
        domain = parsed.domain_of(index - 1) or dsr.DEFAULT_DOMAIN
        if grid is None:
            grid = getattr(parsed, "grid", None) or 60
        volume = voxelise_expr(expr, grid, domain)
        iso = 0.0 if iso is None else float(iso)
        return Source(label=f"{path.name}#{index}", volume=volume, iso=iso, expr=expr, infix=to_infix(expr),
                      domain=domain, cell_mask=volume_pole_mask(expr, volume, iso))
    found = _library(source)
    if found is None and (os.sep in source or "/" in source or path.suffix):
        # A path, not a surface name: "no such file" helps more than the library's names.
        raise FileNotFoundError(errno.ENOENT, "no such file", source)
    if found is None:
        import difflib

        from ga import library

        close = difflib.get_close_matches(source, list(library.LIBRARY), n=1)
        if close:
            raise WorkbenchError(f"unknown SOURCE {source!r}: not a file and not a library surface; "
                           f"did you mean {close[0]!r}?")
        raise WorkbenchError(f"unknown SOURCE {source!r}: not a file and not a library surface "
                       f"({', '.join(library.LIBRARY)})")
    expr, domain, lib_iso = found
    domain = domain or dsr.DEFAULT_DOMAIN
    volume = voxelise_expr(expr, 60 if grid is None else grid, domain)
    iso = lib_iso if iso is None else float(iso)
    return Source(label=source, volume=volume, iso=iso, expr=expr, infix=to_infix(expr), domain=domain,
                  cell_mask=volume_pole_mask(expr, volume, iso))


#: Characters of 11 pt text across the 16-inch figure, with a margin (about 170 fit).
_TITLE_COLUMNS = 160


def verdict_text(failures, columns: int = _TITLE_COLUMNS, max_lines: int = 3) -> str:
    """The figure's verdict: "PASS", or the failures wrapped to ``columns``, at most ``max_lines``.

    A longer list is cut and points to report.md, which has all of it (one line of ten failures
    ran off both edges of the figure).
    """
    if not failures:
        return "PASS"
    lines = textwrap.wrap(f"FAIL ({len(failures)}): " + "; ".join(failures), columns)
    if len(lines) > max_lines:
        tail = " ... (all in report.md)"
        lines = lines[:max_lines]
        lines[-1] = lines[-1][: columns - len(tail)] + tail
    return "\n".join(lines)


@dataclass
class ValidationResult:
    """Everything :func:`validate` measured."""

    source: Source
    camera: object
    method: str
    renders: dict
    metrics: dict
    thresholds: Thresholds
    failures: list = field(default_factory=list)
    timings: dict = field(default_factory=dict)
    dsr_iso_offset: float = 0.0
    #: ``pole_cells``, ``triangles_dropped`` and ``pixels`` (hit pixels in pole cells per renderer).
    poles: dict = field(default_factory=dict)

    @property
    def passed(self) -> bool:
        return not self.failures


def validate(
    source: Source,
    *,
    size=(500, 500),
    method: str = "linear",
    thresholds: Thresholds = Thresholds(),
    camera=None,
    scene=None,
    dsr_iso_offset: float = 0.0,
    sample_distance=None,
) -> ValidationResult:
    """Render ``source`` three ways and compare.

    Parameters
    ----------
    source : Source
    size : (width, height), default: (500, 500)
    method : one of ``workbench.render.METHODS``, default: "linear"
        DSR's hit method (``"refine"`` needs ``source.expr``).
    thresholds : Thresholds
    camera : dsr.Camera, optional
        Default ``dsr.auto_camera`` framing the surface.
    scene : dsr.Scene, optional
        Lights and material for all three (shadows are switched off: VTK cannot match them).
    dsr_iso_offset : float, default: 0.0
        Debugging: added to τ for DSR only, to check that a wrong DSR fails validation.
    sample_distance : float, optional
        Step of the VTK volume mapper (default ``DEFAULT_SAMPLE_DISTANCE · h``).
    """
    volume, iso = source.volume, source.iso
    if camera is None:
        camera = dsr.auto_camera(volume, iso, width=int(size[0]), height=int(size[1]))
    if scene is not None and scene.casts_shadows:
        from dataclasses import replace

        scene = replace(scene, lights=tuple(replace(l, casts_shadows=False) for l in scene.lights))
    timings = {}
    t = time.perf_counter()
    mask = source.cell_mask
    ours = dsr.render(volume, camera, scene, iso=iso + float(dsr_iso_offset), cell_mask=mask,
                      **dsr_method_keywords(method, source.expr))
    timings["dsr"] = time.perf_counter() - t
    t = time.perf_counter()
    contour = render_contour(volume, camera, iso, scene, cell_mask=mask)
    timings["vtk_contour"] = time.perf_counter() - t
    t = time.perf_counter()
    mapper = render_volume_mapper(volume, camera, iso, scene, sample_distance=sample_distance)
    timings["vtk_volume_mapper"] = time.perf_counter() - t
    poles = {
        "pole_cells": 0 if mask is None else int(np.count_nonzero(mask)),
        "triangles_dropped": int(contour.counters.get("triangles_dropped", 0)),
        # Hit pixels in pole cells: 0 for DSR and the contour by construction (checked, not
        # assumed); the volume mapper cannot leave cells out, so its count is the marked ones.
        "pixels": {name: pole_pixels(r, camera, volume, mask)
                   for name, r in (("dsr", ours), ("contour", contour), ("volume_mapper", mapper))},
    }
    h = volume.spacing
    bg = tuple(int(round(255 * c)) for c in (scene or dsr.Scene()).background[:3])
    # Like with like: the pixels where the volume mapper stopped in a pole cell (it cannot leave
    # cells out) are taken out of the comparisons with it, from both images.
    where = pole_pixel_mask(mapper, camera, volume, mask)
    mapper_cmp = _without(mapper, where, bg)
    metrics = {
        "dsr_vs_contour": compare(ours, contour, h, background=bg),
        "dsr_vs_volume_mapper": compare(_without(ours, where, bg), mapper_cmp, h, background=bg),
        "contour_vs_volume_mapper": compare(_without(contour, where, bg), mapper_cmp, h, background=bg),
    }
    if not (ours.hit_mask.any() or contour.hit_mask.any() or mapper.hit_mask.any()):
        # Nothing to compare is not agreement: most likely τ lies outside the data's range.
        lo, hi = float(np.nanmin(volume.values)), float(np.nanmax(volume.values))
        failures = [f"no surface at τ = {iso:g} in any rendering (values span [{lo:.4g}, {hi:.4g}])"]
    else:
        failures = thresholds.failures(metrics["dsr_vs_contour"], "DSR vs VTK contour")
        failures += thresholds.failures(metrics["dsr_vs_volume_mapper"], "DSR vs VTK volume mapper")
    return ValidationResult(
        source=source, camera=camera, method=method,
        renders={"dsr": ours, "contour": contour, "volume_mapper": mapper},
        metrics=metrics, thresholds=thresholds, failures=failures, timings=timings,
        dsr_iso_offset=float(dsr_iso_offset), poles=poles,
    )


def _without(result, pixels, background):
    """A render's fields with ``pixels`` (H, W bool) turned into background, for comparisons."""
    from types import SimpleNamespace

    if not pixels.any():
        return result
    rgba = np.array(result.rgba)
    rgba[pixels, :3] = background
    depth = np.array(result.depth)
    depth[pixels] = np.nan
    normals = None if result.normals is None else np.array(result.normals)
    if normals is not None:
        normals[pixels] = np.nan
    return SimpleNamespace(rgba=rgba, depth=depth, normals=normals, hit_mask=result.hit_mask & ~pixels)


# -- outputs -------------------------------------------------------------------------------------
def _caption(m: dict) -> str:
    return (f"IoU {m['iou']:.4f} (only DSR {m['only_a']}, only VTK {m['only_b']})\n"
            f"depth mean {m['depth_mean_h']:.3f} h, p95 {m['depth_p95_h']:.3f} h, "
            f"max {m['depth_max_h']:.2f} h\n"
            f"normal mean {m['normal_mean_deg']:.2f}°, p95 {m['normal_p95_deg']:.2f}°\n"
            f"SSIM {m['ssim']:.4f}, PSNR {m['psnr']:.1f} dB")


def side_by_side_figure(result: ValidationResult) -> bytes:
    """The PNG: DSR | VTK contour | VTK volume mapper on top, difference maps below."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    from matplotlib.figure import Figure

    r = result.renders
    h = result.source.volume.spacing
    cmp_c = result.metrics["dsr_vs_contour"]
    cmp_v = result.metrics["dsr_vs_volume_mapper"]
    maps_c = difference_maps(r["dsr"], r["contour"], h)
    maps_v = difference_maps(r["dsr"], r["volume_mapper"], h)

    fig = Figure(figsize=(16, 9.6), dpi=100, layout="constrained")
    axes = fig.subplots(2, 4)
    title = f"{result.source.label}   grid {result.source.volume.shape}   τ = {result.source.iso:g}   " \
            f"DSR method {result.method}   {result.camera.width}×{result.camera.height}"
    if result.dsr_iso_offset:
        title += f"   (DSR τ offset {result.dsr_iso_offset:g}: debugging)"
    verdict = verdict_text(result.failures)
    title = "\n".join(textwrap.wrap(title, _TITLE_COLUMNS))
    fig.suptitle(f"{title}\n{verdict}", fontsize=11, color="black" if result.passed else "red")
    bg = (0, 0, 0)
    tiles = [
        ("DSR (dsr.render)", r["dsr"]),
        ("VTK flying-edges contour", r["contour"]),
        (f"VTK GPU volume mapper (iso, step {r['volume_mapper'].counters['sample_distance']:.3g})",
         r["volume_mapper"]),
    ]
    for ax, (name, res) in zip(axes[0, :3], tiles):
        ax.imshow(shaded_rgb(res.rgba, bg), interpolation="nearest")
        ax.set_title(name, fontsize=10)
    ax = axes[0, 3]
    im = ax.imshow(maps_c["colour"], cmap="magma", vmin=0, vmax=max(1.0, float(np.nanmax(maps_c["colour"]))))
    ax.set_title("|DSR − contour| shaded colour", fontsize=10)
    ax.set_xlabel(f"SSIM {cmp_c['ssim']:.4f}, PSNR {cmp_c['psnr']:.1f} dB", fontsize=9)
    fig.colorbar(im, ax=ax, shrink=0.8, label="grey levels")

    def depth_panel(ax, maps, m, who):
        d = maps["depth_h"]
        lim = float(np.nanpercentile(np.abs(d), 99.5)) if np.isfinite(d).any() else 1.0
        lim = max(lim, 1e-3)
        im = ax.imshow(d, cmap="RdBu_r", vmin=-lim, vmax=lim, interpolation="nearest")
        ax.set_title(f"depth DSR − {who} (units of h)", fontsize=10)
        fig.colorbar(im, ax=ax, shrink=0.8, label="h")
        ax.set_xlabel(_caption(m), fontsize=8)

    depth_panel(axes[1, 0], maps_c, cmp_c, "contour")
    ax = axes[1, 1]
    ang = maps_c["normal_deg"]
    top = float(np.nanpercentile(ang, 99)) if np.isfinite(ang).any() else 1.0
    im = ax.imshow(ang, cmap="viridis", vmin=0, vmax=max(top, 0.1), interpolation="nearest")
    ax.set_title("normal angle DSR vs contour (degrees)", fontsize=10)
    fig.colorbar(im, ax=ax, shrink=0.8, label="degrees")
    ax.set_xlabel(f"mean {cmp_c['normal_mean_deg']:.2f}°, p95 {cmp_c['normal_p95_deg']:.2f}°", fontsize=9)
    ax = axes[1, 2]
    from matplotlib.colors import ListedColormap

    sil = ListedColormap(["black", "red", "deepskyblue", "0.75"])
    im = ax.imshow(maps_c["silhouette"], cmap=sil, vmin=-0.5, vmax=3.5, interpolation="nearest")
    ax.set_title("silhouettes: red only DSR, blue only contour", fontsize=10)
    cb = fig.colorbar(im, ax=ax, shrink=0.8, ticks=[0, 1, 2, 3])
    cb.ax.set_yticklabels(["none", "DSR", "contour", "both"])
    ax.set_xlabel(f"IoU {cmp_c['iou']:.4f}: {cmp_c['only_a']} px only DSR, {cmp_c['only_b']} only contour",
                  fontsize=9)
    depth_panel(axes[1, 3], maps_v, cmp_v, "volume mapper")
    for ax in axes.ravel():
        ax.set_xticks([])
        ax.set_yticks([])
    buf = io.BytesIO()
    fig.savefig(buf, format="png")
    return buf.getvalue()


def _jsonable(value):
    if isinstance(value, float):
        return value if math.isfinite(value) else str(value)  # JSON has no inf/nan
    if isinstance(value, dict):
        return {k: _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    if isinstance(value, np.generic):
        return _jsonable(value.item())
    return value


def report_dict(result: ValidationResult) -> dict:
    cam = result.camera
    vol = result.source.volume
    return _jsonable({
        "source": result.source.label,
        "equation": result.source.infix,
        "iso": result.source.iso,
        "grid": list(vol.shape),
        "spacing": list(vol.spacing),
        "origin": list(vol.origin),
        "dsr_method": result.method,
        "dsr_iso_offset": result.dsr_iso_offset,
        "image": [cam.width, cam.height],
        "camera": {
            "position": list(cam.position), "focal_point": list(cam.focal_point),
            "view_up": list(cam.view_up), "view_angle": cam.view_angle,
            "parallel_projection": cam.parallel_projection, "parallel_scale": cam.parallel_scale,
        },
        "vtk_volume_mapper_sample_distance": result.renders["volume_mapper"].counters["sample_distance"],
        "thresholds": asdict(result.thresholds),
        "metrics": result.metrics,
        "timings_s": result.timings,
        "poles": result.poles,
        "passed": result.passed,
        "failures": result.failures,
    })


def report_markdown(result: ValidationResult, png_name: str) -> str:
    d = report_dict(result)
    lines = [
        f"# Validation of DSR against VTK: {d['source']}",
        "",
        f"**{'PASS' if result.passed else 'FAIL'}**" + ("" if result.passed else ": " + "; ".join(result.failures)),
        "",
        f"- equation: `{d['equation']}`" if d["equation"] else "- volume file",
        f"- grid {tuple(d['grid'])}, spacing h = {min(d['spacing']):.4g}, τ = {d['iso']:g}",
        f"- image {d['image'][0]}×{d['image'][1]}, DSR method `{d['dsr_method']}`"
        + (f", DSR τ offset {d['dsr_iso_offset']:g} (debugging)" if d["dsr_iso_offset"] else ""),
        f"- VTK volume mapper sample distance {d['vtk_volume_mapper_sample_distance']:.4g}",
        "",
        f"![side by side]({png_name})",
        "",
        "| measure | DSR vs contour | DSR vs volume mapper | contour vs volume mapper |",
        "|---|---|---|---|",
    ]

    for key in METRIC_KEYS:
        row = [d["metrics"][k][key] for k in ("dsr_vs_contour", "dsr_vs_volume_mapper", "contour_vs_volume_mapper")]
        fmt = lambda v: f"{v:.4g}" if isinstance(v, float) else str(v)  # noqa: E731
        lines.append(f"| {key} | " + " | ".join(fmt(v) for v in row) + " |")
    t = d["thresholds"]
    lines += [
        "",
        "Thresholds (applied to both DSR comparisons): "
        f"IoU ≥ {t['min_iou']}, mean depth ≤ {t['max_depth_mean_h']} h, "
        f"p95 depth ≤ {t['max_depth_p95_h']} h, mean normal angle ≤ {t['max_normal_mean_deg']}°, "
        f"SSIM ≥ {t['min_ssim']}.",
        "",
        "Timings: " + ", ".join(f"{k} {v:.2f} s" for k, v in d["timings_s"].items()),
        "",
    ]
    p = d.get("poles") or {}
    if p.get("pole_cells"):
        px = p["pixels"]
        lines += [
            f"Poles (ga.poles): {p['pole_cells']} pole cells, left out by DSR and the contour "
            f"({p['triangles_dropped']} triangles dropped); hit pixels in pole cells: DSR {px['dsr']}, "
            f"contour {px['contour']}, volume mapper {px['volume_mapper']} (it cannot leave cells out).",
            "",
        ]
    return "\n".join(lines)


def write_outputs(result: ValidationResult, out_dir) -> dict:
    """Write ``validate.png``, ``report.json`` and ``report.md`` into ``out_dir`` (atomically).

    Returns
    -------
    dict
        ``{"png": path, "json": path, "md": path}``.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = {"png": out / "validate.png", "json": out / "report.json", "md": out / "report.md"}
    atomic_write_bytes(paths["png"], side_by_side_figure(result))
    atomic_write_text(paths["json"], json.dumps(report_dict(result), indent=2) + "\n")
    atomic_write_text(paths["md"], report_markdown(result, paths["png"].name))
    return paths
