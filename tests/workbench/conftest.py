"""Fixtures and options for the workbench tests.

``--update-dsr-cache`` rewrites the committed DSR reference images in ``dsr_cache/`` (on purpose
only: ``make refresh-images`` passes it together with pytest-pyvista's ``--reset_image_cache``).
Without it a missing reference image fails its test.
"""

from __future__ import annotations

import numpy as np
import pytest


def pytest_addoption(parser):
    parser.addoption(
        "--update-dsr-cache",
        action="store_true",
        default=False,
        help="rewrite tests/workbench/dsr_cache/*.png from the current DSR renderer",
    )


@pytest.fixture(scope="session")
def update_dsr_cache(pytestconfig) -> bool:
    return bool(pytestconfig.getoption("--update-dsr-cache"))


@pytest.fixture(scope="session")
def validation_surfaces():
    """name → (expr, domain): the library surfaces and four seeded offspring of the paper's
    torus and heart (crossovers with seeds 1 and 8, mutations with seeds 1 and 6 of
    ``ga.breed``), used by the agreement and regression-image tests."""
    from ga import library
    from ga.breed import crossover, mutate

    torus, heart = library.get("torus"), library.get("heart")
    out = {name: (library.get(name).expr, library.get(name).domain)
           for name in ("torus", "heart", "sphere", "hyperboloid")}
    out["cross1"] = (crossover(torus.expr, heart.expr, np.random.default_rng(1))[0], torus.domain)
    out["cross8"] = (crossover(torus.expr, heart.expr, np.random.default_rng(8))[0], torus.domain)
    out["mut1"] = (mutate(torus.expr, np.random.default_rng(1)), torus.domain)
    out["mut6"] = (mutate(torus.expr, np.random.default_rng(6)), torus.domain)
    return out
