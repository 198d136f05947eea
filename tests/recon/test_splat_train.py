"""Training on a synthetic scene rendered from known Gaussians: it learns, densifies under the cap, resumes
exactly, and exports the standard 3DGS PLY (compact colour expanded)."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
import torch

from ofs_mission.recon.splat.data import SplatInput, SplatView, colors_from_views
from ofs_mission.recon.splat.densify import Densifier, DensifyConfig
from ofs_mission.recon.splat.export import PLY_FIELDS, evaluate, ply_bytes
from ofs_mission.recon.splat.model import GaussianModel, apply_exposure
from ofs_mission.recon.splat.rasterizer import Camera, render
from ofs_mission.recon.splat.train import TrainConfig, train_splat

W, H = 64, 48


def look_at(centre: np.ndarray) -> np.ndarray:
    z = -centre / np.linalg.norm(centre)
    x = np.cross(z, [0.0, 0.0, 1.0])
    x /= np.linalg.norm(x)
    rot = np.stack([x, np.cross(z, x), z])
    return np.hstack([rot, (-rot @ centre)[:, None]])


def synthetic_views(n_views: int = 8, n: int = 150, seed: int = 0) -> tuple[list[SplatView], np.ndarray, list]:
    """Views of ``n`` coloured Gaussians on a low slab, each image with an exposure gain (known)."""
    g = torch.Generator().manual_seed(seed)
    means = torch.rand(n, 3, generator=g) * torch.tensor([4.0, 4.0, 0.4]) - torch.tensor([2.0, 2.0, 0.0])
    truth = [means, torch.randn(n, 4, generator=g), torch.full((n, 3), math.log(0.2)), torch.full((n,), 0.9),
             torch.rand(n, 3, generator=g)]
    rng = np.random.default_rng(seed)
    gains = 2.0 ** rng.normal(0, 0.25, n_views)
    views = []
    for k in range(n_views):
        a = 2 * math.pi * k / n_views
        cam = Camera.from_matrices([[45, 0, 32], [0, 45, 24], [0, 0, 1]],
                                   look_at(np.array([3.5 * math.cos(a), 3.5 * math.sin(a), 4.0])), W, H,
                                   name=f"v{k:02d}.png")
        img = (render(cam, *truth).image * gains[k]).clamp(0, 1)
        views.append(SplatView(name=cam.name, camera=cam, image=(img.numpy() * 255 + 0.5).astype(np.uint8),
                               held_out=k % 4 == 3))
    return views, means.numpy(), gains


@pytest.fixture(scope="module")
def data():
    views, means, _ = synthetic_views()
    noisy = means + np.random.default_rng(1).normal(0, 0.08, means.shape)
    colors = colors_from_views(noisy, [v for v in views if not v.held_out])
    return SplatInput(views=tuple(views), points=noisy, colors=colors, source="test")


CONFIG = TrainConfig(iterations=60, max_gaussians=300, checkpoint_every=30,
                     densify=DensifyConfig(start=20, stop=30, every=10, reset_every=10**9, max_gaussians=300))


@pytest.fixture(scope="module")
def trained(data, tmp_path_factory):
    work = tmp_path_factory.mktemp("train")
    return train_splat(data, CONFIG, work), work


def test_training_lowers_the_held_out_error(data):
    """Geometry off by 8 cm, opacity 0.1: 60 iterations (no densification) gain > 2 dB on held-out views."""
    result = train_splat(data, replace(CONFIG, densify=replace(CONFIG.densify, start=10**9)))
    before = GaussianModel.from_points(data.points, data.colors, "compact", len(data.views))
    held = [v for v in data.views if v.held_out]
    psnr0 = np.mean([e.psnr_corrected_db for e in evaluate(before, held, "cpu")])
    psnr1 = np.mean([e.psnr_corrected_db for e in evaluate(result.model, held, "cpu")])
    assert psnr1 > psnr0 + 2.0, (psnr0, psnr1)
    assert result.model.count == len(data.points)


def test_densification_grows_the_scene_up_to_the_cap(data, trained):
    result, work = trained
    assert len(data.points) < result.peak_gaussians <= 300
    assert result.model.count <= 300
    assert (work / "checkpoint.pt").exists()


class Killed(Exception):
    pass


def test_a_killed_run_resumes_and_ends_where_an_uninterrupted_one_does(data, trained, tmp_path):
    full, _ = trained

    def kill_at_45(it, _psnr, _count):
        if it == 45:
            raise Killed

    with pytest.raises(Killed):
        train_splat(data, CONFIG, tmp_path, progress=kill_at_45)
    resumed = train_splat(data, CONFIG, tmp_path)
    assert resumed.resumed_from == 30  # the last checkpoint before the kill
    assert resumed.model.count == full.model.count
    for name, p in full.model.per_gaussian().items():
        assert torch.allclose(p, resumed.model.per_gaussian()[name], atol=1e-5), name
    other = train_splat(data, replace(CONFIG, color="sh3", iterations=31), tmp_path)
    assert other.resumed_from == 0  # another setting does not pick up this checkpoint


def test_compact_colour_has_11_colour_parameters_and_sh3_48(data):
    compact = GaussianModel.from_points(data.points, data.colors, "compact", 3)
    sh3 = GaussianModel.from_points(data.points, data.colors, "sh3", 3)
    assert compact.decoder.shape == (45, 8)
    assert compact.parameters_per_gaussian() == 3 + 3 + 4 + 1 + 3 + 8 == 22
    assert sh3.parameters_per_gaussian() == 3 + 3 + 4 + 1 + 48 == 59
    assert compact.sh_coeffs().shape == sh3.sh_coeffs().shape == (len(data.points), 16, 3)


def test_ply_is_the_standard_3dgs_layout_with_compact_colour_decoded(data, tmp_path):
    model = GaussianModel.from_points(data.points, data.colors, "compact", 1)
    with torch.no_grad():
        model.codes.normal_()
    blob = ply_bytes(model)
    head, body = blob.split(b"end_header\n", 1)
    props = [line.split()[-1] for line in head.decode().splitlines() if line.startswith("property float")]
    assert props == PLY_FIELDS and len(props) == 62
    assert props[6:9] == ["f_dc_0", "f_dc_1", "f_dc_2"] and props[-4:] == ["rot_0", "rot_1", "rot_2", "rot_3"]
    rows = np.frombuffer(body, "<f4").reshape(model.count, 62)
    rest = (model.codes @ model.decoder.T).detach().numpy().reshape(-1, 15, 3)
    assert np.allclose(rows[:, 9:24], rest[:, :, 0], atol=1e-6)  # f_rest_0..14: red, channel-major as 3DGS
    assert np.allclose(rows[:, 39:54], rest[:, :, 2], atol=1e-6)
    (tmp_path / "scene.ply").write_bytes(blob)
    import open3d as o3d

    cloud = o3d.io.read_point_cloud(str(tmp_path / "scene.ply"))
    assert np.allclose(np.asarray(cloud.points), data.points, atol=1e-5)


def test_densifier_clones_small_splits_large_prunes_faint_and_respects_the_cap():
    n = 6
    model = GaussianModel(torch.zeros(n, 3), torch.log(torch.tensor([[0.01] * 3, [0.01] * 3, [0.5] * 3, [0.5] * 3,
                                                                        [0.01] * 3, [0.01] * 3])),
                          torch.tensor([[1.0, 0, 0, 0]]).repeat(n, 1),
                          torch.tensor([0.0, 0.0, 0.0, 0.0, -8.0, 0.0]), torch.zeros(n, 3), "sh3", 1)
    opt = torch.optim.Adam(model.parameters(), lr=0.01)
    model.means.sum().backward()
    opt.step()
    config = DensifyConfig(start=1, stop=100, every=1, max_gaussians=100, min_contribution=0.0)
    dens = Densifier(config, n)
    means2d = torch.zeros(n, 2, requires_grad=True)
    (means2d * torch.tensor([[1.0, 0]] * 3 + [[0.0, 0]] * 3) * 1e-3).sum().backward()  # 0, 1, 2 are hot
    dens.observe(means2d, np.ones(n), 64, 48)
    dens.step(model, opt, extent=10.0, iteration=1)
    # kept: 0, 1, 2→split, 3, 4 pruned (opacity 3e-4), 5 → 0,1,3,5 + clones 0,1 + 2 children of 2
    assert model.count == 4 + 2 + 2
    assert torch.allclose(torch.exp(model.log_scales[-2:]), torch.full((2, 3), 0.5 / 1.6))
    state = opt.state[model.means]
    assert state["exp_avg"].shape == (8, 3) and torch.all(state["exp_avg"][4:] == 0)
    capped = Densifier(replace(config, max_gaussians=model.count + 1), model.count)
    means2d = torch.zeros(model.count, 2, requires_grad=True)
    (means2d[:, 0] * 1e-3).sum().backward()
    capped.observe(means2d, np.ones(model.count), 64, 48)
    capped.step(model, opt, extent=10.0, iteration=1)
    assert model.count == 9


def test_exposure_transform_is_affine_per_channel():
    img = torch.tensor([[[0.2, 0.4, 0.6]]])
    t = torch.tensor([[2.0, 0, 0, 0.1], [0, 1.0, 0, 0], [0, 0, 0.5, -0.1]])
    assert torch.allclose(apply_exposure(img, t), torch.tensor([[[0.5, 0.4, 0.2]]]))
