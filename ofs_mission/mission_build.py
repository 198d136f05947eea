"""Turn planned directions and packed sorties (local metres) into the serialisable ``Mission``."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from ofs_mission.geo.area import SurveyArea
from ofs_mission.geo.camera import Camera
from ofs_mission.geo.frame import LocalFrame
from ofs_mission.mission import (
    CaptureAction,
    DirectionSummary,
    Home,
    Leg,
    Mission,
    MissionSummary,
    Sortie,
    Waypoint,
)
from ofs_mission.settings import PlanSettings
from ofs_mission.sorties import LegPlan, SortiePlan

if TYPE_CHECKING:
    from ofs_mission.survey import DirectionPlan

COORD_DECIMALS = 9  # 1e-9° ≈ 0.1 mm


def to_waypoint(
    frame: LocalFrame, xy: np.ndarray, alt_m: float, speed: float, heading: float, pitch: float
) -> Waypoint:
    lon, lat = frame.to_wgs84(float(xy[0]), float(xy[1]))
    return Waypoint(
        lat_deg=round(float(lat), COORD_DECIMALS), lon_deg=round(float(lon), COORD_DECIMALS),
        alt_rel_m=float(alt_m), speed_m_s=round(float(speed), 6), heading_deg=round(float(heading), 6),
        gimbal_pitch_deg=float(pitch),
    )


def to_leg(frame: LocalFrame, index: int, plan: LegPlan, alt_m: float, spacing_m: float, interval_mode: bool,
           kind: str = "survey") -> Leg:
    """A ``Leg`` from a local-frame ``LegPlan``: entry/exit waypoints and photo positions in WGS84."""
    wp = [to_waypoint(frame, p, alt_m, plan.speed_m_s, plan.heading_deg, plan.gimbal_pitch_deg)
          for p in (plan.start_xy, plan.end_xy)]
    lonlat = frame.to_wgs84_array(plan.photos_xy)
    photos = tuple((round(float(lat), COORD_DECIMALS), round(float(lon), COORD_DECIMALS)) for lon, lat in lonlat)
    return Leg(
        index=index, direction=plan.direction, look_azimuth_deg=round(plan.look_azimuth_deg, 6),
        gimbal_pitch_deg=plan.gimbal_pitch_deg, speed_m_s=wp[0].speed_m_s, length_m=round(plan.length_m, 4),
        waypoints=tuple(wp),
        capture=CaptureAction(
            mode="interval" if interval_mode else "distance", distance_m=round(spacing_m, 6),
            interval_s=round(spacing_m / plan.speed_m_s, 6),
        ),
        photos=photos, kind=kind,
    )


def build_mission(
    area: SurveyArea, camera: Camera, settings: PlanSettings, home: Home,
    plans: list[DirectionPlan], sorties: list[SortiePlan], interval_mode: bool,
) -> Mission:
    spacing = {p.direction: p.layout.photo_spacing_m for p in plans}
    frame, alt = area.frame, settings.altitude_m
    legs: list[Leg] = []
    out_sorties: list[Sortie] = []
    for s_idx, sp in enumerate(sorties):
        first = len(legs)
        for plan in sp.legs:
            legs.append(to_leg(frame, len(legs), plan, alt, spacing[plan.direction], interval_mode))
        out_sorties.append(Sortie(
            index=s_idx,
            leg_indices=tuple(range(first, len(legs))),
            approach_paths=tuple(
                _detour(frame, a, settings, camera, lp.heading_deg)
                for a, lp in zip(sp.approaches, sp.legs, strict=True)
            ),
            return_path=_detour(frame, sp.return_path, settings, camera, 0.0),
            image_count=sum(len(lp.photos_xy) for lp in sp.legs),
            path_length_m=round(sp.path_length_m, 3),
            flight_time_s=round(sp.flight_time_s, 3),
            battery_fraction=round(max(sp.flight_time_s / camera.flight_time_s,
                                       sp.energy_j / 3600.0 / camera.battery_wh), 6),
            resume_leg=len(legs) if s_idx + 1 < len(sorties) else None,
            energy_wh=round(sp.energy_j / 3600.0, 4),
        ))
    summary = MissionSummary(
        image_count=sum(leg.photo_count for leg in legs),
        path_length_m=round(sum(s.path_length_m for s in out_sorties), 3),
        flight_time_s=round(sum(s.flight_time_s for s in out_sorties), 3),
        sortie_count=len(out_sorties),
        area_m2=round(area.area_m2, 3),
        directions=tuple(_direction_summary(p, legs) for p in plans),
    )
    return Mission(
        home=home, frame=frame, area=area.to_geojson(), camera=camera, settings=settings,
        legs=tuple(legs), sorties=tuple(out_sorties), summary=summary,
    )


def _detour(frame: LocalFrame, points: list[np.ndarray], settings: PlanSettings, camera: Camera,
            heading: float) -> tuple[Waypoint, ...]:
    """Transit waypoints (no photos) at survey altitude and transit speed."""
    speed = min(settings.transit_speed_m_s or camera.max_speed_m_s, camera.max_speed_m_s)  # as FlightModel does
    return tuple(to_waypoint(frame, p, settings.altitude_m, speed, heading, settings.nadir_pitch_deg) for p in points)


def _direction_summary(plan: DirectionPlan, legs: list[Leg]) -> DirectionSummary:
    mine = [leg for leg in legs if leg.direction == plan.direction]
    lay = plan.layout
    return DirectionSummary(
        direction=plan.direction, look_azimuth_deg=round(plan.look_azimuth_deg, 6),
        gimbal_pitch_deg=plan.gimbal_pitch_deg, grid_angle_deg=round(lay.grid_angle_deg, 6),
        strip_spacing_m=round(lay.strip_spacing_m, 6), photo_spacing_m=round(lay.photo_spacing_m, 6),
        speed_m_s=round(plan.speed_m_s, 6), speed_limit_reason=plan.speed_limit_reason,
        gsd_cm_px=round(plan.footprint.gsd_cm_px, 6),
        footprint_m=(round(lay.footprint_across_m, 6), round(lay.footprint_along_m, 6)),
        strip_count=len(plan.legs), image_count=sum(leg.photo_count for leg in mine),
    )
