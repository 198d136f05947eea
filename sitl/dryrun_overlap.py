"""Realised overlap, capture-position error and path deviation, from the photos a dry run actually took.

Front overlap along a leg is ``1 − gap / L_along`` for each gap between consecutive photos (projected
on the track), side overlap between adjacent flight lines of one direction is ``1 − gap / L_across``
with the gap between the lines' mean across-track positions. ``L_along`` and ``L_across`` come from the
footprint model at the photos' actual height, gimbal pitch and heading, measured exactly as the planner
measures them (``geo.strips.strip_layout``), so a perfectly flown plan realises exactly the requested
overlap and every shortfall is the flight's.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
import shapely

from ofs_mission.geo.camera import Camera
from ofs_mission.geo.footprint import compute_footprint
from ofs_mission.geo.strips import strip_layout, track_axes
from ofs_mission.mission import Leg, Mission
from ofs_mission.sitl.flightlog import Shot, SortieFlight


@dataclass(frozen=True, kw_only=True)
class DirectionOverlap:
    """Requested vs realised overlap of one view direction over the flown sorties."""

    direction: str
    legs_flown: int
    photos_taken: int
    front_overlap_requested: float
    front_overlap_min: float | None  # worst gap on any leg; None without two photos on one leg
    front_overlap_median: float | None
    photo_spacing_max_m: float | None
    footprint_along_m: float
    side_overlap_requested: float
    side_overlap_min: float | None  # worst gap between adjacent lines; None with fewer than two lines
    strip_spacing_max_m: float | None
    footprint_across_m: float
    lines: int


def track_azimuth_deg(mission: Mission, leg: Leg) -> float:
    """Azimuth of the leg's flight line: its direction's grid angle as the planner used it (so footprint
    extents are measured on the very same axes), else the entry → exit azimuth modulo 180°."""
    for s in mission.summary.directions:
        if s.direction == leg.direction:
            return s.grid_angle_deg
    a, b = (np.array(mission.frame.to_local(w.lon_deg, w.lat_deg)) for w in (leg.waypoints[0], leg.waypoints[-1]))
    d = b - a
    if np.hypot(*d) > 1e-3:
        return math.degrees(math.atan2(d[0], d[1])) % 180.0
    return leg.look_azimuth_deg % 180.0


def footprint_extent_m(camera: Camera, alt_m: float, pitch_deg: float, heading_deg: float,
                       track_deg: float) -> tuple[float, float]:
    """(along-track, across-track) footprint extent as the planner measures it, for the given attitude."""
    return _extent(camera, round(alt_m, 1), round(pitch_deg, 1), round(heading_deg % 360.0, 1), track_deg)


@lru_cache(maxsize=4096)
def _extent(camera: Camera, alt_m: float, pitch_deg: float, heading_deg: float,
            track_deg: float) -> tuple[float, float]:
    fp = compute_footprint(camera, max(alt_m, 0.1), pitch_deg, heading_deg)
    layout = strip_layout(fp, track_deg, 0.0, 0.0)
    return layout.footprint_along_m, layout.footprint_across_m


def shots_by_leg(flights: list[SortieFlight]) -> dict[int, list[Shot]]:
    """Taken photos grouped by mission leg, in time order."""
    out: dict[int, list[Shot]] = {}
    for flight in flights:
        for shot in flight.taken:
            if shot.leg_index >= 0:
                out.setdefault(shot.leg_index, []).append(shot)
    return {k: sorted(v, key=lambda s: s.time_s) for k, v in out.items()}


def direction_overlaps(mission: Mission, flights: list[SortieFlight]) -> list[DirectionOverlap]:
    """Realised front and side overlap per view direction, in the mission's direction order."""
    by_leg = shots_by_leg(flights)
    flown = sorted({i for f in flights for i in mission.sorties[f.sortie_index].leg_indices})
    directions: dict[str, list[Leg]] = {}
    for i in flown:
        directions.setdefault(mission.legs[i].direction, []).append(mission.legs[i])
    return [_direction(mission, name, legs, by_leg) for name, legs in directions.items()]


def _direction(mission: Mission, name: str, legs: list[Leg], by_leg: dict[int, list[Shot]]) -> DirectionOverlap:
    cam, settings = mission.camera, mission.settings
    track = track_azimuth_deg(mission, legs[0])
    along_u, across_u = track_axes(track)
    extent = {leg.index: footprint_extent_m(cam, *_median_attitude(by_leg.get(leg.index, []), leg), track)
              for leg in legs}
    gaps: list[float] = []
    fronts: list[float] = []
    for leg in legs:
        leg_shots = by_leg.get(leg.index, [])
        if len(leg_shots) >= 2:
            leg_gaps = list(np.diff(np.sort(np.array([[s.x_m, s.y_m] for s in leg_shots]) @ along_u)))
        elif leg.photo_count >= 2:  # planned with photos but flown without two: the whole leg is a gap
            leg_gaps = [leg.length_m]
        else:
            continue
        gaps += leg_gaps
        fronts += [1.0 - g / extent[leg.index][0] for g in leg_gaps]
    lines = _lines(legs, by_leg, across_u, extent)
    pairs = list(zip(lines[:-1], lines[1:], strict=True))
    sides = [1.0 - (b[0] - a[0]) / ((a[1] + b[1]) / 2.0) for a, b in pairs]
    line_gaps = [b[0] - a[0] for a, b in pairs]
    return DirectionOverlap(
        direction=name, legs_flown=len(legs), photos_taken=sum(len(by_leg.get(leg.index, [])) for leg in legs),
        front_overlap_requested=settings.front_overlap,
        front_overlap_min=round(float(min(fronts)), 6) if fronts else None,
        front_overlap_median=round(float(np.median(fronts)), 6) if fronts else None,
        photo_spacing_max_m=round(float(max(gaps)), 4) if gaps else None,
        footprint_along_m=round(float(np.median([e[0] for e in extent.values()])), 4),
        side_overlap_requested=settings.side_overlap,
        side_overlap_min=round(float(min(sides)), 6) if sides else None,
        strip_spacing_max_m=round(float(max(line_gaps)), 4) if line_gaps else None,
        footprint_across_m=round(float(np.median([e[1] for e in extent.values()])), 4), lines=len(lines),
    )


def _median_attitude(shots: list[Shot], leg: Leg) -> tuple[float, float, float]:
    """Median height, gimbal pitch and (circular) mean heading of a leg's photos; the plan's without photos."""
    if not shots:
        w = leg.waypoints[0]
        return w.alt_rel_m, leg.gimbal_pitch_deg, w.heading_deg
    heading = math.degrees(np.angle(np.mean(np.exp(1j * np.radians([s.heading_deg for s in shots])))))
    return (float(np.median([s.alt_m for s in shots])), float(np.median([s.gimbal_pitch_deg for s in shots])),
            heading % 360.0)


def _lines(legs: list[Leg], by_leg: dict[int, list[Shot]], across_u: np.ndarray,
           extent: dict[int, tuple[float, float]]) -> list[tuple[float, float]]:
    """(across-track position, across-track footprint extent) of each flown line, in across order; legs on
    one line (pieces split by a no-fly zone or a sortie boundary) merge."""
    offsets = sorted((float(np.mean(np.array([[s.x_m, s.y_m] for s in by_leg[leg.index]]) @ across_u)),
                      extent[leg.index][1]) for leg in legs if by_leg.get(leg.index))
    groups: list[list[tuple[float, float]]] = []
    for c, width in offsets:
        if groups and c - groups[-1][-1][0] <= 0.1 * width:
            groups[-1].append((c, width))
        else:
            groups.append([(c, width)])
    return [(float(np.mean([c for c, _ in g])), float(np.mean([w for _, w in g]))) for g in groups]


def position_errors_m(mission: Mission, flight: SortieFlight) -> tuple[float | None, float | None, int]:
    """(median, max) distance from each planned photo to the nearest photo taken on its leg, and how many
    planned photos had no photo at all on their leg."""
    by_leg = shots_by_leg([flight])
    errors: list[float] = []
    uncovered = 0
    for i in mission.sorties[flight.sortie_index].leg_indices:
        leg = mission.legs[i]
        planned = mission.frame.to_local_array(np.array([[lon, lat] for lat, lon in leg.photos]))
        taken = np.array([[s.x_m, s.y_m] for s in by_leg.get(i, [])])
        if not len(taken):
            uncovered += len(planned)
            continue
        dist = np.linalg.norm(planned[:, None, :] - taken[None, :, :], axis=2).min(axis=1)
        errors += list(dist)
    if not errors:
        return None, None, uncovered
    return round(float(np.median(errors)), 4), round(float(np.max(errors)), 4), uncovered


def planned_path_local(mission: Mission, sortie_index: int) -> np.ndarray:
    """(N, 2) horizontal polyline of the planned sortie: home, detours, legs, return, home."""
    frame, sortie = mission.frame, mission.sorties[sortie_index]
    home = frame.to_local(mission.home.lon_deg, mission.home.lat_deg)
    points = [home]
    for leg_index, approach in zip(sortie.leg_indices, sortie.approach_paths, strict=True):
        for w in (*approach, *mission.legs[leg_index].waypoints):
            points.append(frame.to_local(w.lon_deg, w.lat_deg))
    points += [frame.to_local(w.lon_deg, w.lat_deg) for w in sortie.return_path]
    points.append(home)
    return np.array(points, dtype=float)


def flown_xyz_m(mission: Mission, flight: SortieFlight) -> np.ndarray:
    """(N, 3) local x, y and height above home of every flight-log row."""
    if not flight.rows:
        return np.zeros((0, 3))
    xy = mission.frame.to_local_array(np.array([[r.lon_deg, r.lat_deg] for r in flight.rows]))
    return np.column_stack([xy, [r.alt_m for r in flight.rows]])


def max_path_deviation_m(mission: Mission, sortie_index: int, flown_xyz: np.ndarray) -> float:
    """Largest horizontal distance of any flown sample (``flown_xyz_m``) from the planned sortie path."""
    if not len(flown_xyz):
        return 0.0
    path = planned_path_local(mission, sortie_index)
    line = shapely.LineString(path) if len(path) >= 2 else shapely.Point(path[0])
    return round(float(np.max(shapely.distance(shapely.points(flown_xyz[:, :2]), line))), 4)
