"""The Quality Predictor (paper Sec. "Multi-view aggregation"): per-region error from its views.

Region descriptor → query q. Per branch (geometry, image): a linear embedding of each view's features,
a one-layer four-head transformer over the region's views (padding masked), a per-view error head
(the auxiliary view-level output), and q-guided attention pooling to one vector, which also gives an
initial error estimate. A two-layer fusion MLP over both pooled vectors, both estimates and the region
descriptor outputs ê_r. About 1.2 M parameters with the defaults (``parameter_count``).
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import nn


@dataclass(frozen=True, kw_only=True)
class PredictorConfig:
    """Input widths and layer sizes."""

    region_dim: int
    geometry_dim: int
    image_dim: int
    d_model: int = 192
    heads: int = 4
    ff_dim: int = 512
    fusion_dim: int = 384
    dropout: float = 0.0


@dataclass
class PredictorOutput:
    """ê_r (B,), per-branch initial estimates (B, 2) and per-view error predictions (B, V, 2)."""

    region: torch.Tensor
    branch_estimates: torch.Tensor
    view: torch.Tensor


class _Branch(nn.Module):
    """Embedding, multi-view transformer, view head and q-guided pooling of one feature branch."""

    def __init__(self, in_dim: int, c: PredictorConfig) -> None:
        super().__init__()
        self.embed = nn.Sequential(nn.Linear(in_dim, c.d_model), nn.GELU(), nn.LayerNorm(c.d_model))
        self.mixer = nn.TransformerEncoderLayer(c.d_model, c.heads, c.ff_dim, c.dropout, batch_first=True,
                                                norm_first=True)
        self.view_head = nn.Linear(c.d_model, 1)
        self.pool = nn.MultiheadAttention(c.d_model, c.heads, dropout=c.dropout, batch_first=True)
        self.estimate = nn.Linear(c.d_model, 1)

    def forward(self, x: torch.Tensor, pad: torch.Tensor, q: torch.Tensor) -> tuple[torch.Tensor, ...]:
        h = self.mixer(self.embed(x), src_key_padding_mask=pad)
        pooled, _ = self.pool(q[:, None, :], h, h, key_padding_mask=pad, need_weights=False)
        pooled = pooled[:, 0]
        return pooled, self.estimate(pooled)[:, 0], self.view_head(h)[..., 0]


class QualityPredictor(nn.Module):
    """ê_r from a region descriptor (B, R), view features (B, V, G) and (B, V, I), and a valid mask (B, V)."""

    def __init__(self, config: PredictorConfig) -> None:
        super().__init__()
        c = config
        self.config = c
        self.query = nn.Sequential(nn.Linear(c.region_dim, c.d_model), nn.GELU(), nn.Linear(c.d_model, c.d_model))
        self.geometry = _Branch(c.geometry_dim, c)
        self.image = _Branch(c.image_dim, c)
        self.fusion = nn.Sequential(nn.Linear(2 * c.d_model + 2 + c.region_dim, c.fusion_dim), nn.GELU(),
                                    nn.Linear(c.fusion_dim, 1))

    def forward(self, region: torch.Tensor, geometry: torch.Tensor, image: torch.Tensor,
                valid: torch.Tensor) -> PredictorOutput:
        """Padded views (``valid`` False) never affect the output; a region needs at least one valid view."""
        pad = ~valid.bool()
        if bool(pad.all(1).any()):
            raise ValueError("every region needs at least one valid view")
        keep = (~pad)[..., None]
        geometry = torch.where(keep, geometry, torch.zeros_like(geometry))  # padding (even NaN) never enters a matmul
        image = torch.where(keep, image, torch.zeros_like(image))
        q = self.query(region)
        g_vec, g_est, g_view = self.geometry(geometry, pad, q)
        i_vec, i_est, i_view = self.image(image, pad, q)
        est = torch.stack([g_est, i_est], 1)
        out = self.fusion(torch.cat([g_vec, i_vec, est, region], 1))[:, 0]
        return PredictorOutput(out, est, torch.stack([g_view, i_view], -1))


def parameter_count(model: nn.Module) -> int:
    """Number of trainable parameters."""
    return sum(p.numel() for p in model.parameters() if p.requires_grad)
