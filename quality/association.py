"""Region–view association: which views see each region, where, and how large.

A region is seen by a view when its centre projects inside the image in front of the camera, its
sphere covers at least ``min_footprint_px`` pixels across, it faces the camera (incidence below
``max_incidence_deg``), and the depth map at its pixel is not nearer than the region by more than the
tolerance (z-buffer test against the geometry). The patch is the square box the sphere covers.
Normals must face outwards for the incidence rule: give ``build_regions`` per-point normals, or the
camera centres as ``viewpoints`` when it has to orient PCA normals itself.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from ofs_mission.quality.errors import QualityError
from ofs_mission.quality.regions import RegionSet
from ofs_mission.quality.views import View


@dataclass(frozen=True, kw_only=True)
class AssociationOptions:
    """Visibility thresholds."""

    min_footprint_px: float = 4.0
    max_incidence_deg: float = 85.0
    depth_tolerance_m: float = 0.25  # on top of the region's radius
    depth_tolerance_rel: float = 0.01  # × depth
    near_m: float = 0.1


@dataclass(frozen=True)
class Association:
    """Flat (region, view) observation list, sorted by region then view."""

    region: np.ndarray  # (M,) int region index
    view: np.ndarray  # (M,) int view index
    uv: np.ndarray  # (M, 2) projected centre [px]
    depth_m: np.ndarray  # (M,) z-depth of the centre
    footprint_px: np.ndarray  # (M,) sphere diameter in pixels
    box: np.ndarray  # (M, 4) int patch u0, v0, u1, v1 (exclusive ends), clipped to the image
    n_regions: int

    def __len__(self) -> int:
        return len(self.region)

    def rows_of(self, region: int) -> np.ndarray:
        """Observation row indices of one region."""
        lo, hi = np.searchsorted(self.region, [region, region + 1])
        return np.arange(lo, hi)

    def views_of(self, region: int) -> np.ndarray:
        """View indices that see one region."""
        return self.view[self.rows_of(region)]

    def view_counts(self) -> np.ndarray:
        """(N,) number of views per region."""
        return np.bincount(self.region, minlength=self.n_regions)


DepthSource = Callable[[View], np.ndarray] | Sequence[np.ndarray]


def associate(regions: RegionSet, views: Sequence[View], depth: DepthSource,
              options: AssociationOptions | None = None) -> Association:
    """Observations of every region in every view; ``depth`` is a depth map per view or a function of the view."""
    from ofs_mission.quality.culling import CellIndex

    options = options or AssociationOptions()
    centres, normals, radii = regions.centres(), regions.normals(), regions.radii()
    cells = CellIndex.build(centres)  # each view tests only the regions its frustum can hold
    parts = []
    for j, view in enumerate(views):
        dmap = depth(view) if callable(depth) else depth[j]
        if dmap.shape != (view.height_px, view.width_px):
            raise QualityError(f"depth map of {view.name} is {dmap.shape}, the view is "
                               f"{(view.height_px, view.width_px)}")
        near = np.sort(cells.visible(view))
        part = _observations(j, view, dmap, centres[near], normals[near], radii[near], options)
        parts.append((near[part[0]], *part[1:]))
    cat = [np.concatenate([p[k] for p in parts]) if parts else np.zeros(0) for k in range(6)]
    order = np.lexsort((cat[1], cat[0]))
    return Association(region=cat[0][order].astype(int), view=cat[1][order].astype(int),
                       uv=cat[2].reshape(-1, 2)[order], depth_m=cat[3][order], footprint_px=cat[4][order],
                       box=cat[5].reshape(-1, 4)[order].astype(int), n_regions=len(regions))


def _observations(j: int, view: View, dmap: np.ndarray, centres: np.ndarray, normals: np.ndarray,
                  radii: np.ndarray, o: AssociationOptions) -> tuple[np.ndarray, ...]:
    uv, z = view.project(centres)
    to_cam = view.centre - centres
    cos_inc = np.einsum("ij,ij->i", normals, to_cam) / np.maximum(np.linalg.norm(to_cam, axis=1), 1e-12)
    foot = 2.0 * radii * view.fx_px / np.where(z > 0, z, np.inf)
    ok = (z > o.near_m) & (uv[:, 0] >= 0) & (uv[:, 0] < view.width_px) & (uv[:, 1] >= 0) \
        & (uv[:, 1] < view.height_px) & (foot >= o.min_footprint_px) \
        & (cos_inc >= np.cos(np.radians(o.max_incidence_deg)))
    idx = np.flatnonzero(ok)
    col = np.clip(np.floor(uv[idx, 0]).astype(int), 0, view.width_px - 1)
    row = np.clip(np.floor(uv[idx, 1]).astype(int), 0, view.height_px - 1)
    surface = dmap[row, col]
    tol = radii[idx] + o.depth_tolerance_m + o.depth_tolerance_rel * z[idx]
    idx = idx[z[idx] <= surface + tol]  # nothing in front of the region (inf: open sky behind a point cloud)
    half = foot[idx] / 2.0
    box = np.column_stack([np.floor(uv[idx, 0] - half), np.floor(uv[idx, 1] - half),
                           np.ceil(uv[idx, 0] + half), np.ceil(uv[idx, 1] + half)])
    box = np.clip(box, 0, [view.width_px, view.height_px, view.width_px, view.height_px])
    return idx, np.full(len(idx), j), uv[idx].ravel(), z[idx], foot[idx], box.ravel()
