"""Adaptive density control (3DGS): clone small and split large Gaussians with large screen-space gradients,
reset opacities now and then, prune transparent, oversized and non-contributing Gaussians, keep a cap."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch

from ofs_mission.recon.splat.model import GaussianModel
from ofs_mission.recon.splat.reference import quat_to_rotmat


@dataclass(frozen=True, kw_only=True)
class DensifyConfig:
    """When and how to densify; iteration numbers are absolute."""

    start: int = 500
    stop: int = 15000
    every: int = 100
    reset_every: int = 3000
    grad_threshold: float = 0.0002  # mean |∂L/∂mean2d| in NDC units, as 3DGS
    percent_dense: float = 0.01  # split above this fraction of the scene extent, clone below
    min_opacity: float = 0.005
    min_contribution: float = 0.05  # Σ alpha·T over a view's pixels, best view since the last step
    max_screen_fraction: float = 0.1  # world size above this fraction of the extent is pruned
    max_gaussians: int = 1_000_000

    @classmethod
    def for_iterations(cls, iterations: int, max_gaussians: int) -> DensifyConfig:
        """3DGS's schedule (500 … 15 k of 30 k, every 100, reset every 3 k) scaled down for short runs."""
        every = max(10, min(100, iterations // 30))
        return cls(start=min(500, max(every, iterations // 10)), stop=iterations // 2, every=every,
                   reset_every=3000 if iterations >= 6000 else 10**9, max_gaussians=max_gaussians)


class Densifier:
    """Accumulates view-space gradients and contributions between steps; edits model and optimizer."""

    def __init__(self, config: DensifyConfig, count: int, device: str | torch.device = "cpu") -> None:
        self.config = config
        self.device = torch.device(device)
        self._reset(count)

    def _reset(self, count: int) -> None:
        self.grad = torch.zeros(count, device=self.device)
        self.denom = torch.zeros(count, device=self.device)
        self.best = torch.zeros(count, device=self.device)
        self.seen = torch.zeros(count, dtype=torch.bool, device=self.device)

    def state_dict(self) -> dict[str, Any]:
        """Accumulators (for checkpoints)."""
        return {"grad": self.grad, "denom": self.denom, "best": self.best, "seen": self.seen}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore accumulators from ``state_dict``."""
        self.grad, self.denom, self.best, self.seen = state["grad"], state["denom"], state["best"], state["seen"]

    def observe(self, means2d: torch.Tensor, contribution: np.ndarray | None, width: int, height: int) -> None:
        """Add one view's screen-mean gradients (pixels → NDC) and contributions."""
        g = means2d.grad
        if g is None:
            return
        g = g.detach().float() * torch.tensor([width / 2.0, height / 2.0], device=g.device)
        norm = g.norm(dim=-1)
        hit = torch.from_numpy(contribution).float().to(g.device) if contribution is not None else (norm > 0).float()
        seen = hit > 0
        self.grad += torch.where(seen, norm, torch.zeros_like(norm))
        self.denom += seen.float()
        self.best = torch.maximum(self.best, hit if contribution is not None else torch.full_like(hit, 1e9))
        self.seen |= seen

    def step(self, model: GaussianModel, optimizer: torch.optim.Optimizer, extent: float, iteration: int) -> None:
        """Densify and prune at the scheduled iterations, reset opacities at theirs."""
        c = self.config
        if iteration < c.start or iteration > c.stop:
            return
        if iteration % c.every == 0:
            self._densify_and_prune(model, optimizer, extent)
        if iteration % c.reset_every == 0:
            _reset_opacity(model, optimizer)

    def _densify_and_prune(self, model: GaussianModel, optimizer: torch.optim.Optimizer, extent: float) -> None:
        c = self.config
        with torch.no_grad():
            grads = torch.where(self.denom > 0, self.grad / self.denom.clamp_min(1), torch.zeros_like(self.grad))
            big = torch.exp(model.log_scales).max(1).values > c.percent_dense * extent
            hot = grads >= c.grad_threshold
            prune = (model.opacities() < c.min_opacity) | (self.seen & (self.best < c.min_contribution)) \
                | (torch.exp(model.log_scales).max(1).values > c.max_screen_fraction * extent)
            clone, split = hot & ~big & ~prune, hot & big & ~prune
            budget = c.max_gaussians - (model.count - int(prune.sum()))
            clone, split = _within_budget(grads, clone, split, budget)
            tensors = model.per_gaussian()
            keep = ~(prune | split)
            new = {k: torch.cat([v[keep], v[clone], *_split_rows(model, k, v, split)]) for k, v in tensors.items()}
            n_new = int(clone.sum()) + 2 * int(split.sum())
        _swap_rows(model, optimizer, new, keep, n_new)
        self._reset(model.count)


def _within_budget(grads: torch.Tensor, clone: torch.Tensor, split: torch.Tensor, budget: int) -> tuple:
    """Keep the hottest clones (+1 each) and splits (+1 each) that fit in ``budget`` new Gaussians."""
    want = clone | split
    if int(want.sum()) <= max(budget, 0):
        return clone, split
    allowed = torch.zeros_like(want)
    if budget > 0:
        idx = torch.nonzero(want).squeeze(1)
        allowed[idx[torch.argsort(grads[idx], descending=True)[:budget]]] = True
    return clone & allowed, split & allowed


def _split_rows(model: GaussianModel, name: str, value: torch.Tensor, split: torch.Tensor) -> list[torch.Tensor]:
    """Two children per split Gaussian: means sampled from it, scales / 1.6, other parameters copied."""
    rows = value[split]
    if name == "means":
        scales = torch.exp(model.log_scales[split]).repeat(2, 1)
        rot = quat_to_rotmat(model.quats[split]).repeat(2, 1, 1)
        offset = (rot @ (torch.randn_like(scales) * scales)[..., None]).squeeze(-1)
        return [rows.repeat(2, 1) + offset]
    if name == "log_scales":
        return [rows.repeat(2, 1) - math.log(1.6)]
    return [rows.repeat(2, *([1] * (rows.dim() - 1)))]


def _swap_rows(model: GaussianModel, optimizer: torch.optim.Optimizer, new: dict[str, torch.Tensor],
               keep: torch.Tensor, n_new: int) -> None:
    """Replace per-Gaussian parameters; Adam moments keep the kept rows and start at zero for new ones."""
    old = model.per_gaussian()
    model.replace(new)
    fresh = model.per_gaussian()
    for name, param in old.items():
        state = optimizer.state.pop(param, None)
        for group in optimizer.param_groups:
            group["params"] = [fresh[name] if p is param else p for p in group["params"]]
        if state:
            for key in ("exp_avg", "exp_avg_sq"):
                v = state[key]
                state[key] = torch.cat([v[keep], torch.zeros((n_new, *v.shape[1:]), dtype=v.dtype, device=v.device)])
            optimizer.state[fresh[name]] = state


def _reset_opacity(model: GaussianModel, optimizer: torch.optim.Optimizer) -> None:
    """Clamp opacities to ≤ 0.01 and forget their Adam moments (3DGS's opacity reset)."""
    with torch.no_grad():
        model.opacity_logits.clamp_(max=math.log(0.01 / 0.99))
    state = optimizer.state.get(model.opacity_logits)
    if state:
        state["exp_avg"].zero_()
        state["exp_avg_sq"].zero_()
