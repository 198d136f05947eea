"""Per-point confidence from what the sparse model already knows: a predicted position uncertainty.

Each point's triangulation covariance is the inverse of Σ JᵀJ over its observations (J: the 2×3
Jacobian of the pinhole projection in pixels with respect to the point, cameras held at their solved
poses), so ray count, baseline, depth and viewing angles enter in one number. Scaled by the pixel
noise the point shows (its own mean reprojection error plus a keypoint localisation floor), its
root-trace is a 1-σ position uncertainty in metres, and confidence = exp(−σ / scale).

Measured on the evaluation block (benchmarks/eval_geometry.py, seed 3, 152 images): Spearman of
confidence vs distance to the mesh −0.48 with this σ, against −0.38 for the earlier geometric mean of
track length, reprojection error and triangulation angle scores (campus −0.34 vs −0.31, lakeside −0.37
vs −0.34), and −0.30 / −0.16 / −0.23 for angle, track length and error alone. The floor (0.3 px; 0.2–0.5
rank alike) and the scale only shape the [0, 1] mapping.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pycolmap

NOISE_FLOOR_PX = 0.3  # keypoint localisation noise added to each point's own reprojection error
UNCERTAINTY_SCALE_M = 0.25  # predicted 1-σ position uncertainty at which confidence is e⁻¹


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
    uncertainty_m: np.ndarray | None = None  # predicted 1-σ position uncertainty (None: not computed)


def triangulation_sigma(point_index: np.ndarray, xyz_cam: np.ndarray, r_wc: np.ndarray, fx: np.ndarray,
                        fy: np.ndarray, n_points: int) -> np.ndarray:
    """Root-trace of each point's position covariance [m per px of image noise] from its observations:
    ``point_index`` (M,), camera-frame coordinates ``xyz_cam`` (M, 3), world→camera rotations ``r_wc``
    (M, 3, 3) and focal lengths (M,); inf where the rays do not fix the point."""
    x, y, z = (np.asarray(xyz_cam, float)[:, k] for k in range(3))
    z = np.where(np.abs(z) < 1e-9, 1e-9, z)
    j_cam = np.zeros((len(z), 2, 3))
    j_cam[:, 0, 0], j_cam[:, 0, 2] = fx / z, -fx * x / z**2
    j_cam[:, 1, 1], j_cam[:, 1, 2] = fy / z, -fy * y / z**2
    j = j_cam @ np.asarray(r_wc, float)
    info = np.zeros((n_points, 3, 3))
    np.add.at(info, np.asarray(point_index, int), np.einsum("mki,mkj->mij", j, j))
    out = np.full(n_points, np.inf)
    ok = np.linalg.det(info) > 1e-12 * np.maximum(np.einsum("nii->n", info), 1e-300) ** 3
    out[ok] = np.sqrt(np.einsum("nii->n", np.linalg.inv(info[ok])))
    return out


def uncertainty_m(sigma_per_px: np.ndarray, error_px: np.ndarray) -> np.ndarray:
    """Predicted 1-σ position uncertainty [m]: the geometric σ times the point's pixel noise."""
    return np.asarray(sigma_per_px, float) * (np.maximum(np.asarray(error_px, float), 0.0) + NOISE_FLOOR_PX)


def uncertainty_confidence(sigma_m: np.ndarray) -> np.ndarray:
    """Confidence in [0, 1] from a predicted uncertainty: exp(−σ / UNCERTAINTY_SCALE_M)."""
    return np.clip(np.exp(-np.maximum(np.asarray(sigma_m, float), 0.0) / UNCERTAINTY_SCALE_M), 0.0, 1.0)


def max_triangulation_angle_deg(xyz: np.ndarray, centres: np.ndarray) -> float:
    """Largest angle at ``xyz`` between the rays to any two of ``centres``."""
    rays = centres - xyz
    rays /= np.maximum(np.linalg.norm(rays, axis=1, keepdims=True), 1e-12)
    cos = np.clip(rays @ rays.T, -1.0, 1.0)
    return float(np.degrees(np.arccos(cos.min())))


def point_table(rec: pycolmap.Reconstruction, override: dict[int, float] | None = None) -> PointTable:
    """Every point's cues and confidence (errors refreshed from the current poses); a backend with its
    own per-point confidence (Pi3X) passes it as ``override`` (point id → [0, 1])."""
    rec.update_point_3d_errors()
    images = {i: rec.image(i) for i in rec.reg_image_ids()}
    centres = {i: im.projection_center() for i, im in images.items()}
    poses = {i: im.cam_from_world() for i, im in images.items()}
    rot = {i: np.asarray(p.rotation.matrix()) for i, p in poses.items()}
    trans = {i: np.asarray(p.translation) for i, p in poses.items()}
    focal = {i: tuple(rec.cameras[im.camera_id].calibration_matrix()[[0, 1], [0, 1]]) for i, im in images.items()}
    ids: list[int] = []
    xyz, rgb, length, error, angle = [], [], [], [], []
    obs_point: list[int] = []
    obs_image: list[int] = []
    for pid, point in rec.points3D.items():
        seen = [e.image_id for e in point.track.elements if e.image_id in centres]
        obs_point += [len(ids)] * len(seen)
        obs_image += seen
        ids.append(pid)
        xyz.append(point.xyz)
        rgb.append(point.color)
        length.append(point.track.length())
        error.append(point.error)
        angle.append(max_triangulation_angle_deg(point.xyz, np.array([centres[i] for i in seen]))
                     if len(seen) >= 2 else 0.0)
    n = len(ids)
    xyz_a = np.reshape(xyz, (n, 3)).astype(float)
    length_a, error_a, angle_a = np.array(length, int), np.array(error, float), np.array(angle, float)
    sigma = _sigma(xyz_a, np.array(obs_point, int), obs_image, rot, trans, focal, n)
    conf = uncertainty_confidence(uncertainty_m(sigma, error_a))
    if override:
        conf = np.clip(np.array([override.get(int(i), c) for i, c in zip(ids, conf, strict=True)], float), 0, 1)
    return PointTable(ids=np.array(ids, np.int64), xyz=xyz_a, rgb=np.reshape(rgb, (n, 3)).astype(np.uint8),
                      track_length=length_a, reprojection_error_px=error_a, triangulation_angle_deg=angle_a,
                      confidence=conf, uncertainty_m=uncertainty_m(sigma, error_a))


def _sigma(xyz: np.ndarray, obs_point: np.ndarray, obs_image: list[int], rot: dict, trans: dict, focal: dict,
           n: int) -> np.ndarray:
    if n == 0 or len(obs_point) == 0:
        return np.full(n, np.inf)
    r = np.array([rot[i] for i in obs_image])
    t = np.array([trans[i] for i in obs_image])
    f = np.array([focal[i] for i in obs_image])
    xyz_cam = np.einsum("mij,mj->mi", r, xyz[obs_point]) + t
    return triangulation_sigma(obs_point, xyz_cam, r, f[:, 0], f[:, 1], n)
