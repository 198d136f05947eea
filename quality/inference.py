"""Eval-mode forward of the Quality Predictor for batches without padding, on the trained weights as they are.

``QualityPredictor.forward`` goes through ``nn.TransformerEncoderLayer`` and computes what prediction
never reads (the per-view error heads). Here each branch is written out as the same operations in the
same order — embedding, pre-norm self-attention (``scaled_dot_product_attention``), pre-norm ReLU
feed-forward, q-guided pooling — on flat (B·V, D) rows, so every matrix product is one large GEMM and
no padding mask is needed (``model_io`` groups regions by view count). Same numbers as the module up to
float32 rounding (``tests/quality/test_quality_inference.py`` checks ≤ 1e-4 against a per-region forward).
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn.functional as F

from ofs_mission.quality.model import QualityPredictor, _Branch, single_query_attention


@dataclass(frozen=True)
class _BranchWeights:
    """One branch's parameters, detached, in the layout the flat forward uses."""

    embed: tuple[torch.Tensor, torch.Tensor]
    embed_norm: tuple[torch.Tensor, torch.Tensor, float]
    norm1: tuple[torch.Tensor, torch.Tensor, float]
    in_proj: tuple[torch.Tensor, torch.Tensor]
    out_proj: tuple[torch.Tensor, torch.Tensor]
    norm2: tuple[torch.Tensor, torch.Tensor, float]
    linear1: tuple[torch.Tensor, torch.Tensor]
    linear2_t: torch.Tensor  # (ff, d), transposed once for addmm
    linear2_bias: torch.Tensor
    heads: int
    branch: _Branch

    @classmethod
    def of(cls, b: _Branch) -> _BranchWeights:
        """Read the weights of a trained branch (an encoder layer other than pre-norm ReLU is refused)."""
        mx, sa = b.mixer, b.mixer.self_attn
        if not mx.norm_first or getattr(mx, "activation_relu_or_gelu", 0) != 1 or not sa._qkv_same_embed_dim:
            raise ValueError("the flat forward needs a pre-norm, ReLU encoder layer with packed q/k/v weights")

        def p(t: torch.Tensor) -> torch.Tensor:
            return t.detach().contiguous()

        def norm(n: torch.nn.LayerNorm) -> tuple[torch.Tensor, torch.Tensor, float]:
            return p(n.weight), p(n.bias), float(n.eps)

        return cls(embed=(p(b.embed[0].weight), p(b.embed[0].bias)), embed_norm=norm(b.embed[2]), norm1=norm(mx.norm1),
                   in_proj=(p(sa.in_proj_weight), p(sa.in_proj_bias)), out_proj=(p(sa.out_proj.weight),
                                                                                 p(sa.out_proj.bias)),
                   norm2=norm(mx.norm2), linear1=(p(mx.linear1.weight), p(mx.linear1.bias)),
                   linear2_t=p(mx.linear2.weight.T), linear2_bias=p(mx.linear2.bias), heads=sa.num_heads, branch=b)


class FlatPredictor:
    """ê_r (raw, unclipped) of regions whose ``V`` views are all valid: ``(B, R), (B, V, G), (B, V, I) → (B,)``."""

    def __init__(self, model: QualityPredictor) -> None:
        self.model = model
        self.geometry = _BranchWeights.of(model.geometry)
        self.image = _BranchWeights.of(model.image)

    def __call__(self, region: torch.Tensor, geometry: torch.Tensor, image: torch.Tensor) -> torch.Tensor:
        m = self.model
        q = m.query(region)
        g_vec, g_est = _branch(self.geometry, geometry, q)
        i_vec, i_est = _branch(self.image, image, q)
        return m.fusion(torch.cat([g_vec, i_vec, g_est[:, None], i_est[:, None], region], 1))[:, 0]


def _branch(w: _BranchWeights, x: torch.Tensor, q: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Pooled vector and initial estimate of one branch (``_Branch.forward`` in eval mode, no padding)."""
    b, v, _ = x.shape
    d = w.embed[0].shape[0]
    hd = d // w.heads
    e = F.layer_norm(F.gelu(F.linear(x.reshape(b * v, -1), *w.embed)), (d,), *w.embed_norm)
    qkv = F.linear(F.layer_norm(e, (d,), *w.norm1), *w.in_proj).view(b, v, 3, w.heads, hd)
    qh, kh, vh = (t.transpose(1, 2) for t in qkv.unbind(2))  # (B, H, V, hd) views, no copies
    att = F.scaled_dot_product_attention(qh, kh, vh).transpose(1, 2).reshape(b * v, d)
    h1 = F.linear(att, *w.out_proj).add_(e)  # x + self_attn(norm1(x))
    f = F.linear(F.layer_norm(h1, (d,), *w.norm2), *w.linear1).relu_()
    h = torch.addmm(h1, f, w.linear2_t).add_(w.linear2_bias).view(b, v, d)  # + linear2(relu(linear1(norm2(·))))
    pooled = single_query_attention(w.branch.pool, q, h, None)
    return pooled, w.branch.estimate(pooled)[:, 0]
