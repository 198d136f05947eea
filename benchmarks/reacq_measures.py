"""Independent measures for the reacquisition evaluation: exact mesh occlusion, dense held-out samples.

Nothing here uses the planner's view tables or support model: samples are a 0.5 m grid snapped to the
scene's triangles, visibility is a ray cast against them, and every view is credited to every sample.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ofs_mission.reacq.plan import PlanState
from ofs_mission.reacq.synthetic import Box, box_mesh
from ofs_mission.reacq.view_quality import Views

MAX_RANGE_M = 150.0
MAX_INCIDENCE_DEG = 75.0
MIN_TRIANGULATION_DEG = 15.0
TRIANGULATION_RANGE_M = 60.0
DIRECTION_WITHIN_DEG = 30.0
SAMPLE_STEP_M = 0.5


class MeshRays:
    """A triangle mesh for ray queries (open3d): ``free`` segments and ``closest`` points."""

    def __init__(self, vertices: np.ndarray, triangles: np.ndarray) -> None:
        import open3d as o3d

        self._o3d = o3d
        self._scene = o3d.t.geometry.RaycastingScene()
        self._scene.add_triangles(o3d.core.Tensor(np.ascontiguousarray(vertices, np.float32)),
                                  o3d.core.Tensor(np.ascontiguousarray(triangles, np.uint32)))

    def free(self, origins: np.ndarray, targets: np.ndarray) -> np.ndarray:
        """True where the segment origin → target hits no triangle before its last 5 cm."""
        vec = np.asarray(targets, float) - np.asarray(origins, float)
        length = np.linalg.norm(vec, axis=1)
        rays = np.hstack([origins, vec / np.maximum(length, 1e-9)[:, None]]).astype(np.float32)
        hit = self._scene.cast_rays(self._o3d.core.Tensor(rays))["t_hit"].numpy()
        return hit >= length - 0.05

    def closest(self, pts: np.ndarray) -> np.ndarray:
        """Closest points on the mesh."""
        res = self._scene.compute_closest_points(self._o3d.core.Tensor(np.asarray(pts, np.float32)))
        return res["points"].numpy().astype(float)


class MeshScene(MeshRays):
    """The scene's exact triangles: closest points (to snap samples) and first hits (occlusion)."""

    def __init__(self, boxes: list[Box]) -> None:
        super().__init__(*box_mesh(boxes))


@dataclass(frozen=True)
class HeldOut:
    """Dense evaluation samples: points, normals, weights (target error shared), owning target."""

    pts: np.ndarray
    normals: np.ndarray
    w: np.ndarray
    target: np.ndarray


def held_out_samples(state: PlanState, radius: np.ndarray, mesh: MeshScene) -> HeldOut:
    """A 0.5 m grid in each target's tangent plane within its radius, kept where it lies on the mesh."""
    pos, nrm, err = state.targets["pos"], state.targets["normal"], state.targets["error"]
    pts, nrms, w, tgt = [], [], [], []
    for k in range(len(pos)):
        n = nrm[k]
        t1 = np.cross(n, [0.0, 0.0, 1.0] if abs(n[2]) < 0.9 else [1.0, 0.0, 0.0])
        t1 /= np.linalg.norm(t1)
        t2 = np.cross(n, t1)
        g = np.arange(-radius[k], radius[k] + 1e-9, SAMPLE_STEP_M)
        a, b = (x.ravel() for x in np.meshgrid(g, g))
        inside = a * a + b * b <= radius[k] ** 2
        cand = pos[k] + a[inside, None] * t1 + b[inside, None] * t2
        on = (np.linalg.norm(mesh.closest(cand) - cand, axis=1) < 0.02) & (cand[:, 2] > 0.3)
        cand = cand[on] if on.any() else pos[k][None]
        pts.append(cand)
        nrms.append(np.tile(n, (len(cand), 1)))
        w.append(np.full(len(cand), err[k] / len(cand)))
        tgt.append(np.full(len(cand), k))
    return HeldOut(np.vstack(pts), np.vstack(nrms), np.concatenate(w), np.concatenate(tgt))


def visibility(views: Views, s: HeldOut, mesh: MeshScene, chunk: int = 400) -> tuple[np.ndarray, ...]:
    """(V, P) visible, (V, P, 3) unit directions sample → camera and (V, P) distances.

    Visible: inside the full image, within range, facing the camera, no mesh triangle in between.
    """
    if len(views) > chunk:
        parts = [visibility(views.subset(np.arange(a, min(a + chunk, len(views)))), s, mesh, chunk)
                 for a in range(0, len(views), chunk)]
        return tuple(np.vstack([p[k] for p in parts]) for k in range(3))
    vec = views.pos[:, None, :] - s.pts[None, :, :]
    dist = np.linalg.norm(vec, axis=2)
    dirs = vec / np.maximum(dist, 1e-9)[..., None]
    z = -np.einsum("vpc,vc->vp", vec, views.fwd)
    safe = np.maximum(z, 1e-6)
    x = np.abs(np.einsum("vpc,vc->vp", vec, views.right)) / safe
    y = np.abs(np.einsum("vpc,vc->vp", vec, views.up)) / safe
    ok = (z > 0.5) & (x <= views.tan_half_w[:, None]) & (y <= views.tan_half_h[:, None]) & (dist <= MAX_RANGE_M)
    ok &= np.einsum("vpc,pc->vp", dirs, s.normals) >= math.cos(math.radians(MAX_INCIDENCE_DEG))
    vi, pi = np.nonzero(ok)
    if len(vi):
        ok[vi, pi] = mesh.free(views.pos[vi], s.pts[pi] + 0.01 * s.normals[pi])
    return ok, dirs.astype(np.float32), dist.astype(np.float32)


def canonical(normal: np.ndarray) -> np.ndarray:
    """The normal and eight directions 45° from it, without those below −5° elevation."""
    helper = np.array([0.0, 0.0, 1.0]) if abs(normal[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    t1 = np.cross(normal, helper)
    t1 /= np.linalg.norm(t1)
    t2 = np.cross(normal, t1)
    phi = np.radians(np.arange(0, 360, 45))
    ring = math.cos(math.pi / 4) * normal + math.sin(math.pi / 4) * (np.cos(phi)[:, None] * t1 +
                                                                    np.sin(phi)[:, None] * t2)
    d = np.vstack([normal, ring])
    return d[d[:, 2] >= -0.09]


def measures(vis: np.ndarray, dirs: np.ndarray, dist: np.ndarray, s: HeldOut) -> dict[str, float]:
    """Error-weighted direction coverage, triangulation coverage and mean view count."""
    dcov, tri = np.zeros(len(s.pts)), np.zeros(len(s.pts))
    cos_dir, cos_tri = math.cos(math.radians(DIRECTION_WITHIN_DEG)), math.cos(math.radians(MIN_TRIANGULATION_DEG))
    for p in range(len(s.pts)):
        u = dirs[vis[:, p], p]
        if len(u) == 0:
            continue
        dcov[p] = float(((u @ canonical(s.normals[p]).T) >= cos_dir).any(axis=0).mean())
        near = u[dist[vis[:, p], p] <= TRIANGULATION_RANGE_M]
        tri[p] = float(len(near) >= 3 and (near @ near.T).min() <= cos_tri)
    n_views = vis.sum(axis=0)
    return {"direction_coverage": float(np.average(dcov, weights=s.w)),
            "triangulation_coverage": float(np.average(tri, weights=s.w)),
            "views": float(np.average(n_views, weights=s.w))}
