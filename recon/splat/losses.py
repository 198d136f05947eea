"""Photometric loss (L1 + D-SSIM, as 3DGS), PSNR, and the exposure-corrected error used for evaluation."""

from __future__ import annotations

import math

import numpy as np
import torch
import torch.nn.functional as F

SSIM_WEIGHT = 0.2  # 3DGS's λ
_C1, _C2 = 0.01**2, 0.03**2


def _kernel(size: int = 11, sigma: float = 1.5) -> torch.Tensor:
    x = torch.arange(size, dtype=torch.float64) - size // 2
    g = torch.exp(-(x**2) / (2 * sigma**2))
    return g / g.sum()


_KERNEL = _kernel()


def _blur(x: torch.Tensor) -> torch.Tensor:
    """Separable 11×11 Gaussian filter (σ 1.5, zero padding) of (B, C, H, W), channel by channel."""
    k = _KERNEL.to(x.dtype)
    ch = x.shape[1]
    x = F.conv2d(x, k.view(1, 1, 1, -1).expand(ch, 1, 1, k.numel()), padding=(0, k.numel() // 2), groups=ch)
    return F.conv2d(x, k.view(1, 1, -1, 1).expand(ch, 1, k.numel(), 1), padding=(k.numel() // 2, 0), groups=ch)


def ssim(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """Mean SSIM of two (H, W, 3) images in [0, 1] (11×11 Gaussian window, σ 1.5, same padding)."""
    x, y = a.permute(2, 0, 1)[None], b.permute(2, 0, 1)[None]
    stats = _blur(torch.cat([x, y, x * x, y * y, x * y], 1))
    mu_x, mu_y, exx, eyy, exy = stats.split(3, 1)
    sxx, syy, sxy = exx - mu_x**2, eyy - mu_y**2, exy - mu_x * mu_y
    num = (2 * mu_x * mu_y + _C1) * (2 * sxy + _C2)
    den = (mu_x**2 + mu_y**2 + _C1) * (sxx + syy + _C2)
    return (num / den).mean()


def photometric_loss_torch(render: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """(1 − λ) L1 + λ (1 − SSIM) in torch ops (autograd; any device)."""
    return (1 - SSIM_WEIGHT) * (render - target).abs().mean() + SSIM_WEIGHT * (1 - ssim(render, target))


class _FusedLoss(torch.autograd.Function):
    """The loss and its gradient in one numba pass (``kernels_loss``); backward only scales the saved gradient."""

    @staticmethod
    def forward(ctx, render: torch.Tensor, target: torch.Tensor) -> torch.Tensor:  # type: ignore[override]
        from ofs_mission.recon.splat.kernels_loss import loss_and_grad

        r, t = render.detach().contiguous().numpy(), target.detach().contiguous().numpy()
        grad = np.empty_like(r) if ctx.needs_input_grad[0] else None
        value = loss_and_grad(r, t, SSIM_WEIGHT, grad)
        ctx.grad = grad
        return torch.tensor(value, dtype=render.dtype)

    @staticmethod
    def backward(ctx, g: torch.Tensor) -> tuple:  # type: ignore[override]
        grad, ctx.grad = ctx.grad, None
        return torch.from_numpy(grad) * g, None


def photometric_loss(render: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """(1 − λ) L1 + λ (1 − SSIM): fused numba kernel on CPU images, torch ops elsewhere or when the target trains."""
    if render.device.type == "cpu" and render.dim() == 3 and render.shape[-1] == 3 and not target.requires_grad \
            and render.dtype in (torch.float32, torch.float64):
        return _FusedLoss.apply(render, target.to(render.dtype))
    return photometric_loss_torch(render, target)


def psnr(mse: float) -> float:
    """PSNR in dB of a mean squared error of [0, 1] images."""
    return 10 * math.log10(1.0 / max(mse, 1e-12))


def fit_affine(render: np.ndarray, target: np.ndarray) -> np.ndarray:
    """Least-squares 3×4 colour transform taking ``render`` (H, W, 3) closest to ``target``."""
    x = np.concatenate([render.reshape(-1, 3), np.ones((render.shape[0] * render.shape[1], 1))], 1)
    sol, *_ = np.linalg.lstsq(x.astype(np.float64), target.reshape(-1, 3).astype(np.float64), rcond=None)
    return sol.T


def corrected_error(render: np.ndarray, target: np.ndarray) -> tuple[np.ndarray, float, float]:
    """(per-pixel squared error after the best affine exposure fit (H, W), raw MSE, corrected MSE)."""
    fit = fit_affine(render, target)
    corrected = np.clip(render.reshape(-1, 3) @ fit[:, :3].T + fit[:, 3], 0, 1).reshape(render.shape)
    err = ((corrected - target) ** 2).mean(-1)
    return err, float(((render - target) ** 2).mean()), float(err.mean())
