"""Today's assessment job: coverage from what has arrived, against the plan.

From each received record's GPS position, barometric height and gimbal pitch/yaw the image footprint
is projected onto the ground (flat ground at home height, as the planner assumes). Per view direction
that gives the realised front overlap (consecutive photos of a strip) and side overlap (each photo
against the neighbouring strip's footprints), measured on those footprint polygons as the dry run
measures them (``geo.overlap``), not with the planner's spacing rule: a perfectly received plan realises
the requested overlap at nadir and at least it for obliques; and the gaps: the parts of the area that
fewer than ``min_views`` received images of that direction see (on a grid of at most ``MAX_CELLS`` cells).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from itertools import pairwise
from typing import Any

import numpy as np
import shapely
from shapely.geometry import Polygon, mapping, shape

from ofs_mission.captures import CaptureRecord
from ofs_mission.errors import GeometryError
from ofs_mission.geo.area import json_lists
from ofs_mission.geo.footprint import compute_footprint
from ofs_mission.geo.overlap import GroundShot, front_overlaps, side_overlaps
from ofs_mission.geo.strips import track_axes
from ofs_mission.mission import Leg, Mission
from ofs_mission.sitl.dryrun_overlap import track_azimuth_deg

DEFAULT_MIN_GAP_M2 = 25.0  # smaller holes are not worth a flight
DEFAULT_MIN_VIEWS = 2  # a ground point needs two images of a direction to be triangulated from it
SLIVER_M = 1.0  # opening radius that removes one-cell slivers along the edges
MIN_CELL_M = 1.0  # coverage grid: at least 1 m cells, at most MAX_CELLS cells over the area
MAX_CELLS = 40_000


@dataclass(frozen=True)
class Shot:
    """One usable received image: where it was taken (local metres) and what it saw."""

    record: CaptureRecord
    leg: Leg
    xy: np.ndarray
    footprint: Polygon
    centre: np.ndarray  # where the optical axis meets the ground

    @property
    def ground(self) -> GroundShot:
        return GroundShot(polygon=self.footprint, centre=self.centre)


def coverage_job(ctx: Any) -> dict[str, Any]:
    """Job entry point: the coverage report plus a reacquisition suggestion for its gaps."""
    from ofs_mission.service.suggest import suggest_reacquisition

    report, gaps_local = assess_coverage(
        ctx.mission, ctx.records, min_views=int(ctx.params.get("min_views", DEFAULT_MIN_VIEWS)),
        min_gap_m2=float(ctx.params.get("min_gap_m2", DEFAULT_MIN_GAP_M2)))
    report["reacquisition"] = suggest_reacquisition(ctx.mission, gaps_local) if gaps_local else None
    return report


def assess_coverage(mission: Mission, records: tuple[CaptureRecord, ...] | list[CaptureRecord],
                    min_views: int = DEFAULT_MIN_VIEWS, min_gap_m2: float = DEFAULT_MIN_GAP_M2,
                    ) -> tuple[dict[str, Any], dict[str, Any]]:
    """The JSON report and the local-frame gap geometry per direction."""
    shots, unusable = _shots(mission, records)
    area = shapely.transform(shape(mission.area), mission.frame.to_local_array)
    directions: dict[str, Any] = {}
    gaps_local: dict[str, Any] = {}
    features = []
    for direction in dict.fromkeys(leg.direction for leg in mission.legs):
        legs = [leg for leg in mission.legs if leg.direction == direction]
        mine = [s for s in shots if s.leg.direction == direction]
        gap = _gaps(area, mine, min_views, min_gap_m2)
        directions[direction] = {
            "planned_images": sum(leg.photo_count for leg in legs),
            "received_images": len(mine),
            "planned_front_overlap": mission.settings.front_overlap,
            "planned_side_overlap": mission.settings.side_overlap,
            "front_overlap": _stats(_front_overlaps(mine, mission)),
            "side_overlap": _stats(_side_overlaps(legs, mine, mission)),
            "covered_fraction": round(1.0 - gap.area / area.area, 4) if mine else 0.0,
            "gap_area_m2": round(gap.area, 1),
        }
        if not gap.is_empty:
            gaps_local[direction] = gap
            for part in getattr(gap, "geoms", [gap]):
                wgs = shapely.transform(part, mission.frame.to_wgs84_array)
                features.append({"type": "Feature", "geometry": json_lists(mapping(wgs)),
                                 "properties": {"kind": "gap", "direction": direction,
                                                "area_m2": round(part.area, 1)}})
    report = {
        "received_images": len(records),
        "planned_images": mission.summary.image_count,
        "unusable_records": unusable,
        "min_views": min_views,
        "directions": directions,
        "gap_count": len(features),
        "gap_area_m2": round(sum(f["properties"]["area_m2"] for f in features), 1),
        "gaps": {"type": "FeatureCollection", "features": features},
    }
    return report, gaps_local


def _shots(mission: Mission, records: Any) -> tuple[list[Shot], list[dict[str, str]]]:
    if not records:
        return [], []
    lonlat = np.array([[r.lon_deg, r.lat_deg] for r in records])
    xy = mission.frame.to_local_array(lonlat)
    shots, unusable = [], []
    for rec, pos in zip(records, xy, strict=True):
        if not 0 <= rec.leg < len(mission.legs):
            unusable.append({"id": rec.id, "reason": f"leg {rec.leg} is not in the mission"})
            continue
        leg = mission.legs[rec.leg]
        try:
            fp = compute_footprint(mission.camera, rec.alt_rel_m, rec.gimbal_pitch_deg, rec.gimbal_yaw_deg)
        except GeometryError as exc:
            unusable.append({"id": rec.id, "reason": str(exc)})
            continue
        shots.append(Shot(rec, leg, pos, shapely.affinity.translate(fp.polygon, pos[0], pos[1]), pos + fp.centre_m))
    return shots, unusable


def _front_overlaps(shots: list[Shot], mission: Mission) -> list[float]:
    """Front overlap of consecutive received photos of each strip, on their footprint polygons."""
    out = []
    for leg_index in sorted({s.leg.index for s in shots}):
        mine = [s for s in shots if s.leg.index == leg_index]
        if len(mine) < 2:
            continue
        u, _ = track_axes(track_azimuth_deg(mission, mine[0].leg))
        mine.sort(key=lambda s: float(np.dot(s.xy, u)))
        out += front_overlaps([s.ground for s in mine], u)
    return out


def _side_overlaps(legs: list[Leg], shots: list[Shot], mission: Mission) -> list[float]:
    """Worst side overlap between neighbouring received strips (each photo against the other strip's
    footprints, both ways), on their footprint polygons."""
    if not legs or not shots:
        return []
    along, normal = track_axes(track_azimuth_deg(mission, legs[0]))
    strips: dict[int, list[GroundShot]] = {}
    offsets: dict[int, float] = {}
    for leg_index in {s.leg.index for s in shots}:
        mine = [s for s in shots if s.leg.index == leg_index]
        strips[leg_index] = [s.ground for s in mine]
        offsets[leg_index] = float(np.mean([np.dot(s.xy, normal) for s in mine]))
    order = sorted(offsets, key=offsets.get)  # type: ignore[arg-type]
    out = []
    for a, b in pairwise(order):
        pair = side_overlaps(strips[a], strips[b], along, normal) + side_overlaps(strips[b], strips[a], along, normal)
        out += [min(pair)] if pair else []
    return out


def _gaps(area: Any, shots: list[Shot], min_views: int, min_gap_m2: float) -> Any:
    """Where fewer than ``min_views`` footprints see the area (on a grid), without slivers and small holes."""
    cell = max(MIN_CELL_M, math.sqrt(area.area / MAX_CELLS))
    x0, y0, x1, y1 = area.bounds
    xs, ys = np.meshgrid(np.arange(x0 + cell / 2, x1, cell), np.arange(y0 + cell / 2, y1, cell))
    px, py = xs.ravel(), ys.ravel()
    inside = shapely.contains_xy(area, px, py)
    px, py = px[inside], py[inside]
    counts = np.zeros(px.shape, dtype=np.int32)
    for s in shots:
        bx0, by0, bx1, by1 = s.footprint.bounds
        near = np.flatnonzero((px >= bx0) & (px <= bx1) & (py >= by0) & (py <= by1))
        counts[near] += shapely.contains_xy(s.footprint, px[near], py[near])
    weak = counts < min_views
    if not weak.any():
        return Polygon()
    h = cell / 2 + 1e-6
    cells = shapely.box(px[weak] - h, py[weak] - h, px[weak] + h, py[weak] + h)
    rest = shapely.union_all(cells).intersection(area)
    rest = rest.buffer(-SLIVER_M).buffer(SLIVER_M).intersection(area)
    parts = [p for p in getattr(rest, "geoms", [rest]) if isinstance(p, Polygon) and p.area >= min_gap_m2]
    return shapely.union_all(parts) if parts else Polygon()


def _stats(values: list[float]) -> dict[str, Any]:
    if not values:
        return {"count": 0, "min": None, "median": None}
    return {"count": len(values), "min": round(min(values), 3), "median": round(float(np.median(values)), 3)}

