"""Where each image is taken: the mission's planned photo positions, or the photo events of a dry-run log.

A ``Shot`` is the *true* pose of one capture (the renderer uses it; the manifest reports it with
noise). Planned shots get a simple clock (leg length / speed, a pause per turn and per battery
swap); a flight log (rows with ``event == "photo"`` of ``time_s, lat_deg, lon_deg, alt_m,
heading_deg, gimbal_pitch_deg, event``, as ``ofs_mission.sitl.flightlog`` writes it) gives its own
times and poses; ``alt_m`` there is the height above home (an ``alt_rel_m`` column wins if present).
Legs are matched from ``leg`` / ``sortie`` / ``photo_index`` columns when present,
otherwise from the nearest planned photo with a similar view direction.
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from ofs_mission.errors import MissionFormatError
from ofs_mission.geo.frame import LocalFrame
from ofs_mission.mission import Mission

TURN_PAUSE_S = 10.0
BATTERY_SWAP_S = 600.0
FLIGHT_COLUMNS = ("time_s", "lat_deg", "lon_deg", "alt_m", "heading_deg", "gimbal_pitch_deg", "event")


@dataclass(frozen=True, kw_only=True)
class Shot:
    """The true pose and bookkeeping of one capture."""

    time_s: float  # seconds since the mission start
    sortie: int
    leg: int
    photo_index: int | None
    lat_deg: float
    lon_deg: float
    alt_rel_m: float
    heading_deg: float
    gimbal_pitch_deg: float
    velocity_m_s: tuple[float, float, float]  # ENU, for motion blur


def shots_from_mission(mission: Mission) -> list[Shot]:
    """Every planned photo of every sortie in flight order, with an estimated clock."""
    shots: list[Shot] = []
    clock = 0.0
    for sortie in mission.sorties:
        for li in sortie.leg_indices:
            leg = mission.legs[li]
            wp = leg.waypoints[0]
            velocity = _leg_velocity(mission.frame, leg.waypoints[0], leg.waypoints[-1], leg.speed_m_s)
            spacing_s = leg.capture.interval_s if leg.capture.mode == "interval" else (
                leg.capture.distance_m / max(leg.speed_m_s, 1e-6))
            for k, (lat, lon) in enumerate(leg.photos):
                shots.append(Shot(time_s=round(clock + k * spacing_s, 3), sortie=sortie.index, leg=leg.index,
                                  photo_index=k, lat_deg=lat, lon_deg=lon, alt_rel_m=wp.alt_rel_m,
                                  heading_deg=wp.heading_deg, gimbal_pitch_deg=leg.gimbal_pitch_deg,
                                  velocity_m_s=velocity))
            clock += leg.length_m / max(leg.speed_m_s, 1e-6) + TURN_PAUSE_S
        clock += BATTERY_SWAP_S
    return shots


def central_shots(shots: list[Shot], frame: LocalFrame, count: int) -> list[Shot]:
    """The ``count`` shots whose optical axis meets z = 0 nearest the frame origin (L∞), in flight order.

    A compact, well-overlapping subset of a survey (all view directions over the same ground)."""
    from ofs_mission.geo.footprint import camera_axes

    xy = frame.to_local_array(np.array([[s.lon_deg, s.lat_deg] for s in shots], float).reshape(-1, 2))
    ground = np.empty((len(shots), 2))
    for i, s in enumerate(shots):
        f = np.asarray(camera_axes(s.heading_deg, s.gimbal_pitch_deg)[0], float)
        t = s.alt_rel_m / max(-f[2], 1e-3)
        ground[i] = xy[i] + t * f[:2]
    keep = np.sort(np.argsort(np.abs(ground).max(axis=1), kind="stable")[:count])
    return [shots[i] for i in keep]


def shots_from_flight(path: str | Path, mission: Mission) -> list[Shot]:
    """The ``event == "photo"`` rows of a dry-run flight log, matched to the mission's legs."""
    path = Path(path)
    rows = _read_rows(path)
    photos = [r for r in rows if r.get("event", "").strip().lower() == "photo"]
    if not photos:
        raise MissionFormatError(f"{path}: no rows with event == 'photo' (nothing to render)")
    matcher = _LegMatcher(mission)
    shots: list[Shot] = []
    offset = 0.0  # a log whose clock restarts per sortie is made monotonic (file order is flight order)
    for n, row in enumerate(photos):
        try:
            shot = _shot_from_row(row, mission, matcher)
        except (KeyError, ValueError) as exc:
            raise MissionFormatError(f"{path}: photo row {n + 1}: bad value ({exc})") from None
        if shots and shot.time_s + offset < shots[-1].time_s:
            offset = shots[-1].time_s - shot.time_s + BATTERY_SWAP_S
        shots.append(replace(shot, time_s=shot.time_s + offset))
    return shots


def _read_rows(path: Path) -> list[dict[str, str]]:
    try:
        with path.open(newline="", encoding="utf-8") as fh:
            reader = csv.DictReader(fh)
            columns = [c.strip() for c in (reader.fieldnames or [])]
            missing = [c for c in FLIGHT_COLUMNS if c not in columns]
            if missing:
                raise MissionFormatError(
                    f"{path}: not a flight log: missing column(s) {', '.join(missing)} "
                    f"(need {', '.join(FLIGHT_COLUMNS)})")
            return [{(k or "").strip(): (v or "") for k, v in row.items()} for row in reader]
    except FileNotFoundError:
        raise MissionFormatError(f"{path}: no such flight log") from None
    except (UnicodeDecodeError, csv.Error) as exc:
        raise MissionFormatError(f"{path}: not a readable CSV file ({exc})") from None


def _shot_from_row(row: dict[str, str], mission: Mission, matcher: _LegMatcher) -> Shot:
    lat, lon = float(row["lat_deg"]), float(row["lon_deg"])
    if not (-90 <= lat <= 90 and -180 <= lon <= 180):
        raise ValueError(f"lat/lon out of range ({lat}, {lon})")
    alt_rel = float(row["alt_rel_m"]) if row.get("alt_rel_m") else float(row["alt_m"])  # above home
    heading, pitch = float(row["heading_deg"]), float(row["gimbal_pitch_deg"])
    values = [float(row["time_s"]), lat, lon, alt_rel, heading, pitch]
    if not all(math.isfinite(v) for v in values):
        raise ValueError("non-finite number")
    if row.get("leg"):
        leg_index = int(float(row["leg"]))
        if not 0 <= leg_index < len(mission.legs):
            raise ValueError(f"leg {leg_index} is not in the mission")
        photo = int(float(row["photo_index"])) if row.get("photo_index") else None
    else:
        leg_index, photo = matcher.match(lat, lon, heading, pitch)
    sortie = int(float(row["sortie"])) if row.get("sortie") else matcher.sortie_of[leg_index]
    leg = mission.legs[leg_index]
    speed = float(row["speed_m_s"]) if row.get("speed_m_s") else leg.speed_m_s
    velocity = _leg_velocity(mission.frame, leg.waypoints[0], leg.waypoints[-1], speed)
    return Shot(time_s=values[0], sortie=sortie, leg=leg_index, photo_index=photo, lat_deg=lat, lon_deg=lon,
                alt_rel_m=alt_rel, heading_deg=heading, gimbal_pitch_deg=pitch, velocity_m_s=velocity)


class _LegMatcher:
    """Nearest planned photo in (x, y, view direction) space."""

    def __init__(self, mission: Mission) -> None:
        from scipy.spatial import cKDTree

        feats, keys = [], []
        for leg in mission.legs:
            if not leg.photos:
                continue
            xy = mission.frame.to_local_array(np.array([[lon, lat] for lat, lon in leg.photos]))
            view = _view_features(leg.waypoints[0].heading_deg, leg.gimbal_pitch_deg)
            feats.append(np.hstack([xy, np.broadcast_to(view, (len(xy), 3))]))
            keys += [(leg.index, k) for k in range(len(xy))]
        if not feats:
            raise MissionFormatError("the mission has no planned photos to match the flight log against")
        self.frame = mission.frame
        self.tree = cKDTree(np.vstack(feats))
        self.keys = keys
        self.sortie_of = {li: s.index for s in mission.sorties for li in s.leg_indices}

    def match(self, lat: float, lon: float, heading: float, pitch: float) -> tuple[int, int]:
        """(leg index, photo index) of the nearest planned photo."""
        x, y = self.frame.to_local(lon, lat)
        _, i = self.tree.query(np.hstack([[x, y], _view_features(heading, pitch)]))
        return self.keys[int(i)]


def _view_features(heading_deg: float, pitch_deg: float) -> np.ndarray:
    """Viewing direction scaled so 30° of difference weighs like ~25 m of distance."""
    h, p = math.radians(heading_deg), math.radians(pitch_deg)
    return 50.0 * np.array([math.sin(h) * math.cos(p), math.cos(h) * math.cos(p), math.sin(p)])


def _leg_velocity(frame: LocalFrame, entry, exit_, speed_m_s: float) -> tuple[float, float, float]:  # type: ignore[no-untyped-def]
    a = np.asarray(frame.to_local(entry.lon_deg, entry.lat_deg))
    b = np.asarray(frame.to_local(exit_.lon_deg, exit_.lat_deg))
    d = b - a
    norm = float(np.hypot(*d))
    if norm < 1e-6:
        return (0.0, 0.0, 0.0)
    return (float(d[0] / norm * speed_m_s), float(d[1] / norm * speed_m_s), 0.0)
