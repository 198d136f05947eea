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

    A region normal whose sign disagrees with the camera-facing surface normals around its centre is
    flipped, so a target on a facade faces the street it was seen from.
    """
    cfg = config or ReacqConfig()
    if not predicted.regions:
        raise AssessmentError("the quality prediction found no regions")
    kept, merged = merge_duplicates(predicted.regions, cfg.merge_radius_m, cfg.merge_normal_deg)
    count = dict(zip([r.id for r in kept], merged.tolist(), strict=True))
    tree = cKDTree(surface.points) if len(surface.points) else None
    chosen = [_facing(r, surface, tree) for r in select_targets(kept, n_targets)]
    chosen = [replace(r, extra={**r.extra, "merged_duplicates": int(count[r.id]), "rank": k + 1})
              for k, r in enumerate(chosen)]
    extra = {**predicted.extra, "selected_from": len(predicted.regions), "n_targets": n_targets}
    return TargetSet(origin=predicted.origin, regions=tuple(chosen), extra=extra)


def _facing(region: Region, surface: SurfaceSamples, tree: cKDTree | None) -> Region:
    if tree is None:
        return region
    _, idx = tree.query(np.asarray(region.enu_m), k=min(ORIENT_NEIGHBOURS, len(surface.points)))
    around = surface.normals[np.atleast_1d(idx)].sum(axis=0)
    n = np.asarray(region.normal, float)
    if float(n @ around) >= 0:
        return region
    return replace(region, normal=(-n[0], -n[1], -n[2]))
