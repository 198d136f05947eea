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
    """Azimuth of the leg's flight line (entry → exit), or its direction's grid angle for a one-photo leg."""
    a, b = (np.array(mission.frame.to_local(w.lon_deg, w.lat_deg)) for w in (leg.waypoints[0], leg.waypoints[-1]))
    d = b - a
    if np.hypot(*d) > 1e-3:
        return math.degrees(math.atan2(d[0], d[1])) % 360.0
    for s in mission.summary.directions:
        if s.direction == leg.direction:
            return s.grid_angle_deg
    return leg.look_azimuth_deg


def footprint_extent_m(camera: Camera, alt_m: float, pitch_deg: float, heading_deg: float,
                       track_deg: float) -> tuple[float, float]:
    """(along-track, across-track) footprint extent as the planner measures it, for the given attitude."""
    return _extent(camera, round(alt_m, 1), round(pitch_deg, 1), round(heading_deg % 360.0, 1), round(track_deg, 1))


@lru_cache(maxsize=4096)
def _extent(camera: Camera, alt_m: float, pitch_deg: float, heading_deg: float, track_deg: float) -> tuple[float, float]:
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
    shots = [s for leg in legs for s in by_leg.get(leg.index, [])]
    ref = _median_attitude(shots, legs[0])
    along_m, across_m = footprint_extent_m(cam, *ref, track)
    gaps: list[float] = []
    for leg in legs:
        leg_shots = by_leg.get(leg.index, [])
        if len(leg_shots) >= 2:
            pos = np.sort(np.array([[s.x_m, s.y_m] for s in leg_shots]) @ along_u)
            gaps += list(np.diff(pos))
        elif leg.photo_count >= 2:  # the leg was planned with photos but flown without two: all of it is a gap
            gaps.append(leg.length_m)
    lines = _line_offsets(legs, by_leg, across_u, 0.1 * across_m)
    line_gaps = np.diff(lines) if len(lines) >= 2 else np.array([])
    return DirectionOverlap(
        direction=name, legs_flown=len(legs), photos_taken=len(shots),
        front_overlap_requested=settings.front_overlap,
        front_overlap_min=_overlap(max(gaps), along_m) if gaps else None,
        front_overlap_median=_overlap(float(np.median(gaps)), along_m) if gaps else None,
        photo_spacing_max_m=round(max(gaps), 4) if gaps else None, footprint_along_m=round(along_m, 4),
        side_overlap_requested=settings.side_overlap,
        side_overlap_min=_overlap(float(line_gaps.max()), across_m) if line_gaps.size else None,
        strip_spacing_max_m=round(float(line_gaps.max()), 4) if line_gaps.size else None,
        footprint_across_m=round(across_m, 4), lines=len(lines),
    )


def _median_attitude(shots: list[Shot], leg: Leg) -> tuple[float, float, float]:
    if not shots:
        w = leg.waypoints[0]
        return w.alt_rel_m, leg.gimbal_pitch_deg, w.heading_deg
    heading = math.degrees(np.angle(np.mean(np.exp(1j * np.radians([s.heading_deg for s in shots])))))
    return (float(np.median([s.alt_m for s in shots])), float(np.median([s.gimbal_pitch_deg for s in shots])),
            heading % 360.0)


def _line_offsets(legs: list[Leg], by_leg: dict[int, list[Shot]], across_u: np.ndarray, merge_m: float) -> list[float]:
    """Across-track positions of the flown lines; legs on one line (split pieces) merge."""
    offsets = sorted(float(np.mean(np.array([[s.x_m, s.y_m] for s in by_leg[leg.index]]) @ across_u))
                     for leg in legs if by_leg.get(leg.index))
    lines: list[list[float]] = []
    for c in offsets:
        if lines and c - lines[-1][-1] <= merge_m:
            lines[-1].append(c)
        else:
            lines.append([c])
    return [float(np.mean(group)) for group in lines]


def _overlap(gap_m: float, extent_m: float) -> float:
    return round(1.0 - gap_m / extent_m, 6)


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


def max_path_deviation_m(mission: Mission, flight: SortieFlight) -> float:
    """Largest horizontal distance of any flown sample from the planned sortie path."""
    if not flight.rows:
        return 0.0
    path = planned_path_local(mission, flight.sortie_index)
    line = shapely.LineString(path) if len(path) >= 2 else shapely.Point(path[0])
    xy = mission.frame.to_local_array(np.array([[r.lon_deg, r.lat_deg] for r in flight.rows]))
    return round(float(np.max(shapely.distance(shapely.points(xy), line))), 4)
