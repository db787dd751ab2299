"""workbench.imaging.metrics: each measure against a hand-made truth."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pytest

from workbench.imaging.metrics import METRIC_KEYS, compare, difference_maps, shaded_rgb


@dataclass
class Fake:
    rgba: np.ndarray
    depth: np.ndarray
    normals: np.ndarray | None
    hit_mask: np.ndarray


def disc(h=40, w=50, r=12.0, cx=25.0, cy=20.0, depth=100.0, normal=(0.0, 0.0, 1.0), grey=200):
    yy, xx = np.mgrid[0:h, 0:w]
    hit = (xx + 0.5 - cx) ** 2 + (yy + 0.5 - cy) ** 2 < r * r
    rgba = np.zeros((h, w, 4), np.uint8)
    rgba[hit] = (grey, grey, grey, 255)
    rgba[~hit, 3] = 255
    d = np.where(hit, depth, np.nan).astype(np.float32)
    n = np.full((h, w, 3), np.nan, np.float32)
    n[hit] = normal
    return Fake(rgba, d, n, hit)


def test_identical_renderings_agree_perfectly():
    a = disc()
    m = compare(a, a, 0.5)
    assert set(METRIC_KEYS) <= set(m)
    assert m["iou"] == 1.0 and m["only_a"] == m["only_b"] == 0
    assert m["depth_mean_h"] == m["depth_max_h"] == m["depth_bias_h"] == 0.0
    assert m["normal_mean_deg"] == 0.0
    assert m["ssim"] == pytest.approx(1.0) and m["psnr"] == math.inf
    assert m["hits_a"] == m["hits_b"] == int(a.hit_mask.sum()) and m["pixels"] == 2000


def test_silhouette_iou_and_exclusive_pixels_by_hand():
    a, b = disc(cx=25.0), disc(cx=28.0)
    m = compare(a, b, 1.0)
    inter = np.sum(a.hit_mask & b.hit_mask)
    union = np.sum(a.hit_mask | b.hit_mask)
    assert m["iou"] == pytest.approx(inter / union) and m["iou"] < 1
    assert m["only_a"] == np.sum(a.hit_mask & ~b.hit_mask) > 0
    assert m["only_b"] == np.sum(b.hit_mask & ~a.hit_mask) > 0
    empty = disc(r=0.0)
    assert compare(empty, empty, 1.0)["iou"] == 1.0
    m = compare(a, empty, 1.0)
    assert m["iou"] == 0.0 and math.isnan(m["depth_mean_h"]) and math.isnan(m["normal_mean_deg"])


def test_depth_differences_are_in_units_of_h_and_signed_bias():
    a = disc(depth=100.0)
    b = disc(depth=100.0)
    b.depth = b.depth + np.linspace(0, 0.6, b.depth.size, dtype=np.float32).reshape(b.depth.shape)
    diff = (b.depth - a.depth)[a.hit_mask] / 0.25
    m = compare(a, b, (0.25, 0.5, 1.0))  # h is the smallest spacing
    assert m["depth_mean_h"] == pytest.approx(diff.mean(), rel=1e-5)
    assert m["depth_max_h"] == pytest.approx(diff.max(), rel=1e-5)
    assert m["depth_p95_h"] == pytest.approx(np.percentile(diff, 95), rel=1e-5)
    assert m["depth_bias_h"] == pytest.approx(-diff.mean(), rel=1e-5)  # a is nearer
    assert compare(b, a, 0.25)["depth_bias_h"] == pytest.approx(diff.mean(), rel=1e-5)


@pytest.mark.parametrize("degrees", [0.5, 10.0, 60.0])
def test_normal_angle_in_degrees_and_orientation_free(degrees):
    t = math.radians(degrees)
    a = disc(normal=(0.0, 0.0, 1.0))
    b = disc(normal=(math.sin(t), 0.0, math.cos(t)))
    m = compare(a, b, 1.0)
    assert m["normal_mean_deg"] == pytest.approx(degrees, abs=1e-3)
    assert m["normal_p95_deg"] == pytest.approx(degrees, abs=1e-3)
    flipped = disc(normal=(-math.sin(t), 0.0, -math.cos(t)))
    assert compare(a, flipped, 1.0)["normal_mean_deg"] == pytest.approx(degrees, abs=1e-3)
    b.normals = None
    assert math.isnan(compare(a, b, 1.0)["normal_mean_deg"])


def test_ssim_and_psnr_follow_skimage_and_fall_with_difference():
    from skimage.metrics import peak_signal_noise_ratio

    a = disc(grey=200)
    b = disc(grey=190)
    c = disc(grey=100)
    mb, mc = compare(a, b, 1.0), compare(a, c, 1.0)
    expected = peak_signal_noise_ratio(shaded_rgb(a.rgba), shaded_rgb(b.rgba), data_range=255)
    assert mb["psnr"] == pytest.approx(expected)
    assert mc["psnr"] < mb["psnr"] < math.inf
    assert mc["ssim"] < mb["ssim"] < 1.0


def test_shaded_rgb_composites_alpha():
    rgba = np.array([[[200, 100, 0, 255], [200, 100, 0, 0]]], np.uint8)
    out = shaded_rgb(rgba, background=(10, 20, 30))
    np.testing.assert_array_equal(out, [[[200, 100, 0], [10, 20, 30]]])


def test_difference_maps():
    a, b = disc(depth=10.0), disc(cx=27.0, depth=10.5)
    maps = difference_maps(a, b, 0.5)
    both = a.hit_mask & b.hit_mask
    np.testing.assert_allclose(maps["depth_h"][both], -1.0)
    assert np.isnan(maps["depth_h"][~both]).all()
    assert set(np.unique(maps["silhouette"])) == {0, 1, 2, 3}
    assert (maps["silhouette"] == 3).sum() == both.sum()
    assert maps["colour"].shape == a.hit_mask.shape


def test_bad_inputs():
    a = disc()
    with pytest.raises(ValueError, match="sizes differ"):
        compare(a, disc(h=30), 1.0)
    with pytest.raises(ValueError, match="spacing"):
        compare(a, a, 0.0)
    with pytest.raises(TypeError):
        compare(a, object(), 1.0)
    bad = disc()
    bad.rgba = bad.rgba.astype(np.float32)
    with pytest.raises(ValueError, match="uint8"):
        compare(a, bad, 1.0)
