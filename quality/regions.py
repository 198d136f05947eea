"""Evaluation regions: small spherical neighbourhoods on a chunk's point cloud (the paper's regions).

Each region's radius follows the local point spacing: ``radius_scale`` × the distance to the
``k``-th nearest neighbour at its seed point, clamped to [``min_radius_m``, ``max_radius_m``]. Seeds
are picked greedily, most confident point first, among points no region covers yet, so regions tile
the surface with little overlap. Shape comes from the PCA of the member points; the normal from the
given per-point normals (mean direction) or else the smallest PCA axis, oriented towards ``viewpoints``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy.spatial import cKDTree

from ofs_mission.quality.errors import QualityError


@dataclass(frozen=True, kw_only=True)
class RegionOptions:
    """How regions are sized and merged."""

    k_neighbours: int = 8
    radius_scale: float = 2.0
    min_radius_m: float = 0.5
    max_radius_m: float = 4.0
    min_points: int = 3  # a seed with fewer members makes no region
    merge_fraction: float = 0.5  # regions of different chunks closer than this × the smaller radius merge

    def __post_init__(self) -> None:
        if self.k_neighbours < 1 or self.min_points < 1:
            raise QualityError("k_neighbours and min_points must be at least 1")
        if not 0 < self.min_radius_m <= self.max_radius_m or self.radius_scale <= 0:
            raise QualityError("need 0 < min_radius_m ≤ max_radius_m and radius_scale > 0")


@dataclass(frozen=True, kw_only=True)
class ConfidenceStats:
    """Per-point confidence of a region's members, summarised."""

    mean: float
    min: float
    median: float
    std: float


@dataclass(frozen=True, kw_only=True)
class Region:
    """One region: sphere (centre, radius), surface normal, PCA eigenvalues (descending) and statistics."""

    id: str
    chunk: int
    centre_m: tuple[float, float, float]
    normal: tuple[float, float, float]
    eigenvalues_m2: tuple[float, float, float]
    radius_m: float
    point_count: int
    confidence: ConfidenceStats
    merged_ids: tuple[str, ...] = ()  # duplicates from overlapping chunks this region stands for
    extra: dict[str, Any] = field(default_factory=dict, compare=False)

    @property
    def centre(self) -> np.ndarray:
        """Centre as an array."""
        return np.asarray(self.centre_m, float)

    @property
    def normal_vec(self) -> np.ndarray:
        """Unit normal as an array."""
        return np.asarray(self.normal, float)

    def shape_features(self) -> tuple[float, float, float]:
        """(linearity, planarity, scattering) from the PCA eigenvalues, each in [0, 1]."""
        l1, l2, l3 = (max(v, 0.0) for v in self.eigenvalues_m2)
        if l1 <= 0:
            return 0.0, 0.0, 0.0
        return (l1 - l2) / l1, (l2 - l3) / l1, l3 / l1


@dataclass(frozen=True)
class RegionSet:
    """Regions plus, when built here, each region's member point indices (not serialised).

    Member indices point into the cloud of the region's own chunk (after ``merge_chunks`` too).
    """

    regions: tuple[Region, ...]
    members: tuple[np.ndarray, ...] | None = field(default=None, compare=False)

    def __len__(self) -> int:
        return len(self.regions)

    def centres(self) -> np.ndarray:
        """(N, 3) centres."""
        return np.array([r.centre_m for r in self.regions], float).reshape(-1, 3)

    def normals(self) -> np.ndarray:
        """(N, 3) unit normals."""
        return np.array([r.normal for r in self.regions], float).reshape(-1, 3)

    def radii(self) -> np.ndarray:
        """(N,) radii in metres."""
        return np.array([r.radius_m for r in self.regions], float)


def local_radius(points: np.ndarray, options: RegionOptions) -> np.ndarray:
    """Per-point region radius: ``radius_scale`` × k-NN distance, clamped."""
    k = min(options.k_neighbours, len(points) - 1)
    if k < 1:
        return np.full(len(points), options.min_radius_m)
    dist, _ = cKDTree(points).query(points, k=k + 1)
    return np.clip(options.radius_scale * dist[:, k], options.min_radius_m, options.max_radius_m)


def build_regions(points: np.ndarray, confidence: np.ndarray, *, normals: np.ndarray | None = None,
                  chunk: int = 0, options: RegionOptions | None = None,
                  viewpoints: np.ndarray | None = None) -> RegionSet:
    """Regions of one chunk's filtered cloud (``points`` (N, 3) m, ``confidence`` (N,) in [0, 1])."""
    options = options or RegionOptions()
    pts, conf = _check_cloud(points, confidence, normals)
    radius = local_radius(pts, options)
    tree = cKDTree(pts)
    covered = np.zeros(len(pts), bool)
    seeds: list[int] = []
    members: list[np.ndarray] = []
    order = np.lexsort((np.arange(len(pts)), -conf))  # most confident first, then by index
    pos = 0
    while pos < len(order):
        # the next uncovered candidates, queried in one call; a candidate covered by an earlier one of the
        # same batch is skipped exactly as a one-at-a-time loop would skip it
        window = order[pos:pos + 8 * BALL_BATCH]
        free = np.flatnonzero(~covered[window])[:BALL_BATCH]
        pos += int(free[-1]) + 1 if len(free) else len(window)
        batch = window[free]
        for seed, ball in zip(batch, tree.query_ball_point(pts[batch], radius[batch]) if len(batch) else [],
                              strict=True):
            if covered[seed]:
                continue
            idx = np.asarray(ball, int)
            covered[idx] = True
            if len(idx) >= options.min_points:
                idx.sort()
                seeds.append(int(seed))
                members.append(idx)
    regions = _regions_of(chunk, pts, conf, radius, seeds, members, normals, viewpoints)
    return RegionSet(regions, tuple(members))


BALL_BATCH = 512  # seeds per cKDTree ball query


def _check_cloud(points: Any, confidence: Any, normals: Any) -> tuple[np.ndarray, np.ndarray]:
    pts = np.asarray(points, float)
    conf = np.asarray(confidence, float)
    if pts.ndim != 2 or pts.shape[1] != 3 or len(pts) == 0:
        raise QualityError(f"points must be a non-empty (N, 3) array, got shape {pts.shape}")
    if conf.shape != (len(pts),):
        raise QualityError(f"confidence must have shape ({len(pts)},), got {conf.shape}")
    if normals is not None and np.shape(normals) != pts.shape:
        raise QualityError(f"normals must have shape {pts.shape}, got {np.shape(normals)}")
    if not (np.isfinite(pts).all() and np.isfinite(conf).all()):
        raise QualityError("points and confidence must be finite")
    return pts, conf


def _regions_of(chunk: int, pts: np.ndarray, conf: np.ndarray, radius: np.ndarray, seeds: list[int],
                members: list[np.ndarray], normals: np.ndarray | None, viewpoints: np.ndarray | None
                ) -> tuple[Region, ...]:
    """All regions' PCA shape, normal and confidence statistics at once (segment sums over the members)."""
    if not seeds:
        return ()
    sizes = np.array([len(m) for m in members])
    flat = np.concatenate(members)
    seg = np.repeat(np.arange(len(members)), sizes)
    starts = np.concatenate([[0], np.cumsum(sizes)[:-1]])
    mean = np.add.reduceat(pts[flat], starts) / sizes[:, None]
    d = pts[flat] - mean[seg]
    cov = np.add.reduceat(d[:, :, None] * d[:, None, :], starts) / sizes[:, None, None]
    evals, evecs = np.linalg.eigh(cov)
    smallest = evecs[:, :, 0]
    centre = pts[np.asarray(seeds)]
    if normals is not None:
        total = np.add.reduceat(np.asarray(normals, float)[flat], starts)
        length = np.linalg.norm(total, axis=1, keepdims=True)
        n = np.where(length > 1e-12, total / np.where(length > 1e-12, length, 1.0), smallest)
    else:
        n = smallest * _orientation(smallest, centre, viewpoints)[:, None]
    evals = np.maximum(evals[:, ::-1], 0.0)
    c = conf[flat]
    c_mean = np.add.reduceat(c, starts) / sizes
    c_std = np.sqrt(np.add.reduceat((c - c_mean[seg]) ** 2, starts) / sizes)
    c_min = np.minimum.reduceat(c, starts)
    from ofs_mission.quality.features_geometry import group_median

    c_med = group_median(seg, c[:, None])[:, 0]
    return tuple(Region(id=f"{chunk}:{k}", chunk=int(chunk), centre_m=_tuple3(centre[k]), normal=_tuple3(n[k]),
                        eigenvalues_m2=_tuple3(evals[k]), radius_m=float(radius[s]), point_count=int(sizes[k]),
                        confidence=ConfidenceStats(mean=float(c_mean[k]), min=float(c_min[k]),
                                                   median=float(c_med[k]), std=float(c_std[k])))
                 for k, s in enumerate(seeds))


def _orientation(normal: np.ndarray, centre: np.ndarray, viewpoints: np.ndarray | None) -> np.ndarray:
    """(N,) +1/−1 so each normal faces its nearest viewpoint (or up when none is given)."""
    if viewpoints is None or len(viewpoints) == 0:
        towards = np.broadcast_to([0.0, 0.0, 1.0], centre.shape)
    else:
        vp = np.asarray(viewpoints, float).reshape(-1, 3)
        towards = vp[cKDTree(vp).query(centre)[1]] - centre
    return np.where(np.einsum("ij,ij->i", normal, towards) < 0, -1.0, 1.0)


def _tuple3(v: np.ndarray) -> tuple[float, float, float]:
    return float(v[0]), float(v[1]), float(v[2])


def merge_chunks(sets: list[RegionSet], options: RegionOptions | None = None) -> RegionSet:
    """One set from per-chunk sets: a region of another chunk closer than ``merge_fraction`` × the smaller
    radius is a duplicate; the one with more points (then higher mean confidence, then id) stays."""
    options = options or RegionOptions()
    regions = [r for s in sets for r in s.regions]
    members = [m for s in sets for m in (s.members or [None] * len(s.regions))]
    if not regions:
        return RegionSet((), ())
    centres = np.array([r.centre_m for r in regions])
    radii = np.array([r.radius_m for r in regions])
    tree = cKDTree(centres)
    order = sorted(range(len(regions)), key=lambda i: (-regions[i].point_count, -regions[i].confidence.mean,
                                                      regions[i].chunk, regions[i].id))
    absorbed = np.zeros(len(regions), bool)
    kept, kept_members = [], []
    for i in order:
        if absorbed[i]:
            continue
        near = tree.query_ball_point(centres[i], options.merge_fraction * radii[i])
        dups = [j for j in sorted(near) if j != i and not absorbed[j] and regions[j].chunk != regions[i].chunk
                and np.linalg.norm(centres[j] - centres[i]) < options.merge_fraction * min(radii[i], radii[j])]
        absorbed[[i, *dups]] = True
        ids = (*regions[i].merged_ids, *(x for j in dups for x in (regions[j].id, *regions[j].merged_ids)))
        kept.append(_with_merged(regions[i], ids))
        kept_members.append(members[i])
    complete = [m for m in kept_members if m is not None]
    return RegionSet(tuple(kept), tuple(complete) if len(complete) == len(kept) else None)


def _with_merged(region: Region, ids: tuple[str, ...]) -> Region:
    from dataclasses import replace

    return replace(region, merged_ids=tuple(ids), extra=dict(region.extra))
