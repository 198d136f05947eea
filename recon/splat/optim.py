"""Adam for the CPU trainer: torch's update rule and state layout, applied in place by one parallel numba pass.

``SplatAdam`` is a ``torch.optim.Adam`` (same ``state`` keys ``step``, ``exp_avg``, ``exp_avg_sq``, so
checkpoints, densification's state surgery and ``load_state_dict`` are unchanged); on contiguous float32 /
float64 CPU parameters without weight decay, amsgrad or maximize, ``step`` updates each parameter and its two
moments in one pass over the numba threads (torch's own kernel would use torch's threads, which the CPU
trainer keeps at one), otherwise it is torch's step.
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable
from typing import Any

import numpy as np
import torch

os.environ.setdefault("NUMBA_THREADING_LAYER", "workqueue")

from numba import njit, prange  # noqa: E402


@njit(cache=True, parallel=True, fastmath={"nsz", "contract"})
def adam_step(p: np.ndarray, g: np.ndarray, m: np.ndarray, v: np.ndarray, step: Any, one_minus_beta1: Any,
              beta2: Any, one_minus_beta2: Any, eps: Any, bias2_sqrt: Any) -> None:
    """In place on flat arrays: m ← m + (1 − β1)(g − m), v ← β2 v + (1 − β2) g², p ← p − step · m / (√v / √b2 + ε),
    ``step`` = lr / b1; the scalars come in the arrays' dtype, so float32 runs 8 lanes wide as torch's kernel."""
    for i in prange(p.shape[0]):
        gi = g[i]
        mi = m[i] + one_minus_beta1 * (gi - m[i])
        vi = beta2 * v[i] + one_minus_beta2 * gi * gi
        m[i] = mi
        v[i] = vi
        p[i] -= step * mi / (np.sqrt(vi) / bias2_sqrt + eps)


def _flat(t: torch.Tensor) -> np.ndarray:
    return t.detach().view(-1).numpy()


def _numba_ok(p: torch.Tensor) -> bool:
    """Whether parameter ``p`` can go through ``adam_step`` in place (dense, contiguous, CPU, float32/64)."""
    return p.device.type == "cpu" and p.dtype in (torch.float32, torch.float64) and p.layout == torch.strided \
        and p.is_contiguous()


class SplatAdam(torch.optim.Adam):
    """``torch.optim.Adam`` whose step runs as one in-place numba pass per CPU tensor (see the module docstring)."""

    @torch.no_grad()
    def step(self, closure: Callable[[], float] | None = None) -> float | None:  # type: ignore[override]
        """One Adam step; options the numba pass does not implement go through torch's own step."""
        if any(g["weight_decay"] or g["amsgrad"] or g["maximize"] or g.get("capturable") or g.get("differentiable")
               or torch.is_tensor(g["lr"]) or not all(_numba_ok(p) for p in g["params"]) for g in self.param_groups):
            return super().step(closure)
        loss = None
        if closure is not None:
            with torch.enable_grad():
                loss = closure()
        for group in self.param_groups:
            beta1, beta2 = group["betas"]
            lr, eps = float(group["lr"]), group["eps"]
            for p in group["params"]:
                if p.grad is None:
                    continue
                state = self.state[p]
                if not state:
                    state["step"] = torch.tensor(0.0, dtype=torch.float32)
                    state["exp_avg"] = torch.zeros_like(p, memory_format=torch.preserve_format)
                    state["exp_avg_sq"] = torch.zeros_like(p, memory_format=torch.preserve_format)
                state["step"] += 1
                t = float(state["step"])
                bias1, bias2_sqrt = 1.0 - beta1**t, math.sqrt(1.0 - beta2**t)
                for key in ("exp_avg", "exp_avg_sq"):  # a loaded state may come in another layout
                    state[key] = state[key].to(p.dtype).contiguous()
                g, m, v = p.grad.to(p.dtype).contiguous(), state["exp_avg"], state["exp_avg_sq"]
                dt = np.float32 if p.dtype == torch.float32 else np.float64
                adam_step(_flat(p), _flat(g), _flat(m), _flat(v), dt(lr / bias1), dt(1 - beta1), dt(beta2),
                          dt(1 - beta2), dt(eps), dt(bias2_sqrt))
        return loss
