"""Image-branch features of each observation's patch, as float32 numpy (images are (H, W, 3) uint8 sRGB).

Local colour statistics, gradient energy, texture entropy, saturation and specular/clipped-pixel
cues, and the frame's exposure (mean luminance of the whole image, and the patch's relative to it).
A pretrained encoder can later add columns through the same per-view call.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from scipy.stats import entropy

from ofs_mission.quality.association import Association

IMAGE_COLUMNS = ("mean_r", "mean_g", "mean_b", "std_r", "std_g", "std_b", "gradient_energy", "entropy_bits",
                 "saturation_mean", "specular_fraction", "clipped_fraction", "frame_luminance",
                 "relative_luminance")
LUMA = np.array([0.299, 0.587, 0.114])  # Rec. 601 weights, as PIL/OpenCV's grey conversion
ENTROPY_BINS = 32
CLIP_LEVEL = 250 / 255
SPECULAR_VALUE, SPECULAR_SATURATION = 0.9, 0.15
IMAGE_THREADS = 2  # views in flight at once (the machine target is two cores)


def patch_features(patch: np.ndarray, frame_luminance: float) -> np.ndarray:
    """Features of one (h, w, 3) uint8 patch (see ``IMAGE_COLUMNS``)."""
    x = np.asarray(patch, float).reshape(-1, 3) / 255.0
    grey = (np.asarray(patch, float) / 255.0) @ LUMA
    gx, gy = np.diff(grey, axis=1), np.diff(grey, axis=0)
    energy = (float((gx ** 2).mean()) if gx.size else 0.0) + (float((gy ** 2).mean()) if gy.size else 0.0)
    hist = np.histogram(grey, bins=ENTROPY_BINS, range=(0.0, 1.0))[0]
    hi, lo = x.max(1), x.min(1)
    sat = np.where(hi > 0, (hi - lo) / np.where(hi > 0, hi, 1.0), 0.0)
    specular = float(((hi > SPECULAR_VALUE) & (sat < SPECULAR_SATURATION)).mean())
    clipped = float((hi >= CLIP_LEVEL).mean())
    lum = float(grey.mean())
    return np.array([*x.mean(0), *x.std(0), energy, float(entropy(hist, base=2)), float(sat.mean()), specular,
                     clipped, frame_luminance, lum / max(frame_luminance, 1e-6)], np.float32)


def frame_luminance(image: np.ndarray) -> float:
    """Mean Rec. 601 luminance of a whole frame in [0, 1] (its exposure)."""
    return float(((np.asarray(image, float) / 255.0) @ LUMA).mean())


def image_features(assoc: Association, load_image: Callable[[int], np.ndarray]) -> np.ndarray:
    """(M, len(IMAGE_COLUMNS)) features of every observation row; each view's image is loaded once.

    Per view, summed-area tables of every per-pixel term (and a 32-bin integral histogram) give each
    box's features in O(1) pixels, instead of one pass over every patch (``patch_features`` is the
    per-patch reference the tests compare against).
    """
    from concurrent.futures import ThreadPoolExecutor

    out = np.zeros((len(assoc), len(IMAGE_COLUMNS)), np.float32)
    order = np.argsort(assoc.view, kind="stable")
    views, starts = np.unique(assoc.view[order], return_index=True)
    groups = np.split(order, starts[1:]) if len(order) else []

    def one(k: int) -> None:  # the compiled tables release the GIL: two views at a time on two cores
        rows = groups[k]
        out[rows] = boxes_features(load_image(int(views[k])), assoc.box[rows])

    with ThreadPoolExecutor(max_workers=IMAGE_THREADS) as pool:
        list(pool.map(one, range(len(views))))
    return out


def boxes_features(image: np.ndarray, boxes: np.ndarray) -> np.ndarray:
    """Features of many (u0, v0, u1, v1) boxes of one (H, W, 3) uint8 image, as ``patch_features`` computes them."""
    from ofs_mission.quality.kernels import box_sums, integral_tables

    img = np.ascontiguousarray(image, np.uint8)
    h, w = img.shape[:2]
    b = np.asarray(boxes, int).reshape(-1, 4)
    u0, v0 = np.clip(b[:, 0], 0, w - 1), np.clip(b[:, 1], 0, h - 1)
    u1, v1 = np.clip(np.maximum(b[:, 2], u0 + 1), 1, w), np.clip(np.maximum(b[:, 3], v0 + 1), 1, h)
    terms, hist, gx_t, gy_t = integral_tables(img, ENTROPY_BINS, LUMA, CLIP_LEVEL, SPECULAR_VALUE,
                                              SPECULAR_SATURATION)
    n = ((v1 - v0) * (u1 - u0)).astype(float)
    sums = box_sums(terms, u0, v0, u1, v1) / n[:, None]
    mean, sq = sums[:, :3], sums[:, 3:6]
    gx = box_sums(gx_t, u0, v0, np.maximum(u1 - 1, u0), v1)[:, 0]
    gy = box_sums(gy_t, u0, v0, u1, np.maximum(v1 - 1, v0))[:, 0]
    nx, ny = (v1 - v0) * (u1 - u0 - 1), (v1 - v0 - 1) * (u1 - u0)
    energy = np.where(nx > 0, gx / np.maximum(nx, 1), 0.0) + np.where(ny > 0, gy / np.maximum(ny, 1), 0.0)
    p = box_sums(hist, u0, v0, u1, v1) / n[:, None]
    with np.errstate(divide="ignore", invalid="ignore"):
        ent = -np.where(p > 0, p * np.log2(p), 0.0).sum(1)
    frame = float(terms[h, w, 9]) / (h * w)
    cols = [mean, np.sqrt(np.maximum(sq - mean ** 2, 0.0)), energy, ent, sums[:, 6], sums[:, 7], sums[:, 8],
            np.full(len(b), frame), sums[:, 9] / max(frame, 1e-6)]
    return np.column_stack(cols).astype(np.float32)
