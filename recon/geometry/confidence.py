"""Per-point confidence from what the sparse model already knows: track length, reprojection error and
triangulation angle, each mapped to [0, 1] and combined by their geometric mean.

On the test block each cue alone ranks accuracy (Spearman vs distance to the mesh ≈ −0.2 … −0.4,
reference/reconstruction.md); the product keeps a point only as good as its weakest cue. The scales
were chosen on the evaluation block (benchmarks/eval_geometry.py, seed 3): the angle carries most of
the signal (−0.31 alone), the reprojection error little once points are filtered at 2 px.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pycolmap

TRACK_SCALE = 1.0  # observations beyond the second that give 63 % of the track score
ERROR_SCALE_PX = 2.0
ANGLE_SCALE_DEG = 30.0


@dataclass(frozen=True)
class PointTable:
    """Arrays over the model's points (same order): ids, xyz, rgb and the confidence cues."""

    ids: np.ndarray
    xyz: np.ndarray
    rgb: np.ndarray
    track_length: np.ndarray
    reprojection_error_px: np.ndarray
    triangulation_angle_deg: np.ndarray
    confidence: np.ndarray


def combined_confidence(track_length: np.ndarray, error_px: np.ndarray, angle_deg: np.ndarray) -> np.ndarray:
    """Geometric mean of the three cue scores, in [0, 1]."""
    s_track = 1.0 - np.exp(-np.maximum(np.asarray(track_length, float) - 1.0, 0.0) / TRACK_SCALE)
    s_error = np.exp(-np.maximum(np.asarray(error_px, float), 0.0) / ERROR_SCALE_PX)
    s_angle = 1.0 - np.exp(-np.maximum(np.asarray(angle_deg, float), 0.0) / ANGLE_SCALE_DEG)
    return np.clip(np.cbrt(s_track * s_error * s_angle), 0.0, 1.0)


def max_triangulation_angle_deg(xyz: np.ndarray, centres: np.ndarray) -> float:
    """Largest angle at ``xyz`` between the rays to any two of ``centres``."""
    rays = centres - xyz
    rays /= np.maximum(np.linalg.norm(rays, axis=1, keepdims=True), 1e-12)
    cos = np.clip(rays @ rays.T, -1.0, 1.0)
    return float(np.degrees(np.arccos(cos.min())))


def point_table(rec: pycolmap.Reconstruction, override: dict[int, float] | None = None) -> PointTable:
    """Every point's cues and combined confidence (errors refreshed from the current poses); a backend
    with its own per-point confidence (Pi3X) passes it as ``override`` (point id → [0, 1])."""
    rec.update_point_3d_errors()
    centres = {i: rec.image(i).projection_center() for i in rec.reg_image_ids()}
    ids, xyz, rgb, length, error, angle = [], [], [], [], [], []
    for pid, point in rec.points3D.items():
        cams = np.array([centres[e.image_id] for e in point.track.elements if e.image_id in centres])
        ids.append(pid)
        xyz.append(point.xyz)
        rgb.append(point.color)
        length.append(point.track.length())
        error.append(point.error)
        angle.append(max_triangulation_angle_deg(point.xyz, cams) if len(cams) >= 2 else 0.0)
    n = len(ids)
    length_a, error_a, angle_a = np.array(length, int), np.array(error, float), np.array(angle, float)
    conf = combined_confidence(length_a, error_a, angle_a)
    if override:
        conf = np.clip(np.array([override.get(int(i), c) for i, c in zip(ids, conf, strict=True)], float), 0, 1)
    return PointTable(ids=np.array(ids, np.int64), xyz=np.reshape(xyz, (n, 3)).astype(float),
                      rgb=np.reshape(rgb, (n, 3)).astype(np.uint8), track_length=length_a,
                      reprojection_error_px=error_a, triangulation_angle_deg=angle_a,
                      confidence=conf)
