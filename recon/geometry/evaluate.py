"""Geometry against ground truth (benchmarks and tests only; production code never reads truth/).

Camera centres and rotations vs the simulator's exact poses, both raw (in the survey frame) and after
the Sim(3) that best maps the estimate onto the truth; points vs the truth mesh (median distance),
completeness over truth surface samples, and how well ``confidence`` ranks point accuracy (Spearman).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
import pycolmap

from ofs_mission.recon.geometry.align import Sim3, estimate_sim3


@dataclass(frozen=True, kw_only=True)
class GeometryScores:
    """Scores of one model against truth (metres, degrees)."""

    registered_fraction: float
    centre_error_median_m: float
    centre_error_p95_m: float
    centre_error_sim3_median_m: float
    rotation_error_median_deg: float
    point_error_median_m: float | None = None
    point_within_1m: float | None = None
    completeness_0_5m: float | None = None
    confidence_spearman: float | None = None

    def to_dict(self) -> dict:
        """JSON form."""
        return asdict(self)


def pose_errors(est_centres: np.ndarray, est_r_wc: np.ndarray, true_centres: np.ndarray,
                true_r_wc: np.ndarray) -> dict[str, np.ndarray]:
    """Per-image centre error (raw and after Sim(3) to truth) and rotation error."""
    raw = np.linalg.norm(est_centres - true_centres, axis=1)
    aligned = raw
    sim = estimate_sim3(est_centres, true_centres, max_error_m=3.0)
    if sim is not None:  # RANSAC picks the inliers, a least-squares fit over them is the Sim(3) (order-free)
        inl = np.linalg.norm(sim.apply(est_centres) - true_centres, axis=1) <= 3.0
        fit = pycolmap.estimate_sim3d(est_centres[inl], true_centres[inl]) if inl.sum() >= 3 else None
        sim = Sim3.from_pycolmap(fit) if fit is not None else sim
        aligned = np.linalg.norm(sim.apply(est_centres) - true_centres, axis=1)
    rel = np.einsum("nij,nkj->nik", est_r_wc, true_r_wc)
    cos = (np.trace(rel, axis1=1, axis2=2) - 1.0) / 2.0
    return {"centre_m": raw, "centre_sim3_m": aligned, "rotation_deg": np.degrees(np.arccos(np.clip(cos, -1, 1)))}


def point_errors(points: np.ndarray, mesh_vertices: np.ndarray, mesh_triangles: np.ndarray) -> np.ndarray:
    """Unsigned distance of each point to the truth mesh (open3d raycasting scene)."""
    import open3d as o3d

    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(o3d.core.Tensor.from_numpy(np.ascontiguousarray(mesh_vertices, np.float32)),
                        o3d.core.Tensor.from_numpy(np.ascontiguousarray(mesh_triangles, np.uint32)))
    query = o3d.core.Tensor.from_numpy(np.ascontiguousarray(points, np.float32))
    return scene.compute_distance(query).numpy().astype(float)


def completeness(points: np.ndarray, surface_samples: np.ndarray, radius_m: float = 0.5) -> float:
    """Share of truth surface samples with a reconstructed point within ``radius_m``."""
    from scipy.spatial import cKDTree

    if len(points) == 0 or len(surface_samples) == 0:
        return 0.0
    d, _ = cKDTree(points).query(surface_samples, k=1, distance_upper_bound=radius_m)
    return float(np.mean(np.isfinite(d)))


def spearman(a: np.ndarray, b: np.ndarray) -> float:
    """Spearman rank correlation."""
    from scipy.stats import spearmanr

    return float(spearmanr(a, b).statistic) if len(a) > 2 else float("nan")


def truth_poses(captures_dir, frame) -> dict[str, tuple[np.ndarray, np.ndarray]]:  # type: ignore[no-untyped-def]
    """``truth/poses.json`` as name → (centre, R_wc) in ``frame`` (the manifest origin's ENU frame)."""
    import json
    from pathlib import Path

    doc = json.loads((Path(captures_dir) / "truth" / "poses.json").read_text())
    out = {}
    for e in doc["images"]:
        x, y = frame.to_local(e["lon_deg"], e["lat_deg"])
        out[e["file_name"]] = (np.array([x, y, e["position_m"][2]]), np.asarray(e["world_to_camera"])[:3, :3])
    return out


def to_frame(points_scene: np.ndarray, scene_frame, frame) -> np.ndarray:  # type: ignore[no-untyped-def]
    """Scene-anchor ENU points → ``frame`` (same heights: both are relative to the scene ground)."""
    lonlat = scene_frame.to_wgs84_array(points_scene[:, :2])
    return np.column_stack([frame.to_local_array(lonlat), points_scene[:, 2]])


def score_model(rec, captures_dir, manifest, scene=None, samples: np.ndarray | None = None,  # type: ignore[no-untyped-def]
                confidence: np.ndarray | None = None, points: np.ndarray | None = None,
                registered: set[str] | None = None) -> GeometryScores:
    """All scores of a pycolmap model (points: the PLY's xyz/confidence when given, else the model's)."""
    frame = manifest.frame()
    truth = truth_poses(captures_dir, frame)
    names = [r.file_name for r in manifest.records]
    images = {rec.image(i).name: rec.image(i) for i in rec.reg_image_ids()}
    ok = [n for n in names if n in images and (registered is None or n in registered)]
    est_c = np.array([images[n].projection_center() for n in ok]).reshape(-1, 3)
    est_r = np.array([images[n].cam_from_world().rotation.matrix() for n in ok]).reshape(-1, 3, 3)
    true_c = np.array([truth[n][0] for n in ok]).reshape(-1, 3)
    true_r = np.array([truth[n][1] for n in ok]).reshape(-1, 3, 3)
    err = pose_errors(est_c, est_r, true_c, true_r)
    kw: dict = {}
    if scene is not None:
        if points is None:
            points = np.array([p.xyz for p in rec.points3D.values()]).reshape(-1, 3)
        verts = to_frame(scene.mesh.vertices.astype(float), scene.frame, frame)
        d = point_errors(points, verts, scene.mesh.triangles)
        kw.update(point_error_median_m=float(np.median(d)) if len(d) else None,
                  point_within_1m=float(np.mean(d <= 1.0)) if len(d) else None)
        if samples is not None:
            kw["completeness_0_5m"] = completeness(points, to_frame(samples, scene.frame, frame))
        if confidence is not None:
            kw["confidence_spearman"] = spearman(confidence, d)
    return GeometryScores(
        registered_fraction=len(ok) / len(names), centre_error_median_m=float(np.median(err["centre_m"])),
        centre_error_p95_m=float(np.percentile(err["centre_m"], 95)),
        centre_error_sim3_median_m=float(np.median(err["centre_sim3_m"])),
        rotation_error_median_deg=float(np.median(err["rotation_deg"])), **kw)
