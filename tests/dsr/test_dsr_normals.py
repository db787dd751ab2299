"""The interior normal of the ray caster (``dsr._kernels.normal_at``) has the bits of the plain
corner loop it replaced: eight central-difference gradients, trilinearly weighted, summed with
di fastest, then dj, then dk (docs/performance.md, issue 15 part 1's third attempt)."""

from __future__ import annotations

import numpy as np
import pytest

from dsr import _kernels


def _corner_loop(values, i, j, k, u, v, w, hx, hy, hz):
    # The obviously-correct twin: every difference read from the 3-D array, in the loop's order.
    gx = gy = gz = 0.0
    for dk in range(2):
        wk = w if dk == 1 else 1.0 - w
        for dj in range(2):
            wj = v if dj == 1 else 1.0 - v
            for di in range(2):
                wgt = (u if di == 1 else 1.0 - u) * wj * wk
                a, b, c = i + di, j + dj, k + dk
                # float(): the difference in the volume's dtype, the weighting in float64, as
                # the kernel does it (a Python float times a float32 scalar would stay float32)
                gx += wgt * float(values[a + 1, b, c] - values[a - 1, b, c])
                gy += wgt * float(values[a, b + 1, c] - values[a, b - 1, c])
                gz += wgt * float(values[a, b, c + 1] - values[a, b, c - 1])
    return gx * (0.5 / hx), gy * (0.5 / hy), gz * (0.5 / hz)


@pytest.mark.parametrize("dtype", [np.float64, np.float32])
def test_interior_normal_has_the_corner_loops_bits(dtype):
    rng = np.random.default_rng(3)
    shape = (7, 6, 8)
    values = np.asfortranarray(rng.normal(size=shape).astype(dtype))
    # nasty values beside ordinary ones: huge, tiny, signed zeros
    values[2, 2, 3] = 1e30
    values[3, 3, 3] = -0.0
    values[4, 2, 4] = 1e-30
    flat = values.ravel(order="F")
    hx, hy, hz = 0.5, 0.7, 1.1
    checked = 0
    for i in range(1, shape[0] - 2):
        for j in range(1, shape[1] - 2):
            for k in range(1, shape[2] - 2):
                for u, v, w in [(0.0, 0.0, 0.0), (1.0, 1.0, 1.0), (0.5, 0.0, 1.0),
                                tuple(rng.random(3))]:
                    got = _kernels.normal_at(values, flat, i, j, k, u, v, w, hx, hy, hz)
                    want = _corner_loop(values, i, j, k, u, v, w, hx, hy, hz)
                    assert np.array_equal(np.array(got), np.array(want)), (i, j, k, u, v, w)
                    checked += 1
    assert checked == 4 * 4 * 3 * 5


def test_normal_at_the_grid_faces_is_still_one_sided():
    # Cells touching the grid's faces take the general path: one-sided differences there.
    values = np.asfortranarray(np.fromfunction(lambda x, y, z: 2.0 * x + 3.0 * y - z, (4, 4, 4)))
    flat = values.ravel(order="F")
    g = _kernels.normal_at(values, flat, 0, 0, 0, 0.3, 0.6, 0.2, 1.0, 1.0, 1.0)
    np.testing.assert_allclose(g, (2.0, 3.0, -1.0), rtol=1e-12)
