"""Columns of the per-row counter array that the kernels fill and :func:`dsr.render` sums.

A numba-free module of its own, so that the wrapper (``dsr.rendering``) and the kernels
(``dsr._kernels``) share one list without importing numba at ``import dsr``.  numba freezes the
column numbers into the kernels it caches, keyed on ``_kernels.py``: renumbering them here needs
that file touched too (the package test checks the columns are 0 … NCOUNTERS-1 in name order).
"""

C_RAYS = 0
C_CELLS = 1
C_TRANSVERSE = 2
C_HITS = 3
C_SHADOW = 4
C_NORMALS = 5
C_SPECULAR = 6
C_BLOCKS = 7
#: Counter names in column order (the keys of ``RenderResult.counters``).
COUNTER_NAMES = (
    "rays",
    "cells_visited",
    "transverse_cells",
    "hits",
    "shadow_rays",
    "normals_evaluated",
    "specular_terms",
    "blocks_skipped",
)
NCOUNTERS = len(COUNTER_NAMES)
