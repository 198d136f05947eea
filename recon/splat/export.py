"""Outputs of a trained scene: ``scene.ply`` (standard 3DGS layout), per-view evaluation, error maps, PNG."""

from __future__ import annotations

import io
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from ofs_mission.fileio import atomic_write_bytes
from ofs_mission.recon.splat.data import SplatView
from ofs_mission.recon.splat.losses import corrected_error, psnr
from ofs_mission.recon.splat.model import GaussianModel
from ofs_mission.recon.splat.rasterizer import render

PLY_FIELDS = (["x", "y", "z", "nx", "ny", "nz"] + [f"f_dc_{i}" for i in range(3)]
              + [f"f_rest_{i}" for i in range(45)] + ["opacity"] + [f"scale_{i}" for i in range(3)]
              + [f"rot_{i}" for i in range(4)])


def ply_bytes(model: GaussianModel) -> bytes:
    """Binary little-endian PLY as 3DGS writes it (f_rest channel-major; compact colour decoded to SH3)."""
    with torch.no_grad():
        sh = model.sh_coeffs().float().cpu().numpy()
        n = model.count
        cols = [model.means.cpu().numpy(), np.zeros((n, 3), np.float32), sh[:, 0, :],
                sh[:, 1:, :].transpose(0, 2, 1).reshape(n, 45), model.opacity_logits.cpu().numpy()[:, None],
                model.log_scales.cpu().numpy(), (model.quats / model.quats.norm(dim=1, keepdim=True)).cpu().numpy()]
    data = np.ascontiguousarray(np.concatenate(cols, 1), dtype="<f4")
    header = "ply\nformat binary_little_endian 1.0\n" f"element vertex {n}\n" \
        + "".join(f"property float {f}\n" for f in PLY_FIELDS) + "end_header\n"
    return header.encode("ascii") + data.tobytes()


@dataclass(frozen=True)
class ViewEval:
    """One view after training: PSNR raw and exposure-corrected, the render and the squared-error map."""

    name: str
    held_out: bool
    psnr_raw_db: float
    psnr_corrected_db: float
    render: np.ndarray  # (H, W, 3) float32 in [0, 1]
    sq_error: np.ndarray  # (H, W) float32, after the best affine exposure fit


def evaluate(model: GaussianModel, views: list[SplatView], backend: str, sh_degree: int = 3) -> list[ViewEval]:
    """Render every view without the learned exposure and score it raw and after a least-squares colour fit."""
    out = []
    with torch.no_grad():
        for v in views:
            c = v.camera
            res = render(c, model.means, model.quats, model.log_scales, model.opacities(),
                         model.colors(c.centre, sh_degree), backend=backend)
            img = res.image.clamp(0, 1).float().cpu().numpy()
            target = v.image.astype(np.float32) / 255.0
            err, raw, corr = corrected_error(img, target)
            out.append(ViewEval(v.name, v.held_out, psnr(raw), psnr(corr), img, err.astype(np.float32)))
    return out


def error_npz(ev: ViewEval) -> bytes:
    """``sq_error`` (H, W) float16 of one view, exposure-corrected, for the per-region quality labels."""
    buf = io.BytesIO()
    np.savez_compressed(buf, sq_error=ev.sq_error.astype(np.float16), psnr_corrected_db=ev.psnr_corrected_db,
                        held_out=ev.held_out)
    return buf.getvalue()


def side_by_side_png(views: list[SplatView], evals: list[ViewEval], limit: int = 6) -> bytes:
    """One PNG: for each (held-out) view a row of capture | render | error map."""
    from PIL import Image, ImageDraw

    rows = []
    for v, ev in list(zip(views, evals, strict=True))[:limit]:
        err = np.clip(np.sqrt(ev.sq_error) * 4, 0, 1)
        heat = np.stack([err, err * 0.3, 1 - err], -1)
        rows.append(np.concatenate([v.image, (ev.render * 255).astype(np.uint8), (heat * 255).astype(np.uint8)], 1))
    canvas = Image.fromarray(np.concatenate(rows, 0))
    draw = ImageDraw.Draw(canvas)
    h = views[0].image.shape[0]
    for k, ev in enumerate(evals[:limit]):
        draw.text((4, k * h + 2), f"{ev.name}  {ev.psnr_corrected_db:.1f} dB", fill=(255, 255, 0))
    buf = io.BytesIO()
    canvas.save(buf, format="PNG")
    return buf.getvalue()


def write_error_maps(out_dir: Path, evals: list[ViewEval]) -> None:
    """``errors/<stem>.npz`` per view."""
    for ev in evals:
        atomic_write_bytes(out_dir / "errors" / f"{Path(ev.name).stem}.npz", error_npz(ev))
