"""Surface samples (points + normals, ENU metres of the targets' origin) and approximate occlusion.

Occlusion model: every sample becomes a small square "splat" (two triangles in its tangent plane,
side 1.5 × the median sample spacing so neighbours overlap) and rays are cast with open3d's
``RaycastingScene``. This works on any sample cloud — facades, roofs and terrain alike — without a
surface reconstruction step, and casts millions of rays a second on a CPU; a voxel grid would need a
hand-written ray march and blurs thin walls. A ray camera → sample is free when it hits nothing
before the last ``tolerance`` metres (half a splat: coplanar neighbours are only hit at the sample).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree

from ofs_mission.errors import ReacquisitionError
from ofs_mission.fileio import atomic_write_bytes, native_output_to_log


@dataclass(frozen=True)
class SurfaceSamples:
    """N surface points with unit normals."""

    points: np.ndarray  # (N, 3)
    normals: np.ndarray  # (N, 3)

    def spacing_m(self) -> float:
        """Median distance to the nearest other sample."""
        if len(self.points) < 2:
            return 1.0
        d, _ = cKDTree(self.points).query(self.points, k=2)
        return float(np.median(d[:, 1]))


def load_surface(path: str | Path) -> SurfaceSamples:
    """Read a PLY/PCD point cloud with normals (open3d)."""
    import open3d as o3d

    path = Path(path)
    if not path.is_file():
        raise ReacquisitionError(f"{path}: no such surface sample file")
    with native_output_to_log(logging.getLogger(__name__)):  # RPly/Open3D print parse errors on stderr
        pcd = o3d.io.read_point_cloud(str(path))  # type: ignore[arg-type]
    pts = np.asarray(pcd.points, dtype=float)
    if len(pts) == 0:
        raise ReacquisitionError(f"{path}: no points read (a PLY point cloud with normals is expected)")
    if not pcd.has_normals():
        raise ReacquisitionError(f"{path}: the point cloud has no normals")
    nrm = np.asarray(pcd.normals, dtype=float)
    nrm = nrm / np.maximum(np.linalg.norm(nrm, axis=1, keepdims=True), 1e-12)
    return SurfaceSamples(pts, nrm)


def write_surface(samples: SurfaceSamples, path: str | Path) -> None:
    """Write samples as a binary PLY with normals (open3d renders it, ``atomic_write_bytes`` writes it)."""
    import tempfile

    import open3d as o3d

    path = Path(path)
    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(samples.points))
    pcd.normals = o3d.utility.Vector3dVector(samples.normals)
    with tempfile.TemporaryDirectory(prefix="ofs-ply-") as tmp:
        scratch = Path(tmp) / "surface.ply"  # open3d only writes to a path
        if not o3d.io.write_point_cloud(str(scratch), pcd, write_ascii=False):  # type: ignore[arg-type]
            raise ReacquisitionError(f"{path}: open3d could not write the point cloud")
        atomic_write_bytes(path, scratch.read_bytes())


class RayOccluder:
    """Ray casting against a triangle soup with open3d; ``visible`` answers many segments at once."""

    def __init__(self, vertices: np.ndarray, triangles: np.ndarray, tolerance_m: float) -> None:
        import open3d as o3d

        self._scene = o3d.t.geometry.RaycastingScene()
        tensor = o3d.core.Tensor
        self._scene.add_triangles(tensor(vertices.astype(np.float32)),  # type: ignore[call-overload]
                                  tensor(triangles.astype(np.uint32)))  # type: ignore[call-overload]
        self._o3d = o3d
        self.tolerance_m = float(tolerance_m)

    def visible(self, origins: np.ndarray, targets: np.ndarray) -> np.ndarray:
        """True where nothing is hit between ``origins`` and ``targets`` except near the target."""
        vec = targets - origins
        length = np.linalg.norm(vec, axis=1)
        rays = np.hstack([origins, vec / np.maximum(length, 1e-9)[:, None]]).astype(np.float32)
        hit = self._scene.cast_rays(self._o3d.core.Tensor(rays))["t_hit"].numpy()  # type: ignore[call-overload]
        return hit >= length - self.tolerance_m


def splat_occluder(samples: SurfaceSamples, size_factor: float = 1.5) -> RayOccluder:
    """An occluder made of one square splat per sample (see the module docstring)."""
    if len(samples.points) == 0:
        raise ReacquisitionError("the surface has no samples to cast rays against")
    side = size_factor * samples.spacing_m()
    n = samples.normals
    helper = np.where(np.abs(n[:, 2:3]) < 0.9, np.array([[0.0, 0.0, 1.0]]), np.array([[1.0, 0.0, 0.0]]))
    t1 = np.cross(n, helper)
    t1 /= np.linalg.norm(t1, axis=1, keepdims=True)
    t2 = np.cross(n, t1)
    h = side / 2.0
    p = samples.points
    corners = np.stack([p - h * t1 - h * t2, p + h * t1 - h * t2, p + h * t1 + h * t2, p - h * t1 + h * t2], axis=1)
    base = 4 * np.arange(len(p))[:, None]
    tris = np.concatenate([base + np.array([[0, 1, 2]]), base + np.array([[0, 2, 3]])])
    return RayOccluder(corners.reshape(-1, 3), tris, tolerance_m=0.5 * side)
