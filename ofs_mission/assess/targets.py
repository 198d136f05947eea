"""Target selection: the worst predicted regions, duplicates merged, normals facing the cameras."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
from scipy.spatial import cKDTree

from ofs_mission.assess.options import AssessmentError
from ofs_mission.reacq.config import ReacqConfig
from ofs_mission.reacq.grouping import merge_duplicates, select_targets
from ofs_mission.reacq.surface import SurfaceSamples
from ofs_mission.reacq.targets import Region, TargetSet

ORIENT_NEIGHBOURS = 8


def choose_targets(predicted: TargetSet, surface: SurfaceSamples, n_targets: int,
                   config: ReacqConfig | None = None) -> TargetSet:
    """The ``n_targets`` highest-error regions after merging duplicates (as the planner merges them).

    First every region normal whose sign disagrees with the camera-facing surface normals around its centre
    is flipped, so a target on a facade faces the street it was seen from; duplicates are merged on the
    flipped normals, as the planner sees them.
    """
    cfg = config or ReacqConfig()
    if not predicted.regions:
        raise AssessmentError("the quality prediction found no regions")
    kept, merged = merge_duplicates(_facing(predicted.regions, surface), cfg.merge_radius_m, cfg.merge_normal_deg)
    count = dict(zip([r.id for r in kept], merged.tolist(), strict=True))
    chosen = [replace(r, extra={**r.extra, "merged_duplicates": int(count[r.id]), "rank": k + 1})
              for k, r in enumerate(select_targets(kept, n_targets))]
    extra = {**predicted.extra, "selected_from": len(predicted.regions), "n_targets": n_targets}
    return TargetSet(origin=predicted.origin, regions=tuple(chosen), extra=extra)


def _facing(regions: tuple[Region, ...], surface: SurfaceSamples) -> tuple[Region, ...]:
    """``regions`` with each normal that points against the summed normals of its nearest surface samples flipped."""
    if not len(surface.points):
        return regions
    k = min(ORIENT_NEIGHBOURS, len(surface.points))
    _, idx = cKDTree(surface.points).query(np.array([r.enu_m for r in regions], float), k=k)
    around = surface.normals[np.asarray(idx).reshape(len(regions), k)].sum(axis=1)
    flip = np.einsum("ij,ij->i", np.array([r.normal for r in regions], float), around) < 0
    return tuple(replace(r, normal=(-r.normal[0], -r.normal[1], -r.normal[2])) if f else r
                 for r, f in zip(regions, flip.tolist(), strict=True))
