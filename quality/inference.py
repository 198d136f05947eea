"""Eval-mode forward of the Quality Predictor for batches without padding, in float32 or bfloat16.

``QualityPredictor.forward`` goes through ``nn.TransformerEncoderLayer`` and computes what prediction
never reads (the per-view error heads). Here each branch is written out as the same operations in the
same order — embedding, pre-norm self-attention, pre-norm ReLU feed-forward, q-guided pooling — on flat
(B·V, D) rows, so every matrix product is one large GEMM and no padding mask is needed (``model_io``
groups regions by view count). The self-attention is two batched products and a softmax written out,
which for the few views of a region costs ~2.5× less than ``scaled_dot_product_attention``'s kernel.

Precision ``"bf16"`` keeps the four large products of each branch (q/k/v, output projection, both
feed-forward layers: 1.3 of the 1.4 MFLOP per view slot) in bfloat16 with weights converted once, on
oneDNN's AMX / AVX512-BF16 kernels (bias and ReLU fused); the embedding, every layer norm, the residual
stream, the softmax, the pooling and the fusion head stay float32, so ê_r is not quantised to bfloat16's
8 bits. ``"auto"`` picks bf16 only where the CPU multiplies bfloat16 natively, else float32.
``tests/quality/test_quality_inference.py`` checks fp32 ≤ 1e-4 and bf16 ≤ 5e-3 against a per-region forward.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn.functional as F

from ofs_mission.quality.model import QualityPredictor, _Branch, single_query_attention

PRECISIONS = ("auto", "bf16", "fp32")
ROW_QUANTUM = 512  # oneDNN compiles a kernel per row count (~5 ms each): rows are padded to a multiple of this


def native_bf16() -> bool:
    """Whether this CPU multiplies bfloat16 natively through oneDNN (AMX tiles or AVX512-BF16)."""
    cpu = torch.cpu
    try:
        hw = bool(cpu._is_amx_tile_supported() or cpu._is_avx512_bf16_supported())
        return (hw and torch.backends.mkldnn.is_available() and bool(torch.ops.mkldnn._is_mkldnn_bf16_supported())
                and hasattr(torch.ops.mkldnn, "_linear_pointwise"))
    except (AttributeError, RuntimeError):  # a torch build without these probes: assume no
        return False


def resolve_precision(precision: str) -> str:
    """``"auto"`` → ``"bf16"`` where ``native_bf16()``, else ``"fp32"``; ``"bf16"`` / ``"fp32"`` as asked."""
    if precision not in PRECISIONS:
        raise ValueError(f"precision must be one of {', '.join(PRECISIONS)}, got {precision!r}")
    if precision == "auto":
        return "bf16" if native_bf16() else "fp32"
    return precision


@dataclass(frozen=True)
class _BranchWeights:
    """One branch's parameters, detached, in the layout and dtype the flat forward uses."""

    embed: tuple[torch.Tensor, torch.Tensor]
    embed_norm: tuple[torch.Tensor, torch.Tensor, float]
    norm1: tuple[torch.Tensor, torch.Tensor, float]
    in_proj: tuple[torch.Tensor, torch.Tensor]  # query rows pre-scaled by 1/√head_dim
    out_proj: tuple[torch.Tensor, torch.Tensor]
    norm2: tuple[torch.Tensor, torch.Tensor, float]
    linear1: tuple[torch.Tensor, torch.Tensor]
    linear2: tuple[torch.Tensor, torch.Tensor]
    heads: int
    dtype: torch.dtype  # of the four large weight matrices (biases stay float32)
    branch: _Branch

    @classmethod
    def of(cls, b: _Branch, dtype: torch.dtype = torch.float32) -> _BranchWeights:
        """Read the weights of a trained branch (an encoder layer other than pre-norm ReLU is refused)."""
        mx, sa = b.mixer, b.mixer.self_attn
        if not mx.norm_first or getattr(mx, "activation_relu_or_gelu", 0) != 1 or not sa._qkv_same_embed_dim:
            raise ValueError("the flat forward needs a pre-norm, ReLU encoder layer with packed q/k/v weights")

        def p(t: torch.Tensor) -> torch.Tensor:
            return t.detach().float().contiguous()

        def norm(n: torch.nn.LayerNorm) -> tuple[torch.Tensor, torch.Tensor, float]:
            return p(n.weight), p(n.bias), float(n.eps)

        d, heads = sa.embed_dim, sa.num_heads
        scale = torch.ones(3 * d)
        scale[:d] = (d // heads) ** -0.5  # softmax(q·k/√hd): the scale moves into the query projection
        w_in, b_in = p(sa.in_proj_weight) * scale[:, None], p(sa.in_proj_bias) * scale

        def big(w: torch.Tensor, bias: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
            return p(w).to(dtype).contiguous(), p(bias)

        return cls(embed=(p(b.embed[0].weight), p(b.embed[0].bias)), embed_norm=norm(b.embed[2]), norm1=norm(mx.norm1),
                   in_proj=big(w_in, b_in), out_proj=big(sa.out_proj.weight, sa.out_proj.bias), norm2=norm(mx.norm2),
                   linear1=big(mx.linear1.weight, mx.linear1.bias), linear2=big(mx.linear2.weight, mx.linear2.bias),
                   heads=heads, dtype=dtype, branch=b)


class FlatPredictor:
    """ê_r (raw, unclipped) of regions whose ``V`` views are all valid: ``(B, R), (B, V, G), (B, V, I) → (B,)``.

    ``precision`` is ``"fp32"``, ``"bf16"`` or ``"auto"`` (``resolve_precision``); ``self.precision`` is the
    one used."""

    def __init__(self, model: QualityPredictor, precision: str = "fp32") -> None:
        self.model = model
        self.precision = resolve_precision(precision)
        dtype = torch.bfloat16 if self.precision == "bf16" else torch.float32
        self.geometry = _BranchWeights.of(model.geometry, dtype)
        self.image = _BranchWeights.of(model.image, dtype)
        self._onednn = dtype == torch.bfloat16 and native_bf16()

    def __call__(self, region: torch.Tensor, geometry: torch.Tensor, image: torch.Tensor) -> torch.Tensor:
        m = self.model
        b, v = geometry.shape[:2]
        rows = b * v
        padded = -(-rows // ROW_QUANTUM) * ROW_QUANTUM if self._onednn else rows  # a few row counts, not hundreds
        q = m.query(region)
        g_vec, g_est = self._branch(self.geometry, _pad_rows(geometry.reshape(rows, -1), padded), b, v, q)
        i_vec, i_est = self._branch(self.image, _pad_rows(image.reshape(rows, -1), padded), b, v, q)
        return m.fusion(torch.cat([g_vec, i_vec, g_est[:, None], i_est[:, None], region], 1))[:, 0]

    def _linear(self, x: torch.Tensor, wb: tuple[torch.Tensor, torch.Tensor], relu: bool = False) -> torch.Tensor:
        """``x @ w.T + b`` (ReLU'd), in ``w``'s dtype; bfloat16 through oneDNN with bias and ReLU fused."""
        w, b = wb
        if self._onednn:
            return torch.ops.mkldnn._linear_pointwise(x, w, b, "relu" if relu else "none", [], "")
        y = F.linear(x, w, b.to(w.dtype))
        return y.relu_() if relu else y

    def _branch(self, w: _BranchWeights, x: torch.Tensor, b: int, v: int, q: torch.Tensor
                ) -> tuple[torch.Tensor, torch.Tensor]:
        """Pooled vector and initial estimate of one branch (``_Branch.forward`` in eval mode) from its (B·V + pad,
        F) view rows; rows past B·V are padding that only the row-wise operations see."""
        d = w.embed[0].shape[0]
        e = F.layer_norm(F.gelu(F.linear(x, *w.embed)), (d,), *w.embed_norm)
        qkv = self._linear(F.layer_norm(e, (d,), *w.norm1).to(w.dtype), w.in_proj)
        att = _self_attention(qkv[:b * v], b, v, w.heads, len(x))
        h1 = e.add_(self._linear(att, w.out_proj))  # x + self_attn(norm1(x))
        f = self._linear(F.layer_norm(h1, (d,), *w.norm2).to(w.dtype), w.linear1, relu=True)
        if w.dtype == torch.float32:  # + linear2(relu(linear1(norm2(·)))), the residual fused into the addmm
            h = torch.addmm(h1, f, w.linear2[0].T).add_(w.linear2[1])
        else:
            h = h1.add_(self._linear(f, w.linear2))  # float32 residual stream
        pooled = single_query_attention(w.branch.pool, q, h[:b * v].view(b, v, d), None)
        return pooled, w.branch.estimate(pooled)[:, 0]


def _pad_rows(x: torch.Tensor, rows: int) -> torch.Tensor:
    """``x`` with zero rows appended up to ``rows``."""
    return x if len(x) == rows else F.pad(x, (0, 0, 0, rows - len(x)))


def _self_attention(qkv: torch.Tensor, b: int, v: int, heads: int, rows: int) -> torch.Tensor:
    """Unmasked multi-head attention of packed, pre-scaled (B·V, 3·D) q/k/v rows → (rows ≥ B·V, D), zero
    rows past B·V; the softmax in float32."""
    d = qkv.shape[1] // 3
    hd = d // heads
    t = qkv.view(b, v, 3, heads, hd).permute(2, 0, 3, 1, 4).reshape(3, b * heads, v, hd)  # one copy
    s = torch.bmm(t[0], t[1].transpose(1, 2)).float()  # (B·H, V, V)
    s = s.sub_(s.amax(-1, keepdim=True)).exp_()  # written out: ~4× faster than softmax() on rows of ≤ 32
    p = s.div_(s.sum(-1, keepdim=True)).to(qkv.dtype)
    out = qkv.new_empty(rows, d)
    out[b * v:].zero_()
    out[:b * v].view(b, v, heads, hd).copy_(torch.bmm(p, t[2]).view(b, heads, v, hd).transpose(1, 2))
    return out
