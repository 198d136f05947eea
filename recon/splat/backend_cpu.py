"""The ``cpu`` backend: numba projection and tile rasteriser wrapped as torch autograd functions.

Arrays stay in the parameters' dtype (float32 in training, float64 in the reference tests) and are shared
with torch without copies; the kernels compute in float64 either way. Outputs nobody differentiates get no
materialised zero gradients. ``torch_threads(1)`` around a training loop leaves the cores to the numba
kernels: torch's OpenMP workers spin after every parallel op and only took CPU from them.
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

import numpy as np
import torch
from numba import get_num_threads

from ofs_mission.recon.splat import kernels_project as kp
from ofs_mission.recon.splat import kernels_raster as kr
from ofs_mission.recon.splat.rasterizer import Camera, RenderResult


def _np(x: torch.Tensor, dtype: Any) -> np.ndarray:
    """A contiguous numpy view of ``x`` in ``dtype`` (a copy only where the dtype or layout differ)."""
    return np.ascontiguousarray(x.detach().cpu().numpy(), dtype=dtype)


def _dtype(x: torch.Tensor) -> Any:
    return np.float32 if x.dtype == torch.float32 else np.float64


@contextmanager
def torch_threads(count: int = 1) -> Iterator[None]:
    """Torch with ``count`` intra-op threads inside the block (the numba kernels keep theirs), restored after."""
    before = torch.get_num_threads()
    torch.set_num_threads(count)
    try:
        yield
    finally:
        torch.set_num_threads(before)


class _Project(torch.autograd.Function):
    @staticmethod
    def forward(ctx: Any, means: torch.Tensor, log_scales: torch.Tensor, quats: torch.Tensor,
                camera: Camera) -> tuple:
        n, dt = means.shape[0], _dtype(means)
        m, s, q = _np(means, dt), _np(log_scales, dt), _np(quats, dt)
        rot, trans, intr = camera.rotation.astype(np.float64), camera.translation.astype(np.float64), camera.intrinsics
        lim = kp.frustum_limits(intr, camera.width_px, camera.height_px)
        mean2d, conic, cov2d = np.zeros((n, 2), dt), np.zeros((n, 3), dt), np.zeros((n, 3), dt)
        depth, valid = np.zeros(n, dt), np.zeros(n, np.bool_)
        kp.project_forward(m, s, q, rot, trans, intr, lim, mean2d, conic, cov2d, depth, valid)
        ctx.saved = (m, s, q, rot, trans, intr, lim, conic, valid)
        ctx.set_materialize_grads(False)
        ctx.dtypes = (means.dtype, log_scales.dtype, quats.dtype)
        out = [torch.from_numpy(a) for a in (mean2d, conic, cov2d, depth)]
        valid_t = torch.from_numpy(valid)
        ctx.mark_non_differentiable(out[2], out[3], valid_t)
        return (*out, valid_t)

    @staticmethod
    def backward(ctx: Any, g_mean2d: torch.Tensor, g_conic: torch.Tensor, *_: Any) -> tuple:
        m, s, q, rot, trans, intr, lim, conic, valid = ctx.saved
        ctx.saved = None  # one backward per forward: free the arrays now, not when the graph's owner goes
        n, dt = m.shape[0], m.dtype
        gm, gs, gq = np.empty((n, 3), dt), np.empty((n, 3), dt), np.empty((n, 4), dt)
        g2 = _np(g_mean2d, dt) if g_mean2d is not None else np.zeros((n, 2), dt)
        gc = _np(g_conic, dt) if g_conic is not None else np.zeros((n, 3), dt)
        kp.project_backward(m, s, q, rot, trans, intr, lim, conic, valid, g2, gc, gm, gs, gq)
        return tuple(torch.from_numpy(a).to(d) for a, d in zip((gm, gs, gq), ctx.dtypes, strict=True)) + (None,)


class _Rasterize(torch.autograd.Function):
    @staticmethod
    def forward(ctx: Any, mean2d: torch.Tensor, conic: torch.Tensor, opacity: torch.Tensor, colors: torch.Tensor,
                cov2d: torch.Tensor, depth: torch.Tensor, valid: torch.Tensor, background: torch.Tensor,
                camera: Camera, stats: dict) -> tuple:
        w, h, dt = camera.width_px, camera.height_px, _dtype(mean2d)
        arrays = [_np(t, dt) for t in (mean2d, conic, opacity.reshape(-1), colors, background)]
        cov, dep, val = _np(cov2d, dt), _np(depth, dt), valid.numpy()
        offsets, ids = kr.bin_tiles(arrays[0], cov, arrays[2], dep, val, w, h)
        # final transmittance stays float64: the backward divides its way back from it
        image, t_final, n_last = np.empty((h, w, 3), dt), np.empty((h, w)), np.empty((h, w), np.int64)
        blends = np.zeros(get_num_threads(), np.int64)
        kr.rasterize_forward(offsets, ids, *arrays, w, h, image, t_final, n_last, blends)
        ctx.saved = (offsets, ids, arrays, t_final, n_last, w, h)
        ctx.set_materialize_grads(False)
        ctx.stats, ctx.dtypes = stats, (mean2d.dtype, conic.dtype, opacity.dtype, colors.dtype)
        stats["overlaps"] = int(ids.shape[0])
        stats["covered_px"] = int(np.count_nonzero(t_final < 1.0))
        stats["blends"] = int(blends.sum())  # (pixel, Gaussian) pairs composited
        alpha = torch.from_numpy((1.0 - t_final).astype(dt))
        ctx.mark_non_differentiable(alpha)
        return torch.from_numpy(image), alpha

    @staticmethod
    def backward(ctx: Any, g_image: torch.Tensor, _g_alpha: Any) -> tuple:
        offsets, ids, arrays, t_final, n_last, w, h = ctx.saved
        ctx.saved = None
        n, dt = arrays[0].shape[0], arrays[0].dtype
        out = np.empty((n, kr.GRAD_COLS), dt)
        g_img = _np(g_image, dt) if g_image is not None else np.zeros((h, w, 3), dt)
        kr.rasterize_backward(offsets, ids, *arrays, w, h, t_final, n_last, g_img, out, get_num_threads())
        ctx.stats["contribution"] = out[:, 9].copy()
        g = torch.from_numpy(out)
        grads = (g[:, 0:2], g[:, 2:5], g[:, 5], g[:, 6:9])
        return (*(a.to(d) for a, d in zip(grads, ctx.dtypes, strict=True)), None, None, None, None, None, None)


def render_gaussians(camera: Camera, means: torch.Tensor, quats: torch.Tensor, log_scales: torch.Tensor,
                     opacities: torch.Tensor, colors: torch.Tensor, background: torch.Tensor) -> RenderResult:
    """Project with numba, bin into tiles, composite; gradients flow to every input through our backward."""
    mean2d, conic, cov2d, depth, valid = _Project.apply(means, log_scales, quats, camera)
    stats: dict = {}
    op = opacities.reshape(-1)
    image, alpha = _Rasterize.apply(mean2d, conic, op, colors, cov2d, depth, valid, background, camera, stats)
    return RenderResult(image=image, alpha=alpha, means2d=mean2d, visible=valid, overlaps=stats["overlaps"],
                        covered_px=stats["covered_px"], stats=stats)
