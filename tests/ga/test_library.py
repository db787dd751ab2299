"""The library of classic surfaces: each formula checked against an independent NumPy
version, each surface inside its domain, the whole library through the file format."""

from __future__ import annotations

import numpy as np
import pytest

import dsr
from ga import compile_expr, evaluate, library
from ga.files import format_equation_file, parse_equation_text
from ga.postfix import to_postfix


def _r2(x, y, z):
    return x * x + y * y + z * z


def _t4(t):
    return 8 * t**4 - 8 * t**2 + 1


def _taubin(x, y, z):
    return (2 * x**2 + y**2 + z**2 - 1) ** 3 - 0.1 * x**2 * z**3 - y**2 * z**3


# Written from the formulas in the literature, independently of the postfix strings.
TRUTH = {
    "sphere": lambda x, y, z: _r2(x, y, z) - 1,
    "ellipsoid": lambda x, y, z: (x / 1.5) ** 2 + y**2 + (z / 0.75) ** 2 - 1,
    "torus": lambda x, y, z: (_r2(x, y, z) - (144 + 25)) ** 2 - 4 * 144 * (25 - z**2),
    "heart": lambda x, y, z: -((2 * x**2 + y**2 + z**2 - 1) ** 3) - 0.1 * x**2 * z**3 - y**2 * z**3,
    "heart_taubin": _taubin,
    "hyperboloid": lambda x, y, z: 3 * x**2 + 2 * y**2 - 0.9 * z**2 + 1,
    "goursat": lambda x, y, z: x**4 - 5 * x**2 + y**4 - 5 * y**2 + z**4 - 5 * z**2 + 11.8,
    "genus2": lambda x, y, z: 4 * (x**2 - x**4 - y**2) ** 2 + z**2 - 0.1,
    "steiner": lambda x, y, z: x**2 * y**2 + y**2 * z**2 + z**2 * x**2 - x * y * z,
    "cube_sphere": lambda x, y, z: 0.5 * (x**8 + y**8 + z**8 - 1) + 0.5 * (_r2(x, y, z) - 1),
    "chmutov4": lambda x, y, z: _t4(x) + _t4(y) + _t4(z),
    "klein": lambda x, y, z: (_r2(x, y, z) + 2 * y - 1) * ((_r2(x, y, z) - 2 * y - 1) ** 2 - 8 * z**2)
    + 16 * x * z * (_r2(x, y, z) - 2 * y - 1),
}

NAMES = library.names()


def test_library_has_the_required_surfaces():
    required = {"sphere", "ellipsoid", "torus", "heart", "hyperboloid"}
    assert required <= set(NAMES)
    assert len(set(NAMES) - required) >= 5
    assert set(TRUTH) == set(NAMES)  # every surface has an independent check


@pytest.mark.parametrize("name", NAMES)
def test_formula_matches_truth(name):
    s = library.get(name)
    rng = np.random.default_rng(7)
    (x0, x1), (y0, y1), (z0, z1) = s.domain
    x, y, z = rng.uniform(x0, x1, 500), rng.uniform(y0, y1, 500), rng.uniform(z0, z1, 500)
    want = TRUTH[name](x, y, z)
    np.testing.assert_allclose(evaluate(s.expr, x, y, z), want, rtol=1e-10, atol=1e-12 * np.abs(want).max())


@pytest.mark.parametrize("name", NAMES)
def test_postfix_round_trips(name):
    s = library.get(name)
    assert to_postfix(s.expr) == s.postfix
    assert list(s.expr.constants) == [f"a{k}" for k in range(1, len(s.constants) + 1)]
    assert list(s.expr.constants.values()) == list(s.constants)


@pytest.mark.parametrize("name", NAMES)
def test_surface_lies_inside_its_domain(name):
    s = library.get(name)
    vol = dsr.voxelise(compile_expr(s.expr), 33, s.domain, dtype=np.float64)
    v = vol.values
    inside = v <= s.iso
    # a sign change inside the domain, and a surface that is neither a speck nor everything
    assert 0.01 < inside.mean() < 0.99
    faces = np.concatenate([f.ravel() for f in (v[0], v[-1], v[:, 0], v[:, -1], v[:, :, 0], v[:, :, -1])])
    if s.bounded:
        # the domain frames it: the whole boundary is on one side (outside) of the surface
        assert np.all(faces > s.iso) or np.all(faces <= s.iso)
        # ... with a margin: the surface also stays off the layer next to the boundary
        inner = v[1:-1, 1:-1, 1:-1]
        ring = np.concatenate([f.ravel() for f in (inner[0], inner[-1], inner[:, 0], inner[:, -1],
                                                   inner[:, :, 0], inner[:, :, -1])])
        assert np.all((ring > s.iso) == (faces[0] > s.iso))
    else:
        assert (faces <= s.iso).any() and (faces > s.iso).any()


def test_paper_torus_is_the_papers_postfix():
    from pathlib import Path

    from ga.files import read_equation_file

    paper = read_equation_file(Path(__file__).resolve().parents[2] / "examples/data/paper_renderer.txt")
    assert library.get("torus").expr == paper.equations[0]


def test_paper_heart_is_taubins_upside_down():
    rng = np.random.default_rng(1)
    x, y, z = rng.uniform(-1.5, 1.5, (3, 100))
    heart, taubin = library.get("heart").expr, library.get("heart_taubin").expr
    np.testing.assert_allclose(evaluate(heart, x, y, z), -evaluate(taubin, x, y, -z), rtol=1e-12, atol=1e-12)


def test_steiner_axes_are_outside():
    s = library.get("steiner")
    axis = np.linspace(-0.6, 0.6, 9)
    zero = np.zeros_like(axis)
    for pts in ((axis, zero, zero), (zero, axis, zero), (zero, zero, axis)):
        assert np.all(evaluate(s.expr, *pts) > s.iso)


def test_get_unknown_name():
    with pytest.raises(KeyError, match="known: sphere"):
        library.get("teapot")


def test_whole_library_through_an_equation_file():
    surfaces = [library.get(n) for n in NAMES]
    text = format_equation_file([s.expr for s in surfaces], grid=40, domains=[s.domain for s in surfaces])
    f = parse_equation_text(text)
    assert len(f.equations) == len(surfaces)
    for k, s in enumerate(surfaces):
        assert f.domain_of(k) == s.domain
        assert [(n.kind, n.value) for n in f.equations[k].nodes] == [(n.kind, n.value) for n in s.expr.nodes]
