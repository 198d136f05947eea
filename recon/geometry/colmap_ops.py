"""pycolmap building blocks: SIFT into a database, matching listed pairs, a model from pose priors,
triangulation, pose-prior bundle adjustment and point filtering (COLMAP 4.2.1 API, CPU)."""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pycolmap

from ofs_mission.recon.geometry.options import GeometryOptions
from ofs_mission.recon.geometry.priors import PosePriorENU


def quiet() -> None:
    """Keep COLMAP's INFO log and Ceres summaries off the terminal (errors still show)."""
    pycolmap.logging.minloglevel = 2
    pycolmap.logging.stderrthreshold = 2


def threads(options: GeometryOptions) -> int:
    """Worker threads: the option, or every core this process may run on."""
    return options.threads if options.threads > 0 else len(os.sched_getaffinity(0))


def extract_features(db_path: Path, image_dir: Path, priors: Sequence[PosePriorENU],
                     options: GeometryOptions, camera_id: int | None = None) -> None:
    """CPU SIFT of the priors' images into the database: one shared PINHOLE camera from the metadata
    (or the database's camera ``camera_id``)."""
    p0 = priors[0]
    reader = pycolmap.ImageReaderOptions()
    reader.camera_model = "PINHOLE"
    reader.camera_params = f"{p0.fx_px!r},{p0.fy_px!r},{p0.cx_px!r},{p0.cy_px!r}"
    if camera_id is not None:
        reader.existing_camera_id = camera_id
    extraction = pycolmap.FeatureExtractionOptions()
    extraction.num_threads = threads(options)
    extraction.sift.max_num_features = options.max_features
    extraction.sift.first_octave = options.first_octave
    pycolmap.extract_features(db_path, image_dir, image_names=[p.name for p in priors],
                              camera_mode=pycolmap.CameraMode.SINGLE, reader_options=reader,
                              extraction_options=extraction, device=pycolmap.Device.cpu)


def match_pairs(db_path: Path, pairs: Sequence[tuple[str, str]], pairs_path: Path, options: GeometryOptions) -> None:
    """Match and geometrically verify exactly the listed image-name pairs."""
    pairs_path.write_text("".join(f"{a} {b}\n" for a, b in pairs))
    matching = pycolmap.FeatureMatchingOptions()
    matching.num_threads = threads(options)
    pairing = pycolmap.ImportedPairingOptions()
    pairing.match_list_path = str(pairs_path)
    pycolmap.match_image_pairs(db_path, matching_options=matching, pairing_options=pairing,
                               device=pycolmap.Device.cpu)


def rigid_from_prior(prior: PosePriorENU) -> pycolmap.Rigid3d:
    """cam_from_world of a prior: [R | −R C]."""
    r = prior.r_wc
    return pycolmap.Rigid3d(np.hstack([r, (-r @ prior.centre)[:, None]]))


def model_from_priors(db_path: Path, priors: Sequence[PosePriorENU],
                      poses: dict[str, pycolmap.Rigid3d] | None = None) -> pycolmap.Reconstruction:
    """A model with the database's camera and keypoints, images posed at their priors (or ``poses``)."""
    wanted = {p.name: p for p in priors}
    rec = pycolmap.Reconstruction()
    db = pycolmap.Database.open(db_path)
    try:
        for cam in db.read_all_cameras():
            rec.add_camera_with_trivial_rig(cam)
        for im in db.read_all_images():
            if im.name not in wanted:
                continue
            kp = db.read_keypoints(im.image_id)[:, :2].astype(np.float64)
            img = pycolmap.Image(name=im.name, keypoints=kp, camera_id=im.camera_id, image_id=im.image_id)
            pose = poses[im.name] if poses and im.name in poses else rigid_from_prior(wanted[im.name])
            rec.add_image_with_trivial_frame(img, pose)
    finally:
        db.close()
    return rec


def triangulate(rec: pycolmap.Reconstruction, db_path: Path, image_dir: Path, scratch: Path,
                options: GeometryOptions, *, own_images: bool = False,
                refinements: int | None = None) -> pycolmap.Reconstruction:
    """Triangulate every verified track with the model's poses held fixed (points from scratch).

    ``own_images``: load only the model's images from the database (a chunk's copy holds the whole
    survey; loading it all made every chunk round cost the survey's size). ``refinements``: COLMAP's
    point-only BA / merge / filter iterations (5 by default). Colours are left to the writers."""
    pipeline = pycolmap.IncrementalPipelineOptions()
    pipeline.num_threads = threads(options)
    pipeline.random_seed = options.seed
    pipeline.ba_refine_focal_length = False
    pipeline.ba_refine_principal_point = False
    pipeline.ba_refine_extra_params = False
    pipeline.extract_colors = False
    if own_images:
        pipeline.image_names = [rec.image(i).name for i in rec.reg_image_ids()]
    if refinements is not None:
        pipeline.ba_global_max_refinements = refinements
    scratch.mkdir(parents=True, exist_ok=True)
    return pycolmap.triangulate_points(rec, db_path, image_dir, scratch, clear_points=True, options=pipeline)


def pose_priors(rec: pycolmap.Reconstruction, priors: Sequence[PosePriorENU]) -> list[pycolmap.PosePrior]:
    """pycolmap position priors (ENU, with covariance) for the model's images."""
    by_name = {p.name: p for p in priors}
    out = []
    for image_id in rec.reg_image_ids():
        image = rec.image(image_id)
        p = by_name[image.name]
        out.append(pycolmap.PosePrior(position=p.centre, position_covariance=p.position_covariance(),
                                      coordinate_system=pycolmap.PosePriorCoordinateSystem.CARTESIAN,
                                      corr_data_id=image.data_id))
    return out


def pose_prior_ba(rec: pycolmap.Reconstruction, priors: Sequence[PosePriorENU], options: GeometryOptions,
                  fixed: set[int] | None = None, function_tolerance: float = 0.0) -> None:
    """One pose-prior bundle adjustment (Cauchy loss, intrinsics fixed); with ``fixed`` image ids a plain
    bundle adjustment in which those poses are constant (they define the frame, priors are not needed)."""
    ba = pycolmap.BundleAdjustmentOptions()
    ba.refine_focal_length = False
    ba.refine_principal_point = False
    ba.refine_extra_params = False
    ba.print_summary = False
    ba.ceres.loss_function_type = pycolmap.LossFunctionType.CAUCHY
    ba.ceres.solver_options.max_num_iterations = options.ba_max_iterations
    ba.ceres.solver_options.function_tolerance = function_tolerance
    ba.ceres.solver_options.num_threads = threads(options)
    config = pycolmap.BundleAdjustmentConfig()
    for image_id in rec.reg_image_ids():
        config.add_image(image_id)
        if fixed and image_id in fixed:
            config.set_constant_rig_from_world_pose(rec.image(image_id).frame_id)
    config.set_constant_cam_intrinsics(next(iter(rec.cameras)))
    if fixed:  # the fixed images hold the gauge; the pose-prior adjuster would first re-align everything
        pycolmap.create_default_bundle_adjuster(ba, config, rec).solve()
        return
    prior_opts = pycolmap.PosePriorBundleAdjustmentOptions()
    pycolmap.create_pose_prior_bundle_adjuster(ba, prior_opts, config, pose_priors(rec, priors), rec).solve()


def centres(rec: pycolmap.Reconstruction) -> dict[str, np.ndarray]:
    """Registered images' camera centres by name."""
    return {rec.image(i).name: rec.image(i).projection_center() for i in rec.reg_image_ids()}


def median_move_m(before: dict[str, np.ndarray], after: dict[str, np.ndarray]) -> float:
    """Median distance the cameras registered in both moved (inf when none are)."""
    moves = [float(np.linalg.norm(after[n] - before[n])) for n in after.keys() & before.keys()]
    return float(np.median(moves)) if moves else float("inf")


def refine(rec: pycolmap.Reconstruction, db_path: Path, image_dir: Path, scratch: Path,
           priors: Sequence[PosePriorENU], options: GeometryOptions,
           max_rounds: int, own_images: bool = False) -> tuple[pycolmap.Reconstruction, list[float]]:
    """Rounds of filter → pose-prior BA → retriangulation until a round moves the median camera by less
    than ``options.ba_converged_m`` (or ``max_rounds``); returns the model and each round's median move.

    From 1.5 m GNSS priors the cameras need several rounds: each retriangulation recovers the tracks the
    previous poses were too far off to keep (152-image block: 0.79, 0.88, 0.33, 0.07, 0.008 m moved)."""
    moves: list[float] = []
    for _ in range(max_rounds):
        if rec.num_points3D() == 0:
            break
        before = centres(rec)
        filter_points(rec, options, priors)  # outliers out before they pull on poses
        pose_prior_ba(rec, priors, options, function_tolerance=options.ba_function_tolerance)
        rec = triangulate(rec, db_path, image_dir, scratch, options, own_images=own_images,
                          refinements=options.tri_refinements)
        moves.append(median_move_m(before, centres(rec)))
        if moves[-1] < options.ba_converged_m:
            break
    return rec, moves


BOUNDS_RANGE = 5.0  # footprint rays kept out to 5 × the camera height for the survey box


def survey_bounds(priors: Sequence[PosePriorENU]) -> tuple[np.ndarray, np.ndarray]:
    """Box that can hold surveyed surface: the footprints' extent, from below the ground to the cameras."""
    from ofs_mission.recon.geometry.pairs import footprint

    polys = [footprint(p, max_range=BOUNDS_RANGE) for p in priors]
    xy = np.array([b for p in polys for b in (p.bounds[:2], p.bounds[2:])])
    top = max(p.centre_m[2] for p in priors)
    return np.array([*xy.min(axis=0), -0.5 * top]), np.array([*xy.max(axis=0), top])


def filter_points(rec: pycolmap.Reconstruction, options: GeometryOptions,
                  priors: Sequence[PosePriorENU] | None = None) -> int:
    """Drop points with a large reprojection error, a small triangulation angle, a short track, or
    (with ``priors``) outside the box the footprints span (false matches far beyond the survey)."""
    manager = pycolmap.ObservationManager(rec)
    removed = manager.filter_all_points3D(options.max_reproj_error_px, options.min_tri_angle_deg)
    removed += manager.filter_points3D_with_short_tracks(2)
    if priors:
        lo, hi = survey_bounds(priors)
        for pid in [pid for pid, pt in rec.points3D.items() if np.any(pt.xyz < lo) or np.any(pt.xyz > hi)]:
            removed += rec.points3D[pid].track.length()
            manager.delete_point3D(pid)
    rec.update_point_3d_errors()
    return int(removed)
