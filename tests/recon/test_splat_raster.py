"""The numba tile rasteriser against a dense torch reference, finite differences, an analytic footprint
and (where it imports) gsplat's pure-torch projection and SH."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from ofs_mission.recon.splat import kernels_raster as kr
from ofs_mission.recon.splat.rasterizer import Camera, SplatError, render, resolve_device
from ofs_mission.recon.splat.sh import sh_to_rgb

W, H = 64, 48


def camera(yaw_deg: float = 0.0) -> Camera:
    """A camera 4 m from the origin looking at it, rotated ``yaw_deg`` about the vertical (OpenCV axes)."""
    a = math.radians(yaw_deg)
    rot = np.array([[math.cos(a), 0, -math.sin(a)], [0, 1, 0], [math.sin(a), 0, math.cos(a)]])
    return Camera.from_matrices([[55, 0, 31.3], [0, 57, 24.6], [0, 0, 1]],
                                np.hstack([rot, [[0.1], [-0.05], [4.0]]]), W, H)


def scene(n: int, seed: int = 0, spread: float = 0.6) -> list[torch.Tensor]:
    g = torch.Generator().manual_seed(seed)
    d = torch.float64
    means = torch.randn(n, 3, generator=g, dtype=d) * spread
    quats = torch.randn(n, 4, generator=g, dtype=d)
    log_scales = torch.randn(n, 3, generator=g, dtype=d) * 0.4 - 2.3
    opac = torch.rand(n, generator=g, dtype=d) * 0.6 + 0.2
    colors = torch.rand(n, 3, generator=g, dtype=d)
    return [means, quats, log_scales, opac, colors]


BG = torch.tensor([0.2, 0.1, 0.3], dtype=torch.float64)


def grads(backend: str, params: list[torch.Tensor], cam: Camera, weight: torch.Tensor) -> tuple:
    ps = [p.clone().requires_grad_() for p in params]
    res = render(cam, *ps, background=BG, backend=backend)
    (res.image * weight).sum().backward()
    return res, [p.grad for p in ps]


@pytest.mark.parametrize("yaw", [0.0, 35.0])
def test_cpu_matches_dense_reference_image_and_every_gradient(yaw):
    params = scene(300, seed=1)
    cam = camera(yaw)
    weight = torch.randn(H, W, 3, generator=torch.Generator().manual_seed(2), dtype=torch.float64)
    cpu, g_cpu = grads("cpu", params, cam, weight)
    dense, g_dense = grads("dense", params, cam, weight)
    assert cpu.covered_px > 0.5 * W * H
    assert torch.allclose(cpu.image, dense.image, atol=1e-5, rtol=0)
    assert (cpu.image - dense.image).abs().max() < 1e-10
    for name, a, b in zip(("means", "quats", "log_scales", "opacities", "colors"), g_cpu, g_dense, strict=True):
        scale = b.abs().max().item()
        assert scale > 1e-3, name
        assert (a - b).abs().max().item() <= 1e-8 * max(scale, 1.0), name


def test_no_overlap_is_dropped_in_a_crowded_tile():
    """700 Gaussians piled into one 16×16 tile: every one is binned there (no per-tile cap) and still matches."""
    params = scene(700, seed=3, spread=0.05)
    params[3] = params[3] * 0.02 + 0.01  # faint, so transmittance stays above the cut-off deep into the pile
    params[2] = params[2] - 1.0
    cam = camera()
    res = render(cam, *params, background=BG, backend="cpu")
    dense = render(cam, *params, background=BG, backend="dense")
    from ofs_mission.recon.splat import kernels_project as kp

    m, s, q = (np.ascontiguousarray(p.numpy()) for p in (params[0], params[2], params[1]))
    out = [np.zeros((700, k)) for k in (2, 3, 3)] + [np.zeros(700), np.zeros(700, np.bool_)]
    kp.project_forward(m, s, q, cam.rotation, cam.translation, cam.intrinsics,
                       kp.frustum_limits(cam.intrinsics, W, H), *out)
    offsets, _ = kr.bin_tiles(out[0], out[2], params[3].numpy(), out[3], out[4], W, H)
    assert np.diff(offsets).max() > 256  # more than the 256-per-tile cap of a dense torch rasteriser
    assert (res.image - dense.image).abs().max() < 1e-10


def test_gradients_match_central_finite_differences():
    params = scene(25, seed=4)
    cam = camera(10.0)
    weight = torch.randn(H, W, 3, generator=torch.Generator().manual_seed(5), dtype=torch.float64)
    _, g = grads("cpu", params, cam, weight)
    gen = torch.Generator().manual_seed(6)
    for k, p in enumerate(params):
        direction = torch.randn(p.shape, generator=gen, dtype=torch.float64)
        eps = 1e-6
        values = []
        for sign in (1, -1):
            moved = [q.clone() for q in params]
            moved[k] = p + sign * eps * direction
            values.append(float((render(cam, *moved, background=BG, backend="cpu").image * weight).sum()))
        numeric = (values[0] - values[1]) / (2 * eps)
        analytic = float((g[k] * direction).sum())
        assert abs(numeric - analytic) <= 1e-4 * max(1.0, abs(analytic)), (k, numeric, analytic)


def test_single_gaussian_renders_its_analytic_footprint():
    """An isotropic Gaussian on the optical axis: σ_px² = (f σ / z)² + 0.3, alpha = o·exp(−d²/2σ_px²)."""
    f, z, sigma, o = 50.0, 5.0, 0.2, 0.8
    cam = Camera.from_matrices([[f, 0, 32], [0, f, 24], [0, 0, 1]], np.hstack([np.eye(3), [[0], [0], [z]]]), W, H)
    d = torch.float64
    params = [torch.zeros(1, 3, dtype=d), torch.tensor([[1.0, 0, 0, 0]], dtype=d),
              torch.full((1, 3), math.log(sigma), dtype=d), torch.tensor([o], dtype=d),
              torch.tensor([[1.0, 0.5, 0.25]], dtype=d)]
    res = render(cam, *params, backend="cpu")
    s2 = (f * sigma / z) ** 2 + 0.3
    ys, xs = np.mgrid[0:H, 0:W] + 0.5
    alpha = o * np.exp(-((xs - 32) ** 2 + (ys - 24) ** 2) / (2 * s2))
    alpha = np.where(alpha >= 1 / 255, alpha, 0.0)
    expected = alpha[..., None] * np.array([1.0, 0.5, 0.25])
    assert np.abs(res.image.numpy() - expected).max() < 1e-12
    assert res.covered_px == int((alpha > 0).sum())
    # the footprint: pixels within r = σ_px √(2 ln(255 o)) of the centre
    r = math.sqrt(s2 * 2 * math.log(255 * o))
    assert abs(res.covered_px - math.pi * r * r) < 2 * math.pi * r


def test_gaussians_behind_the_camera_or_off_screen_cost_nothing():
    params = scene(50, seed=7)
    params[0][:, 2] -= 10.0  # all behind the camera (z_c < 0)
    res = render(camera(), *params, background=BG, backend="cpu")
    assert res.overlaps == 0 and res.covered_px == 0
    assert torch.allclose(res.image, BG.expand(H, W, 3))


def test_unknown_backend_and_missing_cuda_are_user_errors():
    with pytest.raises(SplatError):
        render(camera(), *scene(3), backend="vulkan")
    if not torch.cuda.is_available():
        with pytest.raises(SplatError, match="cuda"):
            resolve_device("cuda")
        assert resolve_device("auto") == "cpu"


def test_projection_and_sh_agree_with_gsplats_torch_implementation():
    impl = pytest.importorskip("gsplat.cuda._torch_impl")
    from ofs_mission.recon.splat import kernels_project as kp
    from ofs_mission.recon.splat.reference import quat_to_rotmat

    means, quats, log_scales, _, _ = scene(200, seed=8)
    cam = camera(20.0)
    rot = quat_to_rotmat(quats)
    m = rot * torch.exp(log_scales)[:, None, :]
    covars = m @ m.transpose(1, 2)
    viewmat = torch.as_tensor(cam.viewmat())[None]
    K = torch.as_tensor(cam.K())[None]
    radii, mean2d, depths, conics, _ = impl._fully_fused_projection(means, covars, viewmat, K, W, H)
    out = [np.zeros((200, k)) for k in (2, 3, 3)] + [np.zeros(200), np.zeros(200, np.bool_)]
    kp.project_forward(means.numpy(), log_scales.numpy(), quats.numpy(), cam.rotation, cam.translation,
                       cam.intrinsics, kp.frustum_limits(cam.intrinsics, W, H), *out)
    assert np.abs(out[0] - mean2d[0].numpy()).max() < 1e-9
    assert np.abs(out[1] - conics[0].numpy()).max() < 1e-9 * np.abs(out[1]).max()
    assert np.abs(out[3] - depths[0].numpy()).max() < 1e-12
    coeffs = torch.randn(200, 16, 3, generator=torch.Generator().manual_seed(9), dtype=torch.float64)
    centre = torch.as_tensor(cam.centre)
    ours = sh_to_rgb(3, coeffs, means, centre)
    theirs = torch.clamp_min(impl._spherical_harmonics(3, means - centre, coeffs) + 0.5, 0.0)
    assert torch.allclose(ours, theirs, atol=1e-12)


def test_ssim_matches_a_direct_11x11_window():
    import torch.nn.functional as F

    from ofs_mission.recon.splat.losses import ssim

    g = torch.Generator().manual_seed(10)
    a, b = torch.rand(20, 24, 3, generator=g, dtype=torch.float64), torch.rand(20, 24, 3, generator=g, dtype=torch.float64)
    x = torch.arange(11, dtype=torch.float64) - 5
    k = torch.exp(-x**2 / 4.5)
    w = (k[:, None] * k[None] / k.sum() ** 2).expand(3, 1, 11, 11)
    X, Y = a.permute(2, 0, 1)[None], b.permute(2, 0, 1)[None]
    mu_x, mu_y = F.conv2d(X, w, padding=5, groups=3), F.conv2d(Y, w, padding=5, groups=3)
    sxx = F.conv2d(X * X, w, padding=5, groups=3) - mu_x**2
    syy = F.conv2d(Y * Y, w, padding=5, groups=3) - mu_y**2
    sxy = F.conv2d(X * Y, w, padding=5, groups=3) - mu_x * mu_y
    c1, c2 = 0.01**2, 0.03**2
    direct = ((2 * mu_x * mu_y + c1) * (2 * sxy + c2) / ((mu_x**2 + mu_y**2 + c1) * (sxx + syy + c2))).mean()
    assert abs(float(ssim(a, b)) - float(direct)) < 1e-12
    assert abs(float(ssim(a, a)) - 1.0) < 1e-12


@pytest.mark.parametrize("degree", [0, 1, 2, 3])
def test_numba_sh_colour_and_its_backward_match_torch_autograd(degree):
    from ofs_mission.recon.splat.sh import colour_cpu

    def sh_to_rgb_cpu(degree, c, m, centre):  # type: ignore[no-untyped-def]
        return colour_cpu(degree, c[:, 0], m, centre, rest=c[:, 1:])

    g = torch.Generator().manual_seed(11)
    coeffs = torch.randn(300, 16, 3, generator=g, dtype=torch.float64) * 2.0
    means = torch.randn(300, 3, generator=g, dtype=torch.float64)
    centre = torch.tensor([0.3, -2.0, 1.0], dtype=torch.float64)
    weight = torch.randn(300, 3, generator=g, dtype=torch.float64)
    out = []
    for fn in (sh_to_rgb, sh_to_rgb_cpu):
        c, m = coeffs.clone().requires_grad_(), means.clone().requires_grad_()
        rgb = fn(degree, c, m, centre)
        (rgb * weight).sum().backward()
        out.append((rgb.detach(), c.grad, torch.zeros_like(m) if m.grad is None else m.grad))
    assert (out[0][0] == 0).any() and (out[0][0] > 0).any()  # the clamp at 0 is exercised
    for a, b in zip(out[0], out[1], strict=True):
        assert torch.allclose(a, b, atol=1e-12), degree
