"""SplatAdam, the trainer's in-place numba Adam, against torch.optim.Adam: same updates, same state layout."""

from __future__ import annotations

import copy

import pytest
import torch

from ofs_mission.recon.splat.optim import SplatAdam


def params(dtype: torch.dtype) -> list[torch.Tensor]:
    g = torch.Generator().manual_seed(30)
    return [torch.randn(257, 3, generator=g, dtype=dtype), torch.randn(64, 15, 3, generator=g, dtype=dtype),
            torch.randn(5, generator=g, dtype=dtype)]


def run(opt_cls, dtype: torch.dtype, steps: int = 7, **kw) -> tuple[list[torch.Tensor], torch.optim.Optimizer]:
    ps = [p.clone().requires_grad_() for p in params(dtype)]
    opt = opt_cls([{"params": ps[:2], "lr": 3e-2}, {"params": ps[2:], "lr": 1e-3, "eps": 1e-15}], **kw)
    g = torch.Generator().manual_seed(31)
    for k in range(steps):
        for i, p in enumerate(ps):
            if i == 2 and k == 3:
                p.grad = None  # a parameter without a gradient this step is left alone
                continue
            scale = 10.0 ** (k % 3 - 1)
            if i == 1:  # a non-contiguous gradient: made contiguous for the numba pass
                p.grad = torch.randn(p.shape[::-1], generator=g, dtype=dtype).permute(2, 1, 0) * scale
            else:
                p.grad = torch.randn(p.shape, generator=g, dtype=dtype) * scale
        opt.step()
    return ps, opt


@pytest.mark.parametrize(("dtype", "tol"), [(torch.float64, 1e-12), (torch.float32, 2e-6)])
def test_splat_adam_follows_torch_adam_including_non_contiguous_gradients(dtype, tol):
    ours, opt = run(SplatAdam, dtype)
    ref, ref_opt = run(torch.optim.Adam, dtype, foreach=False)
    start = params(dtype)
    for a, b, p0 in zip(ours, ref, start, strict=True):
        assert (b - p0).abs().max() > 1e-3  # the parameters did move
        assert (a - b).abs().max() <= tol * max(1.0, float(b.detach().abs().max()))
    for p, q in zip(ours, ref, strict=True):
        s, r = opt.state[p], ref_opt.state[q]
        assert s.keys() == r.keys() and float(s["step"]) == float(r["step"])
        for key in ("exp_avg", "exp_avg_sq"):
            assert s[key].dtype == dtype and (s[key] - r[key]).abs().max() <= tol * float(r[key].abs().max())


def test_splat_adam_resumes_from_a_torch_adam_state_dict():
    ref, ref_opt = run(torch.optim.Adam, torch.float32, steps=4, fused=True)
    ps = [p.detach().clone().requires_grad_() for p in ref]
    opt = SplatAdam([{"params": ps[:2], "lr": 3e-2}, {"params": ps[2:], "lr": 1e-3, "eps": 1e-15}])
    opt.load_state_dict(copy.deepcopy(ref_opt.state_dict()))  # load_state_dict would share the moment tensors
    for p, q in zip(ps, ref, strict=True):
        p.grad = torch.full_like(p, 0.5)
        q.grad = torch.full_like(q, 0.5)
    opt.step()
    ref_opt.step()
    for p, q in zip(ps, ref, strict=True):
        assert (p - q).abs().max() <= 2e-6 * max(1.0, float(q.detach().abs().max()))
        assert float(opt.state[p]["step"]) == float(ref_opt.state[q]["step"]) >= 4.0
