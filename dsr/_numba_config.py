"""numba compilation flags, in one place (STUMPY pattern).

* ``cache=True``: a fresh process loads the machine code from ``__pycache__`` instead of
  recompiling (compilation of the render kernel takes several seconds).
* ``nogil=True``: callers may render from worker threads (the GUI, dask) without holding the GIL.
* ``error_model="numpy"``: no ZeroDivisionError checks in the inner loops; every division in the
  kernels is guarded explicitly anyway, because under ``NUMBA_DISABLE_JIT=1`` Python floats *do*
  raise.
* ``fastmath=False``: fastmath assumes no NaN/inf and would silently delete the NaN guards of the
  transverse test and of the normal fallback.  Do not turn it on without running
  ``tests/dsr/test_dsr_guards.py`` with the flags you ship.

This module imports numba, so only the kernel modules import it (lazily, from ``dsr.render``).
"""

from __future__ import annotations

import os

# Threads of numba's OpenMP pool sleep between parallel regions instead of spinning.  A render
# is one short parallel region; with the default (active) policy a spinning worker competes for
# the core with whatever else runs on this 2-core machine (the GUI, a test worker, a second
# render), and the region then waits for a whole scheduler tick (4 ms) before the descheduled
# thread finishes its rows: measured on the torus 60³ → 500², 2 threads, other core busy,
# 24 ms active against 12 ms passive; on an idle machine the two are the same (7.0 ms).
# ``setdefault``: a user's own choice wins; it must be set before the OpenMP runtime starts,
# i.e. before the first parallel kernel runs, which is after this import.
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

import numba  # noqa: E402  (after the environment variable above)

__all__ = ["JIT", "PARALLEL", "njit", "prange"]

JIT = dict(cache=True, nogil=True, error_model="numpy", fastmath=False, boundscheck=False)
PARALLEL = dict(JIT, parallel=True)

prange = numba.prange


def njit(parallel: bool = False, inline: bool = False):
    """``numba.njit`` with the project's flags (``parallel=True`` adds the thread pool).

    ``inline=True`` inlines the function into its callers at numba-IR level: for the ray march
    this saves the reference counting of the array arguments on every call (~25 ns per ray).
    """
    flags = dict(PARALLEL if parallel else JIT)
    if inline:
        flags["inline"] = "always"
    return numba.njit(**flags)
