"""DSR held against VTK on the same volume, camera and image size.

Every threshold below was measured (the figures in the comments: this machine, Mesa llvmpipe,
VTK 9.7.2, 200×200 unless noted) and then loosened by roughly a third, so that each test can
still fail on a real regression: a DSR whose τ is off by a tenth of a voxel already breaks the
torus' depth limits (see ``test_a_shifted_tau_breaks_the_limits``).

Why the references differ at all
--------------------------------
* Flying edges interpolates f linearly along cube *edges* and fills each cube with flat
  triangles; DSR (``exact``) hits the trilinear interpolant inside the cube and ``linear`` its
  bilinear facet values joined by a line.  On curved surfaces the triangles cut chords, an
  error of order h²/R for curvature radius R – linear in h when quoted in units of h (torus:
  0.037 h at 20³ → 0.005 h at 120³).
* For separable quadrics (sphere, the paper's hyperboloid 3x² + 2y² − 0.9z² + 1) the trilinear
  interpolant of a sum of one-variable terms is a sum of piecewise-linear terms, i.e. *planar
  inside every cell*: marching cubes' triangles lie exactly on it and so does DSR's hit.  There
  the two agree to float precision (≤ 1e-4 h), a sharp test of the camera and depth conversion.
* The GPU volume mapper steps along the ray (0.1 h) and stops at the first sample past the
  crossing: its depth is late by half a step on average (the ~0.05 h bias below), and its
  specular highlight is shaped differently (SSIM ≈ 0.985).

The heart's crease
------------------
The paper's heart f = −(2x² + y² + z² − 1)³ − x²z³/10 − y²z³ is not a smooth surface
everywhere.  Near the z axis, f = 0 reads A = −(x²/10 + y²)^(1/3) · z with A = 2x² + y² + z² − 1:
a cube root, so the surface has a *crease* – the notch between the two lobes at (0, 0, −1) – and a
cusp at its tip (0, 0, 1), and around them the lobes curve with radii of about three voxels at
20³ (h = 0.158).  Cells there hold several crossings of the surface; flying edges resolves them
with its fixed case table, DSR ``linear`` with the facet span test of equation 2 (which misses a
ray that enters and leaves the surface in one cell), so silhouettes and depths part at the
notch, the tip and along the tight flanks of the lobes: IoU 0.990 at 20³ (200² and 500²; the
prototype's 0.992), 0.996 at 40³, 0.9996 at 120³ – a resolution effect that vanishes with h.
Separately, ∇f = 0 on the whole ring z = 0, A = 0 (every term of ∇f carries A² or z²): the
normals from voxel differences are unreliable there and every renderer shows a dark line
across the heart's middle, but they share the same voxel gradients, so the ring adds nothing
to the disagreement (measured: mean normal angle 1.47° within |z| < 0.15 against 1.58°
elsewhere).
"""

from __future__ import annotations

import os

import numpy as np
import pytest

import dsr
from ga import compile_expr
from workbench.imaging.metrics import compare
from workbench.vtk.renderers import render_contour, render_volume_mapper

SIZE = 200


def _volume(surfaces, name, grid):
    expr, domain = surfaces[name]
    return dsr.voxelise(compile_expr(expr), grid, domain)


def _check(m, *, iou, depth_mean, depth_p95, normal_mean, ssim, depth_max=None):
    assert m["hits_a"] > 2000, m  # the surface is in the picture, not a speck
    assert m["iou"] >= iou, m
    assert m["depth_mean_h"] <= depth_mean, m
    assert m["depth_p95_h"] <= depth_p95, m
    assert m["normal_mean_deg"] <= normal_mean, m
    assert m["ssim"] >= ssim, m
    if depth_max is not None:
        assert m["depth_max_h"] <= depth_max, m


# (surface, grid, method, limits): measured values in the comment after each row.
CONTOUR_CASES = [
    ("torus", 20, "linear", dict(iou=0.992, depth_mean=0.05, depth_p95=0.16, normal_mean=0.8, ssim=0.995)),
    # measured 0.9940 0.0367 0.118 0.61° 0.9967
    ("torus", 60, "linear", dict(iou=0.999, depth_mean=0.016, depth_p95=0.05, normal_mean=0.09, ssim=0.998)),
    # measured 0.9996 0.0113 0.036 0.060° 0.9991
    ("torus", 120, "exact", dict(iou=0.9995, depth_mean=0.006, depth_p95=0.016, normal_mean=0.02, ssim=0.998)),
    # measured 1.0000 0.0037 0.0117 0.012° 0.9993
    ("heart", 20, "linear", dict(iou=0.985, depth_mean=0.12, depth_p95=0.42, normal_mean=2.0, ssim=0.985)),
    # measured 0.9900 0.0906 0.316 1.52° 0.9913 (the crease, module notes)
    ("heart", 60, "exact", dict(iou=0.997, depth_mean=0.055, depth_p95=0.17, normal_mean=0.6, ssim=0.995)),
    # measured 0.9984 0.0392 0.130 0.44° 0.9978
    ("sphere", 20, "linear", dict(iou=0.9995, depth_mean=1e-4, depth_p95=1e-4, normal_mean=0.01, ssim=0.999, depth_max=1e-3)),
    # measured 1.0000 1.0e-6 (max 3.9e-5) 0.0017° 0.9996: planar cells, module notes
    ("sphere", 120, "exact", dict(iou=0.9995, depth_mean=1e-4, depth_p95=1e-4, normal_mean=0.01, ssim=0.999, depth_max=0.02)),
    # measured max 0.0092 h: one grazing silhouette pixel, where float32 depth along a ray
    # nearly tangent to the surface is ill-conditioned
    ("hyperboloid", 40, "linear", dict(iou=0.9995, depth_mean=1e-4, depth_p95=1e-4, normal_mean=0.08, ssim=0.998, depth_max=0.06)),
    # measured 1.0000 ~1e-6 (max 0.033 h, grazing rim pixel) 0.051° 0.9984
    ("cross1", 20, "linear", dict(iou=0.992, depth_mean=0.16, depth_p95=0.46, normal_mean=1.5, ssim=0.99)),
    # measured 0.9948 0.122 0.354 1.12° 0.9925
    ("cross8", 40, "exact", dict(iou=0.998, depth_mean=0.013, depth_p95=0.036, normal_mean=0.09, ssim=0.998)),
    # measured 0.9992 0.0092 0.026 0.068° 0.9990
    ("mut1", 40, "linear", dict(iou=0.995, depth_mean=0.09, depth_p95=0.23, normal_mean=1.45, ssim=0.99)),
    # measured 0.9974 0.0695 0.171 1.09° 0.9944
    ("mut6", 120, "linear", dict(iou=0.9995, depth_mean=0.005, depth_p95=0.015, normal_mean=0.02, ssim=0.999)),
    # measured 1.0000 0.0034 0.0106 0.012° 0.9999
]


@pytest.mark.parametrize("name, grid, method, limits", CONTOUR_CASES,
                         ids=[f"{c[0]}-{c[1]}-{c[2]}" for c in CONTOUR_CASES])
def test_dsr_agrees_with_vtk_contour(validation_surfaces, name, grid, method, limits):
    vol = _volume(validation_surfaces, name, grid)
    cam = dsr.auto_camera(vol, 0.0, SIZE, SIZE)
    ours = dsr.render(vol, cam, iso=0.0, method=method)
    theirs = render_contour(vol, cam, 0.0)
    _check(compare(ours, theirs, vol.spacing), **limits)


def test_torus_figure_1_at_500(validation_surfaces):
    """The prototype's figure: torus, 60³, 500×500 – IoU 0.9997 and ≈0.01 h mean depth."""
    vol = _volume(validation_surfaces, "torus", 60)
    cam = dsr.auto_camera(vol, 0.0, 500, 500)
    m = compare(dsr.render(vol, cam), render_contour(vol, cam, 0.0, normals=False), vol.spacing)
    # measured 0.9997 (17 pixels of 49172 only in VTK), 0.0112 h, p95 0.036 h
    assert m["iou"] >= 0.9995 and m["depth_mean_h"] <= 0.015 and m["depth_p95_h"] <= 0.05, m


VM_CASES = [
    ("torus", 60, dict(iou=0.999, depth_mean=0.065, depth_p95=0.12, normal_mean=0.3, ssim=0.975)),
    # measured 0.9999 0.0500 0.095 0.19° 0.9854
    ("heart", 40, dict(iou=0.998, depth_mean=0.065, depth_p95=0.12, normal_mean=0.9, ssim=0.975)),
    # measured 0.9996 0.0478 0.093 0.64° 0.9855
    ("hyperboloid", 60, dict(iou=0.994, depth_mean=0.09, depth_p95=0.12, normal_mean=0.3, ssim=0.97)),
    # measured 0.9970 0.0666 0.094 0.20° 0.9814
]


@pytest.mark.parametrize("name, grid, limits", VM_CASES, ids=[f"{c[0]}-{c[1]}" for c in VM_CASES])
def test_dsr_agrees_with_vtk_volume_mapper(validation_surfaces, name, grid, limits):
    vol = _volume(validation_surfaces, name, grid)
    cam = dsr.auto_camera(vol, 0.0, SIZE, SIZE)
    ours = dsr.render(vol, cam, iso=0.0, method="exact")
    m = compare(ours, render_volume_mapper(vol, cam, 0.0), vol.spacing)
    _check(m, **limits)
    # The mapper's depth is late by about half its step (module notes): a bias, not noise.
    assert -0.08 <= m["depth_bias_h"] <= -0.02, m


def test_scanned_mri_agrees(tmp_path):
    """nibabel's anatomical MRI (33×41×25, 2 mm) at τ = 8000, exact DSR.

    Scanned data is rough at the voxel scale: flying edges' flat triangles deviate from the
    trilinear surface by a fair fraction of a voxel in noisy cells, while the two ray casters
    (DSR exact and VTK's GPU mapper) both follow the trilinear surface and agree closely.
    Measured: vs contour IoU 0.978, depth mean 0.27 h, SSIM 0.936; vs mapper IoU 0.9936,
    depth p95 0.095 h, normals 1.85°.
    """
    from nibabel.testing import data_path

    from workbench.vtk.volume_io import load_volume

    vol = load_volume(os.path.join(data_path, "anatomical.nii")).astype(np.float32)
    iso = 8000.0
    cam = dsr.auto_camera(vol, iso, SIZE, SIZE)
    ours = dsr.render(vol, cam, iso=iso, method="exact")
    assert ours.hit_mask.sum() > 10000
    mc = compare(ours, render_contour(vol, cam, iso), vol.spacing)
    assert mc["iou"] >= 0.97 and mc["depth_mean_h"] <= 0.35 and mc["ssim"] >= 0.91, mc
    mv = compare(ours, render_volume_mapper(vol, cam, iso), vol.spacing)
    assert mv["iou"] >= 0.99 and mv["depth_p95_h"] <= 0.13 and mv["normal_mean_deg"] <= 2.5, mv
    assert mv["ssim"] >= 0.94, mv


def test_a_shifted_tau_breaks_the_limits(validation_surfaces):
    """The limits above can fail: DSR at τ + δ with δ moving the torus ≈0.1 h breaks them."""
    vol = _volume(validation_surfaces, "torus", 60)
    cam = dsr.auto_camera(vol, 0.0, SIZE, SIZE)
    theirs = render_contour(vol, cam, 0.0, normals=False)
    # |grad f| on the torus is ≥ 2·4a²·b ≈ 5760 per unit on its inner rim: δ = 0.1 h · 5760.
    delta = 0.1 * vol.min_spacing * 5760.0
    m = compare(dsr.render(vol, cam, iso=delta), theirs, vol.spacing)
    assert m["depth_mean_h"] > 0.016 or m["depth_p95_h"] > 0.05, m


SCENES = {
    # measured SSIM vs the contour: 0.9998, 0.9996, 0.9913 (highlights differ: Blinn vs Phong)
    # (scene, min SSIM, tolerance of the mean surface colour in grey levels)
    "directional": (dict(lights=("directional", (-1, 1, -1)), colour=(0.3, 0.6, 0.9), specular=0.0), 0.998, 1.0),
    "point+head": (dict(lights=("point", (30, -40, 40)), colour=(0.9, 0.75, 0.5), specular=0.0,
                        background=(0.2, 0.2, 0.3)), 0.998, 1.0),
    # measured mean colour 3.0 grey levels apart: VTK's Phong lobe is narrower than Blinn's
    "specular": (dict(lights=("directional", (-1, 1, -1)), colour=(0.9, 0.75, 0.5), specular=0.3), 0.985, 4.0),
}


@pytest.mark.parametrize("case", list(SCENES))
def test_scene_lights_and_material_carry_over_to_vtk(validation_surfaces, case):
    """Lights (directional, point + headlight), colour, background reach VTK's polygon path."""
    spec, min_ssim, colour_tol = SCENES[case]
    kind, vector = spec["lights"]
    light = dsr.Light.directional(vector) if kind == "directional" else dsr.Light.point(vector, intensity=0.8)
    lights = (light,) if kind == "directional" else (light, dsr.Light.headlight(intensity=0.3))
    scene = dsr.Scene(lights=lights, material=dsr.Material(colour=spec["colour"], specular=spec["specular"]),
                      background=spec.get("background", (0, 0, 0)))
    vol = _volume(validation_surfaces, "torus", 60)
    cam = dsr.auto_camera(vol, 0.0, SIZE, SIZE)
    ours = dsr.render(vol, cam, scene)
    theirs = render_contour(vol, cam, 0.0, scene)
    bg = tuple(int(round(255 * c)) for c in scene.background[:3])
    m = compare(ours, theirs, vol.spacing, background=bg)
    assert m["ssim"] >= min_ssim, m
    # The background and the surface's mean colour match, not only the structure.
    # (background 0.3 → 76.5 grey levels: VTK truncates, DSR rounds)
    np.testing.assert_allclose(theirs.rgba[0, 0, :3].astype(int), ours.rgba[0, 0, :3], atol=1)
    both = ours.hit_mask & theirs.hit_mask
    np.testing.assert_allclose(theirs.rgba[both, :3].mean(0), ours.rgba[both, :3].mean(0), atol=colour_tol)


def test_volume_mapper_depth_is_corrected_for_its_texture_scaling():
    """The GPU mapper's raw depth image is that of a grid shrunk by one voxel (VTK 9.7); after
    ``_undo_texture_scaling`` the depth of an anisotropic sphere volume is within the expected
    half-step of the analytic sphere.  Measured: raw bias 0.25 h; corrected 0.05 h."""
    vol = dsr.voxelise(lambda x, y, z: x * x + y * y + z * z - 15.0**2, (30, 50, 40),
                       ((-20, 25), (-22, 21), (-19, 24)))
    cam = dsr.auto_camera(vol, 0.0, 120, 120, direction=(0.3, -1.0, 0.5))
    res = render_volume_mapper(vol, cam, 0.0)
    o, d = cam.rays()
    b = np.sum(o * d, -1)
    disc = b * b - (np.sum(o * o, -1) - 15.0**2)
    t = -b - np.sqrt(np.where(disc > 0, disc, np.nan))
    truth = cam.depth_of(o + d * t[..., None])
    ok = res.hit_mask & np.isfinite(truth)
    err = (res.depth[ok] - truth[ok]) / vol.min_spacing
    assert ok.sum() > 2500
    assert 0.0 < err.mean() < 0.12 and np.percentile(np.abs(err), 95) < 0.25, (err.mean(), err.max())


def test_parallel_projection_on_an_anisotropic_grid(validation_surfaces):
    """Orthographic camera, 40×50×30 grid (three spacings): both references still agree.
    Measured: contour IoU 1.0000, depth 0.013 h, normals 0.11°; mapper IoU 0.9996,
    depth bias −0.050 h (its half step), SSIM 0.977."""
    expr, domain = validation_surfaces["torus"]
    vol = dsr.voxelise(compile_expr(expr), (40, 50, 30), domain)
    cam = dsr.auto_camera(vol, 0.0, 160, 120, parallel_projection=True)
    ours = dsr.render(vol, cam, method="exact")
    mc = compare(ours, render_contour(vol, cam, 0.0), vol.spacing)
    _check(mc, iou=0.999, depth_mean=0.02, depth_p95=0.06, normal_mean=0.16, ssim=0.998)
    mv = compare(ours, render_volume_mapper(vol, cam, 0.0), vol.spacing)
    _check(mv, iou=0.998, depth_mean=0.065, depth_p95=0.12, normal_mean=0.3, ssim=0.965)
    assert -0.08 <= mv["depth_bias_h"] <= -0.02, mv
