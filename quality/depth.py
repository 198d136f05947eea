"""Depth maps (z along the optical axis, metres; inf where nothing is hit) for the visibility test.

From a triangle mesh through open3d's ``RaycastingScene`` (truth geometry, or a meshed reconstruction),
or from a point cloud by z-buffering each point over a small square splat (a reconstructed cloud).
"""

from __future__ import annotations

import numpy as np

from ofs_mission.quality.views import View


class MeshDepth:
    """Ray-casts one mesh into any number of views (the scene is built once)."""

    def __init__(self, vertices: np.ndarray, triangles: np.ndarray) -> None:
        import open3d as o3d  # heavy import, only where depth from a mesh is needed

        self._o3d = o3d
        self._scene = o3d.t.geometry.RaycastingScene()
        self._scene.add_triangles(o3d.core.Tensor.from_numpy(np.ascontiguousarray(vertices, np.float32)),
                                  o3d.core.Tensor.from_numpy(np.ascontiguousarray(triangles, np.uint32)))

    def depth(self, view: View) -> np.ndarray:
        """(H, W) z-depth of the first surface along every pixel ray."""
        d = view.pixel_rays().reshape(-1, 3)
        rays = np.concatenate([np.broadcast_to(view.centre, d.shape), d], 1).astype(np.float32)
        hit = self._scene.cast_rays(self._o3d.core.Tensor.from_numpy(rays))["t_hit"].numpy()
        return hit.reshape(view.height_px, view.width_px).astype(np.float32)  # camera z of d is 1 → t is z


def depth_from_points(view: View, points: np.ndarray, splat_px: int = 1) -> np.ndarray:
    """(H, W) z-buffer of ``points``: each point covers a (2·splat_px + 1)² square, nearest wins."""
    from ofs_mission.quality.kernels import zbuffer

    pts = np.ascontiguousarray(np.asarray(points, np.float64).reshape(-1, 3))
    return zbuffer(pts, np.ascontiguousarray(view.r_wc), np.ascontiguousarray(view.centre), view.fx_px, view.fy_px,
                   view.cx_px, view.cy_px, view.width_px, view.height_px, int(splat_px)).astype(np.float32)
