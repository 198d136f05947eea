"""The ``dense`` backend: every Gaussian against every pixel in plain torch (autograd), for tests only.

Same rules as the tile rasteriser (EWA with a 0.3 px² low-pass and gsplat's frustum clamp, alpha ≤ 0.99,
alpha < 1/255 skipped, stop before transmittance falls below 1e-4), written the obvious way so the
numba kernels and their hand-written backward can be checked against torch's autograd.
"""

from __future__ import annotations

import torch

from ofs_mission.recon.splat.kernels_project import EPS2D, NEAR_M, frustum_limits
from ofs_mission.recon.splat.kernels_raster import ALPHA_MAX, ALPHA_MIN, T_MIN
from ofs_mission.recon.splat.rasterizer import Camera, RenderResult


def quat_to_rotmat(quats: torch.Tensor) -> torch.Tensor:
    """(N, 4) quaternions (w, x, y, z), any norm → (N, 3, 3) rotations."""
    w, x, y, z = torch.unbind(quats / quats.norm(dim=-1, keepdim=True), -1)
    return torch.stack([
        1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y),
        2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x),
        2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1).reshape(-1, 3, 3)


def project(camera: Camera, means: torch.Tensor, quats: torch.Tensor, log_scales: torch.Tensor) -> tuple:
    """(mean2d (N, 2), cov2d (N, 2, 2) with the low-pass, depth (N,)) in torch."""
    rot = torch.as_tensor(camera.rotation, dtype=means.dtype)
    trans = torch.as_tensor(camera.translation, dtype=means.dtype)
    fx, fy, cx, cy = camera.intrinsics
    t = means @ rot.T + trans
    tz = t[:, 2]
    lim = frustum_limits(camera.intrinsics, camera.width_px, camera.height_px)
    tx = tz * torch.clamp(t[:, 0] / tz, -lim[0], lim[1])
    ty = tz * torch.clamp(t[:, 1] / tz, -lim[2], lim[3])
    zero = torch.zeros_like(tz)
    jac = torch.stack([fx / tz, zero, -fx * tx / tz**2, zero, fy / tz, -fy * ty / tz**2], -1).reshape(-1, 2, 3)
    m = quat_to_rotmat(quats) * torch.exp(log_scales)[:, None, :]
    sigma = m @ m.transpose(1, 2)
    tm = jac @ rot
    cov2d = tm @ sigma @ tm.transpose(1, 2) + EPS2D * torch.eye(2, dtype=means.dtype)
    mean2d = torch.stack([fx * t[:, 0] / tz + cx, fy * t[:, 1] / tz + cy], -1)
    return mean2d, cov2d, tz


def render_gaussians(camera: Camera, means: torch.Tensor, quats: torch.Tensor, log_scales: torch.Tensor,
                     opacities: torch.Tensor, colors: torch.Tensor, background: torch.Tensor) -> RenderResult:
    """Dense front-to-back compositing of all Gaussians at all pixel centres (memory N × H × W)."""
    mean2d, cov2d, depth = project(camera, means, quats, log_scales)
    valid = depth > NEAR_M
    order = torch.argsort(depth.detach(), stable=True)
    order = order[valid[order]]
    conic = torch.linalg.inv(cov2d[order])
    h, w = camera.height_px, camera.width_px
    ys, xs = torch.meshgrid(torch.arange(h, dtype=means.dtype) + 0.5, torch.arange(w, dtype=means.dtype) + 0.5,
                            indexing="ij")
    dx = xs[None] - mean2d[order, 0, None, None]
    dy = ys[None] - mean2d[order, 1, None, None]
    power = -0.5 * (conic[:, 0, 0, None, None] * dx**2 + conic[:, 1, 1, None, None] * dy**2) \
        - conic[:, 0, 1, None, None] * dx * dy
    alpha = torch.clamp(opacities.reshape(-1)[order, None, None] * torch.exp(power), max=ALPHA_MAX)
    alpha = torch.where((power <= 0) & (alpha >= ALPHA_MIN), alpha, torch.zeros_like(alpha))
    after = torch.cumprod(1 - alpha, 0)
    alpha = torch.where(after >= T_MIN, alpha, torch.zeros_like(alpha))
    before = torch.cat([torch.ones_like(alpha[:1]), torch.cumprod(1 - alpha, 0)[:-1]], 0)
    weight = alpha * before
    t_final = torch.prod(1 - alpha, 0)
    image = torch.einsum("nhw,nc->hwc", weight, colors[order]) + t_final[..., None] * background
    return RenderResult(image=image, alpha=1 - t_final.detach(), means2d=mean2d, visible=valid,
                        covered_px=int((t_final < 1).sum()))
