"""The ``cuda`` backend: gsplat's ``rasterization()`` behind the same interface (needs ``.[cuda]`` and a GPU)."""

from __future__ import annotations

import torch

from ofs_mission.recon.splat.rasterizer import Camera, RenderResult


class _Means2d:
    """gsplat's (1, N, 2) screen means seen as (N, 2): its gradient is read after backward."""

    def __init__(self, batched: torch.Tensor) -> None:
        self._t = batched
        batched.retain_grad()

    def retain_grad(self) -> None:
        """Already retained when gsplat returned it."""

    @property
    def grad(self) -> torch.Tensor | None:
        return None if self._t.grad is None else self._t.grad[0]

    def detach(self) -> torch.Tensor:
        return self._t[0].detach()


def render_gaussians(camera: Camera, means: torch.Tensor, quats: torch.Tensor, log_scales: torch.Tensor,
                     opacities: torch.Tensor, colors: torch.Tensor, background: torch.Tensor) -> RenderResult:
    """gsplat's CUDA rasteriser with colours precomputed (the same EWA, low-pass 0.3 and near plane as ours)."""
    from gsplat import rasterization

    dev = means.device
    viewmat = torch.as_tensor(camera.viewmat(), dtype=means.dtype, device=dev)[None]
    K = torch.as_tensor(camera.K(), dtype=means.dtype, device=dev)[None]
    image, alpha, meta = rasterization(means, quats, torch.exp(log_scales), opacities.reshape(-1), colors,
                                       viewmat, K, camera.width_px, camera.height_px, near_plane=0.01, eps2d=0.3,
                                       packed=False, backgrounds=background.to(dev)[None])
    radii = meta["radii"][0]
    visible = (radii > 0).all(-1) if radii.dim() == 2 else radii > 0
    return RenderResult(image=image[0], alpha=alpha[0, ..., 0].detach(), means2d=_Means2d(meta["means2d"]),
                        visible=visible, overlaps=int(meta.get("isect_ids", torch.empty(0)).numel()),
                        covered_px=int((alpha[0, ..., 0] > 0).sum()))
