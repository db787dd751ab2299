"""ga.CompiledExpr.instructions through dsr.tape and ga's NumPy evaluator give the same field, bit for bit."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import dsr
import ga
from ga.evaluate import compile_expr
from ga.random_trees import random_population
from dsr.tape import Tape, evaluate_tape
from dsr.volume import storage_values
from ga_strategies import exprs


def _bits(a):
    a = np.asarray(a, dtype=np.float64)
    return np.where(np.isnan(a), np.uint64(0x7FF8000000000000), a.view(np.uint64))


@settings(max_examples=200)
@given(exprs(max_leaves=14, finite=False), st.integers(0, 2**32 - 1))
def test_random_trees_on_nasty_points(expr, seed):
    f = compile_expr(expr)
    rng = np.random.default_rng(seed)
    pool = np.array([0.0, -0.0, 1.0, -1.0, 2.0, -3.0, 0.5, 1e-13, 1e300, -1e308, np.inf, np.nan])
    with np.errstate(over="ignore"):
        x, y, z = (rng.choice(pool, 50) * rng.choice([1.0, -2.3, 0.7], 50) for _ in range(3))
    np.testing.assert_array_equal(_bits(evaluate_tape(Tape(f.instructions), x, y, z)), _bits(f(x, y, z)))


@pytest.mark.parametrize("name", ga.library.names())
def test_library_volumes_identical(name):
    surface = ga.library.get(name)
    f = compile_expr(surface.expr)
    compiled = dsr.voxelise(f, 24, surface.domain)
    axes = [np.linspace(lo, hi, 24) for lo, hi in surface.domain]
    with np.errstate(all="ignore"):
        plain = storage_values(f(axes[0][:, None, None], axes[1][None, :, None], axes[2][None, None, :]),
                               np.float32)
    np.testing.assert_array_equal(compiled.values.view(np.uint32), plain.view(np.uint32))


def test_random_population_volumes_identical():
    for expr in random_population(40, np.random.default_rng(11)):
        f = compile_expr(expr)
        compiled = dsr.voxelise(f, 12, dsr.DEFAULT_DOMAIN, np.float64)
        plain = dsr.voxelise(lambda x, y, z, f=f: f(x, y, z), 12, dsr.DEFAULT_DOMAIN, np.float64)
        np.testing.assert_array_equal(_bits(compiled.values), _bits(plain.values))
