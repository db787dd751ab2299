"""The ancestry of a surface as a picture: thumbnails of its ancestors linked by the operations.

One row per generation, the surface itself at the bottom and its oldest ancestors at the top;
an arrow runs from every parent to its child, labelled with the operation that made the child
(mutation, crossover, blend, kept).  Drawn with matplotlib's Agg canvas – no window.

Examples
--------
>>> path = render_lineage(session, gen=3, index=0, path="lineage.png")   # doctest: +SKIP
"""

from __future__ import annotations

import os

import numpy as np

from workbench.evolve.session import Session, ancestry

__all__ = ["lineage_image", "write_lineage", "render_lineage", "describe_op"]

_OP_NAMES = {"m": "mutation", "c": "crossover", "b": "blend", "k": "kept", "n": "new random"}


def describe_op(op: str) -> str:
    """A breeder line in words: ``"c1,4"`` → ``"crossover c1,4"``, ``""`` → ``"first generation"``."""
    if not op:
        return "first generation"
    return f"{_OP_NAMES.get(op[0], op[0])} {op}" if len(op) > 1 else _OP_NAMES.get(op, op)


def _thumbnails(session: Session, nodes, size: int, tiles: dict | None):
    """RGB thumbnails (size × size) of every node, from the GUI's tile cache where possible."""
    from workbench.render.generation import composite, render_generation

    images: dict[tuple[int, int], np.ndarray] = {}
    missing = []
    for key in nodes:
        gen, index = key
        cached = (tiles or {}).get(gen)
        if cached is not None and index < len(cached) and cached[index] is not None:
            images[key] = _resize(composite(cached[index].rgba), size)
        else:
            missing.append(key)
    if missing:
        individuals = [session.individual(g, i) for g, i in missing]
        rendered = render_generation(individuals, grid=session.params.grid, size=size, progress=False)
        for key, tile in zip(missing, rendered):
            images[key] = composite(tile.rgba)
    return images


def _resize(rgb: np.ndarray, size: int) -> np.ndarray:
    if rgb.shape[:2] == (size, size):
        return rgb
    from PIL import Image

    return np.asarray(Image.fromarray(rgb).resize((size, size), Image.LANCZOS))


def lineage_image(session: Session, gen: int, index: int, *, thumb: int = 110, max_depth: int | None = 8,
                  tiles: dict | None = None, dpi: int = 100, return_layout: bool = False):
    """The ancestry of individual ``index`` of generation ``gen`` as an RGBA image.

    Parameters
    ----------
    session : Session
    gen, index : int
        The surface (generation id, 0-based index).
    thumb : int, default: 110
        Thumbnail size, pixels.
    max_depth : int or None, default: 8
        Generations of ancestors shown (None: all).
    tiles : dict, optional
        ``{generation id: [Tile, ...]}`` already rendered (the GUI's cache); others are rendered.

    return_layout : bool, default: False
        Also return ``{(generation, index): (x, y)}``, the pixel centre of every thumbnail.

    Returns
    -------
    image : ndarray, shape (H, W, 4), uint8
    layout : dict, only if ``return_layout``
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    nodes, links = ancestry(session, gen, index, max_depth=max_depth)
    levels: dict[int, list[tuple[int, int]]] = {}
    for node in nodes:
        levels.setdefault(node[0], []).append(node)
    for members in levels.values():
        members.sort(key=lambda n: n[1])
    order = sorted(levels, reverse=True)  # the surface (newest) at the bottom: row 0 is the top
    order.reverse()
    images = _thumbnails(session, nodes, thumb, tiles)

    cell_w, cell_h = thumb * 1.6, thumb * 1.9  # room for labels between rows
    widest = max(len(m) for m in levels.values())
    width_px = float(round(max(widest * cell_w, 3.2 * thumb)))
    _order_by_children(levels, order, links, width_px, cell_w)
    height_px = float(round(0.25 * thumb + (len(order) - 1) * cell_h + thumb + 48))
    fig = Figure(figsize=(width_px / dpi, height_px / dpi), dpi=dpi, facecolor=(0.09, 0.09, 0.11))
    FigureCanvasAgg(fig)
    ax = fig.add_axes((0, 0, 1, 1))
    ax.set_xlim(0, width_px)
    ax.set_ylim(height_px, 0)  # y down, in pixels
    ax.axis("off")

    centre: dict[tuple[int, int], tuple[float, float]] = {}
    for row, g in enumerate(order):
        members = levels[g]
        y = 0.25 * thumb + row * cell_h + thumb / 2
        span = len(members) * cell_w
        for k, node in enumerate(members):
            x = (width_px - span) / 2 + (k + 0.5) * cell_w
            centre[node] = (x, y)
            ax.imshow(images[node], extent=(x - thumb / 2, x + thumb / 2, y + thumb / 2, y - thumb / 2),
                      interpolation="nearest", zorder=2)
            ind = session.individual(*node)
            edge = (0.95, 0.62, 0.08) if node == (gen, index) else (0.5, 0.5, 0.55)
            ax.add_patch(_frame(x, y, thumb, edge))
            label = f"gen {node[0]} · #{node[1] + 1}"
            if ind.name:
                label += f"\n{ind.name}"
            ax.text(x, y + thumb / 2 + 3, label, ha="center", va="top", fontsize=8, color="white", zorder=3)
    for link in links:
        cx, cy = centre[link.child]
        label = describe_op(link.op)
        note = session.individual(*link.child).note
        if note and note not in ("kept",):
            label += f"\n{_shorten(note, 34)}"
        for k, parent in enumerate(link.parents):
            if parent not in centre:
                continue
            px, py = centre[parent]
            ax.annotate("", xy=(cx, cy - thumb / 2 - 2), xytext=(px, py + thumb / 2 + 26),
                        arrowprops=dict(arrowstyle="->", color=(0.75, 0.75, 0.8), lw=1.2), zorder=1)
            if len(link.parents) == 2:
                role = ("tree", "subtree")[k] if link.op.startswith("c") else f"parent {k + 1}"
                mx, my = px + 0.3 * (cx - px), py + thumb / 2 + 26 + 0.3 * (cy - py - thumb - 28)
                ax.text(mx, my, role, fontsize=7, color=(0.7, 0.8, 1.0), ha="center", zorder=3)
        ax.text(cx, cy - thumb / 2 - 6, label, ha="center", va="bottom", fontsize=8,
                color=(1.0, 0.85, 0.5), zorder=3,
                bbox=dict(boxstyle="round,pad=0.2", fc=(0.15, 0.15, 0.2), ec="none"))
    child = session.individual(gen, index)
    ax.text(6, 6, f"lineage of generation {gen}, surface {index + 1}"
            + (f" ({describe_op(child.op)})" if child.op else ""), fontsize=9, color="white", va="top")
    fig.canvas.draw()
    image = np.asarray(fig.canvas.buffer_rgba()).copy()
    return (image, centre) if return_layout else image


def _order_by_children(levels, order, links, width_px: float, cell_w: float) -> None:
    """Sort each row, from the bottom up, by the mean x of its members' children (barycentre).

    Sorted by surface number alone, a parent on the left of its row often had its child on the
    right of the row below, and the links crossed.  Ties keep the number order.
    """
    kids: dict = {}
    for link in links:
        for parent in link.parents:
            kids.setdefault(parent, []).append(link.child)
    x_of: dict = {}
    for g in reversed(order):  # the bottom row first: its x are known when the row above sorts
        members = levels[g]
        def key(node):
            xs = [x_of[c] for c in kids.get(node, ()) if c in x_of]
            return (sum(xs) / len(xs) if xs else float("inf"), node[1])
        members.sort(key=key)
        span = len(members) * cell_w
        for k, node in enumerate(members):
            x_of[node] = (width_px - span) / 2 + (k + 0.5) * cell_w


def _shorten(text: str, n: int) -> str:
    return text if len(text) <= n else text[: n - 1] + "\u2026"


def _frame(x, y, size, colour):
    from matplotlib.patches import Rectangle

    return Rectangle((x - size / 2, y - size / 2), size, size, fill=False, ec=colour, lw=2, zorder=3)


def write_lineage(path, image: np.ndarray) -> str:
    """Write a lineage image to ``path`` (PNG, atomically; directories are created)."""
    from workbench.render.generation import write_png

    directory = os.path.dirname(os.path.abspath(path))
    os.makedirs(directory, exist_ok=True)
    return write_png(path, image)


def render_lineage(session: Session, gen: int, index: int, path, **kwargs) -> str:
    """:func:`lineage_image` written to ``path``; returns the path."""
    return write_lineage(path, lineage_image(session, gen, index, **kwargs))
