"""``train_splat``: fit Gaussians to posed captures (L1 + D-SSIM, Adam, densification, exposure), resumable.

Training order is a function of (seed, epoch), so a run restarted from its checkpoint sees the same views in
the same order as one that was never stopped.
"""

from __future__ import annotations

import hashlib
import io
import json
import logging
import math
import time
from collections.abc import Callable
from contextlib import nullcontext
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch

from ofs_mission.fileio import atomic_write_bytes
from ofs_mission.recon.splat.backend_cpu import torch_threads
from ofs_mission.recon.splat.data import SplatInput, SplatView
from ofs_mission.recon.splat.densify import Densifier, DensifyConfig
from ofs_mission.recon.splat.losses import photometric_loss, psnr
from ofs_mission.recon.splat.model import GaussianModel, apply_exposure
from ofs_mission.recon.splat.optim import SplatAdam
from ofs_mission.recon.splat.rasterizer import SplatError, render

log = logging.getLogger(__name__)
CHECKPOINT = "checkpoint.pt"


@dataclass(frozen=True, kw_only=True)
class TrainConfig:
    """Training settings; the learning rates are 3DGS's (means scaled by the scene extent, decayed 100×)."""

    iterations: int = 7000
    color: str = "compact"  # or "sh3"
    backend: str = "cpu"
    max_gaussians: int = 1_000_000
    exposure: bool = True
    sh_degree: int = 3
    seed: int = 0
    checkpoint_every: int = 500
    densify: DensifyConfig | None = None  # None: DensifyConfig.for_iterations
    lr: dict[str, float] = field(default_factory=lambda: {
        "means": 1.6e-4, "log_scales": 5e-3, "quats": 1e-3, "opacity_logits": 5e-2, "sh_dc": 2.5e-3,
        "sh_rest": 2.5e-3 / 20, "codes": 2.5e-3, "decoder": 1e-3, "exposure": 1e-3})

    def __post_init__(self) -> None:
        if self.color not in ("compact", "sh3"):
            raise SplatError(f"--color must be compact or sh3, got {self.color!r}")
        if self.iterations < 1 or self.max_gaussians < 1:
            raise SplatError("--iterations and --max-gaussians must be ≥ 1")

    def densify_config(self) -> DensifyConfig:
        """The densification schedule in force."""
        return self.densify or DensifyConfig.for_iterations(self.iterations, self.max_gaussians)


@dataclass
class TrainResult:
    """The trained model and what happened (times per stage, iterations resumed from, last PSNR)."""

    model: GaussianModel
    iterations: int
    resumed_from: int
    seconds: dict[str, float]
    train_psnr: float
    peak_gaussians: int
    state_bytes: int  # parameters + Adam moments at the end


def scene_extent(views: list[SplatView]) -> float:
    """3DGS's extent: 1.1 × the largest camera distance from the mean camera centre."""
    centres = np.array([v.camera.centre for v in views])
    return 1.1 * float(np.linalg.norm(centres - centres.mean(0), axis=1).max()) or 1.0


def _optimizer(model: GaussianModel, lr: dict[str, float], extent: float, backend: str = "cpu") -> torch.optim.Adam:
    groups = [{"params": [p], "lr": lr[name] * (extent if name == "means" else 1.0), "name": name, "eps": 1e-15}
              for name, p in model.named_parameters()]
    if backend == "cpu":
        return SplatAdam(groups)  # one in-place numba pass per tensor over both cores
    return torch.optim.Adam(groups, fused=True)


def _means_lr(config: TrainConfig, extent: float, it: int) -> float:
    t = min(it / max(config.iterations, 1), 1.0)
    start = config.lr["means"] * extent
    return math.exp((1 - t) * math.log(start) + t * math.log(start / 100))


def _view_order(seed: int, n: int, it: int) -> int:
    epoch, k = divmod(it, n)
    return int(np.random.default_rng([seed, epoch]).permutation(n)[k])


def fingerprint(data: SplatInput, config: TrainConfig) -> str:
    """What a checkpoint must match to be resumed: the inputs' names, points and the settings."""
    h = hashlib.sha256(json.dumps(asdict(config), sort_keys=True, default=str).encode())
    h.update("|".join(v.name for v in data.views).encode())
    h.update(np.ascontiguousarray(data.points, np.float64).tobytes())
    return h.hexdigest()[:16]


def _save(path: Path, model: GaussianModel, opt: torch.optim.Optimizer, dens: Densifier, it: int, fp: str,
          elapsed: float) -> None:
    buf = io.BytesIO()
    torch.save({"iteration": it, "fingerprint": fp, "color": model.color, "model": model.state_dict(),
                "optimizer": opt.state_dict(), "densifier": dens.state_dict(), "elapsed_s": elapsed,
                "rng": torch.get_rng_state()}, buf)
    atomic_write_bytes(path, buf.getvalue())


def _load(path: Path, fp: str, n_views: int) -> dict[str, Any] | None:
    if not path.exists():
        return None
    try:
        ck = torch.load(path, weights_only=False, map_location="cpu")
    except Exception as exc:  # a checkpoint from another torch version or a broken file: start over
        log.warning("%s unreadable (%s): starting over", path, exc)
        return None
    if ck.get("fingerprint") != fp:
        log.warning("%s is from other inputs or settings: starting over", path)
        return None
    return ck


def _restore(ck: dict[str, Any], n_views: int) -> GaussianModel:
    s = ck["model"]
    model = GaussianModel(s["means"], s["log_scales"], s["quats"], s["opacity_logits"], s["sh_dc"], ck["color"],
                          n_views)
    model.load_state_dict(s)
    return model


def train_splat(data: SplatInput, config: TrainConfig, work_dir: Path | None = None,
                progress: Callable[[int, float, int], None] | None = None) -> TrainResult:
    """Train on the non-held-out views of ``data``; with ``work_dir``, checkpoint there and resume from it."""
    t0 = time.perf_counter()
    train_idx = [i for i, v in enumerate(data.views) if not v.held_out]
    if not train_idx:
        raise SplatError("no training views (all captures are held out)")
    extent = scene_extent([data.views[i] for i in train_idx])
    fp = fingerprint(data, config)
    ck_path = work_dir / CHECKPOINT if work_dir else None
    ck = _load(ck_path, fp, len(data.views)) if ck_path else None
    torch.manual_seed(config.seed)
    model = _restore(ck, len(data.views)) if ck else _initial(data, config)
    device = "cuda" if config.backend == "cuda" else "cpu"
    model.to(device)
    opt = _optimizer(model, config.lr, extent, config.backend)
    dens = Densifier(config.densify_config(), model.count, device)
    start, elapsed = 0, 0.0
    if ck:
        opt.load_state_dict(ck["optimizer"])
        dens.load_state_dict(ck["densifier"])
        torch.set_rng_state(ck["rng"])
        start, elapsed = int(ck["iteration"]), float(ck["elapsed_s"])
    seconds = {"init": time.perf_counter() - t0}
    t1 = time.perf_counter()
    last_psnr, peak = float("nan"), model.count
    # CPU backend: the numba kernels do the parallel work; torch's spinning OpenMP workers would take their cores
    with torch_threads(1) if config.backend == "cpu" else nullcontext():
        for it in range(start, config.iterations):
            view_i = train_idx[_view_order(config.seed, len(train_idx), it)]
            last_psnr = _step(model, opt, dens, data.views[view_i], view_i, config, extent, it)
            peak = max(peak, model.count)
            if progress:
                progress(it + 1, last_psnr, model.count)
            if ck_path and ((it + 1) % config.checkpoint_every == 0 or it + 1 == config.iterations):
                _save(ck_path, model, opt, dens, it + 1, fp, elapsed + time.perf_counter() - t1)
    seconds["train"] = elapsed + time.perf_counter() - t1
    return TrainResult(model=model, iterations=config.iterations, resumed_from=start, seconds=seconds,
                       train_psnr=last_psnr, peak_gaussians=peak, state_bytes=_state_bytes(model, opt))


def _initial(data: SplatInput, config: TrainConfig) -> GaussianModel:
    points, colors = data.points, data.colors
    if len(points) > config.max_gaussians:
        keep = np.random.default_rng(config.seed).choice(len(points), config.max_gaussians, replace=False)
        points, colors = points[keep], colors[keep]
    return GaussianModel.from_points(points, colors, config.color, len(data.views))


def _step(model: GaussianModel, opt: torch.optim.Optimizer, dens: Densifier, view: SplatView, view_i: int,
          config: TrainConfig, extent: float, it: int) -> float:
    """One iteration on one view; returns the training PSNR of that view (exposure applied)."""
    for group in opt.param_groups:
        if group["name"] == "means":
            group["lr"] = _means_lr(config, extent, it)
    cam = view.camera
    degree = min(config.sh_degree, it // max(1, min(1000, config.iterations // 4)))
    res = render(cam, model.means, model.quats, model.log_scales, model.opacities(), model.colors(cam.centre, degree),
                 backend=config.backend)
    res.means2d.retain_grad()
    image = apply_exposure(res.image, model.exposure[view_i]) if config.exposure else res.image
    target = torch.from_numpy(view.image).to(image.device, image.dtype) / 255.0
    loss = photometric_loss(image, target)
    loss.backward()
    dens.observe(res.means2d, res.stats.get("contribution"), cam.width_px, cam.height_px)
    opt.step()
    opt.zero_grad(set_to_none=True)
    dens.step(model, opt, extent, it + 1)
    with torch.no_grad():
        return psnr(float(((image.clamp(0, 1) - target) ** 2).mean()))


def _state_bytes(model: GaussianModel, opt: torch.optim.Optimizer) -> int:
    total = sum(p.numel() * p.element_size() for p in model.parameters())
    for state in opt.state.values():
        total += sum(v.numel() * v.element_size() for v in state.values() if torch.is_tensor(v) and v.dim() > 0)
    return total
