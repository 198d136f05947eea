"""Closed-loop evaluation, Gaussian splatting: train on a (joint) geometry, render at any camera, score.

``run_register`` names the reacquisition images ``reacq/<file>`` in the joint model, while their capture
manifest says ``<file>``; ``splat_input`` pairs each capture directory with its name prefix so the joint
model trains on every registered image with its own pose, at the evaluation's size (``recon.splat.data.load_input``
resolves the prefixes the same way since; this keeps the benchmark's own view set). All views train: the
evaluation uses its own truth views. Training checkpoints in its directory, so ``train`` on a finished
directory returns the model at once.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
import torch

from ofs_mission.recon.splat.data import SplatInput, SplatView, load_colmap
from ofs_mission.recon.splat.model import GaussianModel
from ofs_mission.recon.splat.rasterizer import Camera, render
from ofs_mission.recon.splat.train import TrainConfig, train_splat


def read_image(path: Path, size: tuple[int, int]) -> np.ndarray:
    """An 8-bit RGB image box-filtered to ``size`` (as ``recon.splat.data`` reads captures)."""
    from PIL import Image

    with Image.open(path) as src:
        rgb = src.convert("RGB")
    if rgb.size != tuple(size):
        rgb = rgb.resize(tuple(size), Image.Resampling.BOX)
    return np.asarray(rgb, np.uint8).copy()


def splat_input(geometry_dir: Path, sources: Sequence[tuple[Path, str]], size: tuple[int, int]) -> SplatInput:
    """Every registered image of ``sources`` ((capture dir, model name prefix), …) at ``size``, none held out."""
    from ofs_mission.captures import load_captures

    cameras, points, colors = load_colmap(Path(geometry_dir) / "sparse" / "0")
    views = []
    for directory, prefix in sources:
        for rec in load_captures(directory).records:
            cam = cameras.get(prefix + rec.file_name)
            if cam is not None:
                views.append(SplatView(name=prefix + rec.file_name, camera=cam.scaled(*size),
                                       image=read_image(Path(directory) / rec.file_name, size), held_out=False))
    return SplatInput(views=tuple(views), points=points, colors=colors, source="colmap")


def train(data: SplatInput, iterations: int, max_gaussians: int, work_dir: Path, progress=None) -> GaussianModel:  # type: ignore[no-untyped-def]
    """Train (or resume / reload from ``work_dir``'s checkpoint) with the CPU rasteriser, compact colour."""
    work_dir.mkdir(parents=True, exist_ok=True)
    config = TrainConfig(iterations=iterations, max_gaussians=max_gaussians,
                         checkpoint_every=max(50, iterations // 4))
    return train_splat(data, config, work_dir, progress).model


def camera_from(K: np.ndarray, world_to_camera: np.ndarray, size: tuple[int, int], name: str = "") -> Camera:
    """A rasteriser camera from K and a world→camera matrix."""
    return Camera.from_matrices(K, world_to_camera, size[0], size[1], name=name)


def render_views(model: GaussianModel, cameras: Sequence[Camera]) -> list[np.ndarray]:
    """(H, W, 3) float32 renders in [0, 1], without any learned exposure (the evaluation fits its own)."""
    out = []
    with torch.no_grad():
        for c in cameras:
            res = render(c, model.means, model.quats, model.log_scales, model.opacities(),
                         model.colors(c.centre, 3), backend="cpu")
            out.append(res.image.clamp(0, 1).float().cpu().numpy())
    return out


def model_views(data: SplatInput, prefix: str) -> list[SplatView]:
    """The views of ``data`` whose names start with ``prefix``."""
    return [v for v in data.views if v.name.startswith(prefix)]
