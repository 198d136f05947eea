"""Prior-guided 2D–3D matching for registration: each new keypoint against the model's 3D points that project
near it, by SIFT descriptor, and the accepted inliers written back as verified matches.

Image-to-image matching (ratio test over the whole image, then two-view RANSAC) finds nothing for most views
framed tightly on window grids, curtain walls and plain roofs at a third of the survey's range: the survey
saw those surfaces at 3× the scale, so their fine features have no partner and the repeated ones fail the
ratio test. Here a keypoint only competes with the points whose projection under the GNSS/gimbal prior
lies within the prior's uncertainty of it (3σ at the point's depth plus the attitude error), which keeps
the ratio test meaningful on repeated texture. A first pose from those matches is matched again in a tight
window around its own projections. The pose is still estimated from the images alone (PnP/RANSAC) and gated
against the prior as before; the prior only narrows the search.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np
import pycolmap
from scipy.spatial import cKDTree

SIFT_NORM = 512.0  # COLMAP stores SIFT descriptors as uint8 scaled to this L2 norm


@dataclass(frozen=True)
class PointObservations:
    """Every observation of the model's 3D points: point id, position, observing centre, unit descriptor."""

    point_ids: np.ndarray
    xyz: np.ndarray
    seen_from: np.ndarray
    descriptors: np.ndarray
    tracks: dict[int, list[tuple[int, int]]]  # point id → (image id, keypoint index) of its track


def point_observations(db: pycolmap.Database, rec: pycolmap.Reconstruction) -> PointObservations:
    """The model's points with one descriptor per observation (read from the database)."""
    by_image: dict[int, list[tuple[int, int]]] = {}
    tracks: dict[int, list[tuple[int, int]]] = {}
    for pid, point in rec.points3D.items():
        tracks[pid] = [(int(e.image_id), int(e.point2D_idx)) for e in point.track.elements]
        for image_id, idx in tracks[pid]:
            by_image.setdefault(image_id, []).append((pid, idx))
    ids, xyz, seen, desc = [], [], [], []
    for image_id, obs in by_image.items():
        d = np.asarray(db.read_descriptors(image_id).data)
        centre = rec.image(image_id).projection_center()
        for pid, idx in obs:
            ids.append(pid)
            xyz.append(rec.point3D(pid).xyz)
            seen.append(centre)
            desc.append(d[idx])
    if not ids:
        z = np.zeros((0, 3))
        return PointObservations(np.zeros(0, int), z, z, np.zeros((0, 128), np.float32), tracks)
    return PointObservations(np.asarray(ids), np.asarray(xyz), np.asarray(seen),
                             np.asarray(desc, np.float32) / SIFT_NORM, tracks)


@dataclass(frozen=True, kw_only=True)
class GuidedOptions:
    """Search windows [px, σ, degrees] and descriptor tests of the guided matching."""

    sigma_k: float = 3.0  # window: this many σ of the prior position, at the point's depth
    attitude_deg: float = 1.5  # plus the gimbal attitude error
    min_window_px: float = 8.0
    max_window_px: float = 60.0
    refine_window_px: float = 6.0  # around the projections of the first pose
    ratio: float = 0.8  # best / second-best descriptor distance among the candidate points
    max_distance: float = 0.7  # unit descriptors, as COLMAP's SIFT matcher
    max_view_angle_deg: float = 60.0  # an observation seen from further round is not a candidate
    min_first_inliers: int = 8  # a first pose needs this many inliers before it is matched again


def _project(obs: PointObservations, cam_from_world: np.ndarray, camera: pycolmap.Camera,
             max_view_angle_deg: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(pixel, depth, usable) of every observation under ``cam_from_world`` (3×4)."""
    r, t = cam_from_world[:, :3], cam_from_world[:, 3]
    centre = -r.T @ t
    pc = obs.xyz @ r.T + t
    depth = pc[:, 2]
    k = camera.calibration_matrix()
    uv = pc[:, :2] / np.maximum(depth, 1e-6)[:, None] @ k[:2, :2].T + k[:2, 2]
    inside = (depth > 0.5) & (uv[:, 0] >= 0) & (uv[:, 0] < camera.width) & (uv[:, 1] >= 0) & (uv[:, 1] < camera.height)
    a, b = obs.xyz - centre, obs.xyz - obs.seen_from
    cos = np.einsum("ij,ij->i", a, b) / np.maximum(np.linalg.norm(a, axis=1) * np.linalg.norm(b, axis=1), 1e-9)
    return uv, depth, inside & (cos >= np.cos(np.radians(max_view_angle_deg)))


def guided_matches(obs: PointObservations, keypoints: np.ndarray, descriptors: np.ndarray,
                   cam_from_world: np.ndarray, camera: pycolmap.Camera, window_px: np.ndarray | float,
                   options: GuidedOptions) -> dict[int, int]:
    """Keypoint index → point id: the keypoint's nearest candidate descriptor within its window, if it
    passes the ratio test against the next-best *other* point; each point keeps its closest keypoint."""
    uv, depth, usable = _project(obs, cam_from_world, camera, options.max_view_angle_deg)
    windows = np.broadcast_to(np.asarray(window_px, float), depth.shape) if np.ndim(window_px) == 0 else window_px
    sub = np.flatnonzero(usable)
    if sub.size == 0 or len(keypoints) == 0:
        return {}
    tree = cKDTree(uv[sub])
    reach = float(windows[sub].max())
    best: dict[int, tuple[float, int]] = {}  # point id → (distance, keypoint)
    for j, cand in enumerate(tree.query_ball_point(keypoints, reach)):
        if not cand:
            continue
        c = sub[cand]
        c = c[np.linalg.norm(uv[c] - keypoints[j], axis=1) <= windows[c]]
        if c.size == 0:
            continue
        dist = np.linalg.norm(obs.descriptors[c] - descriptors[j], axis=1)
        order = np.argsort(dist)
        first = obs.point_ids[c[order[0]]]
        others = dist[order][obs.point_ids[c[order]] != first]
        d0 = float(dist[order[0]])
        if d0 > options.max_distance or (others.size and d0 > options.ratio * float(others[0])):
            continue
        if first not in best or d0 < best[first][0]:
            best[int(first)] = (d0, j)
    return {j: pid for pid, (_, j) in best.items()}


def prior_windows(obs: PointObservations, cam_from_world: np.ndarray, camera: pycolmap.Camera, sigma_m: float,
                  options: GuidedOptions) -> np.ndarray:
    """Per observation: the search radius [px] the prior's position and attitude errors allow at its depth."""
    _, depth, _ = _project(obs, cam_from_world, camera, 180.0)
    f = float(camera.calibration_matrix()[0, 0])
    w = f * (options.sigma_k * sigma_m / np.maximum(depth, 0.5) + np.tan(np.radians(options.attitude_deg)))
    return np.clip(w, options.min_window_px, options.max_window_px)


def pnp(points2d: np.ndarray, points3d: np.ndarray, camera: pycolmap.Camera, max_error_px: float) -> dict | None:
    """PnP/RANSAC (seeded) on the correspondences, or None."""
    if len(points2d) < 4:
        return None
    est = pycolmap.AbsolutePoseEstimationOptions()
    est.ransac.max_error = max_error_px
    est.ransac.random_seed = 0
    return pycolmap.estimate_and_refine_absolute_pose(points2d, points3d, camera, est)


def write_track_matches(db: pycolmap.Database, image_id: int, matches: Iterable[tuple[int, int]],
                        obs: PointObservations, registered: set[int]) -> int:
    """Add ``(keypoint, point id)`` inliers of ``image_id`` to the database as verified matches with every
    registered image of the point's track, so retriangulation continues those tracks; returns matches added."""
    per_image: dict[int, list[tuple[int, int]]] = {}
    for kp, pid in matches:
        for other, idx in obs.tracks.get(pid, ()):
            if other != image_id and other in registered:
                per_image.setdefault(other, []).append((kp, idx))
    added = 0
    for other, pairs in per_image.items():
        if db.exists_two_view_geometry(image_id, other):
            geom = db.read_two_view_geometry(image_id, other)
            old = np.asarray(geom.inlier_matches).reshape(-1, 2)
        else:
            geom, old = pycolmap.TwoViewGeometry(), np.zeros((0, 2), int)
        used_a, used_b = set(old[:, 0].tolist()), set(old[:, 1].tolist())
        new = []
        for a, b in pairs:  # one match per keypoint on either side
            if a not in used_a and b not in used_b:
                new.append((a, b))
                used_a.add(a)
                used_b.add(b)
        if not new:
            continue
        keep = np.vstack([old, np.asarray(new)]).astype(np.uint32)
        if geom.config not in (pycolmap.TwoViewGeometryConfiguration.CALIBRATED,
                               pycolmap.TwoViewGeometryConfiguration.UNCALIBRATED,
                               pycolmap.TwoViewGeometryConfiguration.PLANAR,
                               pycolmap.TwoViewGeometryConfiguration.PANORAMIC,
                               pycolmap.TwoViewGeometryConfiguration.PLANAR_OR_PANORAMIC):
            geom.config = pycolmap.TwoViewGeometryConfiguration.CALIBRATED
        geom.inlier_matches = keep
        if db.exists_two_view_geometry(image_id, other):
            db.delete_two_view_geometry(image_id, other)
        db.write_two_view_geometry(image_id, other, geom)
        added += len(new)
    return added
