"""Can structure from motion work on a simulated capture? SIFT, spatial matching, then two scores vs truth.

The probe behind ``benchmarks/eval_scene_sfm.py`` and the scene tests: it extracts SIFT (pycolmap,
CPU), matches spatially from the reported (noisy) positions, then (1) triangulates with the *true*
poses from ``truth/poses.json`` and measures how many points lie more than 1 m from the scene mesh
(false matches on repeating textures show up here), and (2) optionally runs incremental mapping
from scratch and scores the largest model after a Sim(3) to the true camera centres.
"""

from __future__ import annotations

import json
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from ofs_mission.captures import load_captures
from ofs_mission.sitl.scene.materials import MATERIALS
from ofs_mission.sitl.scene.world import Scene

OUTLIER_M = 1.0


@dataclass(frozen=True, kw_only=True)
class ProbeOptions:
    """SIFT and pairing knobs (defaults: the CPU route of reconstruction.md)."""

    max_features: int = 8192
    neighbors: int = 20
    threads: int = 2
    mapping: bool = True
    seed: int = 0


@dataclass
class ProbeResult:
    """Scores of one capture directory (JSON-ready)."""

    images: int = 0
    keypoints_median: float = 0.0
    verified_pairs: int = 0
    truth_points: int = 0
    truth_outlier_fraction: float = float("nan")  # share of points > 1 m from the mesh (truth poses)
    truth_outlier_fraction_inside: float = float("nan")  # the same for points over the scene square only
    truth_points_inside: int = 0
    truth_outlier_fraction_track3: float = float("nan")  # points seen in ≥ 3 images (two-view tracks dropped)
    truth_median_distance_m: float = float("nan")
    outliers_by_material: dict[str, float] = field(default_factory=dict)
    models: list[int] = field(default_factory=list)  # registered images per model, largest first
    registered_fraction: float = float("nan")
    centre_error_median_m: float = float("nan")
    centre_error_p95_m: float = float("nan")
    timings_s: dict[str, float] = field(default_factory=dict)

    def to_dict(self) -> dict:
        """JSON form."""
        return asdict(self)


def probe_captures(capture_dir: Path, scene: Scene, work_dir: Path,
                   options: ProbeOptions = ProbeOptions()) -> ProbeResult:
    """Run extraction, spatial matching, truth-pose triangulation and (optionally) mapping on ``capture_dir``."""
    import pycolmap

    pycolmap.logging.minloglevel = 2  # COLMAP's per-image INFO lines drown the table
    work_dir.mkdir(parents=True, exist_ok=True)
    db_path = work_dir / "database.db"
    db_path.unlink(missing_ok=True)
    truth = json.loads((capture_dir / "truth" / "poses.json").read_text())
    manifest = load_captures(capture_dir / "captures.json")
    names = [r.file_name for r in manifest.records]
    result = ProbeResult(images=len(names))
    clock = time.perf_counter()
    _extract(pycolmap, db_path, capture_dir, names, truth["camera"], options)
    _write_priors(pycolmap, db_path, manifest, scene)
    result.timings_s["extract"] = round(time.perf_counter() - clock, 2)
    clock = time.perf_counter()
    pairing = pycolmap.SpatialPairingOptions(max_num_neighbors=options.neighbors, ignore_z=False,
                                             max_distance=1000.0, num_threads=options.threads)
    matching = pycolmap.FeatureMatchingOptions(num_threads=options.threads)
    pycolmap.match_spatial(db_path, matching_options=matching, pairing_options=pairing, device=pycolmap.Device.cpu)
    result.timings_s["match"] = round(time.perf_counter() - clock, 2)
    with pycolmap.Database.open(db_path) as db:
        result.verified_pairs = int(db.num_verified_image_pairs())
        counts = [db.num_keypoints_for_image(i.image_id) for i in db.read_all_images()]
    result.keypoints_median = float(np.median(counts)) if counts else 0.0
    clock = time.perf_counter()
    _score_truth_triangulation(pycolmap, db_path, capture_dir, work_dir, truth, scene, result, options)
    result.timings_s["triangulate"] = round(time.perf_counter() - clock, 2)
    if options.mapping:
        clock = time.perf_counter()
        _score_mapping(pycolmap, db_path, capture_dir, work_dir, truth, result, options)
        result.timings_s["map"] = round(time.perf_counter() - clock, 2)
    return result


def _extract(pycolmap, db_path: Path, image_dir: Path, names: list[str], cam: dict,  # type: ignore[no-untyped-def]
             options: ProbeOptions) -> None:
    k = cam["K"]
    reader = pycolmap.ImageReaderOptions(camera_model="PINHOLE",
                                         camera_params=f"{k[0][0]},{k[1][1]},{k[0][2]},{k[1][2]}")
    extraction = pycolmap.FeatureExtractionOptions(num_threads=options.threads)
    extraction.sift.max_num_features = options.max_features
    pycolmap.extract_features(db_path, image_dir, image_names=names, camera_mode=pycolmap.CameraMode.SINGLE,
                              reader_options=reader, extraction_options=extraction, device=pycolmap.Device.cpu)


def _write_priors(pycolmap, db_path: Path, manifest, scene: Scene) -> None:  # type: ignore[no-untyped-def]
    """Reported positions (GNSS + barometer) in the scene's local frame, as CARTESIAN pose priors."""
    by_name = manifest.by_file_name()
    with pycolmap.Database.open(db_path) as db:
        for image in db.read_all_images():
            rec = by_name[image.name]
            x, y = scene.frame.to_local(rec.lon_deg, rec.lat_deg)
            prior = pycolmap.PosePrior(position=np.array([x, y, rec.alt_rel_m], float),
                                       coordinate_system=pycolmap.PosePriorCoordinateSystem.CARTESIAN,
                                       corr_data_id=image.data_id)
            db.write_pose_prior(prior)


def _truth_reconstruction(pycolmap, db_path: Path, truth: dict):  # type: ignore[no-untyped-def]
    """An empty model holding the database's camera and every image at its true pose."""
    rec = pycolmap.Reconstruction()
    poses = {e["file_name"]: np.asarray(e["world_to_camera"], float) for e in truth["images"]}
    with pycolmap.Database.open(db_path) as db:
        for cam in db.read_all_cameras():
            rec.add_camera_with_trivial_rig(cam)
        for image in db.read_all_images():
            m = poses[image.name]
            pose = pycolmap.Rigid3d(rotation=pycolmap.Rotation3d(m[:3, :3]), translation=m[:3, 3])
            rec.add_image_with_trivial_frame(pycolmap.Image(name=image.name, camera_id=image.camera_id,
                                                            image_id=image.image_id), pose)
    return rec


def _score_truth_triangulation(pycolmap, db_path: Path, image_dir: Path, work_dir: Path, truth: dict,  # type: ignore[no-untyped-def]
                               scene: Scene, result: ProbeResult, options: ProbeOptions) -> None:
    out = work_dir / "truth_model"
    out.mkdir(exist_ok=True)
    rec = pycolmap.triangulate_points(_truth_reconstruction(pycolmap, db_path, truth), db_path, image_dir, out,
                                      options=_pipeline(pycolmap, options))
    points = np.array([p.xyz for p in rec.points3D.values()], float).reshape(-1, 3)
    track = np.array([p.track.length() for p in rec.points3D.values()], int)
    result.truth_points = int(len(points))
    if not len(points):
        return
    dist, material = mesh_distance(scene, points)
    result.truth_outlier_fraction = float(np.mean(dist > OUTLIER_M))
    x0, y0, x1, y1 = scene.extent_m
    inside = (points[:, 0] >= x0) & (points[:, 0] <= x1) & (points[:, 1] >= y0) & (points[:, 1] <= y1)
    result.truth_points_inside = int(inside.sum())
    if inside.any():
        result.truth_outlier_fraction_inside = float(np.mean(dist[inside] > OUTLIER_M))
    result.truth_median_distance_m = float(np.median(dist))
    if (track >= 3).any():
        result.truth_outlier_fraction_track3 = float(np.mean(dist[track >= 3] > OUTLIER_M))
    names = {m.id: m.name for m in MATERIALS}
    for mid in np.unique(material):
        sel = material == mid
        if sel.sum() >= 20:
            result.outliers_by_material[f"{names.get(int(mid), mid)} ({int(sel.sum())})"] = round(
                float(np.mean(dist[sel] > OUTLIER_M)), 4)


def mesh_distance(scene: Scene, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Distance of (N, 3) points to the scene mesh, and the material of the closest triangle."""
    import open3d as o3d

    rc = o3d.t.geometry.RaycastingScene()
    rc.add_triangles(o3d.core.Tensor(scene.mesh.vertices.astype(np.float32)),
                     o3d.core.Tensor(scene.mesh.triangles.astype(np.uint32)))
    q = o3d.core.Tensor(points.astype(np.float32))
    closest = rc.compute_closest_points(q)
    nearest = closest["points"].numpy()
    tri = closest["primitive_ids"].numpy().astype(np.int64)
    return np.linalg.norm(nearest - points, axis=1), scene.mesh.material[tri]


def _pipeline(pycolmap, options: ProbeOptions):  # type: ignore[no-untyped-def]
    opts = pycolmap.IncrementalPipelineOptions(num_threads=options.threads, random_seed=options.seed)
    opts.ba_refine_focal_length = False
    opts.ba_refine_extra_params = False
    return opts


def _score_mapping(pycolmap, db_path: Path, image_dir: Path, work_dir: Path, truth: dict,  # type: ignore[no-untyped-def]
                   result: ProbeResult, options: ProbeOptions) -> None:
    out = work_dir / "mapped"
    out.mkdir(exist_ok=True)
    models = pycolmap.incremental_mapping(db_path, image_dir, out, options=_pipeline(pycolmap, options))
    ranked = sorted(models.values(), key=lambda r: r.num_reg_images(), reverse=True)
    result.models = [int(r.num_reg_images()) for r in ranked]
    if not ranked:
        result.registered_fraction = 0.0
        return
    best = ranked[0]
    result.registered_fraction = best.num_reg_images() / max(result.images, 1)
    centres = {e["file_name"]: _centre(np.asarray(e["world_to_camera"], float)) for e in truth["images"]}
    reg = [best.image(i) for i in best.reg_image_ids()]
    names = [im.name for im in reg]
    ransac = pycolmap.RANSACOptions(max_error=2.0)
    sim = pycolmap.align_reconstruction_to_locations(best, names, np.array([centres[n] for n in names]), 3, ransac)
    if sim is None:
        return
    best.transform(sim)
    err = np.array([np.linalg.norm(best.image(i).projection_center() - centres[best.image(i).name])
                    for i in best.reg_image_ids()])
    result.centre_error_median_m = float(np.median(err))
    result.centre_error_p95_m = float(np.percentile(err, 95))


def _centre(world_to_camera: np.ndarray) -> np.ndarray:
    r, t = world_to_camera[:3, :3], world_to_camera[:3, 3]
    return -r.T @ t
