"""Real spherical harmonics up to degree 3 (the 3DGS constants): view-dependent colour per Gaussian."""

from __future__ import annotations

import numpy as np
import torch

C0 = 0.28209479177387814
C1 = 0.4886025119029199
C2 = (1.0925484305920792, -1.0925484305920792, 0.31539156525252005, -1.0925484305920792, 0.5462742152960396)
C3 = (-0.5900435899266435, 2.890611442640554, -0.4570457994644658, 0.3731763325901154, -0.4570457994644658,
      1.445305721320277, -0.5900435899266435)


def sh_bases(degree: int, dirs: torch.Tensor) -> torch.Tensor:
    """(N, (degree + 1)²) basis values at unit directions ``dirs`` (N, 3)."""
    x, y, z = torch.unbind(dirs, -1)
    out = [torch.full_like(x, C0)]
    if degree >= 1:
        out += [-C1 * y, C1 * z, -C1 * x]
    if degree >= 2:
        xx, yy, zz = x * x, y * y, z * z
        out += [C2[0] * x * y, C2[1] * y * z, C2[2] * (2 * zz - xx - yy), C2[3] * x * z, C2[4] * (xx - yy)]
    if degree >= 3:
        out += [C3[0] * y * (3 * xx - yy), C3[1] * x * y * z, C3[2] * y * (4 * zz - xx - yy),
                C3[3] * z * (2 * zz - 3 * xx - 3 * yy), C3[4] * x * (4 * zz - xx - yy), C3[5] * z * (xx - yy),
                C3[6] * x * (xx - 3 * yy)]
    return torch.stack(out, -1)


def sh_to_rgb(degree: int, coeffs: torch.Tensor, means: torch.Tensor, centre: torch.Tensor) -> torch.Tensor:
    """RGB (N, 3) of SH ``coeffs`` (N, K, 3) seen from ``centre``: 3DGS's ``max(SH · basis + 0.5, 0)``."""
    dirs = means - centre
    dirs = dirs / dirs.norm(dim=-1, keepdim=True).clamp_min(1e-12)
    k = (degree + 1) ** 2
    rgb = (sh_bases(degree, dirs)[..., None] * coeffs[:, :k]).sum(-2)
    return torch.clamp_min(rgb + 0.5, 0.0)


class _Colour(torch.autograd.Function):
    @staticmethod
    def forward(ctx, dc: torch.Tensor, rest: torch.Tensor | None, codes: torch.Tensor | None,
                decoder: torch.Tensor | None, means: torch.Tensor, centre: torch.Tensor, degree: int) -> torch.Tensor:
        from ofs_mission.recon.splat import kernels_sh

        compact = rest is None
        arrays = [np.ascontiguousarray(t.detach().numpy()) if t is not None else np.zeros((1,) * nd, np.float32)
                  for t, nd in ((dc, 2), (rest, 3), (codes, 2), (decoder, 2), (means, 2))]
        o = centre.detach().double().numpy()
        rgb = np.empty((means.shape[0], 3), arrays[0].dtype)
        kernels_sh.colour_forward(*arrays[:4], compact, arrays[4], o, degree, rgb)
        ctx.saved = (arrays, compact, o, degree, rgb)
        ctx.dtypes = [t.dtype if t is not None else None for t in (dc, rest, codes, decoder, means)]
        return torch.from_numpy(rgb)

    @staticmethod
    def backward(ctx, g_rgb: torch.Tensor) -> tuple:
        from numba import get_num_threads

        from ofs_mission.recon.splat import kernels_sh

        arrays, compact, o, degree, rgb = ctx.saved
        ctx.saved = None  # one backward per forward: free the arrays now
        grads = [np.empty_like(a) for a in arrays]
        kernels_sh.colour_backward(*arrays[:4], compact, arrays[4], o, degree, rgb,
                                   np.ascontiguousarray(g_rgb.numpy(), dtype=rgb.dtype), *grads, get_num_threads())
        out = [torch.from_numpy(g).to(d) if d is not None else None for g, d in zip(grads, ctx.dtypes, strict=True)]
        return (*out[:4], out[4], None, None)


def colour_cpu(degree: int, dc: torch.Tensor, means: torch.Tensor, centre: torch.Tensor,
               rest: torch.Tensor | None = None, codes: torch.Tensor | None = None,
               decoder: torch.Tensor | None = None) -> torch.Tensor:
    """``sh_to_rgb`` of [dc, rest] (or of [dc, codes @ decoderᵀ], compact) in one numba pass each way, without
    materialising the (N, 16, 3) coefficients or their gradient (CPU tensors)."""
    if (rest is None) == (codes is None or decoder is None):
        raise ValueError("colour_cpu needs rest, or codes and decoder")
    return _Colour.apply(dc, rest, codes, decoder, means, centre, degree)


def rgb_to_dc(rgb: torch.Tensor) -> torch.Tensor:
    """DC coefficient that renders ``rgb`` from every direction."""
    return (rgb - 0.5) / C0
