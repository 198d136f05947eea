"""The ``pi3x`` backend through the shared chunking / Sim(3) / output code, with a tiny TorchScript
stand-in that has Pi3X's forward signature: it intersects every pixel ray of the given poses with the
ground plane and reports everything in the first camera's frame at 1/10 scale (an arbitrary gauge)."""

from __future__ import annotations

import warnings
from dataclasses import replace
from typing import Optional

import numpy as np
import pycolmap
import pytest

torch = pytest.importorskip("torch")

from ofs_mission.captures import load_captures  # noqa: E402
from ofs_mission.cli import main  # noqa: E402
from ofs_mission.mission import load_mission  # noqa: E402
from ofs_mission.recon.geometry.options import GeometryOptions  # noqa: E402
from ofs_mission.recon.geometry.pipeline import run_geometry  # noqa: E402
from ofs_mission.recon.geometry.ply import read_points_ply  # noqa: E402
from ofs_mission.recon.geometry.priors import priors_from_manifest  # noqa: E402
from ofs_mission.sitl.capture.shots import shots_from_mission  # noqa: E402
from ofs_mission.sitl.capture.simulate import CaptureOptions, simulate_captures  # noqa: E402
from ofs_mission.sitl.scene.world import generate_scene  # noqa: E402

GAUGE_SCALE = 0.1


class StandInPi3X(torch.nn.Module):
    """Same forward signature and output keys as Pi3X; geometry from the pose/intrinsic conditions."""

    def __init__(self) -> None:
        super().__init__()
        self.conf_head = torch.nn.Conv2d(3, 1, 3, padding=1)
        self.gauge_scale = GAUGE_SCALE

    def forward(self, imgs: torch.Tensor, depths: Optional[torch.Tensor] = None,  # noqa: UP045 (TorchScript)
                intrinsics: Optional[torch.Tensor] = None, rays: Optional[torch.Tensor] = None,  # noqa: UP045
                poses: Optional[torch.Tensor] = None, with_prior: bool = True) -> dict[str, torch.Tensor]:  # noqa: UP045
        assert intrinsics is not None and poses is not None
        b, n, _, h, w = imgs.shape
        v, u = torch.meshgrid(torch.arange(h, dtype=torch.float32) + 0.5,
                              torch.arange(w, dtype=torch.float32) + 0.5, indexing="ij")
        pix = torch.stack([u, v, torch.ones_like(u)], dim=-1)
        d_cam = torch.einsum("bnij,hwj->bnhwi", torch.linalg.inv(intrinsics), pix)
        d_world = torch.einsum("bnij,bnhwj->bnhwi", poses[..., :3, :3], d_cam)
        centres = poses[..., :3, 3]
        depth = -centres[..., 2][..., None, None] / d_world[..., 2].clamp(max=-1e-3)
        ground = centres[:, :, None, None, :] + depth[..., None] * d_world
        to_first = torch.linalg.inv(poses[:, 0])
        homog = torch.cat([ground, torch.ones_like(ground[..., :1])], dim=-1)
        points = torch.einsum("bij,bnhwj->bnhwi", to_first, homog)[..., :3] * self.gauge_scale
        camera_poses = torch.einsum("bij,bnjk->bnik", to_first, poses)
        camera_poses[..., :3, 3] = camera_poses[..., :3, 3] * self.gauge_scale
        conf = self.conf_head(imgs.reshape(b * n, 3, h, w)).reshape(b, n, h, w, 1)
        return {"points": points, "conf": conf, "camera_poses": camera_poses,
                "metric": torch.ones(b) / self.gauge_scale}


@pytest.fixture(scope="module")
def small_capture(tmp_path_factory):
    root = tmp_path_factory.mktemp("pi3x_world")
    scene = generate_scene(7, (80.0, 80.0), "block", max_height_m=25.0)
    from ofs_mission.sitl.scene.io import write_scene

    write_scene(scene, root / "scene", sample_spacing_m=4.0, preview=False)
    assert main(["plan", str(root / "scene" / "area.geojson"), "--altitude", "75", "--directions", "nadir,N,E",
                 "--oblique-pitch", "-55", "--front-overlap", "0.7", "--side-overlap", "0.45",
                 "-o", str(root / "plan")]) == 0
    mission = load_mission(root / "plan" / "mission.json")
    simulate_captures(mission, scene, shots_from_mission(mission), root / "cap",
                      CaptureOptions(width_px=160, truth_maps=False))
    checkpoint = root / "standin_pi3x.pt"
    torch.manual_seed(0)
    with warnings.catch_warnings():  # torch 2.13 marks TorchScript deprecated; it still loads everywhere
        warnings.simplefilter("ignore", DeprecationWarning)
        torch.jit.save(torch.jit.script(StandInPi3X()), str(checkpoint))
    return root, checkpoint


def test_pi3x_chunks_align_into_the_prior_frame(small_capture):
    root, checkpoint = small_capture
    run = run_geometry(root / "cap", root / "out", replace(GeometryOptions(), chunk_images=30), backend="pi3x",
                       checkpoint=str(checkpoint))
    doc = run.doc
    assert doc["backend"]["name"] == "pi3x" and len(doc["chunks"]) >= 2
    for chunk in doc["chunks"]:
        assert chunk["stats"]["to_enu_scale"] == pytest.approx(1.0 / GAUGE_SCALE, rel=1e-4)
        sim = chunk["sim3"]
        assert sim["scale"] == pytest.approx(1.0, abs=1e-4) and np.linalg.norm(sim["translation_m"]) < 1e-2
    priors = {p.name: p for p in priors_from_manifest(load_captures(root / "cap"))}
    rec = pycolmap.Reconstruction(root / "out" / "sparse" / "0")
    assert rec.num_reg_images() == len(priors)
    for image_id in rec.reg_image_ids():
        image = rec.image(image_id)
        assert np.linalg.norm(image.projection_center() - priors[image.name].centre) < 1e-2
    ply = read_points_ply(root / "out" / "points.ply")
    assert len(ply) == rec.num_points3D() > 1000
    assert np.abs(ply["z"]).max() < 0.05  # the stand-in's ground plane, through two Sim(3)s
    assert ply["confidence"].min() >= 0.2 and ply["confidence"].max() <= 1.0


def test_pi3x_without_a_checkpoint_is_one_line(small_capture, tmp_path, capsys):
    root, _ = small_capture
    assert main(["recon", "geometry", str(root / "cap"), "--backend", "pi3x", "-o", str(tmp_path / "o")]) == 2
    assert "needs --checkpoint" in capsys.readouterr().err and not (tmp_path / "o").exists()
    assert main(["recon", "geometry", str(root / "cap"), "--backend", "pi3x", "--checkpoint",
                 str(tmp_path / "missing.pt"), "-o", str(tmp_path / "o")]) == 2
    assert "no such Pi3X checkpoint" in capsys.readouterr().err
