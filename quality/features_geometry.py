"""Geometry-branch features, one row per (region, view) observation, as float32 numpy.

Relative camera geometry is expressed in the region's frame (t1, t2, n): n is the region normal, t1 is
horizontal (up × n, or x̂ × n for near-horizontal surfaces), t2 = n × t1. Backend confidence cues and
cross-view consistency are region-level and repeated on each of the region's rows; the photometric
term compares this view's patch colour with the median over the region's views.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ofs_mission.quality.association import Association
from ofs_mission.quality.regions import RegionSet
from ofs_mission.quality.views import View

GEOMETRY_COLUMNS = (
    "dir_t1", "dir_t2", "dir_n",  # unit vector region → camera, region frame
    "axis_t1", "axis_t2", "axis_n",  # optical axis, region frame
    "log10_distance_m", "incidence_deg", "off_axis_deg", "gsd_m", "gsd_slant_m", "log10_footprint_px",
    "conf_mean", "conf_min", "conf_std", "log10_points",
    "track_length_mean", "reprojection_error_mean_px", "triangulation_angle_mean_deg",
    "thickness", "normal_agreement", "log10_views", "angular_spread_deg", "direction_offset_deg",
    "photometric_deviation",
)


@dataclass(frozen=True)
class RegionCues:
    """Per-region means of the backend's per-point cues (zeros where the backend has none)."""

    track_length_mean: np.ndarray
    reprojection_error_mean_px: np.ndarray
    triangulation_angle_mean_deg: np.ndarray
    normal_agreement: np.ndarray  # resultant length of the members' unit normals, 1 when unknown

    @classmethod
    def none(cls, n: int) -> RegionCues:
        """No per-point cues: zeros, and full normal agreement."""
        z = np.zeros(n)
        return cls(z, z, z, np.ones(n))

    @classmethod
    def from_points(cls, members: Sequence[np.ndarray], track_length: np.ndarray, reprojection_error_px: np.ndarray,
                    triangulation_angle_deg: np.ndarray, normals: np.ndarray | None = None) -> RegionCues:
        """Means over each region's member points (indices into the per-point arrays)."""
        sizes = np.array([len(m) for m in members], int)
        flat = np.concatenate([np.asarray(m, int) for m in members]) if len(members) else np.zeros(0, int)
        starts = np.concatenate([[0], np.cumsum(sizes)[:-1]]).astype(int)

        def mean(a: np.ndarray) -> np.ndarray:  # segment means over each region's members
            if len(flat) == 0:
                return np.zeros(len(members))
            return np.add.reduceat(np.asarray(a, float)[flat], starts, axis=0) / np.maximum(sizes, 1).reshape(
                (-1,) + (1,) * (np.ndim(a) - 1))

        agree = np.ones(len(members)) if normals is None else np.linalg.norm(mean(_unit(np.asarray(normals, float))),
                                                                             axis=1)
        return cls(mean(track_length), mean(reprojection_error_px), mean(triangulation_angle_deg), agree)


def region_frames(normals: np.ndarray) -> np.ndarray:
    """(N, 3, 3) rows t1, t2, n of each region's frame."""
    n = _unit(np.asarray(normals, float))
    helper = np.where(np.abs(n[:, 2:3]) < 0.9, [[0.0, 0.0, 1.0]], [[1.0, 0.0, 0.0]])
    t1 = _unit(np.cross(helper, n))
    return np.stack([t1, np.cross(n, t1), n], axis=1)


def geometry_features(regions: RegionSet, views: Sequence[View], assoc: Association, cues: RegionCues | None = None,
                      patch_colour: np.ndarray | None = None) -> np.ndarray:
    """(M, len(GEOMETRY_COLUMNS)) features of every observation row of ``assoc``."""
    cues = cues or RegionCues.none(len(regions))
    r, j = assoc.region, assoc.view
    centres, frames = regions.centres(), region_frames(regions.normals())
    cam = np.array([v.centre for v in views]).reshape(-1, 3)[j]
    axis = np.array([v.forward for v in views]).reshape(-1, 3)[j]
    fx = np.array([v.fx_px for v in views], float)[j]
    offset = cam - centres[r]
    dist = np.linalg.norm(offset, axis=1)
    direction = offset / dist[:, None]
    d_local = np.einsum("mab,mb->ma", frames[r], direction)
    a_local = np.einsum("mab,mb->ma", frames[r], axis)
    cos_inc = np.clip(d_local[:, 2], 1e-6, 1.0)
    gsd = assoc.depth_m / fx
    conf = np.array([[x.confidence.mean, x.confidence.min, x.confidence.std, x.point_count, x.radius_m,
                      x.eigenvalues_m2[2]] for x in regions.regions]).reshape(-1, 6)
    spread, offset_deg = _direction_spread(r, direction, len(regions))
    counts = assoc.view_counts()
    cols = [d_local, a_local, np.log10(dist), _deg(cos_inc), _deg(np.einsum("ma,ma->m", -direction, axis)), gsd,
            gsd / cos_inc, np.log10(assoc.footprint_px), conf[r, 0], conf[r, 1], conf[r, 2], np.log10(conf[r, 3]),
            cues.track_length_mean[r], cues.reprojection_error_mean_px[r], cues.triangulation_angle_mean_deg[r],
            np.sqrt(conf[r, 5]) / conf[r, 4], cues.normal_agreement[r], np.log10(np.maximum(counts[r], 1)),
            spread[r], offset_deg, photometric_deviation(r, patch_colour, len(regions))]
    return np.column_stack(cols).astype(np.float32)


def _direction_spread(r: np.ndarray, direction: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Per region: mean angle of its view directions from their mean; per row: this view's angle from it."""
    mean = _unit(np.column_stack([np.bincount(r, direction[:, k], minlength=n) for k in range(3)]).reshape(n, 3))
    offset = _deg(np.einsum("ma,ma->m", direction, mean[r]))
    total = np.bincount(r, offset, minlength=n)
    return total / np.maximum(np.bincount(r, minlength=n), 1), offset


def photometric_deviation(r: np.ndarray, patch_colour: np.ndarray | None, n: int) -> np.ndarray:
    """Per row: distance of this view's mean patch colour from the median colour over the region's views."""
    if patch_colour is None:
        return np.zeros(len(r))
    colour = np.asarray(patch_colour, float).reshape(len(r), -1)
    return np.linalg.norm(colour - group_median(np.asarray(r), colour)[np.asarray(r)], axis=1) if len(r) else \
        np.zeros(0)


def group_median(group: np.ndarray, values: np.ndarray) -> np.ndarray:
    """(max(group) + 1, C) per-group column medians of ``values`` (M, C) (as ``np.median``; NaN for empty groups)."""
    n = int(group.max()) + 1 if len(group) else 0
    counts = np.bincount(group, minlength=n)
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
    out = np.full((n, values.shape[1]), np.nan)
    has = counts > 0
    lo, hi = (starts + (counts - 1) // 2)[has], (starts + counts // 2)[has]
    for c in range(values.shape[1]):
        v = values[np.lexsort((values[:, c], group)), c]
        out[has, c] = (v[lo] + v[hi]) / 2
    return out


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), 1e-12)


def _deg(cos: np.ndarray) -> np.ndarray:
    return np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))
