"""Kinematic dry run: a point mass with the drone's speed, acceleration and yaw-rate limits flies a sortie.

The sortie is flown as the mission file describes it: take off at home and climb, then for each leg
fly its approach detour and go to its entry at transit speed, yaw and set the gimbal in place, fly the
leg at its speed while triggering photos by distance or interval; then the return detour, home and
descent. Every straight segment starts and ends at rest with a trapezoidal speed profile (acceleration
``camera.max_accel_m_s2``), as a multirotor flying a survey stops at each waypoint; the limits come
from the planner's ``FlightModel``, so both time the same ramps. The camera serves a trigger only
``camera.min_capture_interval_s`` after its last photo; an earlier one is a missed photo.

Where this differs from the planner's flight-time model (``ofs_mission/flight_time.py``): the gimbal
moves while the drone yaws (the longer of the two) instead of after it. The drone is assumed to take
off already facing its first leg. Where the model yaws during transits (PX4), the heading changes at the
strip entry at no cost; the landing's phases and the land detector's delay are flown as the model times them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ofs_mission.errors import SitlError
from ofs_mission.flight_time import GIMBAL_SETTLE_S, FlightModel
from ofs_mission.geo.frame import LocalFrame
from ofs_mission.mission import Leg, Mission, Waypoint
from ofs_mission.sitl.flightlog import MISSED_PHOTO, PHOTO, LogRow, Shot, SortieFlight, apply_capture_interval

LOG_STEP_S = 0.5  # one flight-log sample every half second, plus a row per event
DISTANCE_TOLERANCE_M = 0.01  # a distance trigger within 1 cm of the exit still fires (rounded coordinates)


@dataclass(frozen=True)
class Move:
    """A straight rest-to-rest segment with a trapezoidal (or triangular) speed profile."""

    t0: float
    p0: np.ndarray  # (3,) x, y, alt
    p1: np.ndarray
    v_max: float
    accel: float

    @property
    def length(self) -> float:
        """Straight-line length of the segment (m)."""
        return float(np.linalg.norm(self.p1 - self.p0))

    @property
    def _profile(self) -> tuple[float, float, float]:
        """(peak speed, acceleration time, cruise time)."""
        d, v, a = self.length, self.v_max, self.accel
        if d >= v * v / a:
            return v, v / a, (d - v * v / a) / v
        peak = math.sqrt(d * a)
        return peak, peak / a, 0.0

    @property
    def duration(self) -> float:
        """Rest-to-rest flight time of the segment (s)."""
        _, t_acc, t_cruise = self._profile
        return 2.0 * t_acc + t_cruise if self.length > 0 else 0.0

    def distance_at(self, t: np.ndarray) -> np.ndarray:
        """Distance travelled ``t`` seconds after the start (clipped to the segment)."""
        peak, t_acc, t_cruise = self._profile
        t = np.clip(np.asarray(t, dtype=float), 0.0, self.duration)
        a, total = self.accel, self.duration
        s_acc = 0.5 * a * t_acc * t_acc
        return np.where(t < t_acc, 0.5 * a * t * t,
                        np.where(t < t_acc + t_cruise, s_acc + peak * (t - t_acc),
                                 self.length - 0.5 * a * (total - t) ** 2))

    def time_at(self, s: np.ndarray) -> np.ndarray:
        """Seconds after the start at which distance ``s`` is reached (inverse of ``distance_at``)."""
        peak, t_acc, t_cruise = self._profile
        s = np.clip(np.asarray(s, dtype=float), 0.0, self.length)
        a, d = self.accel, self.length
        s_acc = 0.5 * a * t_acc * t_acc
        return np.where(s < s_acc, np.sqrt(2.0 * s / a),
                        np.where(s <= d - s_acc, t_acc + (s - s_acc) / max(peak, 1e-12),
                                 self.duration - np.sqrt(np.clip(2.0 * (d - s) / a, 0.0, None))))

    def position_at(self, t: np.ndarray) -> np.ndarray:
        """(N, 3) positions ``t`` seconds after the start."""
        if self.length == 0:
            return np.repeat(self.p0[None, :], len(np.atleast_1d(t)), axis=0)
        frac = self.distance_at(t) / self.length
        return self.p0[None, :] + frac[:, None] * (self.p1 - self.p0)[None, :]


class _Flight:
    """The simulator state and what it recorded so far."""

    def __init__(self, mission: Mission, model: FlightModel, start_xy: np.ndarray, heading: float,
                 pitch: float) -> None:
        self.mission, self.model = mission, model
        self.t, self.pos = 0.0, np.array([start_xy[0], start_xy[1], 0.0])
        self.heading, self.pitch = heading, pitch
        self.samples: list[tuple[np.ndarray, np.ndarray, float | np.ndarray, float | np.ndarray]] = []
        self.events: list[tuple[float, np.ndarray, float, float, str]] = []
        self.triggers: list[tuple[float, np.ndarray, int]] = []

    def event(self, kind: str) -> None:
        """Log an event row at the current time and pose."""
        self.events.append((self.t, self.pos.copy(), self.heading, self.pitch, kind))

    def move(self, target: np.ndarray, speed: float) -> Move:
        """Fly straight to ``target`` at up to ``speed``, from rest to rest."""
        m = Move(self.t, self.pos.copy(), np.asarray(target, dtype=float), speed, self.model.accel_m_s2)
        times = _grid(m.t0, m.t0 + m.duration)
        if len(times):
            self.samples.append((times, m.position_at(times - m.t0), self.heading, self.pitch))
        self.t, self.pos = m.t0 + m.duration, m.p1.copy()
        return m

    def hold(self, seconds: float) -> None:
        """Stay where we are for ``seconds``."""
        if seconds > 0:
            times = _grid(self.t, self.t + seconds)
            self.samples.append((times, np.repeat(self.pos[None, :], len(times), axis=0), self.heading, self.pitch))
            self.t += seconds

    def turn(self, heading: float, pitch: float) -> None:
        """Yaw in place at the yaw-rate limit while the gimbal moves to ``pitch``."""
        delta = (heading - self.heading + 180.0) % 360.0 - 180.0
        duration = max(self.model.turn_time_s(self.heading, heading), GIMBAL_SETTLE_S if pitch != self.pitch else 0.0)
        if duration > 0:
            times = _grid(self.t, self.t + duration)
            frac = (times - self.t) / duration
            self.samples.append((times, np.repeat(self.pos[None, :], len(times), axis=0),
                                 (self.heading + frac * delta) % 360.0, self.pitch + frac * (pitch - self.pitch)))
        self.t += duration
        self.heading, self.pitch = heading % 360.0, pitch

    def fly_leg(self, leg: Leg) -> None:
        """The capture leg: entry → exit at the leg speed, triggering as its capture action says."""
        self.event("leg_start")
        m = self.move(_local(self.mission.frame, leg.waypoints[-1]), leg.speed_m_s)
        if leg.capture.mode == "distance":
            n = int(math.floor((m.length + DISTANCE_TOLERANCE_M) / leg.capture.distance_m)) + 1
            times = m.time_at(np.arange(n) * leg.capture.distance_m)
        else:
            n = int(math.floor(m.duration / leg.capture.interval_s + 1e-9)) + 1
            times = np.arange(n) * leg.capture.interval_s
        positions = m.position_at(times)
        for t, p in zip(times, positions, strict=True):
            self.triggers.append((m.t0 + float(t), p, leg.index))
        self.event("leg_end")


def fly_kinematic(mission: Mission, sortie_index: int) -> SortieFlight:
    """Fly sortie ``sortie_index`` (0-based) of ``mission`` with the kinematic model."""
    legs = mission.sortie_legs(sortie_index)  # raises a readable error for a sortie that does not exist
    sortie = mission.sorties[sortie_index]
    frame = mission.frame
    model = FlightModel.from_camera(mission.camera, mission.settings.transit_speed_m_s)
    transit = model.transit_speed_m_s
    home = np.array(frame.to_local(mission.home.lon_deg, mission.home.lat_deg), dtype=float)
    if not legs:
        raise SitlError(f"sortie {sortie_index + 1} has no legs to fly")
    alt = legs[0].waypoints[0].alt_rel_m
    f = _Flight(mission, model, home, legs[0].waypoints[0].heading_deg, legs[0].gimbal_pitch_deg)
    f.event("takeoff")
    f.move(np.array([home[0], home[1], alt]), model.climb_rate_m_s)
    for leg, approach in zip(legs, sortie.approach_paths, strict=True):
        for w in approach:
            f.move(_local(frame, w), min(w.speed_m_s, transit))
            f.event("waypoint")
        f.move(_local(frame, leg.waypoints[0]), transit)
        f.turn(leg.waypoints[0].heading_deg, leg.gimbal_pitch_deg)
        f.fly_leg(leg)
    for w in sortie.return_path:
        f.move(_local(frame, w), min(w.speed_m_s, transit))
        f.event("waypoint")
    f.move(np.array([home[0], home[1], f.pos[2]]), transit)
    for to_alt, speed in model.descent_phases(f.pos[2]):  # PX4 slows down near the ground
        f.move(np.array([home[0], home[1], to_alt]), speed)
    f.hold(model.land_detect_s)  # on the ground until the autopilot has detected the landing
    f.event("land")
    return _to_flight(f, sortie_index)


def _to_flight(f: _Flight, sortie_index: int) -> SortieFlight:
    """Turn recorded samples, events and triggers into log rows and shots."""
    frame, cam = f.mission.frame, f.mission.camera
    verdicts = apply_capture_interval([t for t, _, _ in f.triggers], cam.min_capture_interval_s)
    shots, rows_local = [], []
    for (t, p, leg_index), (taken, reason) in zip(f.triggers, verdicts, strict=True):
        leg = f.mission.legs[leg_index]
        heading = leg.waypoints[0].heading_deg % 360.0
        shots.append(Shot(time_s=t, x_m=float(p[0]), y_m=float(p[1]), alt_m=float(p[2]), heading_deg=heading,
                          gimbal_pitch_deg=leg.gimbal_pitch_deg, leg_index=leg_index, taken=taken, reason=reason))
        rows_local.append((t, p, heading, leg.gimbal_pitch_deg, PHOTO if taken else MISSED_PHOTO))
    for times, xyz, hdg, pit in f.samples:
        hs, ps = np.broadcast_to(hdg, times.shape), np.broadcast_to(pit, times.shape)
        rows_local += [(float(t), p, float(h), float(g), "") for t, p, h, g in zip(times, xyz, hs, ps, strict=True)]
    rows_local += [(t, p, h, g, kind) for t, p, h, g, kind in f.events]
    rows_local.sort(key=lambda r: (r[0], r[4] != ""))
    xy = np.array([r[1][:2] for r in rows_local])
    lonlat = frame.to_wgs84_array(xy)
    rows = [LogRow(time_s=r[0], lat_deg=float(ll[1]), lon_deg=float(ll[0]), alt_m=float(r[1][2]),
                   heading_deg=r[2], gimbal_pitch_deg=r[3], event=r[4])
            for r, ll in zip(rows_local, lonlat, strict=True)]
    return SortieFlight(sortie_index=sortie_index, engine="kinematic", rows=rows, shots=shots)


def _grid(t0: float, t1: float) -> np.ndarray:
    """Global log-sample times in [t0, t1)."""
    first = math.ceil(t0 / LOG_STEP_S - 1e-9) * LOG_STEP_S
    return np.arange(first, t1 - 1e-9, LOG_STEP_S)


def _local(frame: LocalFrame, w: Waypoint) -> np.ndarray:
    """A waypoint as a local (x, y, alt) point."""
    x, y = frame.to_local(w.lon_deg, w.lat_deg)
    return np.array([float(x), float(y), w.alt_rel_m])
