"""Headless rendering: one task type, one result type, the executors that map them.

Every bulk render of the workbench – the ``evolve`` window's generations, ``workbench render``,
``atlas``, ``accuracy``, the demo, lineage thumbnails – goes through the same pipeline:

* :mod:`workbench.render.tasks` – :class:`RenderSettings`, :class:`EquationTask` (postfix text on
  the wire), :class:`TileResult` (PNG when it travels, decoded lazily), :class:`TaskError`, the
  one camera framer (:func:`fit_camera`), the one scene builder (:func:`make_scene`), the render
  functions and the one error-capture path (:func:`run_task`);
* :mod:`workbench.render.executors` – :class:`Executor`: :class:`LocalExecutor` (threads) or
  :class:`DaskExecutor` (a cluster), chosen by :func:`get_executor`, used only through the
  interface;
* :mod:`workbench.render.generation` – a generation of bred individuals as tasks and tiles;
* :mod:`workbench.render.sheet` – an equation file as one contact sheet.

The package imports NumPy at import time only (numba, dsr and Pillow when something is
rendered or encoded); it never imports VTK, PyVista or matplotlib.

See Also
--------
dsr.render : the ray caster every task calls.
workbench.imaging : PNG, text and contact sheets.
"""

from workbench.render.executors import ENV_SCHEDULER, DaskExecutor, Executor, LocalExecutor, get_executor
from workbench.render.generation import (
    BACKGROUND,
    composite,
    generation_settings,
    generation_tasks,
    render_generation,
    render_individual,
    tile_note,
    voxelise_individual,
    write_contact_sheet,
)
from workbench.render.sheet import (
    SheetResult,
    equation_file_tasks,
    fitted_layout,
    load_equation_file,
    render_equation_file,
    render_equations_sheet,
)
from workbench.render.tasks import (
    ENVIRONMENTAL_ERRORS,
    METHODS,
    TASK_METHODS,
    dsr_method_keywords,
    refine_inputs,
    EquationTask,
    RenderSettings,
    TaskError,
    TileResult,
    analytic_gradient,
    analytic_keywords,
    as_task,
    fit_camera,
    surface_bounds,
    volume_pole_mask,
    volume_pole_kinds,
    pole_render_keywords,
    kernel_guard,
    key_light_direction,
    make_scene,
    one_line,
    render_analytic_task,
    render_band_task,
    render_equation_task,
    render_view_task,
    render_volume_tile,
    row_bands,
    run_task,
    voxelise_task,
    voxelise_expr,
)

__all__ = [
    # tasks
    "METHODS",
    "TASK_METHODS",
    "dsr_method_keywords",
    "refine_inputs",
    "RenderSettings",
    "EquationTask",
    "TileResult",
    "TaskError",
    "ENVIRONMENTAL_ERRORS",
    "as_task",
    "one_line",
    "run_task",
    "kernel_guard",
    "key_light_direction",
    "make_scene",
    "fit_camera",
    "surface_bounds",
    "volume_pole_mask",
    "volume_pole_kinds",
    "pole_render_keywords",
    "voxelise_task",
    "voxelise_expr",
    "render_volume_tile",
    "render_equation_task",
    "render_analytic_task",
    "analytic_gradient",
    "analytic_keywords",
    "render_band_task",
    "render_view_task",
    "row_bands",
    # executors
    "ENV_SCHEDULER",
    "Executor",
    "LocalExecutor",
    "DaskExecutor",
    "get_executor",
    # generation
    "BACKGROUND",
    "generation_settings",
    "generation_tasks",
    "voxelise_individual",
    "render_individual",
    "render_generation",
    "write_contact_sheet",
    "composite",
    "tile_note",
    # equation files
    "SheetResult",
    "render_equations_sheet",
    "render_equation_file",
    "load_equation_file",
    "equation_file_tasks",
    "fitted_layout",
]
