"""Image pairs from pose priors: ground footprints that overlap, k best per image (never exhaustive).

Each image's footprint is its four corner rays cut by the ground plane (capped at ``max_range`` × the
height above it, so obliques stay finite). A pair's score is the overlap area over the geometric
mean of the two footprint areas (a nadir footprint inside a large oblique one scores below its strip
neighbours), times the agreement of the two optical axes ((1 + cos) / 2): opposite obliques see
different façades. Each image keeps its ``k`` best partners, so pairs grow linearly with images.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import shapely
from shapely.geometry import Polygon

from ofs_mission.recon.geometry.priors import PosePriorENU


def footprint(prior: PosePriorENU, ground_z_m: float = 0.0, max_range: float = 3.0) -> Polygon:
    """Ground polygon seen by the image (corner rays meet the plane z = ``ground_z_m``)."""
    w, h = prior.width_px, prior.height_px
    pix = np.array([[0.0, 0.0, 1.0], [w, 0.0, 1.0], [w, h, 1.0], [0.0, h, 1.0]])
    rays = (np.linalg.inv(prior.matrix()) @ pix.T).T @ prior.r_wc  # camera → world: d_w = R_wcᵀ d_c
    c = prior.centre
    height = max(c[2] - ground_z_m, 1.0)
    far = max_range * height
    pts = []
    for d in rays:
        d = d / np.linalg.norm(d)
        t = (ground_z_m - c[2]) / d[2] if d[2] < -1e-6 else np.inf
        t = min(t, far / max(np.linalg.norm(d[:2]), 1e-6))
        pts.append(c[:2] + t * d[:2])
    poly = Polygon(pts)
    return poly if poly.is_valid else poly.buffer(0)


def footprints(priors: Sequence[PosePriorENU], ground_z_m: float = 0.0) -> list[Polygon]:
    """Footprints of all priors."""
    return [footprint(p, ground_z_m) for p in priors]


def scored_pairs(priors: Sequence[PosePriorENU], min_score: float = 0.1, ground_z_m: float = 0.0,
                 polys: Sequence[Polygon] | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(left, right, score) of every overlapping pair (left < right) scoring at least ``min_score``."""
    polys = list(polys) if polys is not None else footprints(priors, ground_z_m)
    empty = (np.zeros(0, int), np.zeros(0, int), np.zeros(0))
    if len(polys) < 2:
        return empty
    tree = shapely.STRtree(polys)
    left, right = tree.query(polys, predicate="intersects")
    keep = left < right
    left, right = left[keep], right[keep]
    if left.size == 0:
        return empty
    geoms = np.array(polys, dtype=object)
    inter = shapely.area(shapely.intersection(geoms[left], geoms[right]))
    areas = shapely.area(geoms)
    fwd = np.array([p.forward for p in priors])
    agree = (1.0 + np.einsum("ij,ij->i", fwd[left], fwd[right])) / 2.0
    score = inter / np.maximum(np.sqrt(areas[left] * areas[right]), 1e-9) * agree
    good = score >= min_score
    return left[good], right[good], score[good]


def footprint_pairs(priors: Sequence[PosePriorENU], k: int = 20, min_score: float = 0.1,
                    ground_z_m: float = 0.0, polys: Sequence[Polygon] | None = None) -> list[tuple[int, int]]:
    """Index pairs (i < j) of images whose footprints overlap, the ``k`` best per image."""
    left, right, score = scored_pairs(priors, min_score, ground_z_m, polys)
    chosen: set[tuple[int, int]] = set()
    for image in range(len(priors) if polys is None else len(polys)):
        idx = np.flatnonzero((left == image) | (right == image))
        for e in idx[np.argsort(-score[idx], kind="stable")][:k]:
            chosen.add((int(left[e]), int(right[e])))
    return sorted(chosen)
