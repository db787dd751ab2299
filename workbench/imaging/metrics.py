"""Agreement between two renderings of the same surface, camera and image size.

Any object with ``rgba (H, W, 4) uint8``, ``depth (H, W)`` (eye-space distance, NaN = no hit),
``normals (H, W, 3)`` (NaN = none) and ``hit_mask (H, W) bool`` can be compared: a
``dsr.RenderResult``, a :class:`workbench.vtk.renderers.VtkRenderResult`, or anything alike.

Every measure is symmetric in its two arguments except the signed depth bias.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["compare", "difference_maps", "shaded_rgb", "METRIC_KEYS"]

#: Keys of the dictionary :func:`compare` returns, in report order.
METRIC_KEYS = (
    "iou",
    "only_a",
    "only_b",
    "hits_a",
    "hits_b",
    "depth_mean_h",
    "depth_p95_h",
    "depth_max_h",
    "depth_bias_h",
    "normal_mean_deg",
    "normal_p95_deg",
    "ssim",
    "psnr",
)


def _fields(r, name: str):
    try:
        rgba = np.asarray(r.rgba)
        depth = np.asarray(r.depth, dtype=np.float64)
        hit = np.asarray(r.hit_mask, dtype=bool)
    except AttributeError as exc:
        raise TypeError(f"{name} needs rgba, depth and hit_mask ({exc})") from None
    normals = getattr(r, "normals", None)
    normals = None if normals is None else np.asarray(normals, dtype=np.float64)
    if rgba.ndim != 3 or rgba.shape[2] not in (3, 4) or rgba.dtype != np.uint8:
        raise ValueError(f"{name}.rgba must be (H, W, 3|4) uint8, got {rgba.shape} {rgba.dtype}")
    if depth.shape != rgba.shape[:2] or hit.shape != rgba.shape[:2]:
        raise ValueError(f"{name}: depth {depth.shape} / hit_mask {hit.shape} != image {rgba.shape[:2]}")
    if normals is not None and normals.shape != rgba.shape[:2] + (3,):
        raise ValueError(f"{name}.normals must be (H, W, 3), got {normals.shape}")
    return rgba, depth, normals, hit


def shaded_rgb(rgba: np.ndarray, background=(0, 0, 0)) -> np.ndarray:
    """Composite an (H, W, 4) uint8 image over ``background`` (0–255 RGB) → (H, W, 3) uint8."""
    rgba = np.asarray(rgba)
    if rgba.shape[-1] == 3:
        return rgba.astype(np.uint8, copy=False)
    alpha = rgba[..., 3:4].astype(np.float64) / 255.0
    bg = np.asarray(background, dtype=np.float64)
    out = rgba[..., :3].astype(np.float64) * alpha + bg * (1.0 - alpha)
    return np.clip(np.rint(out), 0, 255).astype(np.uint8)


def _angle_deg(na: np.ndarray, nb: np.ndarray) -> np.ndarray:
    # Orientation-free: n and -n are the same surface normal, and renderers differ in
    # convention (flying edges points down the gradient, DSR along it).
    with np.errstate(invalid="ignore", divide="ignore"):
        na = na / np.linalg.norm(na, axis=-1, keepdims=True)
        nb = nb / np.linalg.norm(nb, axis=-1, keepdims=True)
        cos = np.abs(np.sum(na * nb, axis=-1))
    return np.degrees(np.arccos(np.clip(cos, 0.0, 1.0)))


def _stats(values: np.ndarray, prefix: str, unit: str) -> dict:
    if values.size == 0:
        return {f"{prefix}_mean_{unit}": math.nan, f"{prefix}_p95_{unit}": math.nan,
                f"{prefix}_max_{unit}": math.nan}
    return {
        f"{prefix}_mean_{unit}": float(values.mean()),
        f"{prefix}_p95_{unit}": float(np.percentile(values, 95)),
        f"{prefix}_max_{unit}": float(values.max()),
    }


def compare(a, b, spacing, *, background=(0, 0, 0)) -> dict:
    """Agreement measures between renderings ``a`` and ``b``.

    Parameters
    ----------
    a, b : RenderResult-like
        Same image size.
    spacing : float or (3,) float
        The voxel spacing h (the smallest of three) in which depth differences are quoted.
    background : (3,) int, default: (0, 0, 0)
        Colour under the unhit pixels for SSIM/PSNR (0–255).

    Returns
    -------
    dict
        ``iou``
            Silhouette intersection over union of the hit masks (1.0 when both are empty).
        ``only_a``, ``only_b``, ``hits_a``, ``hits_b``
            Pixel counts: hit by one only; hit at all.
        ``depth_mean_h``, ``depth_p95_h``, ``depth_max_h``, ``depth_bias_h``
            ``|depth_a - depth_b| / h`` over pixels both hit: mean, 95th percentile, maximum;
            and the signed mean of ``depth_a - depth_b`` (positive: ``a`` sees the surface
            farther away).  NaN when no pixel is hit by both.
        ``normal_mean_deg``, ``normal_p95_deg``
            Angle between the normals where both have one, in degrees, orientation-free
            (``arccos |n_a · n_b|``).  NaN when either has no normals.
        ``ssim``, ``psnr``
            ``skimage.metrics.structural_similarity`` (RGB, data range 255) and
            ``peak_signal_noise_ratio`` (dB; ``inf`` for identical images) of the shaded images
            composited over ``background``.
        ``pixels``
            H · W.
    """
    from skimage.metrics import peak_signal_noise_ratio, structural_similarity

    rgba_a, depth_a, normals_a, hit_a = _fields(a, "a")
    rgba_b, depth_b, normals_b, hit_b = _fields(b, "b")
    if rgba_a.shape[:2] != rgba_b.shape[:2]:
        raise ValueError(f"image sizes differ: {rgba_a.shape[:2]} vs {rgba_b.shape[:2]}")
    h = float(np.min(np.asarray(spacing, dtype=float)))
    if not (math.isfinite(h) and h > 0):
        raise ValueError(f"spacing must be > 0, got {spacing!r}")

    union = int(np.count_nonzero(hit_a | hit_b))
    inter = int(np.count_nonzero(hit_a & hit_b))
    out: dict = {
        "iou": 1.0 if union == 0 else inter / union,
        "only_a": int(np.count_nonzero(hit_a & ~hit_b)),
        "only_b": int(np.count_nonzero(hit_b & ~hit_a)),
        "hits_a": int(np.count_nonzero(hit_a)),
        "hits_b": int(np.count_nonzero(hit_b)),
    }
    both = hit_a & hit_b & np.isfinite(depth_a) & np.isfinite(depth_b)
    signed = (depth_a - depth_b)[both] / h
    out.update(_stats(np.abs(signed), "depth", "h"))
    out["depth_bias_h"] = float(signed.mean()) if signed.size else math.nan

    if normals_a is not None and normals_b is not None:
        ok = both & np.all(np.isfinite(normals_a), -1) & np.all(np.isfinite(normals_b), -1)
        ang = _angle_deg(normals_a[ok], normals_b[ok])
        ang = ang[np.isfinite(ang)]
    else:
        ang = np.empty(0)
    out["normal_mean_deg"] = float(ang.mean()) if ang.size else math.nan
    out["normal_p95_deg"] = float(np.percentile(ang, 95)) if ang.size else math.nan

    img_a = shaded_rgb(rgba_a, background)
    img_b = shaded_rgb(rgba_b, background)
    side = min(img_a.shape[:2])
    win = min(7, side if side % 2 else side - 1)
    if win >= 3:
        out["ssim"] = float(structural_similarity(img_a, img_b, channel_axis=-1, data_range=255, win_size=win))
    else:
        out["ssim"] = math.nan
    if np.array_equal(img_a, img_b):
        out["psnr"] = math.inf
    else:
        out["psnr"] = float(peak_signal_noise_ratio(img_a, img_b, data_range=255))
    out["pixels"] = int(hit_a.size)
    return out


def difference_maps(a, b, spacing, *, background=(0, 0, 0)) -> dict:
    """Per-pixel maps behind :func:`compare`, for figures.

    Returns
    -------
    dict of ndarray, each (H, W)
        ``depth_h``: ``(depth_a - depth_b) / h`` where both hit, NaN elsewhere;
        ``normal_deg``: normal angle where both have one, NaN elsewhere;
        ``silhouette``: 0 neither, 1 only ``a``, 2 only ``b``, 3 both;
        ``colour``: mean absolute RGB difference of the shaded images, 0–255.
    """
    rgba_a, depth_a, normals_a, hit_a = _fields(a, "a")
    rgba_b, depth_b, normals_b, hit_b = _fields(b, "b")
    h = float(np.min(np.asarray(spacing, dtype=float)))
    both = hit_a & hit_b
    depth = np.where(both, (depth_a - depth_b) / h, np.nan)
    if normals_a is not None and normals_b is not None:
        angle = np.where(both, _angle_deg(normals_a, normals_b), np.nan)
    else:
        angle = np.full(hit_a.shape, np.nan)
    sil = hit_a.astype(np.uint8) + 2 * hit_b.astype(np.uint8)
    colour = np.abs(
        shaded_rgb(rgba_a, background).astype(np.int16) - shaded_rgb(rgba_b, background).astype(np.int16)
    ).mean(axis=-1)
    return {"depth_h": depth, "normal_deg": angle, "silhouette": sil, "colour": colour}
