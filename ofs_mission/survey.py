"""``plan_survey(area, camera, settings) -> Mission``: the multidirectional oblique survey planner."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import shapely
from shapely.geometry import Polygon
from shapely.geometry.base import BaseGeometry

from ofs_mission.errors import PlanningError
from ofs_mission.flight_time import FlightModel
from ofs_mission.geo.area import SurveyArea
from ofs_mission.geo.camera import Camera
from ofs_mission.geo.footprint import Footprint, compute_footprint
from ofs_mission.geo.routing import NoFlyRouter
from ofs_mission.geo.strips import StripLayout, auto_grid_angle, boustrophedon, layout_strips, strip_layout
from ofs_mission.mission import Home, Mission
from ofs_mission.mission_build import build_mission
from ofs_mission.power import PowerModel
from ofs_mission.settings import PlanLimits, PlanSettings, direction_azimuth
from ofs_mission.sorties import LegPlan, pack_sorties


@dataclass(frozen=True)
class DirectionPlan:
    """One view direction's geometry, speed and strips in flight order."""

    direction: str
    look_azimuth_deg: float
    gimbal_pitch_deg: float
    footprint: Footprint
    layout: StripLayout
    speed_m_s: float
    speed_limit_reason: str
    legs: list[LegPlan]


CAPTURE_SPEED_MARGIN = 0.02  # distance triggers: PX4 SIH flies ≈ 1 % over the commanded speed (px4-sitl README)


def choose_speed(camera: Camera, photo_spacing_m: float, user_speed: float | None,
                 margin: float = 0.0) -> tuple[float, str]:
    """``v = min(v_user, v_max_camera, s_photo / (T_min·(1 + margin)))`` and which of the three binds.

    ``margin`` (the planner passes ``CAPTURE_SPEED_MARGIN`` for distance triggers) keeps the paper's
    ``v ≤ s_photo / T_min`` when the vehicle flies a little fast: a distance trigger then still fires ≥ T_min
    apart (PX4 SIH at exactly s_photo / T_min triggered every 1.97 s). Timed shots need none.
    """
    limits = {"max_speed": camera.max_speed_m_s}
    if camera.min_capture_interval_s > 0:
        limits["capture_interval"] = photo_spacing_m / (camera.min_capture_interval_s * (1.0 + margin))
    if user_speed is not None:
        limits["user"] = user_speed
    reason = min(limits, key=lambda k: (limits[k], k != "user"))
    return limits[reason], reason


def capture_mode_for(camera: Camera, settings: PlanSettings) -> str:
    """Timed shooting for DJI consumer apps (they ignore distance triggers), distance for MAVLink."""
    if settings.capture_mode:
        return settings.capture_mode
    return "interval" if camera.sdk.startswith("msdk") else "distance"


def direction_geometry(camera: Camera, settings: PlanSettings, direction: str, grid_angle_deg: float,
                       interval_mode: bool) -> tuple[float, float, Footprint, StripLayout, float, str]:
    """(look azimuth, pitch, footprint, spacings, speed, speed reason) of one direction: no strips yet."""
    look = direction_azimuth(direction)
    pitch = settings.nadir_pitch_deg if look is None else settings.oblique_pitch_deg
    look_az = grid_angle_deg if look is None else float(look)
    fp = compute_footprint(camera, settings.altitude_m, pitch, look_az)
    layout = strip_layout(fp, grid_angle_deg, settings.front_overlap, settings.side_overlap)
    if layout.photo_spacing_m <= 0.05 or layout.strip_spacing_m <= 0.05:
        raise PlanningError(f"{direction}: overlaps leave no spacing between photos or strips")
    # timed shots fire by the clock, so a fast vehicle widens the spacing but never shortens the interval: no margin
    speed, reason = choose_speed(camera, layout.photo_spacing_m, settings.speed_m_s, 0.0 if interval_mode else
                                 CAPTURE_SPEED_MARGIN)
    if interval_mode:  # DJI timed shots take whole seconds: slow down so v·T stays s_photo
        rounded = layout.photo_spacing_m / math.ceil(layout.photo_spacing_m / speed - 1e-9)
        speed, reason = (rounded, "whole_second_interval") if rounded < speed - 1e-9 else (speed, reason)
    return look_az, pitch, fp, layout, speed, reason


def estimate_size(area: SurveyArea, camera: Camera, settings: PlanSettings, grid_angle_deg: float,
                  interval_mode: bool) -> tuple[int, int]:
    """Lower bounds on (photos, sorties) of the plan, from spacings alone, before any strip is laid out.

    Every direction's strips sweep at least the area itself: photos ≥ area / (strip × photo
    spacing), and survey time ≥ area / strip spacing / leg speed (transits and margins excluded).
    On the bundled blocks the plan has 1.2–2× these counts, so a cap refuses only what is surely over.
    """
    photos, seconds = 0.0, 0.0
    for direction in settings.directions:
        _, _, _, layout, speed, _ = direction_geometry(camera, settings, direction, grid_angle_deg, interval_mode)
        photos += area.area_m2 / (layout.strip_spacing_m * layout.photo_spacing_m)
        seconds += area.area_m2 / layout.strip_spacing_m / speed
    usable_s = camera.flight_time_s * (1.0 - settings.reserve)
    return math.floor(photos), max(1, math.ceil(seconds / usable_s - 1e-9))


def check_limits(photos: int, sorties: int, limits: PlanLimits, estimated: bool) -> None:
    """``PlanningError`` when the plan's photo or sortie count is over its cap (with the flag that raises it)."""
    least = "at least " if estimated else ""
    if photos > limits.max_photos:
        raise PlanningError(f"the plan would take {least}{photos:,} photos, more than the {limits.max_photos:,} limit: "
                            "raise the altitude, lower the overlaps or split the area (or pass --max-photos)")
    if sorties > limits.max_sorties:
        raise PlanningError(f"the plan needs {least}{sorties:,} sorties, more than the {limits.max_sorties:,} limit: "
                            "raise the speed or the altitude, or split the area (or pass --max-sorties)")


def plan_direction(
    area: SurveyArea, camera: Camera, settings: PlanSettings, direction: str, grid_angle_deg: float,
    no_fly: BaseGeometry | None, start_xy: np.ndarray, interval_mode: bool,
) -> DirectionPlan:
    """Footprint → spacings → speed → strips in boustrophedon order starting near ``start_xy``."""
    look_az, pitch, fp, layout, speed, reason = direction_geometry(camera, settings, direction, grid_angle_deg,
                                                                   interval_mode)
    nadir = direction_azimuth(direction) is None
    lines = layout_strips(area.planning_polygon, layout, fp, no_fly)
    strips = boustrophedon(lines, start_xy)
    legs = [
        LegPlan(
            direction=direction,
            look_azimuth_deg=look_az,
            gimbal_pitch_deg=pitch,
            heading_deg=_track_heading(s.start_xy, s.end_xy, grid_angle_deg) if nadir else look_az,
            speed_m_s=speed,
            start_xy=s.start_xy,
            end_xy=s.end_xy,
            photos_xy=s.photos_xy,
        )
        for s in strips
    ]
    return DirectionPlan(direction, look_az, pitch, fp, layout, speed, reason, legs)


def plan_survey(
    area: SurveyArea, camera: Camera, settings: PlanSettings, home: Home | None = None,
    limits: PlanLimits | None = None,
) -> Mission:
    """Plan every requested direction over ``area`` and split the result into battery sorties.

    ``limits`` caps photos and sorties: checked on an estimate before the work, and on the result.
    """
    limits = limits or PlanLimits()
    grid = settings.grid_angle_deg if settings.grid_angle_deg is not None else auto_grid_angle(area.planning_polygon)
    interval_mode = capture_mode_for(camera, settings) == "interval"
    check_limits(*estimate_size(area, camera, settings, grid, interval_mode), limits, estimated=True)
    home = home or _default_home(area)
    home_xy = np.array(area.frame.to_local(home.lon_deg, home.lat_deg))
    zones = _no_fly_zones(area, settings.keepout_m)
    no_fly = shapely.union_all(zones) if zones else None
    plans, pos = [], home_xy
    for direction in settings.directions:
        plan = plan_direction(area, camera, settings, direction, grid, no_fly, pos, interval_mode)
        if plan.legs:
            pos = plan.legs[-1].end_xy
        plans.append(plan)
    model = FlightModel.from_camera(camera, settings.transit_speed_m_s)
    router = NoFlyRouter(zones)
    usable = 1.0 - settings.reserve
    all_legs = [leg for p in plans for leg in p.legs]
    sorties = pack_sorties(all_legs, home_xy, settings.altitude_m, model, router, camera.flight_time_s * usable,
                           PowerModel.from_camera(camera), camera.battery_wh * 3600.0 * usable)
    check_limits(sum(len(leg.photos_xy) for leg in all_legs), len(sorties), limits, estimated=False)
    return build_mission(area, camera, settings, home, plans, sorties, interval_mode)


def _default_home(area: SurveyArea) -> Home:
    """Without ``--home``: the point of the area boundary nearest its centre (a reachable take-off spot)."""
    poly = area.polygon_local
    boundary = poly.exterior if hasattr(poly, "exterior") else poly.convex_hull.exterior
    p = boundary.interpolate(boundary.project(poly.centroid))
    lon, lat = area.frame.to_wgs84(p.x, p.y)
    return Home(lat_deg=round(float(lat), 9), lon_deg=round(float(lon), 9))


def _no_fly_zones(area: SurveyArea, keepout_m: float) -> list[Polygon]:
    """The area's holes grown by the keep-out buffer: strips are cut out of them and transits go around."""
    return [shapely.buffer(h, keepout_m) if keepout_m else h for h in area.holes_local]


def _track_heading(a: np.ndarray, b: np.ndarray, fallback: float) -> float:
    d = b - a
    if np.hypot(*d) < 1e-9:
        return fallback
    return round(math.degrees(math.atan2(d[0], d[1])) % 360.0, 9)
