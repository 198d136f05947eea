"""Ordered strips → an ``ofs.mission/1`` reacquisition mission (legs of kind "reacquisition").

Legs reuse ``mission_build.to_leg``; sorties come from ``sorties.pack_sorties`` (battery split).
Photos are taken along the strips only; transits carry no capture action.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import shapely
from shapely.geometry import MultiPoint, mapping

from ofs_mission.errors import ReacquisitionError
from ofs_mission.flight_time import FlightModel
from ofs_mission.geo.area import json_lists
from ofs_mission.geo.camera import Camera
from ofs_mission.geo.footprint import compute_footprint
from ofs_mission.geo.frame import LocalFrame
from ofs_mission.geo.routing import NoFlyRouter
from ofs_mission.mission import DirectionSummary, Home, Leg, Mission, MissionSummary, Sortie
from ofs_mission.mission_build import to_leg, to_waypoint
from ofs_mission.reacq.candidates import Row
from ofs_mission.reacq.config import ReacqConfig
from ofs_mission.settings import PlanSettings
from ofs_mission.sorties import LegPlan, SortiePlan, pack_sorties


@dataclass(frozen=True)
class ReacqLegPlan(LegPlan):
    """A ``LegPlan`` that also carries its own altitude (reacquisition strips differ in height)."""

    alt_m: float = 0.0
    spacing_m: float = 0.0
    speed_reason: str = "max_speed"


def leg_plans(order: list[tuple[Row, bool]]) -> list[ReacqLegPlan]:
    """Strips in flight order and direction as leg plans (nadir heading follows the flown direction)."""
    plans = []
    for row, rev in order:
        photos = row.photos_xy[::-1] if rev else row.photos_xy
        heading = row.heading_deg
        if row.pitch_deg <= -89.999 and rev:
            heading = (heading + 180.0) % 360.0
        plans.append(ReacqLegPlan(
            direction=row.direction, look_azimuth_deg=heading if row.pitch_deg <= -89.999 else row.look_az_deg,
            gimbal_pitch_deg=row.pitch_deg, heading_deg=heading, speed_m_s=row.speed_m_s,
            start_xy=photos[0], end_xy=photos[-1], photos_xy=photos, alt_m=row.alt_m, spacing_m=row.spacing_m,
            speed_reason=row.speed_reason,
        ))
    return plans


def build_reacq_mission(order: list[tuple[Row, bool]], frame: LocalFrame, home: Home, camera: Camera,
                        cfg: ReacqConfig, interval_mode: bool, targets_xy: np.ndarray) -> Mission:
    """Pack the ordered strips into sorties and serialise them as a mission."""
    if not order:
        raise ReacquisitionError("no strip was selected: nothing to reacquire within the limits")
    plans = leg_plans(order)
    top = max(p.alt_m for p in plans)
    model = FlightModel.from_camera(camera)
    budget = camera.flight_time_s * (1.0 - cfg.reserve)
    sorties = pack_sorties(list(plans), np.zeros(2), top, model, NoFlyRouter([]), budget)
    legs: list[Leg] = []
    out: list[Sortie] = []
    for s_idx, sp in enumerate(sorties):
        first = len(legs)
        for plan in sp.legs:
            if not isinstance(plan, ReacqLegPlan):
                raise ReacquisitionError("internal: a packed leg lost its altitude")
            legs.append(to_leg(frame, len(legs), plan, plan.alt_m, plan.spacing_m, interval_mode,
                               kind="reacquisition"))
        out.append(_sortie(frame, s_idx, sp, first, len(legs), len(sorties), top, camera))
    settings = PlanSettings(
        altitude_m=round(top, 6), front_overlap=cfg.front_overlap, side_overlap=cfg.side_overlap,
        directions=tuple(dict.fromkeys(p.direction for p in plans)), oblique_pitch_deg=cfg.oblique_pitch_deg,
        reserve=cfg.reserve, capture_mode="interval" if interval_mode else "distance",
    )
    area_gj, area_m2 = _area(plans, targets_xy, frame)
    summary = MissionSummary(
        image_count=sum(leg.photo_count for leg in legs),
        path_length_m=round(sum(s.path_length_m for s in out), 3),
        flight_time_s=round(sum(s.flight_time_s for s in out), 3), sortie_count=len(out),
        area_m2=round(area_m2, 3), directions=tuple(_direction_summaries(plans, legs, camera)),
    )
    return Mission(home=home, frame=frame, area=area_gj, camera=camera, settings=settings, legs=tuple(legs),
                   sorties=tuple(out), summary=summary, name="reacquisition")


def _sortie(frame: LocalFrame, s_idx: int, sp: SortiePlan, first: int, last: int, n: int, alt: float,
            camera: Camera) -> Sortie:
    def detour(points: list[np.ndarray], heading: float = 0.0) -> tuple:
        return tuple(to_waypoint(frame, p, alt, camera.max_speed_m_s, heading, -90.0) for p in points)

    return Sortie(
        index=s_idx, leg_indices=tuple(range(first, last)),
        approach_paths=tuple(detour(a, lp.heading_deg) for a, lp in zip(sp.approaches, sp.legs, strict=True)),
        return_path=detour(sp.return_path), image_count=sum(len(lp.photos_xy) for lp in sp.legs),
        path_length_m=round(sp.path_length_m, 3), flight_time_s=round(sp.flight_time_s, 3),
        battery_fraction=round(sp.flight_time_s / camera.flight_time_s, 6),
        resume_leg=last if s_idx + 1 < n else None,
    )


def _direction_summaries(plans: list[ReacqLegPlan], legs: list[Leg], camera: Camera) -> list[DirectionSummary]:
    out = []
    for d in dict.fromkeys(p.direction for p in plans):
        mine = [p for p in plans if p.direction == d]
        p0 = mine[0]
        fp = compute_footprint(camera, p0.alt_m, p0.gimbal_pitch_deg, p0.look_azimuth_deg)
        out.append(DirectionSummary(
            direction=d, look_azimuth_deg=round(p0.look_azimuth_deg, 6), gimbal_pitch_deg=p0.gimbal_pitch_deg,
            grid_angle_deg=round((p0.heading_deg + (0.0 if p0.gimbal_pitch_deg <= -89.999 else 90.0)) % 180.0, 6),
            strip_spacing_m=0.0, photo_spacing_m=round(p0.spacing_m, 6), speed_m_s=round(p0.speed_m_s, 6),
            speed_limit_reason=p0.speed_reason, gsd_cm_px=round(fp.gsd_cm_px, 6),
            footprint_m=(round(fp.chord_m(p0.heading_deg + 90.0), 6), round(fp.chord_m(p0.heading_deg), 6)),
            strip_count=sum(1 for leg in legs if leg.direction == d),
            image_count=sum(leg.photo_count for leg in legs if leg.direction == d),
        ))
    return out


def _area(plans: list[ReacqLegPlan], targets_xy: np.ndarray, frame: LocalFrame) -> tuple[dict, float]:
    """Convex hull of strips and targets, grown by 10 m, as WGS84 GeoJSON (and its area in m²)."""
    pts = np.vstack([*(p.photos_xy for p in plans), targets_xy.reshape(-1, 2)])
    hull = MultiPoint([tuple(p) for p in pts]).convex_hull.buffer(10.0, quad_segs=4)
    geo = shapely.transform(hull, frame.to_wgs84_array)
    gj = mapping(geo)
    area = float(hull.area) if math.isfinite(hull.area) else 0.0
    return {"type": gj["type"], "coordinates": json_lists(gj["coordinates"])}, area

