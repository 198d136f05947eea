"""Optional pretrained image encoder for the image branch, loaded from a local ``torch.export`` file only.

``--encoder PATH`` names a ``.pt2`` file on disk (``torch.export.save`` of a module exported with a
dynamic batch dimension); nothing is ever downloaded. The module takes a (B, 3, S, S) float batch in
[0, 1] (S = ``input_px``) and returns (B, D) embeddings, appended to the hand-crafted image columns.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np

from ofs_mission.quality.association import Association
from ofs_mission.quality.errors import QualityError


class PatchEncoder:
    """A patch encoder: crops each box, resizes it to ``input_px`` square, embeds the batch."""

    def __init__(self, module: object, input_px: int = 32, batch_size: int = 256) -> None:
        self.module = module
        self.input_px = input_px
        self.batch_size = batch_size

    def encode(self, image: np.ndarray, boxes: np.ndarray) -> np.ndarray:
        """(K, D) float32 embeddings of the (u0, v0, u1, v1) boxes of one (H, W, 3) uint8 image."""
        import torch
        import torch.nn.functional as F

        x = torch.from_numpy(np.ascontiguousarray(image)).permute(2, 0, 1).float() / 255.0
        crops = [F.interpolate(x[None, :, v0:max(v1, v0 + 1), u0:max(u1, u0 + 1)], size=(self.input_px,) * 2,
                               mode="bilinear", align_corners=False) for u0, v0, u1, v1 in np.asarray(boxes, int)]
        if not crops:
            return np.zeros((0, 0), np.float32)
        out = []
        with torch.no_grad():
            batch = torch.cat(crops)
            for lo in range(0, len(batch), self.batch_size):
                out.append(self.module(batch[lo:lo + self.batch_size]).float())  # type: ignore[operator]
        return torch.cat(out).numpy().astype(np.float32)


def load_encoder(path: str | Path, input_px: int = 32) -> PatchEncoder:
    """Load a local exported encoder; a missing or unreadable file is one ``QualityError`` line."""
    import torch

    p = Path(path)
    if not p.is_file():
        raise QualityError(f"--encoder {p}: no such file (encoders are read from disk, never downloaded)")
    try:
        module = torch.export.load(str(p)).module()
    except Exception as exc:  # noqa: BLE001 — torch raises many types for a foreign file; all mean the same here
        first = (str(exc).splitlines() or [type(exc).__name__])[0]
        raise QualityError(f"--encoder {p}: not a torch.export program ({first})") from None
    return PatchEncoder(module, input_px)


def encoder_features(assoc: Association, load_image: Callable[[int], np.ndarray], encoder: PatchEncoder) -> np.ndarray:
    """(M, D) embeddings of every observation's patch; each view's image is loaded once."""
    parts: dict[int, np.ndarray] = {}
    for j in np.unique(assoc.view):
        rows = np.flatnonzero(assoc.view == j)
        emb = encoder.encode(load_image(int(j)), assoc.box[rows])
        for row, e in zip(rows, emb, strict=True):
            parts[int(row)] = e
    if not parts:
        return np.zeros((len(assoc), 0), np.float32)
    return np.stack([parts[r] for r in range(len(assoc))]).astype(np.float32)
