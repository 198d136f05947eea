"""Training loss: L = L_reg + λ_rank L_rank + λ_aux L_aux (paper Sec. "Training").

L_reg is a (weighted) Smooth L1 between ê_r and the normalised Base/Sparse targets; L_rank a logistic
pairwise ranking loss over region pairs whose targets differ by more than ``margin``; L_aux applies
both to the view-level predictions of each branch (regression on view targets, ranking among a
region's own views), before pooling.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn.functional as F

from ofs_mission.quality.model import PredictorOutput


@dataclass(frozen=True, kw_only=True)
class LossConfig:
    """Weights of the three terms and the Smooth L1 / ranking settings."""

    lambda_rank: float = 0.5
    lambda_aux: float = 0.3
    beta: float = 0.1  # Smooth L1 transition
    margin: float = 0.02  # target gap below which a pair carries no ranking signal


def pairwise_rank_loss(pred: torch.Tensor, target: torch.Tensor, margin: float,
                       group: torch.Tensor | None = None) -> torch.Tensor:
    """Mean softplus(−(p_i − p_j)) over pairs with target_i > target_j + margin (within a group if given)."""
    diff_t = target[:, None] - target[None, :]
    pairs = diff_t > margin
    if group is not None:
        pairs &= group[:, None] == group[None, :]
    if not bool(pairs.any()):
        return pred.sum() * 0.0
    return F.softplus(-(pred[:, None] - pred[None, :]))[pairs].mean()


def view_rank_loss(pred: torch.Tensor, target: torch.Tensor, ok: torch.Tensor, margin: float) -> torch.Tensor:
    """``pairwise_rank_loss`` among each region's own views: (B, V) predictions, targets and mask, computed on
    (B, V, V) blocks instead of one (B·V)² matrix (same pairs, same mean)."""
    t = torch.where(ok, target, torch.zeros_like(target))
    pairs = (t[:, :, None] - t[:, None, :] > margin) & ok[:, :, None] & ok[:, None, :]
    if not bool(pairs.any()):
        return pred.sum() * 0.0
    return F.softplus(-(pred[:, :, None] - pred[:, None, :]))[pairs].mean()


def quality_loss(out: PredictorOutput, target: torch.Tensor, view_target: torch.Tensor, valid: torch.Tensor,
                 config: LossConfig | None = None, weight: torch.Tensor | None = None) -> dict[str, torch.Tensor]:
    """The total loss and its terms; ``view_target`` (B, V) is ignored where ``valid`` is False or NaN."""
    c = config or LossConfig()
    reg = F.smooth_l1_loss(out.region, target, beta=c.beta, reduction="none")
    reg = (reg * weight).sum() / weight.sum() if weight is not None else reg.mean()
    rank = pairwise_rank_loss(out.region, target, c.margin)
    ok = valid.bool() & torch.isfinite(view_target)
    aux = out.region.sum() * 0.0
    if bool(ok.any()):
        for k in range(out.view.shape[-1]):
            p, t = out.view[..., k][ok], view_target[ok]
            aux = aux + F.smooth_l1_loss(p, t, beta=c.beta) + view_rank_loss(out.view[..., k], view_target, ok,
                                                                            c.margin)
    total = reg + c.lambda_rank * rank + c.lambda_aux * aux
    return {"total": total, "reg": reg, "rank": rank, "aux": aux}
