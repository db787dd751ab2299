"""The paper's *equation renderer*: every equation of a file rendered into one numbered sheet.

``workbench render FILE -o OUT.png`` and ``workbench atlas`` (which re-renders its sheets' files)
come here: the file's equations become :class:`~workbench.render.tasks.EquationTask` s, the
executor renders them (:meth:`~workbench.render.executors.Executor.render_equations`) and
:func:`workbench.imaging.sheets.contact_sheet` tiles them in the file's layout, numbered from 1,
failures marked, surfaces that miss the picture noted ("no surface").

Everything here and below it is NumPy, numba and Pillow – no VTK, no PyVista, no matplotlib – so
that rendering an equation file starts fast and works where no OpenGL exists.

See Also
--------
ga.files.read_equation_file : the file format (the paper's, plus ``domain`` lines).
workbench.imaging.sheets.contact_sheet : the layout and labels.

References
----------
.. [1] M. W. Jones, *Direct Surface Rendering of General and Genetically Bred Implicit
   Surfaces*, section 4 (the equation renderer).

Examples
--------
>>> from workbench.render.sheet import render_equations_sheet
>>> from workbench.render.tasks import RenderSettings
>>> sheet = render_equations_sheet([("xx*yy*+zz*+a1-", {"a1": 100.0})], RenderSettings(size=32, grid=12))
>>> sheet.image.shape, sheet.errors
((32, 32, 3), [])
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Sequence

import numpy as np

from workbench.imaging.png import encode_png
from workbench.imaging.sheets import contact_sheet
from workbench.render.executors import LocalExecutor
from workbench.render.tasks import EquationTask, RenderSettings, TaskError, TileResult

__all__ = [
    "SheetResult",
    "render_equations_sheet",
    "render_equation_file",
    "load_equation_file",
    "equation_file_tasks",
    "fitted_layout",
]


# =============================================================================================
# Equation files → sheets
# =============================================================================================
def load_equation_file(path, numbering: str = "file"):
    """Read an equation-renderer file (``ga.files.read_equation_file``).

    Returns
    -------
    ga.files.EquationFile
        ``grid``, ``layout`` (rows, columns), ``equations``, ``domain`` and per-equation
        ``domains``.

    Raises
    ------
    ga.errors.FormatError
        ``path:line:col: message`` for a bad file.
    """
    from ga.files import read_equation_file

    return read_equation_file(path, numbering=numbering)  # ga.files.NUMBERINGS


def equation_file_tasks(eqfile, domain=None) -> list:
    """The file's equations as :class:`~workbench.render.tasks.EquationTask` s, numbered ``#1…``.

    Each task carries the domain that applies to it (its own ``domain`` line, else the file's,
    else none – then the batch's settings decide); ``domain`` overrides them all.
    """
    tasks = []
    for i, expr in enumerate(eqfile.equations):
        own = domain if domain is not None else eqfile.domain_of(i)
        tasks.append(EquationTask.from_expr(expr, label=f"#{i + 1}", domain=own))
    return tasks


@dataclass(frozen=True, eq=False)
class SheetResult:
    """A rendered sheet and what went into it.

    Attributes
    ----------
    image : ndarray (H, W, 3) uint8
        The contact sheet.
    tiles : list of TileResult or TaskError
        Per equation, in file order.
    layout : (rows, cols)
    """

    image: np.ndarray
    tiles: list = field(default_factory=list)
    layout: tuple[int, int] = (1, 1)

    @property
    def errors(self) -> list:
        return [t for t in self.tiles if isinstance(t, TaskError)]

    def png(self) -> bytes:
        return encode_png(self.image)


def render_equations_sheet(
    equations: Sequence,
    settings=None,
    layout: tuple[int, int] | None = None,
    *,
    executor=None,
    progress=None,
    numbers: bool = True,
) -> SheetResult:
    """Render equations through ``executor`` and tile them.

    Parameters
    ----------
    equations : sequence
        Anything :func:`workbench.render.tasks.as_task` accepts (``ga.Expr``, postfix text, …).
    settings : RenderSettings, optional
        Per-tile settings (size is the size of one tile).
    layout : (rows, cols), optional
        See :func:`contact_sheet`.
    executor : Executor, optional
        Default: a :class:`~workbench.render.executors.LocalExecutor`, closed afterwards.
    progress : tqdm-like or callable, optional
        Advanced once per rendered equation.
    """
    settings = settings or RenderSettings()
    own = executor is None
    executor = executor or LocalExecutor()
    try:
        results = executor.render_equations(equations, settings, progress=progress)
    finally:
        if own:
            executor.close()
    images = [r.rgba if isinstance(r, TileResult) else None for r in results]
    notes = {i: "no surface" for i, r in enumerate(results) if isinstance(r, TileResult) and r.hits == 0}
    layout = fitted_layout(layout, len(images)) if layout else None
    sheet = contact_sheet(images, layout, tile_size=settings.size, numbers=numbers, notes=notes)
    return SheetResult(sheet, results, layout or (0, 0))


def fitted_layout(layout: tuple[int, int], count: int) -> tuple[int, int]:
    """The file's ``(rows, cols)`` layout shrunk to the rows (and columns) ``count`` tiles use.

    The paper's renderer file names a 10×10 display for a file that prints one equation: the
    layout is the most a sheet shows, not a sheet of empty tiles.  A layout too small for
    ``count`` is returned as it is (``contact_sheet`` says so).
    """
    rows, cols = (int(v) for v in layout)
    if count < 1 or count > rows * cols:
        return rows, cols
    cols = min(cols, count)
    return -(-count // cols), cols


def render_equation_file(path, settings=None, *, executor=None, progress=None, grid=None,
                         domain=None, numbers: bool = True) -> SheetResult:
    """Render every equation of an equation-renderer file into one sheet in the file's layout.

    Parameters
    ----------
    path : str or path-like
    settings : RenderSettings, optional
        Per-tile settings; its ``grid`` is replaced by the file's (or by ``grid``).
    grid : int or (nx, ny, nz), optional
        Overrides the file's grid line.
    domain : box, optional
        Overrides the file's domain lines (file-wide and per equation).
    executor, progress, numbers
        As for :func:`render_equations_sheet`.
    """
    from dataclasses import replace

    f = load_equation_file(path)
    settings = replace(settings or RenderSettings(), grid=grid if grid is not None else f.grid)
    return render_equations_sheet(equation_file_tasks(f, domain), settings, f.layout,
                                  executor=executor, progress=progress, numbers=numbers)
