"""The photometric loss (1 − λ) L1 + λ (1 − SSIM) and its gradient in one numba pass over the image.

Same definition as ``losses.ssim``: an 11-tap Gaussian window (σ 1.5) applied separably with zero padding
to x, y, x², y², xy per channel, 3DGS's C1 = 0.01², C2 = 0.03², means over H × W × 3. The gradient uses
that the zero-padded symmetric blur is its own adjoint: ∂SSIM/∂x = blur(∂S/∂μx) + 2x blur(∂S/∂E[x²]) +
y blur(∂S/∂E[xy]), per pixel, divided by the pixel count. float64 arithmetic, float32 or float64 images.
"""

from __future__ import annotations

import math
import os

import numpy as np

os.environ.setdefault("NUMBA_THREADING_LAYER", "workqueue")

from numba import njit, prange  # noqa: E402

C1, C2 = 0.01**2, 0.03**2
FAST = {"nsz", "arcp", "contract", "afn", "reassoc"}


def window(size: int = 11, sigma: float = 1.5) -> np.ndarray:
    """The normalised 1-D Gaussian window of the SSIM."""
    x = np.arange(size, dtype=np.float64) - size // 2
    g = np.exp(-(x**2) / (2 * sigma**2))
    return g / g.sum()


@njit(cache=True, parallel=True, fastmath=FAST)
def _blur_rows(src: np.ndarray, k: np.ndarray, dst: np.ndarray) -> None:
    """dst[m, c, y, x] = Σ_j k[j] src[m, c, y, x + j − r] (zero outside), for maps (M, 3, H, W)."""
    n_maps, chans, h, w = src.shape
    r = k.shape[0] // 2
    for y in prange(h):
        row = np.zeros(w + 2 * r)
        for m in range(n_maps):
            for c in range(chans):
                for x in range(w):
                    row[x + r] = src[m, c, y, x]
                for x in range(w):
                    s = 0.0
                    for j in range(2 * r + 1):
                        s += k[j] * row[x + j]
                    dst[m, c, y, x] = s


@njit(cache=True, parallel=True, fastmath=FAST)
def _moments_rows(render: np.ndarray, target: np.ndarray, k: np.ndarray, dst: np.ndarray) -> None:
    """The row blur of x, y, x², y², xy per channel straight from the (H, W, 3) images into dst (5, 3, H, W)."""
    h, w, _ = render.shape
    r = k.shape[0] // 2
    for y in prange(h):
        ra = np.zeros(w + 2 * r)
        rb = np.zeros(w + 2 * r)
        for c in range(3):
            for x in range(w):
                ra[x + r] = render[y, x, c]
                rb[x + r] = target[y, x, c]
            for x in range(w):
                s0 = s1 = s2 = s3 = s4 = 0.0
                for j in range(2 * r + 1):
                    kv, a, b = k[j], ra[x + j], rb[x + j]
                    s0 += kv * a
                    s1 += kv * b
                    s2 += kv * a * a
                    s3 += kv * b * b
                    s4 += kv * a * b
                dst[0, c, y, x], dst[1, c, y, x], dst[2, c, y, x] = s0, s1, s2
                dst[3, c, y, x], dst[4, c, y, x] = s3, s4


@njit(cache=True, parallel=True, fastmath=FAST)
def _blur_cols(src: np.ndarray, k: np.ndarray, dst: np.ndarray) -> None:
    """dst[m, c, y, x] = Σ_i k[i] src[m, c, y + i − r, x] (zero outside), for maps (M, 3, H, W)."""
    n_maps, chans, h, w = src.shape
    r = k.shape[0] // 2
    for y in prange(h):
        for m in range(n_maps):
            for c in range(chans):
                for x in range(w):
                    dst[m, c, y, x] = 0.0
                for i in range(max(0, y - r), min(h, y + r + 1)):
                    kv = k[i - y + r]
                    for x in range(w):
                        dst[m, c, y, x] += kv * src[m, c, i, x]


@njit(cache=True, parallel=True, fastmath=FAST)
def _ssim_map(stats: np.ndarray, want_grad: bool, dmaps: np.ndarray) -> float:
    """Σ SSIM over pixels and channels from blurred moments; with ``want_grad`` ∂S/∂(μx, E[x²], E[xy]) in dmaps."""
    _, chans, h, w = stats.shape
    rows = np.zeros(h)
    for y in prange(h):
        acc = 0.0
        for c in range(chans):
            for x in range(w):
                mx, my = stats[0, c, y, x], stats[1, c, y, x]
                sxx = stats[2, c, y, x] - mx * mx
                syy = stats[3, c, y, x] - my * my
                sxy = stats[4, c, y, x] - mx * my
                a1, a2 = 2.0 * mx * my + C1, 2.0 * sxy + C2
                b1, b2 = mx * mx + my * my + C1, sxx + syy + C2
                den = 1.0 / (b1 * b2)
                s = a1 * a2 * den
                acc += s
                if want_grad:
                    d_a1, d_a2 = a2 * den, a1 * den
                    d_b1, d_b2 = -s / b1, -s / b2
                    dmaps[0, c, y, x] = 2.0 * my * (d_a1 - d_a2) + 2.0 * mx * (d_b1 - d_b2)
                    dmaps[1, c, y, x] = d_b2
                    dmaps[2, c, y, x] = 2.0 * d_a2
        rows[y] = acc
    return rows.sum()


@njit(cache=True, parallel=True, fastmath=FAST)
def _l1(render: np.ndarray, target: np.ndarray) -> float:
    h, w, _ = render.shape
    rows = np.zeros(h)
    for y in prange(h):
        acc = 0.0
        for x in range(w):
            for c in range(3):
                acc += abs(float(render[y, x, c]) - float(target[y, x, c]))
        rows[y] = acc
    return rows.sum()


@njit(cache=True, parallel=True, fastmath=FAST)
def _combine(render: np.ndarray, target: np.ndarray, blurred: np.ndarray, w_l1: float, w_ssim: float,
             grad: np.ndarray) -> None:
    """grad = w_l1 sign(x − y) − w_ssim (blur ∂S/∂μx + 2x blur ∂S/∂E[x²] + y blur ∂S/∂E[xy])."""
    h, w, _ = render.shape
    for y in prange(h):
        for x in range(w):
            for c in range(3):
                a, b = float(render[y, x, c]), float(target[y, x, c])
                d = a - b
                sign = 1.0 if d > 0.0 else (-1.0 if d < 0.0 else 0.0)
                dssim = blurred[0, c, y, x] + 2.0 * a * blurred[1, c, y, x] + b * blurred[2, c, y, x]
                grad[y, x, c] = w_l1 * sign - w_ssim * dssim


def loss_and_grad(render: np.ndarray, target: np.ndarray, ssim_weight: float, grad: np.ndarray | None) -> float:
    """(1 − λ) mean |render − target| + λ (1 − mean SSIM) of (H, W, 3) images; its gradient into ``grad``."""
    h, w, _ = render.shape
    n = float(h * w * 3)
    k = window()
    tmp = np.empty((5, 3, h, w))
    _moments_rows(render, target, k, tmp)
    maps = np.empty_like(tmp)
    _blur_cols(tmp, k, maps)  # the blurred moments
    dmaps = np.empty((3, 3, h, w)) if grad is not None else np.empty((3, 1, 1, 1))
    ssim_sum = _ssim_map(maps, grad is not None, dmaps)
    loss = (1 - ssim_weight) * _l1(render, target) / n + ssim_weight * (1.0 - ssim_sum / n)
    if grad is not None:
        _blur_rows(dmaps, k, tmp[:3])
        _blur_cols(tmp[:3], k, dmaps)
        _combine(render, target, dmaps, (1 - ssim_weight) / n, ssim_weight / n, grad)
    return float(loss) if math.isfinite(loss) else float("nan")
