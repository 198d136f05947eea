"""The speed kernels of the splat trainer against plain torch autograd: the fused L1 + D-SSIM loss, the
split SH3 / compact colour, the float32 path of the rasteriser and the parallel tile binning."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from ofs_mission.recon.splat import kernels_raster as kr
from ofs_mission.recon.splat.losses import photometric_loss, photometric_loss_torch
from ofs_mission.recon.splat.rasterizer import Camera, render
from ofs_mission.recon.splat.sh import colour_cpu, sh_to_rgb

W, H = 64, 48
BG = torch.tensor([0.2, 0.1, 0.3], dtype=torch.float64)


def camera(yaw_deg: float) -> Camera:
    """4 m from the origin, looking at it, turned ``yaw_deg`` about the vertical (as test_splat_raster)."""
    a = np.radians(yaw_deg)
    rot = np.array([[np.cos(a), 0, -np.sin(a)], [0, 1, 0], [np.sin(a), 0, np.cos(a)]])
    return Camera.from_matrices([[55, 0, 31.3], [0, 57, 24.6], [0, 0, 1]],
                                np.hstack([rot, [[0.1], [-0.05], [4.0]]]), W, H)


def scene(n: int, seed: int, spread: float = 0.6) -> list[torch.Tensor]:
    g, d = torch.Generator().manual_seed(seed), torch.float64
    return [torch.randn(n, 3, generator=g, dtype=d) * spread, torch.randn(n, 4, generator=g, dtype=d),
            torch.randn(n, 3, generator=g, dtype=d) * 0.4 - 2.3, torch.rand(n, generator=g, dtype=d) * 0.6 + 0.2,
            torch.rand(n, 3, generator=g, dtype=d)]


def _loss_and_grad(fn, a: torch.Tensor, b: torch.Tensor) -> tuple[float, torch.Tensor]:
    x = a.clone().requires_grad_()
    loss = fn(x, b)
    if fn is photometric_loss:  # CPU images take the fused numba kernel, not the torch ops it is compared with
        assert type(loss.grad_fn).__name__ == "_FusedLossBackward"
    (1.7 * loss).backward()
    return float(loss.detach()), x.grad


@pytest.mark.parametrize("shape", [(20, 24), (5, 3), (48, 64), (75, 9)])  # (5, 3): smaller than the window; (75, 9): three row bands
def test_fused_loss_and_its_gradient_match_torch_autograd(shape):
    g = torch.Generator().manual_seed(20)
    a = torch.rand(*shape, 3, generator=g, dtype=torch.float64)
    b = torch.rand(*shape, 3, generator=g, dtype=torch.float64)
    b[0, 0] = a[0, 0]  # |x − y| at 0: both give the zero subgradient
    ref, g_ref = _loss_and_grad(photometric_loss_torch, a, b)
    ours, g_ours = _loss_and_grad(photometric_loss, a, b)
    assert 0.1 < ref < 1.0
    assert abs(ours - ref) < 1e-12
    assert (g_ours - g_ref).abs().max() < 1e-10 * g_ref.abs().max()
    ours32, g32 = _loss_and_grad(photometric_loss, a.float(), b.float())
    assert g32.dtype == torch.float32
    assert abs(ours32 - ref) < 1e-6 and (g32.double() - g_ref).abs().max() < 1e-5 * g_ref.abs().max()


def test_fused_loss_of_identical_images_is_zero_with_zero_gradient():
    a = torch.rand(16, 16, 3, generator=torch.Generator().manual_seed(21), dtype=torch.float64)
    loss, grad = _loss_and_grad(photometric_loss, a, a)
    assert abs(loss) < 1e-12 and grad.abs().max() < 1e-12


@pytest.mark.parametrize("degree", [0, 1, 3])
@pytest.mark.parametrize("mode", ["sh3", "compact"])
def test_split_colour_and_its_backward_match_autograd_through_the_coefficients(mode, degree):
    g = torch.Generator().manual_seed(22)
    n, d = 300, torch.float64
    dc, rest = torch.randn(n, 3, generator=g, dtype=d), torch.randn(n, 15, 3, generator=g, dtype=d)
    codes, decoder = torch.randn(n, 8, generator=g, dtype=d), torch.randn(45, 8, generator=g, dtype=d) * 0.3
    means, centre = torch.randn(n, 3, generator=g, dtype=d), torch.tensor([0.3, -2.0, 1.0], dtype=d)
    weight = torch.randn(n, 3, generator=g, dtype=d)
    used = (0, 1, 4) if mode == "sh3" else (0, 2, 3, 4)
    results = []
    for fused in (False, True):
        p = [t.clone().requires_grad_() for t in (dc, rest, codes, decoder, means)]
        higher = p[1] if mode == "sh3" else (p[2] @ p[3].T).reshape(n, 15, 3)
        if fused:
            extra = {"rest": p[1]} if mode == "sh3" else {"codes": p[2], "decoder": p[3]}
            rgb = colour_cpu(degree, p[0], p[4], centre, **extra)
        else:
            rgb = sh_to_rgb(degree, torch.cat([p[0][:, None], higher], 1), p[4], centre)
        (rgb * weight).sum().backward()
        results.append((rgb.detach(), [t.grad if t.grad is not None or i not in used else torch.zeros_like(t)
                                       for i, t in enumerate(p)]))
    (rgb_ref, g_ref), (rgb_ours, g_ours) = results
    assert 0 < (rgb_ref == 0).float().mean() < 0.5  # some channels are clamped at 0: their gradient must vanish
    assert (rgb_ours - rgb_ref).abs().max() < 1e-12
    for i in used:
        scale = max(float(g_ref[i].abs().max()), 1e-30)
        assert float((g_ours[i] - g_ref[i]).abs().max()) <= 1e-12 * max(scale, 1.0), i
    assert all(g_ours[i] is None for i in range(5) if i not in used)
    if degree == 0:
        assert float(g_ours[4].abs().max()) == 0.0  # the DC does not depend on the view direction


def test_float32_render_and_gradients_match_float64_to_1e_5():
    """Training runs the kernels on float32 arrays (float64 arithmetic inside): same inputs, same result."""
    params = [p.float().double() for p in scene(300, seed=23)]
    cam = camera(20.0)
    weight = torch.randn(H, W, 3, generator=torch.Generator().manual_seed(24), dtype=torch.float64)
    out = {}
    for dtype in (torch.float64, torch.float32):
        ps = [p.to(dtype).detach().requires_grad_() for p in params]
        res = render(cam, *ps, background=BG.to(dtype), backend="cpu")
        (res.image * weight.to(dtype)).sum().backward()
        assert res.image.dtype == dtype and all(p.grad.dtype == dtype for p in ps)
        out[dtype] = (res.image.double(), [p.grad.double() for p in ps], res.covered_px)
    (img64, g64, cov64), (img32, g32, cov32) = out[torch.float64], out[torch.float32]
    assert cov64 == cov32 > 0.5 * W * H
    assert (img32 - img64).abs().max() < 1e-5
    for a, b in zip(g32, g64, strict=True):
        assert (a - b).abs().max() <= 1e-5 * b.abs().max()


def test_parallel_binning_equals_one_stable_depth_sort_per_tile():
    params = scene(2000, seed=25, spread=0.8)
    from ofs_mission.recon.splat import kernels_project as kp

    cam = camera(5.0)
    m, s, q = (np.ascontiguousarray(p.numpy()) for p in (params[0], params[2], params[1]))
    out = [np.zeros((2000, k)) for k in (2, 3, 3)] + [np.zeros(2000), np.zeros(2000, np.bool_)]
    kp.project_forward(m, s, q, cam.rotation, cam.translation, cam.intrinsics,
                       kp.frustum_limits(cam.intrinsics, W, H), *out)
    out[3][::7] = out[3][0]  # many equal camera depths (depth does not move the tile boxes): ties keep index order
    assert np.unique(out[3]).size < 2000 - 250
    op = params[3].numpy()
    offsets, ids = kr.bin_tiles(out[0], out[2], op, out[3], out[4], W, H)
    tiles_x = (W + kr.TILE - 1) // kr.TILE
    order = np.argsort(out[3], kind="stable")
    expected: dict[int, list[int]] = {}
    for i in order:
        x0, x1, y0, y1 = kr.tile_box(out[0], out[2], op, out[4], int(i), W, H)
        for ty in range(y0, y1):
            for tx in range(x0, x1):
                expected.setdefault(ty * tiles_x + tx, []).append(int(i))
    assert len(ids) == sum(len(v) for v in expected.values()) > 2000
    for t in range(len(offsets) - 1):
        assert ids[offsets[t]:offsets[t + 1]].tolist() == expected.get(t, []), t
