"""Register new captures into an existing geometry model with its poses held fixed (the paper's joint
reconstruction step): match new images to the model's images, PnP/RANSAC on 2D–3D correspondences
with the GNSS position prior, gate every pose against its prior (a few passes, triangulating from the
accepted new images in between), then retriangulate everything.
"""

from __future__ import annotations

import time
from collections import Counter, defaultdict
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pycolmap

from ofs_mission.errors import ReconstructionError
from ofs_mission.recon.geometry import colmap_ops as ops
from ofs_mission.recon.geometry.options import GeometryOptions
from ofs_mission.recon.geometry.pairs import scored_pairs
from ofs_mission.recon.geometry.priors import PosePriorENU
from ofs_mission.recon.geometry.report import rotation_change_deg


@dataclass(frozen=True, kw_only=True)
class RegisterOptions:
    """PnP and gating settings (pixels, metres, degrees)."""

    pnp_max_error_px: float = 4.0
    min_inliers: int = 20
    gate_m: float = 6.0  # accepted centre distance from the GNSS prior (4σ at 1.5 m)
    max_rotation_change_deg: float = 10.0  # vs the gimbal attitude
    refine_rounds: int = 1  # pose-prior BA rounds on the new poses (initial poses constant)
    register_rounds: int = 3  # PnP passes; between them, points triangulated from the accepted new images


@dataclass(frozen=True, kw_only=True)
class Registration:
    """The outcome for one new image."""

    name: str
    matches_2d3d: int
    inliers: int
    accepted: bool
    reason: str
    cam_from_world: pycolmap.Rigid3d | None = None
    centre_change_m: float | None = None
    rotation_change_deg: float | None = None

    def to_dict(self) -> dict:
        """JSON form (the pose itself is in the image entry)."""
        return {"name": self.name, "matches_2d3d": self.matches_2d3d, "inliers": self.inliers,
                "accepted": self.accepted, "reason": self.reason, "centre_change_m": self.centre_change_m,
                "rotation_change_deg": self.rotation_change_deg}


def model_priors(rec: pycolmap.Reconstruction, sigma_xy_m: float, sigma_z_m: float) -> list[PosePriorENU]:
    """The model's own poses as priors (for footprints and fixed-image BA terms)."""
    cam = next(iter(rec.cameras.values()))
    fx, fy, cx, cy = cam.params[:4]
    out = []
    for image_id in sorted(rec.reg_image_ids()):
        image = rec.image(image_id)
        r = np.asarray(image.cam_from_world().rotation.matrix())
        out.append(PosePriorENU(name=image.name, centre_m=tuple(map(float, image.projection_center())),
                                rotation_wc=tuple(tuple(map(float, row)) for row in r),
                                width_px=cam.width, height_px=cam.height, fx_px=float(fx), fy_px=float(fy),
                                cx_px=float(cx), cy_px=float(cy), sigma_xy_m=sigma_xy_m, sigma_z_m=sigma_z_m))
    return out


def new_old_pairs(new: Sequence[PosePriorENU], old: Sequence[PosePriorENU], k: int, k_new: int | None = None,
                  min_score: float = 0.05) -> list[tuple[str, str]]:
    """Each new image with its ``k`` best-overlapping model images (its 2D–3D matches for PnP) plus its
    ``k_new`` best new neighbours (new points for retriangulation). Ranked apart: a reacquisition strip's
    own neighbours overlap it most and would otherwise take every slot, leaving no 2D–3D matches."""
    k_new = max(2, k // 3) if k_new is None else k_new
    everything = list(new) + list(old)
    left, right, score = scored_pairs(everything, min_score)
    n = len(new)
    chosen: set[tuple[int, int]] = set()
    for image in range(n):
        touches = (left == image) | (right == image)
        both_new = (left < n) & (right < n)
        for edges, limit in ((touches & ~both_new, k), (touches & both_new, k_new)):
            idx = np.flatnonzero(edges)
            chosen.update((int(left[e]), int(right[e])) for e in idx[np.argsort(-score[idx], kind="stable")][:limit])
    return [(everything[a].name, everything[b].name) for a, b in sorted(chosen)]


def correspondences_2d3d(db: pycolmap.Database, rec: pycolmap.Reconstruction, image_id: int,
                         keypoints: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(2D keypoints, 3D points) of ``image_id`` through its verified matches to the model's images."""
    votes: dict[int, Counter] = defaultdict(Counter)
    for other in rec.reg_image_ids():
        if not db.exists_two_view_geometry(image_id, other):
            continue
        geom = db.read_two_view_geometry(image_id, other)
        matches = np.asarray(geom.inlier_matches)
        if len(matches) == 0:
            continue
        other_image = rec.image(other)
        for idx_new, idx_old in matches:
            p2d = other_image.point2D(int(idx_old))
            if p2d.has_point3D():
                votes[int(idx_new)][p2d.point3D_id] += 1
    idx = sorted(votes)
    xyz = [rec.point3D(votes[i].most_common(1)[0][0]).xyz for i in idx]
    return keypoints[idx].reshape(-1, 2), np.reshape(xyz, (-1, 3))


def estimate_pose(points2d: np.ndarray, points3d: np.ndarray, camera: pycolmap.Camera, prior: PosePriorENU,
                  options: RegisterOptions) -> Registration:
    """PnP/RANSAC from the images alone, gated against the GNSS prior and the gimbal attitude, then
    refined with the position prior (the prior never hides a pose the images disagree with)."""
    name, n = prior.name, len(points2d)
    if n < max(options.min_inliers, 4):
        return Registration(name=name, matches_2d3d=n, inliers=0, accepted=False,
                            reason=f"too few 2D-3D matches ({n} < {options.min_inliers})")
    est = pycolmap.AbsolutePoseEstimationOptions()
    est.ransac.max_error = options.pnp_max_error_px
    est.ransac.random_seed = 0
    found = pycolmap.estimate_and_refine_absolute_pose(points2d, points3d, camera, est)
    if found is None:
        return Registration(name=name, matches_2d3d=n, inliers=0, accepted=False, reason="PnP found no pose")
    pose, inliers = found["cam_from_world"], int(found["num_inliers"])
    dc, dr = _change(pose, prior)
    reason = "accepted"
    if inliers < options.min_inliers:
        reason = f"only {inliers} PnP inliers (< {options.min_inliers})"
    elif dc > options.gate_m:
        reason = f"centre {dc:.1f} m from the GNSS prior (gate {options.gate_m:g} m)"
    elif dr > options.max_rotation_change_deg:
        reason = f"rotation {dr:.1f}° from the gimbal attitude (gate {options.max_rotation_change_deg:g}°)"
    if reason != "accepted":
        return Registration(name=name, matches_2d3d=n, inliers=inliers, accepted=False, reason=reason,
                            cam_from_world=pose, centre_change_m=dc, rotation_change_deg=dr)
    ref = pycolmap.AbsolutePoseRefinementOptions()
    ref.use_position_prior = True
    ref.position_prior_in_world = prior.centre
    ref.position_prior_covariance = prior.position_covariance()
    with_prior = pycolmap.estimate_and_refine_absolute_pose(points2d, points3d, camera, est, ref)
    if with_prior is not None and int(with_prior["num_inliers"]) >= options.min_inliers:
        pose, inliers = with_prior["cam_from_world"], int(with_prior["num_inliers"])
        dc, dr = _change(pose, prior)
    return Registration(name=name, matches_2d3d=n, inliers=inliers, accepted=True, reason=reason,
                        cam_from_world=pose, centre_change_m=dc, rotation_change_deg=dr)


def _change(pose: pycolmap.Rigid3d, prior: PosePriorENU) -> tuple[float, float]:
    """Centre distance [m] and rotation angle [deg] of ``pose`` from the prior."""
    r = np.asarray(pose.rotation.matrix())
    centre = -r.T @ np.asarray(pose.translation)
    return float(np.linalg.norm(centre - prior.centre)), rotation_change_deg(r, prior.r_wc)


def _register_pass(rec: pycolmap.Reconstruction, db_path: Path, pending: Sequence[PosePriorENU],
                   reg_options: RegisterOptions) -> list[Registration]:
    """PnP for each pending image against the model's current points; accepted ones join ``rec``."""
    camera = next(iter(rec.cameras.values()))
    db = pycolmap.Database.open(db_path)
    results = []
    try:
        for prior in pending:
            image = db.read_image_with_name(prior.name)
            if image is None:
                raise ReconstructionError(f"{prior.name}: no features were extracted (unreadable image?)")
            kp = db.read_keypoints(image.image_id)[:, :2].astype(np.float64)
            p2d, p3d = correspondences_2d3d(db, rec, image.image_id, kp)
            result = estimate_pose(p2d, p3d, camera, prior, reg_options)
            results.append(result)
            if result.accepted and result.cam_from_world is not None:
                rec.add_image_with_trivial_frame(
                    pycolmap.Image(name=prior.name, keypoints=kp, camera_id=camera.camera_id,
                                   image_id=image.image_id), result.cam_from_world)
    finally:
        db.close()
    return results


def register_images(rec: pycolmap.Reconstruction, db_path: Path, image_root: Path, new: Sequence[PosePriorENU],
                    options: GeometryOptions, reg_options: RegisterOptions,
                    timings: dict[str, float]) -> tuple[pycolmap.Reconstruction, list[Registration]]:
    """Add ``new`` images (features already in ``db_path``) to ``rec``; the model's own poses never move."""
    old = model_priors(rec, options.gnss_sigma_m, options.height_sigma_m)
    fixed = set(rec.reg_image_ids())
    t = time.perf_counter()
    ops.match_pairs(db_path, new_old_pairs(new, old, options.pair_neighbours), db_path.with_name("pairs.txt"),
                    options)
    timings["match"] = time.perf_counter() - t
    t = time.perf_counter()
    scratch = db_path.parent / "register_scratch"
    by_name: dict[str, Registration] = {}
    pending = list(new)
    for round_ in range(reg_options.register_rounds):
        done = _register_pass(rec, db_path, pending, reg_options)
        by_name.update({r.name: r for r in done})
        pending = [p for p in pending if not by_name[p.name].accepted]
        if not pending or not any(r.accepted for r in done) or round_ == reg_options.register_rounds - 1:
            break
        # points seen by the images accepted so far reach their strip neighbours (new–new matches)
        rec = ops.triangulate(rec, db_path, image_root, scratch, options)
    results = [by_name[p.name] for p in new]
    timings["pnp"] = time.perf_counter() - t
    t = time.perf_counter()
    if not any(r.accepted for r in results):
        raise ReconstructionError("none of the new images could be registered: "
                                  + "; ".join(f"{r.name}: {r.reason}" for r in results[:3]))
    rec = ops.triangulate(rec, db_path, image_root, scratch, options)
    everything = old + list(new)
    for _ in range(reg_options.refine_rounds):
        ops.filter_points(rec, options, everything)
        ops.pose_prior_ba(rec, everything, options, fixed=fixed)
        rec = ops.triangulate(rec, db_path, image_root, scratch, options)
    ops.filter_points(rec, options, everything)
    timings["retriangulate"] = time.perf_counter() - t
    return rec, results
