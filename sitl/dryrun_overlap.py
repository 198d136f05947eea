"""Realised overlap, capture-position error and path deviation, from the photos a dry run actually took.

Overlap is measured on real footprint polygons (``geo.footprint.compute_footprint`` at each photo's
flown position, height, gimbal pitch and heading), not with the planner's spacing rule: front overlap
along a leg between consecutive photos, side overlap of each photo with the neighbouring flight line's
swath, both as the shared share of cuts through the optical-axis ground point (``geo.overlap``). A plan
flown exactly realises the request at nadir and at least the request for obliques; every shortfall is
the flight's.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
import shapely

from ofs_mission.geo.camera import Camera
from ofs_mission.geo.footprint import Footprint, compute_footprint
from ofs_mission.geo.overlap import GroundShot, cut_interval, front_overlaps, side_overlaps
from ofs_mission.geo.strips import track_axes
from ofs_mission.mission import Leg, Mission
from ofs_mission.sitl.flightlog import Shot, SortieFlight


@dataclass(frozen=True, kw_only=True)
class DirectionOverlap:
    """Requested vs realised overlap of one view direction over the flown sorties."""

    direction: str
    legs_flown: int
    photos_taken: int
    front_overlap_requested: float
    front_overlap_min: float | None  # worst pair on any leg; None without two photos on one leg
    front_overlap_median: float | None
    photo_spacing_max_m: float | None
    footprint_along_m: float  # median along-track cut through the optical axis
    side_overlap_requested: float
    side_overlap_min: float | None  # worst photo against a neighbouring line; None with fewer than two lines
    strip_spacing_max_m: float | None
    footprint_across_m: float
    lines: int


def track_azimuth_deg(mission: Mission, leg: Leg) -> float:
    """Azimuth of the leg's flight line: its direction's grid angle as planned, else the entry → exit
    azimuth modulo 180°."""
    for s in mission.summary.directions:
        if s.direction == leg.direction:
            return s.grid_angle_deg
    a, b = (np.array(mission.frame.to_local(w.lon_deg, w.lat_deg)) for w in (leg.waypoints[0], leg.waypoints[-1]))
    d = b - a
    if np.hypot(*d) > 1e-3:
        return math.degrees(math.atan2(d[0], d[1])) % 180.0
    return leg.look_azimuth_deg % 180.0


def ground_shot(camera: Camera, xy: np.ndarray, alt_m: float, pitch_deg: float, heading_deg: float) -> GroundShot:
    """The footprint polygon and optical-axis point of a photo taken at ``xy`` with that attitude."""
    fp = _footprint(camera, round(max(alt_m, 0.1), 3), round(pitch_deg, 3), round(heading_deg % 360.0, 3))
    return GroundShot(polygon=shapely.affinity.translate(fp.polygon, float(xy[0]), float(xy[1])),
                      centre=np.asarray(xy, dtype=float) + fp.centre_m)


@lru_cache(maxsize=4096)
def _footprint(camera: Camera, alt_m: float, pitch_deg: float, heading_deg: float) -> Footprint:
    return compute_footprint(camera, alt_m, pitch_deg, heading_deg)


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
    along_u, across_u = track_axes(track_azimuth_deg(mission, legs[0]))
    ground = {leg.index: _ground_shots(mission, leg, by_leg.get(leg.index, [])) for leg in legs}
    cuts = [_cut_lengths(g, along_u, across_u)
            for leg in legs for g in (ground[leg.index] or [_planned(cam, mission, leg)])]
    gaps: list[float] = []
    fronts: list[float] = []
    for leg in legs:
        shots = sorted(ground[leg.index], key=lambda g: float(g.centre @ along_u))
        if len(shots) >= 2:
            gaps += list(np.diff([g.centre @ along_u for g in shots]))
            fronts += front_overlaps(shots, along_u)
        elif leg.photo_count >= 2:  # planned with photos but flown without two: the whole leg is a gap
            gaps.append(leg.length_m)
            fronts.append(max(0.0, 1.0 - leg.length_m / _cut_lengths(_planned(cam, mission, leg), along_u,
                                                                      across_u)[0]))  # none, never negative
    lines = _lines(legs, ground, across_u)
    sides, line_gaps = [], []
    for a, b in zip(lines[:-1], lines[1:], strict=True):
        pair = side_overlaps(a[1], b[1], along_u, across_u) + side_overlaps(b[1], a[1], along_u, across_u)
        sides += [min(pair)] if pair else []
        line_gaps.append(b[0] - a[0])
    return DirectionOverlap(
        direction=name, legs_flown=len(legs), photos_taken=sum(len(by_leg.get(leg.index, [])) for leg in legs),
        front_overlap_requested=settings.front_overlap,
        front_overlap_min=round(float(min(fronts)), 6) if fronts else None,
        front_overlap_median=round(float(np.median(fronts)), 6) if fronts else None,
        photo_spacing_max_m=round(float(max(gaps)), 4) if gaps else None,
        footprint_along_m=round(float(np.median([c[0] for c in cuts])), 4),
        side_overlap_requested=settings.side_overlap,
        side_overlap_min=round(float(min(sides)), 6) if sides else None,
        strip_spacing_max_m=round(float(max(line_gaps)), 4) if line_gaps else None,
        footprint_across_m=round(float(np.median([c[1] for c in cuts])), 4), lines=len(lines),
    )


def _ground_shots(mission: Mission, leg: Leg, shots: list[Shot]) -> list[GroundShot]:
    return [ground_shot(mission.camera, np.array([s.x_m, s.y_m]), s.alt_m, s.gimbal_pitch_deg, s.heading_deg)
            for s in shots]


def _planned(camera: Camera, mission: Mission, leg: Leg) -> GroundShot:
    """The footprint the plan expects at the leg's entry (for legs flown without photos)."""
    w = leg.waypoints[0]
    return ground_shot(camera, np.array(mission.frame.to_local(w.lon_deg, w.lat_deg)), w.alt_rel_m,
                       leg.gimbal_pitch_deg, w.heading_deg)


def _cut_lengths(g: GroundShot, along: np.ndarray, across: np.ndarray) -> tuple[float, float]:
    """(along-track, across-track) length of the footprint's cuts through its optical-axis point."""
    (a0, a1), (c0, c1) = cut_interval(g.polygon, g.centre, along), cut_interval(g.polygon, g.centre, across)
    return a1 - a0, c1 - c0


def _lines(legs: list[Leg], ground: dict[int, list[GroundShot]],
           across_u: np.ndarray) -> list[tuple[float, list[GroundShot]]]:
    """(across-track position, photos) of each flown line, in across order; legs on one line (pieces split
    by a no-fly zone or a sortie boundary) merge."""
    offsets = sorted(((float(np.mean([g.centre @ across_u for g in ground[leg.index]])), ground[leg.index])
                      for leg in legs if ground[leg.index]), key=lambda t: t[0])
    groups: list[list[tuple[float, list[GroundShot]]]] = []
    for c, shots in offsets:
        width = _cut_lengths(shots[0], across_u, across_u)[1]
        if groups and c - groups[-1][-1][0] <= 0.1 * width:
            groups[-1].append((c, shots))
        else:
            groups.append([(c, shots)])
    return [(float(np.mean([c for c, _ in g])), [s for _, shots in g for s in shots]) for g in groups]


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
