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

    def forward(self, x: torch.Tensor, pad: torch.Tensor | None, q: torch.Tensor) -> tuple[torch.Tensor, ...]:
        h = self.mixer(self.embed(x), src_key_padding_mask=pad)  # None: no padding (faster unmasked kernels)
        if self.training:
            pooled, _ = self.pool(q[:, None, :], h, h, key_padding_mask=pad, need_weights=False)
            pooled = pooled[:, 0]
        else:
            pooled = single_query_attention(self.pool, q, h, pad)
        return pooled, self.estimate(pooled)[:, 0], self.view_head(h)[..., 0]


def single_query_attention(mha: nn.MultiheadAttention, q: torch.Tensor, h: torch.Tensor,
                           pad: torch.Tensor | None) -> torch.Tensor:
    """``mha(q[:, None], h, h)[:, 0]`` (no dropout) with the key/value projections moved off the views.

    With one query per region, scoresₕ = (W_q q + b_q)ₕ · (W_k h + b_k)ₕ = h · W_kₕᵀ(W_q q + b_q)ₕ + const,
    and Σ aₜ (W_v hₜ + b_v) = W_v (Σ aₜ hₜ) + b_v, so each view costs a dot product per head instead of two
    d × d projections (the constant drops out of the softmax). Same numbers up to rounding.
    """
    d, heads = mha.embed_dim, mha.num_heads
    hd = d // heads
    w_q, w_k, w_v = mha.in_proj_weight.split(d)
    b_q, _, b_v = mha.in_proj_bias.split(d)
    qh = (q @ w_q.T + b_q).view(-1, heads, hd) / hd ** 0.5  # (B, H, hd)
    u = torch.einsum("bhe,hed->bhd", qh, w_k.view(heads, hd, d))  # (B, H, D): W_kₕᵀ qₕ
    scores = torch.einsum("bvd,bhd->bhv", h, u)
    if pad is not None:
        scores = scores.masked_fill(pad[:, None, :], float("-inf"))
    mixed = torch.einsum("bhv,bvd->bhd", scores.softmax(-1), h)  # (B, H, D): Σ aₜ hₜ per head
    out = torch.einsum("bhd,hed->bhe", mixed, w_v.view(heads, hd, d)).reshape(-1, d) + b_v
    return mha.out_proj(out)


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
        mask: torch.Tensor | None = None
        if bool(pad.any()):
            keep = (~pad)[..., None]
            geometry = torch.where(keep, geometry, torch.zeros_like(geometry))  # padding (even NaN) stays out
            image = torch.where(keep, image, torch.zeros_like(image))
            mask = pad
        q = self.query(region)
        g_vec, g_est, g_view = self.geometry(geometry, mask, q)
        i_vec, i_est, i_view = self.image(image, mask, q)
        est = torch.stack([g_est, i_est], 1)
        out = self.fusion(torch.cat([g_vec, i_vec, est, region], 1))[:, 0]
        return PredictorOutput(out, est, torch.stack([g_view, i_view], -1))


def parameter_count(model: nn.Module) -> int:
    """Number of trainable parameters."""
    return sum(p.numel() for p in model.parameters() if p.requires_grad)
