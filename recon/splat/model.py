"""The trainable scene: Gaussians, their colour (full SH3 or compact) and per-image exposure.

Compact colour (the paper): per Gaussian the 3 DC coefficients plus an 8-d code; one shared 45×8 linear
decoder turns the code into the 45 higher-order SH3 coefficients (48 → 11 colour parameters).
"""

from __future__ import annotations

import math

import numpy as np
import torch

from ofs_mission.recon.splat.sh import colour_cpu, rgb_to_dc, sh_to_rgb

CODE_DIM = 8
REST = 15  # higher-order SH3 coefficients per channel
PER_GAUSSIAN = ("means", "log_scales", "quats", "opacity_logits", "sh_dc", "sh_rest", "codes")


class GaussianModel(torch.nn.Module):
    """Per-Gaussian parameters (``PER_GAUSSIAN`` that exist), the shared decoder and the exposure transforms."""

    def __init__(self, means: torch.Tensor, log_scales: torch.Tensor, quats: torch.Tensor, opacity_logits: torch.Tensor,
                 sh_dc: torch.Tensor, color: str, n_views: int) -> None:
        super().__init__()
        n = means.shape[0]
        self.color = color
        p = torch.nn.Parameter
        self.means, self.log_scales, self.quats = p(means), p(log_scales), p(quats)
        self.opacity_logits, self.sh_dc = p(opacity_logits), p(sh_dc)
        if color == "sh3":
            self.sh_rest = p(torch.zeros(n, REST, 3))
        else:
            self.codes = p(torch.zeros(n, CODE_DIM))
            self.decoder = p(torch.randn(REST * 3, CODE_DIM, generator=torch.Generator().manual_seed(0)) * 0.01)
        self.exposure = p(torch.cat([torch.eye(3), torch.zeros(3, 1)], 1).repeat(n_views, 1, 1))

    @classmethod
    def from_points(cls, points: np.ndarray, colors: np.ndarray, color: str, n_views: int,
                    opacity: float = 0.1) -> GaussianModel:
        """Isotropic Gaussians on the points, radius the mean distance to their 3 nearest neighbours."""
        from scipy.spatial import cKDTree

        pts = np.asarray(points, np.float64)
        k = min(4, len(pts))
        dist, _ = cKDTree(pts).query(pts, k=k)
        d = dist[:, 1:].mean(1) if k > 1 else np.full(len(pts), 1.0)
        d = np.maximum(d, 1e-3 * max(float(np.ptp(pts, 0).max()), 1e-3))
        n = len(pts)
        quats = torch.zeros(n, 4)
        quats[:, 0] = 1.0
        return cls(torch.tensor(pts, dtype=torch.float32),
                   torch.tensor(np.log(d), dtype=torch.float32)[:, None].repeat(1, 3), quats,
                   torch.full((n,), math.log(opacity / (1 - opacity))),
                   rgb_to_dc(torch.tensor(colors, dtype=torch.float32)), color, n_views)

    @property
    def count(self) -> int:
        """Number of Gaussians."""
        return int(self.means.shape[0])

    def per_gaussian(self) -> dict[str, torch.nn.Parameter]:
        """Name → parameter of everything with one row per Gaussian."""
        return {k: getattr(self, k) for k in PER_GAUSSIAN if hasattr(self, k)}

    def sh_coeffs(self) -> torch.Tensor:
        """(N, 16, 3) SH3 coefficients (the compact code decoded)."""
        rest = self.sh_rest if self.color == "sh3" else (self.codes @ self.decoder.T).reshape(-1, REST, 3)
        return torch.cat([self.sh_dc[:, None, :], rest], 1)

    def colors(self, centre: np.ndarray, degree: int) -> torch.Tensor:
        """RGB (N, 3) seen from camera centre ``centre`` with SH bands up to ``degree``."""
        c = torch.as_tensor(centre, dtype=self.means.dtype, device=self.means.device)
        if self.means.device.type == "cpu":  # numba, straight from sh_rest or the codes (no (N, 16, 3) copy)
            if self.color == "sh3":
                return colour_cpu(degree, self.sh_dc, self.means, c, rest=self.sh_rest)
            return colour_cpu(degree, self.sh_dc, self.means, c, codes=self.codes, decoder=self.decoder)
        return sh_to_rgb(degree, self.sh_coeffs(), self.means, c)

    def opacities(self) -> torch.Tensor:
        """Opacities in (0, 1)."""
        return torch.sigmoid(self.opacity_logits)

    def replace(self, tensors: dict[str, torch.Tensor]) -> None:
        """Swap per-Gaussian parameters (after densification or pruning)."""
        for name, value in tensors.items():
            setattr(self, name, torch.nn.Parameter(value))

    def parameters_per_gaussian(self) -> int:
        """Trainable numbers per Gaussian (59 for SH3, 22 for compact)."""
        return sum(int(np.prod(p.shape[1:])) for p in self.per_gaussian().values())


def apply_exposure(image: torch.Tensor, transform: torch.Tensor) -> torch.Tensor:
    """Affine colour transform (3×4) of an (H, W, 3) image: ``A · rgb + b``."""
    return image @ transform[:, :3].T + transform[:, 3]
