"""From observation rows to model inputs: region descriptors and padded per-view feature tensors.

A region keeps at most ``max_views`` views (largest pixel footprint first, then view index, so the
choice is deterministic); the rest of its slots are padding marked invalid. The padded (N, V, F) feature
arrays are built on first use: prediction reads the observation rows through ``rows`` instead (100 k
regions × 32 slots would be 0.5 GB, two thirds of it padding).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from ofs_mission.quality.association import Association
from ofs_mission.quality.features_geometry import GEOMETRY_COLUMNS
from ofs_mission.quality.regions import RegionSet

REGION_COLUMNS = ("x_rel", "y_rel", "z_rel", "normal_x", "normal_y", "normal_z", "linearity", "planarity",
                  "scattering", "log10_radius_m", "log10_points", "conf_mean", "conf_min", "conf_std",
                  "log10_views", "incidence_mean_deg", "gsd_min_m", "angular_spread_deg")


def region_descriptors(regions: RegionSet, assoc: Association, geometry: np.ndarray) -> np.ndarray:
    """(N, len(REGION_COLUMNS)) position (centred, scaled by the scene's extent), shape and observation stats."""
    c = regions.centres()
    extent = max(float(np.ptp(c, axis=0).max()) if len(c) else 1.0, 1.0)
    pos = (c - c.mean(0)) / extent if len(c) else c
    shape = _shape_features(np.array([r.eigenvalues_m2 for r in regions.regions], float).reshape(-1, 3))
    raw = np.array([(r.radius_m, r.point_count, r.confidence.mean, r.confidence.min, r.confidence.std)
                    for r in regions.regions], float).reshape(-1, 5)
    stats = np.column_stack([np.log10(raw[:, :2]), raw[:, 2:]])
    n = len(regions)
    counts = assoc.view_counts()
    inc = geometry[:, GEOMETRY_COLUMNS.index("incidence_deg")]
    gsd = geometry[:, GEOMETRY_COLUMNS.index("gsd_m")]
    spread = geometry[:, GEOMETRY_COLUMNS.index("angular_spread_deg")]
    inc_mean = np.bincount(assoc.region, inc, minlength=n) / np.maximum(counts, 1)
    gsd_min = np.full(n, 0.0)
    spread_r = np.zeros(n)
    if len(assoc):
        gsd_min = np.full(n, np.inf)
        if np.all(np.diff(assoc.region) >= 0):  # rows sorted by region (as ``associate`` returns them)
            first = np.r_[0, np.flatnonzero(np.diff(assoc.region)) + 1]
            gsd_min[assoc.region[first]] = np.minimum.reduceat(gsd, first)
        else:
            np.minimum.at(gsd_min, assoc.region, gsd)
        gsd_min[counts == 0] = 0.0
        spread_r[assoc.region] = spread
    obs = np.column_stack([np.log10(np.maximum(counts, 1)), inc_mean, gsd_min, spread_r])
    return np.column_stack([pos, regions.normals(), shape, stats, obs]).astype(np.float32)


def _shape_features(eig: np.ndarray) -> np.ndarray:
    """``Region.shape_features`` of (N, 3) eigenvalues at once: (linearity, planarity, scattering)."""
    lam = np.maximum(eig, 0.0)
    l1 = lam[:, :1]
    ok = ~(l1 <= 0)  # as the scalar version: NaN eigenvalues give NaN, not zeros
    ratios = np.column_stack([lam[:, 0] - lam[:, 1], lam[:, 1] - lam[:, 2], lam[:, 2]]) / np.where(ok, l1, 1.0)
    return np.where(ok, ratios, 0.0)


@dataclass(frozen=True)
class PackedViews:
    """The (N, V) valid mask and observation row of each slot (−1: padding; each region's valid slots come
    first), the per-observation feature rows, and from them the (N, V, F) arrays per branch (zero padding)."""

    valid: np.ndarray
    rows: np.ndarray
    geometry_rows: np.ndarray = field(repr=False)  # (M, G) per observation
    image_rows: np.ndarray = field(repr=False)  # (M, I)

    @cached_property
    def geometry(self) -> np.ndarray:
        """(N, V, G) float32, zeros in padding slots (built on first use)."""
        return _gather(features=self.geometry_rows, rows=self.rows)

    @cached_property
    def image(self) -> np.ndarray:
        """(N, V, I) float32, zeros in padding slots (built on first use)."""
        return _gather(features=self.image_rows, rows=self.rows)


def pack_views(assoc: Association, geometry: np.ndarray, image: np.ndarray, max_views: int = 32) -> PackedViews:
    """Pad each region's observation rows into fixed ``max_views`` slots."""
    n = assoc.n_regions
    rows = np.full((n, max_views), -1, int)
    order = np.lexsort((assoc.view, -assoc.footprint_px, assoc.region))  # per region: footprint ↓, then view
    region = assoc.region[order]
    starts = np.searchsorted(region, np.arange(n))
    slot = np.arange(len(order)) - starts[region]
    keep = slot < max_views
    rows.reshape(-1)[region[keep] * max_views + slot[keep]] = order[keep]
    return PackedViews(rows >= 0, rows, geometry, image)


def _gather(*, features: np.ndarray, rows: np.ndarray) -> np.ndarray:
    """(N, V, F) float32 features: observation row ``rows[n, v]`` in slot (n, v), zeros where it is −1."""
    flat = np.flatnonzero(rows.reshape(-1) >= 0)
    out = np.zeros((rows.size, features.shape[1]), np.float32)
    out[flat] = features[rows.reshape(-1)[flat]]  # integer indices: ~10× faster than a boolean-mask assignment
    return out.reshape(*rows.shape, features.shape[1])
