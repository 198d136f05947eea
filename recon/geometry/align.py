"""Sim(3) between chunk models from what they share: image centres and points seen at the same keypoint.

Correspondences are the shared images' camera centres plus every 3D point that both chunks attach
to the same (image, keypoint); ``pycolmap.estimate_sim3d_robust`` (Umeyama inside LO-RANSAC) gives
target_from_source. Chunks are chained breadth-first from the largest, strongest overlap first.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pycolmap

MIN_CORRESPONDENCES = 3


@dataclass(frozen=True, kw_only=True)
class Sim3:
    """x_target = scale · R x_source + t."""

    scale: float
    rotation: tuple[tuple[float, ...], ...]
    translation: tuple[float, float, float]
    inliers: int = 0
    correspondences: int = 0

    @classmethod
    def identity(cls) -> Sim3:
        """The transform that changes nothing."""
        return cls(scale=1.0, rotation=tuple(tuple(float(v) for v in row) for row in np.eye(3)),
                   translation=(0.0, 0.0, 0.0))

    @classmethod
    def from_pycolmap(cls, sim: pycolmap.Sim3d, inliers: int = 0, correspondences: int = 0) -> Sim3:
        """From a ``pycolmap.Sim3d``."""
        m = np.asarray(sim.matrix())
        s = float(sim.scale)
        return cls(scale=s, rotation=tuple(map(tuple, (m[:, :3] / s).tolist())),
                   translation=(float(m[0, 3]), float(m[1, 3]), float(m[2, 3])), inliers=inliers,
                   correspondences=correspondences)

    def to_pycolmap(self) -> pycolmap.Sim3d:
        """As a ``pycolmap.Sim3d``."""
        m = np.hstack([self.scale * np.asarray(self.rotation), np.asarray(self.translation)[:, None]])
        return pycolmap.Sim3d(m)

    def apply(self, xyz: np.ndarray) -> np.ndarray:
        """Transform (N, 3) points."""
        return self.scale * np.asarray(xyz) @ np.asarray(self.rotation).T + np.asarray(self.translation)

    def to_dict(self) -> dict:
        """JSON form."""
        return {"scale": self.scale, "rotation": [list(r) for r in self.rotation],
                "translation_m": list(self.translation), "inliers": self.inliers,
                "correspondences": self.correspondences}


def correspondences(src: pycolmap.Reconstruction, tgt: pycolmap.Reconstruction) -> tuple[np.ndarray, np.ndarray]:
    """Matching (N, 3) positions in ``src`` and ``tgt``: shared image centres, then shared points."""
    tgt_names = {tgt.image(i).name: i for i in tgt.reg_image_ids()}
    a, b, seen = [], [], set()
    for sid in src.reg_image_ids():
        s_img = src.image(sid)
        tid = tgt_names.get(s_img.name)
        if tid is None:
            continue
        t_img = tgt.image(tid)
        a.append(s_img.projection_center())
        b.append(t_img.projection_center())
        for idx in s_img.get_observation_point2D_idxs():
            if idx >= t_img.num_points2D():
                continue
            sp, tp = s_img.point2D(idx), t_img.point2D(idx)
            if tp.has_point3D() and (sp.point3D_id, tp.point3D_id) not in seen:
                seen.add((sp.point3D_id, tp.point3D_id))
                a.append(src.point3D(sp.point3D_id).xyz)
                b.append(tgt.point3D(tp.point3D_id).xyz)
    return np.reshape(a, (-1, 3)), np.reshape(b, (-1, 3))


def estimate_sim3(src_xyz: np.ndarray, tgt_xyz: np.ndarray, max_error_m: float = 0.5, seed: int = 0) -> Sim3 | None:
    """Robust target_from_source Sim(3), or None with too few or degenerate correspondences."""
    n = len(src_xyz)
    if n < MIN_CORRESPONDENCES:
        return None
    ransac = pycolmap.RANSACOptions()
    ransac.max_error = max_error_m
    ransac.random_seed = seed
    found = pycolmap.estimate_sim3d_robust(np.asarray(src_xyz, float), np.asarray(tgt_xyz, float), ransac)
    if found is None:
        return None
    sim = Sim3.from_pycolmap(found["tgt_from_src"] if isinstance(found, dict) else found)
    inl = int(np.count_nonzero(np.linalg.norm(sim.apply(src_xyz) - tgt_xyz, axis=1) <= max_error_m))
    return Sim3(scale=sim.scale, rotation=sim.rotation, translation=sim.translation, inliers=inl, correspondences=n)


def chain_order(shared: dict[tuple[int, int], int], sizes: Sequence[int]) -> list[tuple[int, int | None]]:
    """(chunk, parent) in alignment order: the largest chunk first, then the strongest links breadth-first."""
    n = len(sizes)
    if n == 0:
        return []
    root = int(np.argmax(sizes))
    order: list[tuple[int, int | None]] = [(root, None)]
    done = {root}
    while len(done) < n:
        best = None
        for (i, j), count in shared.items():
            for a, b in ((i, j), (j, i)):
                if a in done and b not in done and (best is None or count > best[0]):
                    best = (count, b, a)
        if best is None:  # disconnected chunks keep their prior frame
            nxt = min(set(range(n)) - done)
            order.append((nxt, None))
            done.add(nxt)
            continue
        order.append((best[1], best[2]))
        done.add(best[1])
    return order
