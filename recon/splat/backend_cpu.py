"""The ``cpu`` backend: numba projection and tile rasteriser wrapped as torch autograd functions."""

from __future__ import annotations

from typing import Any

import numpy as np
import torch
from numba import get_num_threads

from ofs_mission.recon.splat import kernels_project as kp
from ofs_mission.recon.splat import kernels_raster as kr
from ofs_mission.recon.splat.rasterizer import Camera, RenderResult


def _np(x: torch.Tensor) -> np.ndarray:
    return np.ascontiguousarray(x.detach().cpu().numpy(), dtype=np.float64)


class _Project(torch.autograd.Function):
    @staticmethod
    def forward(ctx: Any, means: torch.Tensor, log_scales: torch.Tensor, quats: torch.Tensor,
                camera: Camera) -> tuple:
        n = means.shape[0]
        m, s, q = _np(means), _np(log_scales), _np(quats)
        rot, trans, intr = camera.rotation.astype(np.float64), camera.translation.astype(np.float64), camera.intrinsics
        lim = kp.frustum_limits(intr, camera.width_px, camera.height_px)
        mean2d, conic, cov2d = np.zeros((n, 2)), np.zeros((n, 3)), np.zeros((n, 3))
        depth, valid = np.zeros(n), np.zeros(n, np.bool_)
        kp.project_forward(m, s, q, rot, trans, intr, lim, mean2d, conic, cov2d, depth, valid)
        ctx.saved = (m, s, q, rot, trans, intr, lim, conic, valid)
        ctx.dtype = means.dtype
        out = [torch.from_numpy(a).to(means.dtype) for a in (mean2d, conic, cov2d, depth)]
        valid_t = torch.from_numpy(valid)
        ctx.mark_non_differentiable(out[2], out[3], valid_t)
        return (*out, valid_t)

    @staticmethod
    def backward(ctx: Any, g_mean2d: torch.Tensor, g_conic: torch.Tensor, *_: Any) -> tuple:
        m, s, q, rot, trans, intr, lim, conic, valid = ctx.saved
        n = m.shape[0]
        gm, gs, gq = np.zeros((n, 3)), np.zeros((n, 3)), np.zeros((n, 4))
        g2 = _np(g_mean2d) if g_mean2d is not None else np.zeros((n, 2))
        gc = _np(g_conic) if g_conic is not None else np.zeros((n, 3))
        kp.project_backward(m, s, q, rot, trans, intr, lim, conic, valid, g2, gc, gm, gs, gq)
        return (torch.from_numpy(gm).to(ctx.dtype), torch.from_numpy(gs).to(ctx.dtype),
                torch.from_numpy(gq).to(ctx.dtype), None)


class _Rasterize(torch.autograd.Function):
    @staticmethod
    def forward(ctx: Any, mean2d: torch.Tensor, conic: torch.Tensor, opacity: torch.Tensor, colors: torch.Tensor,
                cov2d: torch.Tensor, depth: torch.Tensor, valid: torch.Tensor, background: torch.Tensor,
                camera: Camera, stats: dict) -> tuple:
        w, h = camera.width_px, camera.height_px
        arrays = [_np(t) for t in (mean2d, conic, opacity.reshape(-1), colors, background)]
        cov, dep, val = _np(cov2d), _np(depth), valid.numpy()
        offsets, ids = kr.bin_tiles(arrays[0], cov, arrays[2], dep, val, w, h)
        image, t_final, n_last = np.zeros((h, w, 3)), np.ones((h, w)), np.zeros((h, w), np.int64)
        kr.rasterize_forward(offsets, ids, *arrays, w, h, image, t_final, n_last)
        ctx.saved = (offsets, ids, arrays, t_final, n_last, w, h)
        ctx.dtype, ctx.stats = mean2d.dtype, stats
        stats["overlaps"] = int(ids.shape[0])
        stats["covered_px"] = int(np.count_nonzero(t_final < 1.0))
        alpha = torch.from_numpy(1.0 - t_final).to(mean2d.dtype)
        ctx.mark_non_differentiable(alpha)
        return torch.from_numpy(image).to(mean2d.dtype), alpha

    @staticmethod
    def backward(ctx: Any, g_image: torch.Tensor, _g_alpha: Any) -> tuple:
        offsets, ids, arrays, t_final, n_last, w, h = ctx.saved
        n = arrays[0].shape[0]
        out = np.zeros((n, kr.GRAD_COLS))
        kr.rasterize_backward(offsets, ids, *arrays, w, h, t_final, n_last, _np(g_image), out, get_num_threads())
        ctx.stats["contribution"] = out[:, 9].copy()
        g = torch.from_numpy(out).to(ctx.dtype)
        return g[:, 0:2], g[:, 2:5], g[:, 5:6].reshape(arrays[2].shape), g[:, 6:9], \
            None, None, None, None, None, None


def render_gaussians(camera: Camera, means: torch.Tensor, quats: torch.Tensor, log_scales: torch.Tensor,
                     opacities: torch.Tensor, colors: torch.Tensor, background: torch.Tensor) -> RenderResult:
    """Project with numba, bin into tiles, composite; gradients flow to every input through our backward."""
    mean2d, conic, cov2d, depth, valid = _Project.apply(means, log_scales, quats, camera)
    stats: dict = {}
    op = opacities.reshape(-1)
    image, alpha = _Rasterize.apply(mean2d, conic, op, colors, cov2d, depth, valid, background, camera, stats)
    return RenderResult(image=image, alpha=alpha, means2d=mean2d, visible=valid, overlaps=stats["overlaps"],
                        covered_px=stats["covered_px"], stats=stats)
