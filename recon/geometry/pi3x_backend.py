"""The ``pi3x`` backend: a local Pi3X checkpoint predicts poses, per-pixel points and confidence per chunk.

Pi3X's ``forward(imgs, depths=None, intrinsics=None, rays=None, poses=None, with_prior=True)`` takes
images (B, N, 3, H, W) in [0, 1] with H, W multiples of 14, pixel intrinsics (B, N, 3, 3) and OpenCV
camera-to-world poses (B, N, 4, 4), and returns ``points`` (B, N, H, W, 3), ``conf`` logits
(B, N, H, W, 1) and ``camera_poses`` (B, N, 4, 4) in its own gauge. Each chunk's prediction is mapped
into ENU by the Sim(3) from its predicted camera centres to the GNSS priors; chunks are then chained
with shared images (same pixels → point correspondences) exactly as the COLMAP chunks are.

``--checkpoint`` is a TorchScript file (``torch.jit.save``) or, with the ``pi3`` package installed, a
Pi3X state dict (``.safetensors`` / ``.pt``). Nothing is downloaded.
"""

from __future__ import annotations

import time
import warnings
import zipfile
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ofs_mission.errors import ReconstructionError
from ofs_mission.recon.geometry.align import Sim3, chain_order, estimate_sim3
from ofs_mission.recon.geometry.backend import ChunkJob, ChunkResult
from ofs_mission.recon.geometry.chunks import Chunk
from ofs_mission.recon.geometry.options import GeometryOptions
from ofs_mission.recon.geometry.priors import PosePriorENU

PATCH = 14
MAX_SIDE = 518  # Pi3X's training resolution (longer side)
STRIDE = 4  # keep every 4th pixel's point in the sparse model
MIN_CONF = 0.2


def check_checkpoint(checkpoint: str | None) -> None:
    """Refuse a missing checkpoint before anything is written."""
    if not checkpoint:
        raise ReconstructionError("--backend pi3x needs --checkpoint FILE (a local Pi3X checkpoint)")
    if not Path(checkpoint).is_file():
        raise ReconstructionError(f"{checkpoint}: no such Pi3X checkpoint")


def load_model(checkpoint: str) -> Any:
    """A TorchScript module, or Pi3X from the ``pi3`` package with the checkpoint's weights."""
    import torch

    path = Path(checkpoint)
    if zipfile.is_zipfile(path) and _is_torchscript(path):
        with warnings.catch_warnings():  # torch ≥ 2.10 marks TorchScript deprecated; it still loads
            warnings.simplefilter("ignore", DeprecationWarning)
            return torch.jit.load(str(path), map_location="cpu").eval()
    try:
        from pi3.models.pi3x import Pi3X  # optional: the upstream package
    except ImportError:
        raise ReconstructionError(f"{path}: not a TorchScript file, and the pi3 package (Pi3X) is not installed") \
            from None
    if path.suffix == ".safetensors":
        from safetensors.torch import load_file

        state = load_file(str(path))
    else:
        state = torch.load(str(path), map_location="cpu", weights_only=True)
    model = Pi3X()
    model.load_state_dict(state)
    return model.eval()


def _is_torchscript(path: Path) -> bool:
    with zipfile.ZipFile(path) as zf:
        return any(n.endswith("constants.pkl") or "/code/" in n for n in zf.namelist())


def network_size(width: int, height: int) -> tuple[int, int]:
    """Input size: longer side ≤ 518, both multiples of 14."""
    s = min(1.0, MAX_SIDE / max(width, height))
    return max(PATCH, round(width * s / PATCH) * PATCH), max(PATCH, round(height * s / PATCH) * PATCH)


def chunk_inputs(job: ChunkJob) -> tuple[Any, Any, Any, tuple[int, int]]:
    """Images, intrinsics and prior camera-to-world poses as tensors at network size."""
    import torch
    from PIL import Image

    p0 = job.priors[0]
    w, h = network_size(p0.width_px, p0.height_px)
    sx, sy = w / p0.width_px, h / p0.height_px
    imgs, ks, poses = [], [], []
    for p in job.priors:
        with Image.open(Path(job.image_dir) / p.name) as img:
            arr = np.asarray(img.convert("RGB").resize((w, h), Image.Resampling.BILINEAR), np.float32) / 255.0
        imgs.append(arr.transpose(2, 0, 1))
        ks.append(np.array([[p.fx_px * sx, 0, p.cx_px * sx], [0, p.fy_px * sy, p.cy_px * sy], [0, 0, 1]]))
        c2w = np.eye(4)
        c2w[:3, :3] = p.r_wc.T
        c2w[:3, 3] = p.centre
        poses.append(c2w)
    t = lambda a: torch.from_numpy(np.asarray(a, np.float32))[None]  # noqa: E731
    return t(np.stack(imgs)), t(np.stack(ks)), t(np.stack(poses)), (w, h)


class Pi3XBackend:
    """Feed-forward geometry per chunk (GPU workstations; CPU works for small chunks)."""

    name = "pi3x"

    def versions(self) -> dict[str, str]:
        """torch version."""
        import torch

        return {"torch": torch.__version__}

    def solve(self, job: ChunkJob) -> ChunkResult:
        """Predict the chunk, map it to ENU with the priors and save ``prediction.npz``."""
        import torch

        check_checkpoint(job.checkpoint)
        t = time.perf_counter()
        model = load_model(job.checkpoint)  # type: ignore[arg-type]
        imgs, ks, poses, (w, h) = chunk_inputs(job)
        with torch.no_grad():
            out = model(imgs, None, ks, None, poses, True)
        pred_c2w = out["camera_poses"][0].double().numpy()
        points = out["points"][0].double().numpy()
        conf = torch.sigmoid(out["conf"][0, ..., 0]).double().numpy()
        timings = {"predict": time.perf_counter() - t}
        prior_c = np.array([p.centre for p in job.priors])
        sim = estimate_sim3(pred_c2w[:, :3, 3], prior_c, max_error_m=3.0 * job.priors[0].sigma_xy_m) \
            or Sim3.identity()
        c2w = pred_c2w.copy()
        c2w[:, :3, :3] = np.asarray(sim.rotation) @ pred_c2w[:, :3, :3]
        c2w[:, :3, 3] = sim.apply(pred_c2w[:, :3, 3])
        pts = sim.apply(points[:, ::STRIDE, ::STRIDE].reshape(-1, 3)).reshape(len(job.priors), -1, 3)
        v, u = np.mgrid[0:h:STRIDE, 0:w:STRIDE]
        work = Path(job.work_dir)
        work.mkdir(parents=True, exist_ok=True)
        np.savez(work / "prediction.npz", names=np.array([p.name for p in job.priors]), c2w=c2w, points=pts,
                 conf=conf[:, ::STRIDE, ::STRIDE].reshape(len(job.priors), -1),
                 uv=np.column_stack([(u.ravel() + 0.5) / w * job.priors[0].width_px,
                                     (v.ravel() + 0.5) / h * job.priors[0].height_px]),
                 sim=np.array([sim.scale, *np.ravel(sim.rotation), *sim.translation]))
        return ChunkResult(chunk_id=job.chunk_id, model_dir=str(work / "prediction.npz"), database=None,
                           timings_s=timings, stats={"to_enu_scale": sim.scale, "to_enu_inliers": sim.inliers})


def merge_pi3x(chunks: Sequence[Chunk], results: Sequence[ChunkResult], priors: Sequence[PosePriorENU],
               options: GeometryOptions) -> tuple[Any, list[Sim3], dict[int, float]]:
    """Chain chunk predictions by shared images, then one COLMAP model (one observation per point)."""
    preds = [dict(np.load(r.model_dir)) for r in results]
    shared = {(a.id, b.id): len(set(a.images) & set(b.images)) for a in chunks for b in chunks if a.id < b.id}
    sims: list[Sim3] = [Sim3.identity()] * len(chunks)
    for cid, parent in chain_order({k: v for k, v in shared.items() if v}, [len(c.images) for c in chunks]):
        if parent is None:
            continue
        src, tgt = _shared_points(preds[cid], preds[parent])
        sim = estimate_sim3(src, tgt, max_error_m=0.5, seed=options.seed)
        if sim is not None:
            _transform(preds[cid], sim)
            sims[cid] = sim
    rec, conf = _to_model(chunks, preds, priors)
    return rec, sims, conf


def _shared_points(a: dict, b: dict, min_conf: float = MIN_CONF) -> tuple[np.ndarray, np.ndarray]:
    index_b = {str(n): k for k, n in enumerate(b["names"])}
    src, tgt = [], []
    for k, name in enumerate(a["names"]):
        j = index_b.get(str(name))
        if j is None:
            continue
        ok = (a["conf"][k] >= min_conf) & (b["conf"][j] >= min_conf)
        src += [a["c2w"][k, :3, 3], *a["points"][k][ok]]
        tgt += [b["c2w"][j, :3, 3], *b["points"][j][ok]]
    return np.reshape(src, (-1, 3)), np.reshape(tgt, (-1, 3))


def _transform(pred: dict, sim: Sim3) -> None:
    r = np.asarray(sim.rotation)
    pred["c2w"][:, :3, :3] = r @ pred["c2w"][:, :3, :3]
    pred["c2w"][:, :3, 3] = sim.apply(pred["c2w"][:, :3, 3])
    n = pred["points"].shape[0]
    pred["points"] = sim.apply(pred["points"].reshape(-1, 3)).reshape(n, -1, 3)


def _to_model(chunks: Sequence[Chunk], preds: list[dict],
              priors: Sequence[PosePriorENU]) -> tuple[Any, dict[int, float]]:
    """Images from their home chunk, one 3D point per kept pixel; returns the model and Pi3X confidences."""
    import pycolmap

    confidence: dict[int, float] = {}

    p0 = priors[0]
    rec = pycolmap.Reconstruction()
    rec.add_camera_with_trivial_rig(pycolmap.Camera(model="PINHOLE", width=p0.width_px, height=p0.height_px,
                                                    params=[p0.fx_px, p0.fy_px, p0.cx_px, p0.cy_px], camera_id=1))
    names = [p.name for p in priors]
    for chunk, pred in zip(chunks, preds, strict=True):
        index = {str(n): k for k, n in enumerate(pred["names"])}
        for i in chunk.core:
            k = index[names[i]]
            keep = np.flatnonzero(pred["conf"][k] >= MIN_CONF)
            c2w = pred["c2w"][k]
            pose = pycolmap.Rigid3d(np.hstack([c2w[:3, :3].T, (-c2w[:3, :3].T @ c2w[:3, 3])[:, None]]))
            image = pycolmap.Image(name=names[i], keypoints=pred["uv"][keep].astype(np.float64), camera_id=1,
                                   image_id=i + 1)
            rec.add_image_with_trivial_frame(image, pose)
            for obs, px in enumerate(keep):
                track = pycolmap.Track()
                track.add_element(i + 1, obs)
                pid = rec.add_point3D(pred["points"][k][px], track, np.zeros(3, np.uint8))
                confidence[int(pid)] = float(pred["conf"][k][px])
    return rec, confidence
