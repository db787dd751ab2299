"""``workbench demo``: the whole workflow in one go, with or without a screen.

1. a session starts from the classic library (``ga.library``), filled up with variations;
2. several generations are bred with a *scripted* ranking – in each generation the surfaces whose
   DSR image is neither empty nor swamped (those most of whose pixels are near a third covered)
   are chosen, best first, the way a person keeps the interesting ones;
3. each generation's contact sheet is written (numbered tiles, the ranking as badges);
4. for the favourite – the first choice of the last generation – the lineage picture, a
   DSR-vs-VTK side-by-side validation (:mod:`workbench.vtk.validate`) and its mesh (``.ply``), volume (``.vti``) and equation;
5. everything written is listed at the end.

With a display (or ``interactive=True``) the ``evolve`` window then opens on the same session.
Deterministic: the same seed gives the same files.
"""

from __future__ import annotations

import errno
import hashlib
import os
import sys
import time
from dataclasses import dataclass, field

import numpy as np

from ga.atomic import atomic_write_text
from ga.postfix import to_infix
from workbench.evolve.lineage import render_lineage
from workbench.evolve.session import Session, SessionParams
from workbench.vtk.validate import Source, validate, write_outputs

__all__ = ["run_demo", "DemoResult", "scripted_ranking"]


@dataclass
class DemoResult:
    """What the demo wrote (paths) and how long it took."""

    output: str
    session: str
    contact_sheets: list[str] = field(default_factory=list)
    lineage: str = ""
    validation: str = ""
    validation_metrics: dict = field(default_factory=dict)
    mesh: str = ""
    volume: str = ""
    equation: str = ""
    favourite: tuple[int, int] = (0, 0)
    seconds: float = 0.0

    def files(self) -> list[str]:
        out = [os.path.join(self.session, "session.json"), *self.contact_sheets, self.lineage, self.validation,
               self.mesh, self.volume, self.equation]
        return [p for p in out if p]


def scripted_ranking(tiles, k: int = 3, target: float = 0.3) -> list[int]:
    """A deterministic stand-in for a person's choice: ``k`` tiles, best first.

    The score of a tile is how close the fraction of its pixels showing surface is to ``target``
    (an empty frame or one filled edge to edge is rarely what a person picks); ties go to the
    lower index.  Tiles that failed to render are never chosen.
    """
    scores = []
    for t in tiles:
        if t.error:
            continue
        hit = getattr(t, "hit_mask", None)
        frac = float(np.mean(hit)) if hit is not None else float(np.mean(t.rgba[..., 3] > 0))
        if frac <= 0.0:
            continue
        scores.append((abs(frac - target), t.index))
    scores.sort()
    return [i for _, i in scores[:k]]


def _validation(individual, label: str, grid: int, size: int, out_dir: str) -> tuple[str, dict]:
    """DSR vs VTK (contour and volume mapper) side by side (:mod:`workbench.vtk.validate`).

    Returns the PNG's path and the DSR-vs-contour measures.
    """
    from workbench.render.generation import voxelise_individual

    volume = voxelise_individual(individual, grid)
    source = Source(label=label, volume=volume, iso=individual.iso, expr=individual.expr,
                    infix=to_infix(individual.expr), domain=individual.domain)
    result = validate(source, size=(size, size))
    paths = write_outputs(result, out_dir)
    m = result.metrics["dsr_vs_contour"]
    keys = ("iou", "depth_mean_h", "depth_p95_h", "normal_mean_deg", "ssim")
    return str(paths["png"]), {k: m[k] for k in keys} | {"passed": not result.failures}


def run_demo(output: str = "demo-output", *, generations: int = 4, population: int = 20, seed: int = 2026,
             grid: int = 40, tile: int = 200, choose: int = 3, log=print, progress: bool = True) -> DemoResult:
    """Run the demo workflow headless and write everything into ``output``.

    Parameters
    ----------
    output : str, default: "demo-output"
        Directory (created; files in it are replaced).  The session lives in ``output/session``.
    generations : int, default: 4
        Generations bred after the first.
    population : int, default: 20
        Surfaces per generation (a 4 × 5 contact sheet).
    seed : int, default: 2026
    grid, tile : int
        Voxels per axis and tile size in pixels.
    choose : int, default: 3
        Surfaces ranked per generation by :func:`scripted_ranking`.
    log : callable
        Where progress lines go (``print`` by default).

    Returns
    -------
    DemoResult
    """
    from workbench.evolve.gui import contact_sheet_path, export_individual
    from workbench.render.generation import render_generation, write_contact_sheet

    start = time.perf_counter()
    output = os.path.abspath(output)
    session_dir = os.path.join(output, "session")
    _refuse_foreign_session(session_dir)
    os.makedirs(session_dir, exist_ok=True)
    params = SessionParams(population=population, grid=grid, tile=tile)
    session = Session.from_library(seed=seed, params=params, directory=session_dir)
    result = DemoResult(output=output, session=session_dir)
    names = ", ".join(ind.name for ind in session.current.individuals if ind.name)
    log(f"session: {session_dir} (seed {seed}; library: {names})")

    def render_current():
        gen = session.current
        tiles = render_generation(gen.individuals, grid=grid, size=tile, progress=progress,
                                  desc=f"generation {gen.id}")
        return tiles

    tiles = render_current()
    for g in range(generations + 1):
        gen = session.current
        ranking = scripted_ranking(tiles, choose)
        if not ranking:
            raise RuntimeError(f"generation {gen.id}: no surface rendered; nothing to choose")
        session.set_ranking(ranking)
        _save(session, session_dir)
        path = contact_sheet_path(session, gen.id)
        os.makedirs(os.path.dirname(path), exist_ok=True)
        write_contact_sheet(path, tiles, badges={i: r + 1 for r, i in enumerate(ranking)},
                            title=f"generation {gen.id}" + (f" (bred from {gen.parent})" if gen.parent is not None else ""))
        result.contact_sheets.append(path)
        log(f"generation {gen.id}: chose {', '.join(str(i + 1) for i in ranking)} -> {path}")
        if g == generations:
            break
        session.breed()
        _save(session, session_dir)
        tiles = render_current()

    gen, index = session.current_id, session.current.ranking[0]
    session.toggle_favourite(index)
    _save(session, session_dir)
    result.favourite = (gen, index)
    favourite = session.individual(gen, index)

    log(f"favourite: generation {gen}, surface {index + 1} ({favourite.op or 'first generation'}): "
        f"f = {_shorten(to_infix(favourite.expr))}")
    result.lineage = render_lineage(session, gen, index, os.path.join(output, "favourite-lineage.png"))
    log(f"lineage: {result.lineage}")
    result.validation, result.validation_metrics = _validation(
        favourite, f"generation {gen}, surface {index + 1}", grid=60, size=320,
        out_dir=os.path.join(output, "favourite-validation"))
    log(f"validation: {result.validation} " + " ".join(
        f"{k}={v:.4g}" if not isinstance(v, bool) else f"{k}={v}" for k, v in result.validation_metrics.items()))
    paths = export_individual(session, gen, index, directory=os.path.join(output, "favourite"), grid=80)
    result.mesh, result.volume, result.equation = paths["mesh"], paths["volume"], paths["equation"]
    log(f"mesh: {result.mesh}\nvolume: {result.volume}\nequation: {result.equation}")
    # Contact sheets of an earlier, longer run would sit beside this run's and be taken for it.
    generations_dir = os.path.dirname(result.contact_sheets[0])
    for name in sorted(os.listdir(generations_dir)):
        path = os.path.join(generations_dir, name)
        if name.startswith("gen-") and name.endswith(".png") and path not in result.contact_sheets:
            os.unlink(path)
    _write_marker(session_dir)
    result.seconds = time.perf_counter() - start
    return result


#: Beside ``session.json``: the digest of the session the demo wrote.  A rerun replaces the
#: session only while it is still the demo's own – not after ``workbench evolve --session``
#: has bred on from it, which would otherwise be lost to a second ``workbench demo``.
DEMO_MARKER = ".written-by-demo"


def _digest(path: str) -> str:
    with open(path, "rb") as fh:
        return hashlib.sha256(fh.read()).hexdigest()


def _write_marker(session_dir: str, *digests: str) -> None:
    digests = digests or (_digest(os.path.join(session_dir, "session.json")),)
    atomic_write_text(os.path.join(session_dir, DEMO_MARKER), "".join(d + "\n" for d in digests))


def _save(session, session_dir: str) -> None:
    """Save the session with the marker always naming it, so that an interrupted demo (at any
    point, even between the two writes) leaves a directory the next demo may replace.

    The marker first names both the session on disk and the one about to be written, then
    only the new one.
    """
    path = os.path.join(session_dir, "session.json")
    new = hashlib.sha256(session.to_json().encode("utf-8")).hexdigest()
    old = _digest(path) if os.path.exists(path) else None
    _write_marker(session_dir, *([old] if old else []), new)
    session.autosave()
    _write_marker(session_dir, new)


def _refuse_foreign_session(session_dir: str) -> None:
    session_file = os.path.join(session_dir, "session.json")
    if not os.path.exists(session_file):
        return
    try:
        with open(os.path.join(session_dir, DEMO_MARKER)) as fh:
            mine = _digest(session_file) in fh.read().split()
    except FileNotFoundError:
        mine = False
    if not mine:
        raise FileExistsError(
            errno.EEXIST,
            "holds a session the demo did not write, or one bred on since (workbench evolve); "
            "the demo would replace it: choose another -o, or move the session away", session_dir)


def _shorten(text: str, n: int = 100) -> str:
    return text if len(text) <= n else text[: n - 3] + "..."


def has_display() -> bool:
    """True when a window can be opened: an X display that accepts a connection (or Wayland).

    ``DISPLAY`` alone is not enough – an ssh session may set it with no X server behind it, and
    VTK would then fail deep inside the first render – so on X the display is opened (and
    closed again) through Xlib.
    """
    if not sys.platform.startswith("linux"):
        return True
    display = os.environ.get("DISPLAY")
    if not display:
        return bool(os.environ.get("WAYLAND_DISPLAY"))
    try:
        import ctypes
        import ctypes.util

        xlib = ctypes.CDLL(ctypes.util.find_library("X11") or "libX11.so.6")
        xlib.XOpenDisplay.restype = ctypes.c_void_p
        xlib.XOpenDisplay.argtypes = [ctypes.c_char_p]
        xlib.XCloseDisplay.argtypes = [ctypes.c_void_p]
        handle = xlib.XOpenDisplay(display.encode())
    except (OSError, AttributeError):  # no Xlib: VTK could not open a window either
        return False
    if not handle:
        return False
    xlib.XCloseDisplay(handle)
    return True
