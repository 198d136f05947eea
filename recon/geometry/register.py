"""Register new captures into an existing geometry model with its poses held fixed (the paper's joint
reconstruction step): 2D–3D correspondences through matches to the model's images' tracks and by
prior-guided descriptor matching to the model's points (``register_guided``), PnP/RANSAC, a gate against
the GNSS prior, a few passes (accepted images' inliers join their tracks in the database and points are
triangulated from them in between), then retriangulate everything.
"""

from __future__ import annotations

import time
from collections import Counter, defaultdict
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
import pycolmap

from ofs_mission.errors import ReconstructionError
from ofs_mission.recon.geometry import colmap_ops as ops
from ofs_mission.recon.geometry.options import GeometryOptions
from ofs_mission.recon.geometry.pairs import scored_pairs
from ofs_mission.recon.geometry.priors import PosePriorENU
from ofs_mission.recon.geometry.register_guided import (
    SIFT_NORM,
    GuidedOptions,
    PointObservations,
    guided_matches,
    pnp,
    point_observations,
    prior_windows,
    write_track_matches,
)
from ofs_mission.recon.geometry.report import MIN_REGISTERED_POINTS, rotation_change_deg


@dataclass(frozen=True, kw_only=True)
class RegisterOptions:
    """PnP and gating settings (pixels, metres, degrees)."""

    pnp_max_error_px: float = 4.0
    min_inliers: int = 20
    gate_m: float = 6.0  # accepted centre distance from the GNSS prior (4σ at 1.5 m)
    max_rotation_change_deg: float = 10.0  # vs the gimbal attitude
    refine_rounds: int = 1  # pose-prior BA rounds on the new poses (initial poses constant)
    register_rounds: int = 3  # PnP passes; between them, points triangulated from the accepted new images
    guided: GuidedOptions | None = GuidedOptions()  # None: 2D–3D matches through image pairs only
    max_attitude_spread_deg: float = 3.0  # after the joint adjustment, vs the new images' median attitude offset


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
    inlier_mask: np.ndarray | None = field(default=None, repr=False, compare=False)
    sources: dict[str, int] = field(default_factory=dict)  # where the 2D–3D matches came from
    passes: int = 1  # the pass that decided (accepted, or the last one tried)

    def to_dict(self) -> dict:
        """JSON form (the pose itself is in the image entry)."""
        return {"name": self.name, "matches_2d3d": self.matches_2d3d, "inliers": self.inliers,
                "accepted": self.accepted, "reason": self.reason, "centre_change_m": self.centre_change_m,
                "rotation_change_deg": self.rotation_change_deg, "matches_by_source": dict(self.sources),
                "pass": self.passes}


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


def track_matches(db: pycolmap.Database, rec: pycolmap.Reconstruction, image_id: int) -> dict[int, int]:
    """Keypoint index → point id of ``image_id`` through its verified matches to the model's images
    (a keypoint matched into several tracks takes the most voted)."""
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
    return {i: int(v.most_common(1)[0][0]) for i, v in votes.items()}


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
    pose, inliers, mask = found["cam_from_world"], int(found["num_inliers"]), found["inlier_mask"]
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
        pose, inliers, mask = with_prior["cam_from_world"], int(with_prior["num_inliers"]), with_prior["inlier_mask"]
        dc, dr = _change(pose, prior)
    return Registration(name=name, matches_2d3d=n, inliers=inliers, accepted=True, reason=reason,
                        cam_from_world=pose, centre_change_m=dc, rotation_change_deg=dr,
                        inlier_mask=np.asarray(mask, bool))


def _change(pose: pycolmap.Rigid3d, prior: PosePriorENU) -> tuple[float, float]:
    """Centre distance [m] and rotation angle [deg] of ``pose`` from the prior."""
    return float(np.linalg.norm(np.asarray(pose.tgt_origin_in_src()) - prior.centre)), rotation_change_deg(
        np.asarray(pose.rotation.matrix()), prior.r_wc)


def correspondences(db: pycolmap.Database, rec: pycolmap.Reconstruction, obs: PointObservations | None,
                    image_id: int, keypoints: np.ndarray, prior: PosePriorENU,
                    options: RegisterOptions) -> tuple[dict[int, int], dict[str, int]]:
    """Keypoint → point id of one new image: its tracks through matched model images, plus (with
    ``options.guided``) prior-guided descriptor matches, re-matched tightly around a first PnP pose that
    lies within the gate; track matches win where both found one. Also the count from each source."""
    tracks = track_matches(db, rec, image_id)
    g = options.guided
    if g is None or obs is None or len(obs.point_ids) == 0 or len(keypoints) == 0:
        return tracks, {"tracks": len(tracks)}
    camera = next(iter(rec.cameras.values()))
    desc = np.asarray(db.read_descriptors(image_id).data, np.float32) / SIFT_NORM
    p0 = ops.rigid_from_prior(prior).matrix()
    guided = guided_matches(obs, keypoints, desc, p0, camera, prior_windows(obs, p0, camera, prior.sigma_xy_m, g), g)
    merged = {**guided, **tracks}
    sources = {"tracks": len(tracks), "guided_prior": len(guided)}
    _, p2d, p3d = _arrays(merged, keypoints, rec)
    first = pnp(p2d, p3d, camera, options.pnp_max_error_px)
    if first is not None and int(first["num_inliers"]) >= g.min_first_inliers \
            and _change(first["cam_from_world"], prior)[0] <= options.gate_m:
        tight = guided_matches(obs, keypoints, desc, first["cam_from_world"].matrix(), camera, g.refine_window_px, g)
        merged = {**tight, **tracks}
        sources["guided_pose"] = len(tight)
    return merged, sources


def _arrays(found: dict[int, int], keypoints: np.ndarray,
            rec: pycolmap.Reconstruction) -> tuple[list[int], np.ndarray, np.ndarray]:
    """(keypoint indices, 2D points, 3D points) of keypoint → point id matches."""
    idx = sorted(found)
    return idx, keypoints[idx].reshape(-1, 2), np.reshape([rec.point3D(found[i]).xyz for i in idx], (-1, 3))


def _register_pass(rec: pycolmap.Reconstruction, db_path: Path, pending: Sequence[PosePriorENU],
                   reg_options: RegisterOptions, pass_no: int = 1) -> list[Registration]:
    """PnP for each pending image against the model's current points; accepted ones join ``rec`` and their
    inliers join the points' tracks in the database (so retriangulation keeps them)."""
    camera = next(iter(rec.cameras.values()))
    db = pycolmap.Database.open(db_path)
    results = []
    try:
        obs = point_observations(db, rec) if reg_options.guided is not None else None
        registered = set(rec.reg_image_ids())
        for prior in pending:
            image = db.read_image_with_name(prior.name)
            if image is None:
                raise ReconstructionError(f"{prior.name}: no features were extracted (unreadable image?)")
            kp = db.read_keypoints(image.image_id)[:, :2].astype(np.float64)
            found, sources = correspondences(db, rec, obs, image.image_id, kp, prior, reg_options)
            idx, p2d, p3d = _arrays(found, kp, rec)
            result = replace(estimate_pose(p2d, p3d, camera, prior, reg_options), sources=sources, passes=pass_no)
            results.append(result)
            if result.accepted and result.cam_from_world is not None:
                rec.add_image_with_trivial_frame(
                    pycolmap.Image(name=prior.name, keypoints=kp, camera_id=camera.camera_id,
                                   image_id=image.image_id), result.cam_from_world)
                if obs is not None and result.inlier_mask is not None:
                    inl = [(i, found[i]) for i, ok in zip(idx, result.inlier_mask, strict=True) if ok]
                    write_track_matches(db, image.image_id, inl, obs, registered)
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
        done = _register_pass(rec, db_path, pending, reg_options, round_ + 1)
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
    results = _final_check(rec, new, results, reg_options)
    ops.filter_points(rec, options, everything)
    timings["retriangulate"] = time.perf_counter() - t
    return rec, results


def _final_check(rec: pycolmap.Reconstruction, new: Sequence[PosePriorENU], results: list[Registration],
                 options: RegisterOptions) -> list[Registration]:
    """Re-gate every accepted image in the jointly adjusted model and deregister those that fail the GNSS
    gate or whose attitude offset from the gimbal is unlike the other new images' (the median offset
    absorbs a compass bias; a pose locked onto a shifted copy of a window grid is turned by shift / range,
    e.g. 3 m at 30 m ≈ 6°). An image left with fewer points than the report counts as registered is no
    longer held by the adjustment (its few guided matches to each model image stay under COLMAP's
    15-match pair threshold): it keeps its gated PnP pose."""
    priors = {p.name: p for p in new}
    held: dict[str, bool] = {}
    for r in results:
        image = rec.find_image_with_name(r.name) if r.accepted else None
        if image is None or r.cam_from_world is None:
            continue
        held[r.name] = image.num_points3D >= MIN_REGISTERED_POINTS
        if not held[r.name]:
            rec.frame(image.frame_id).rig_from_world = r.cam_from_world
    spread = attitude_spread_deg({n: np.asarray(rec.find_image_with_name(n).cam_from_world().rotation.matrix()).T
                                  @ priors[n].r_wc for n in held})
    out = []
    for r in results:
        if r.name not in held:
            out.append(r)
            continue
        image = rec.find_image_with_name(r.name)
        dc, dr = _change(image.cam_from_world(), priors[r.name])
        reason = r.reason if held[r.name] else f"accepted (PnP pose kept: {image.num_points3D} points when adjusted)"
        ok = True
        if dc > options.gate_m:
            ok, reason = False, f"centre {dc:.1f} m from the GNSS prior when adjusted (gate {options.gate_m:g} m)"
        elif spread[r.name] > options.max_attitude_spread_deg:
            ok, reason = False, (f"attitude offset {spread[r.name]:.1f}° unlike the other new images' "
                                 f"(gate {options.max_attitude_spread_deg:g}°)")
        if ok:
            out.append(replace(r, reason=reason, cam_from_world=image.cam_from_world(), centre_change_m=dc,
                               rotation_change_deg=dr))
            continue
        rec.deregister_frame(image.frame_id)
        out.append(replace(r, accepted=False, reason=reason, cam_from_world=None, centre_change_m=dc,
                           rotation_change_deg=dr))
    return out


def attitude_spread_deg(offsets: dict[str, np.ndarray]) -> dict[str, float]:
    """Angle [deg] of each rotation offset (R_estᵀ R_prior) from their median (median rotation vector)."""
    if not offsets:
        return {}
    from scipy.spatial.transform import Rotation

    names = list(offsets)
    rot = Rotation.from_matrix(np.stack([offsets[n] for n in names]))
    median = Rotation.from_rotvec(np.median(rot.as_rotvec(), axis=0))
    return dict(zip(names, np.degrees((median.inv() * rot).magnitude()).tolist(), strict=True))
