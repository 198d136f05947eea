"""The photometric loss (1 − λ) L1 + λ (1 − SSIM) and its gradient in one numba pass over the image.

Same definition as ``losses.ssim``: an 11-tap Gaussian window (σ 1.5) applied separably with zero padding
to x, y, x², y², xy per channel, 3DGS's C1 = 0.01², C2 = 0.03², means over H × W × 3. The gradient uses
that the zero-padded symmetric blur is its own adjoint: ∂SSIM/∂x = blur(∂S/∂μx) + 2x blur(∂S/∂E[x²]) +
y blur(∂S/∂E[xy]), per pixel, divided by the pixel count. Both passes work on bands of rows whose blurred
moments stay in cache. float64 arithmetic, float32 or float64 images.
"""

from __future__ import annotations

import math
import os

import numpy as np

os.environ.setdefault("NUMBA_THREADING_LAYER", "workqueue")

from numba import njit, prange  # noqa: E402

from ofs_mission.recon.splat.losses import _C1 as C1  # noqa: E402  # the torch loss's constants and window
from ofs_mission.recon.splat.losses import _C2 as C2  # noqa: E402
from ofs_mission.recon.splat.losses import _KERNEL  # noqa: E402

FAST = {"nsz", "arcp", "contract", "afn", "reassoc"}


BAND = 32  # image rows per work item: a band's blurred moments stay in cache between the row and column pass


@njit(cache=True, inline="always")
def _band(h: int, band: int, r: int, bi: int) -> tuple:
    """Rows [y0, y1) of band ``bi`` and the rows [ya, yb) its column blur reads."""
    y0 = bi * band
    y1 = min(h, y0 + band)
    return y0, y1, max(0, y0 - r), min(h, y1 + r)


@njit(cache=True, parallel=True, fastmath=FAST)
def _ssim_pass(render: np.ndarray, target: np.ndarray, k: np.ndarray, want_grad: bool, dmaps: np.ndarray,
               sums: np.ndarray) -> None:
    """Per band of rows: row blur of x, y, x², y², xy (band ± radius), column blur, SSIM; Σ SSIM and Σ |x − y|
    per band into sums (bands, 2); with ``want_grad`` ∂S/∂(μx, E[x²], E[xy]) per pixel into dmaps (3, 3, H, W)."""
    h, w, _ = render.shape
    r = k.shape[0] // 2
    for bi in prange(sums.shape[0]):
        y0, y1, ya, yb = _band(h, BAND, r, bi)
        rows = np.empty((5, yb - ya, w))
        ra = np.zeros(w + 2 * r)
        rb = np.zeros(w + 2 * r)
        mom = np.empty((5, w))
        acc_s = acc_l1 = 0.0
        for c in range(3):
            for y in range(ya, yb):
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
                    rows[0, y - ya, x], rows[1, y - ya, x], rows[2, y - ya, x] = s0, s1, s2
                    rows[3, y - ya, x], rows[4, y - ya, x] = s3, s4
            for y in range(y0, y1):
                mom[:] = 0.0
                for i in range(max(0, y - r), min(h, y + r + 1)):
                    kv = k[i - y + r]
                    for m in range(5):
                        for x in range(w):
                            mom[m, x] += kv * rows[m, i - ya, x]
                for x in range(w):
                    acc_l1 += abs(float(render[y, x, c]) - float(target[y, x, c]))
                    mx, my = mom[0, x], mom[1, x]
                    sxx = mom[2, x] - mx * mx
                    syy = mom[3, x] - my * my
                    sxy = mom[4, x] - mx * my
                    a1, a2 = 2.0 * mx * my + C1, 2.0 * sxy + C2
                    b1, b2 = mx * mx + my * my + C1, sxx + syy + C2
                    den = 1.0 / (b1 * b2)
                    s = a1 * a2 * den
                    acc_s += s
                    if want_grad:
                        d_a1, d_a2 = a2 * den, a1 * den
                        d_b1, d_b2 = -s / b1, -s / b2
                        dmaps[0, c, y, x] = 2.0 * my * (d_a1 - d_a2) + 2.0 * mx * (d_b1 - d_b2)
                        dmaps[1, c, y, x] = d_b2
                        dmaps[2, c, y, x] = 2.0 * d_a2
        sums[bi, 0], sums[bi, 1] = acc_s, acc_l1


@njit(cache=True, parallel=True, fastmath=FAST)
def _grad_pass(render: np.ndarray, target: np.ndarray, k: np.ndarray, dmaps: np.ndarray, w_l1: float,
               w_ssim: float, n_bands: int, grad: np.ndarray) -> None:
    """grad = w_l1 sign(x − y) − w_ssim (blur ∂S/∂μx + 2x blur ∂S/∂E[x²] + y blur ∂S/∂E[xy]), band by band
    (the zero-padded symmetric blur is its own adjoint)."""
    h, w, _ = render.shape
    r = k.shape[0] // 2
    for bi in prange(n_bands):
        y0, y1, ya, yb = _band(h, BAND, r, bi)
        rows = np.empty((3, yb - ya, w))
        pad = np.zeros(w + 2 * r)
        blur = np.empty((3, w))
        for c in range(3):
            for m in range(3):
                for y in range(ya, yb):
                    for x in range(w):
                        pad[x + r] = dmaps[m, c, y, x]
                    for x in range(w):
                        s = 0.0
                        for j in range(2 * r + 1):
                            s += k[j] * pad[x + j]
                        rows[m, y - ya, x] = s
            for y in range(y0, y1):
                blur[:] = 0.0
                for i in range(max(0, y - r), min(h, y + r + 1)):
                    kv = k[i - y + r]
                    for m in range(3):
                        for x in range(w):
                            blur[m, x] += kv * rows[m, i - ya, x]
                for x in range(w):
                    a, b = float(render[y, x, c]), float(target[y, x, c])
                    d = a - b
                    sign = 1.0 if d > 0.0 else (-1.0 if d < 0.0 else 0.0)
                    grad[y, x, c] = w_l1 * sign - w_ssim * (blur[0, x] + 2.0 * a * blur[1, x] + b * blur[2, x])


_WINDOW = _KERNEL.numpy()


def loss_and_grad(render: np.ndarray, target: np.ndarray, ssim_weight: float, grad: np.ndarray | None) -> float:
    """(1 − λ) mean |render − target| + λ (1 − mean SSIM) of (H, W, 3) images; its gradient into ``grad``.

    Two parallel passes over bands of rows (moments → SSIM, then the adjoint blur → gradient); the only
    image-sized intermediate is the three ∂S maps per channel, kept in the images' dtype."""
    h, w, _ = render.shape
    n = float(h * w * 3)
    n_bands = (h + BAND - 1) // BAND
    sums = np.empty((n_bands, 2))
    dmaps = np.empty((3, 3, h, w), render.dtype) if grad is not None else np.empty((3, 1, 1, 1), render.dtype)
    _ssim_pass(render, target, _WINDOW, grad is not None, dmaps, sums)
    ssim_sum, l1_sum = sums[:, 0].sum(), sums[:, 1].sum()
    loss = (1 - ssim_weight) * l1_sum / n + ssim_weight * (1.0 - ssim_sum / n)
    if grad is not None:
        _grad_pass(render, target, _WINDOW, dmaps, (1 - ssim_weight) / n, ssim_weight / n, n_bands, grad)
    return float(loss) if math.isfinite(loss) else float("nan")
