"""Surface samples for the planner from the sparse model: points with normals facing the cameras.

Normals are estimated by open3d (PCA of each point's nearest neighbours). PCA leaves the sign open, so
each normal is turned toward the cameras that observed its point (the mean unit ray point → camera over
the point's COLMAP track): a roof's normal points up, a facade's out of the wall toward its viewers.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ofs_mission.assess.options import AssessmentError
from ofs_mission.reacq.surface import SurfaceSamples


@dataclass(frozen=True)
class SparseCloud:
    """The model's 3D points, each with the mean unit direction toward the cameras that see it."""

    points: np.ndarray  # (N, 3) local ENU metres
    view_dirs: np.ndarray  # (N, 3) unit vectors
    colours: np.ndarray  # (N, 3) uint8
    camera_centres: np.ndarray  # (M, 3) registered images


def read_sparse_cloud(model_dir: Path) -> SparseCloud:
    """Points, colours and viewing directions of a COLMAP model (``sparse/0``)."""
    import pycolmap

    rec = pycolmap.Reconstruction(str(model_dir))
    centres = {image_id: np.asarray(img.projection_center(), float) for image_id, img in rec.images.items()}
    pts, dirs, rgb = [], [], []
    for point in rec.points3D.values():
        xyz = np.asarray(point.xyz, float)
        rays = np.array([centres[e.image_id] - xyz for e in point.track.elements if e.image_id in centres])
        if not len(rays):
            continue
        rays /= np.maximum(np.linalg.norm(rays, axis=1, keepdims=True), 1e-9)
        mean = rays.mean(axis=0)
        pts.append(xyz)
        dirs.append(mean / max(float(np.linalg.norm(mean)), 1e-9))
        rgb.append(np.asarray(point.color, np.uint8))
    if len(pts) < 3:
        raise AssessmentError(f"{model_dir}: the geometry has {len(pts)} points; nothing to assess")
    cams = np.array(list(centres.values()), float).reshape(-1, 3)
    return SparseCloud(np.array(pts), np.array(dirs), np.array(rgb, np.uint8), cams)


def oriented_normals(points: np.ndarray, view_dirs: np.ndarray, neighbours: int = 16) -> np.ndarray:
    """Unit PCA normals (open3d, ``neighbours`` nearest points) with the sign that faces ``view_dirs``."""
    import open3d as o3d

    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.asarray(points, float)))
    pcd.estimate_normals(o3d.geometry.KDTreeSearchParamKNN(knn=int(max(3, min(neighbours, len(points) - 1)))))
    normals = np.asarray(pcd.normals, float)
    flip = np.einsum("ij,ij->i", normals, view_dirs) < 0
    normals[flip] *= -1.0
    return normals / np.maximum(np.linalg.norm(normals, axis=1, keepdims=True), 1e-12)


def surface_from_cloud(cloud: SparseCloud, neighbours: int = 16) -> SurfaceSamples:
    """The planner's surface samples: every sparse point with its camera-facing normal."""
    return SurfaceSamples(cloud.points, oriented_normals(cloud.points, cloud.view_dirs, neighbours))
