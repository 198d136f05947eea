"""Flight-time model: climb, cruise with acceleration limits, yaw turns, transit and landing.

Every straight segment starts and ends at rest (a multirotor stops at each waypoint of a survey), so a
segment of length d at cruise speed v with acceleration a takes d/v + v/a when it reaches v, else 2√(d/a).

A MAVLink airframe is timed as PX4 flies it, measured against PX4 v1.16 SITL (SIH quad) flight logs
(``ofs dry-run --engine px4``; README "Dry run"): it reaches a commanded speed more slowly than its
acceleration limit (jerk limit and velocity-loop lag), yaws while it flies the transit to a strip instead of
turning in place, and lands like PX4's land mode (slower below ``MPC_LAND_ALT1``/``ALT2``, then a few seconds
until the land detector has seen the touchdown).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ofs_mission.geo.camera import Camera

GIMBAL_SETTLE_S = 1.0  # time allowed for a gimbal pitch change between directions
# PX4 (SIH, MPC_ACC_HOR = the airframe's limit): legs and transits flown in SITL take about d/v + v/a_eff with
# a_eff = 0.6 × MPC_ACC_HOR, as exported (a run-in before and a run-out past every strip: adapters/mavlink/items.py).
# Fitted to a nadir sortie (250 s, flown −1.7 % vs planned) and a nadir + 4-oblique sortie (400 s, −0.3 %), legs
# 38–140 m at 5–13 m/s; repeated flights of one mission varied by ±3 %. Legs alone fly close to a = MPC_ACC_HOR;
# the rest goes in the corners (PX4 slows down at each run-in and run-out) and the 90–180° yaws between directions.
# The 15 m run-ins kept the fit. With E/W obliques flown nose first (gimbal yawed 90°) and every oblique stopping 1 s
# on its run-in, the same two sorties flew +0.3 … +1.7 % (4 flights) and −1.2 … +0.5 % (12 flights); without that
# stop nose-first obliques came in 5.8–8.0 % under the plan (this fraction was fitted to sideways flight).
PX4_ACCEL_FRACTION = 0.6
PX4_LAND_ALT1_M, PX4_LAND_ALT2_M, PX4_LAND_SPEED_M_S = 10.0, 5.0, 0.7  # MPC_LAND_ALT1/ALT2/SPEED (defaults)
PX4_LAND_DETECT_S = 4.0  # touchdown to "Landing detected" in SITL (3.9–5.8 s measured)


@dataclass(frozen=True, kw_only=True)
class FlightModel:
    accel_m_s2: float
    yaw_rate_deg_s: float
    climb_rate_m_s: float
    descent_rate_m_s: float
    transit_speed_m_s: float
    yaw_in_transit: bool = False  # the heading changes during the transit to a strip (PX4), not in place
    land_slow_alt_m: float = 0.0  # below this the descent slows to ``land_speed_m_s`` (0 = no slow phase)
    land_final_alt_m: float = 0.0  # the last metres at ``land_speed_m_s``
    land_speed_m_s: float = 0.0
    land_detect_s: float = 0.0  # touchdown until the autopilot reports landed (and the sortie ends)

    @classmethod
    def from_camera(cls, camera: Camera, transit_speed_m_s: float | None = None) -> FlightModel:
        transit = min(transit_speed_m_s or camera.max_speed_m_s, camera.max_speed_m_s)
        common = {"yaw_rate_deg_s": camera.max_yaw_rate_deg_s, "climb_rate_m_s": camera.climb_rate_m_s,
                  "descent_rate_m_s": camera.descent_rate_m_s, "transit_speed_m_s": transit}
        if camera.sdk == "mavlink":  # flown by PX4 (or ArduPilot): as measured in PX4 SITL
            return cls(accel_m_s2=camera.max_accel_m_s2 * PX4_ACCEL_FRACTION, yaw_in_transit=True,
                       land_slow_alt_m=PX4_LAND_ALT1_M, land_final_alt_m=PX4_LAND_ALT2_M,
                       land_speed_m_s=min(PX4_LAND_SPEED_M_S, camera.descent_rate_m_s),
                       land_detect_s=PX4_LAND_DETECT_S, **common)
        return cls(accel_m_s2=camera.max_accel_m_s2, **common)

    def segment_time_s(self, distance_m: float, speed_m_s: float) -> float:
        if distance_m <= 0:
            return 0.0
        a, v = self.accel_m_s2, speed_m_s
        if distance_m >= v * v / a:
            return distance_m / v + v / a
        return 2.0 * math.sqrt(distance_m / a)

    def path_time_s(self, points: list[np.ndarray], speed_m_s: float) -> float:
        """Time along a polyline flown at ``speed_m_s``, stopping at each vertex."""
        return sum(
            self.segment_time_s(float(np.linalg.norm(b - a)), speed_m_s)
            for a, b in zip(points[:-1], points[1:], strict=True)
        )

    def turn_time_s(self, from_heading_deg: float, to_heading_deg: float) -> float:
        """Time spent yawing in place: none where the autopilot yaws during the transit."""
        if self.yaw_in_transit:
            return 0.0
        delta = abs((to_heading_deg - from_heading_deg + 180.0) % 360.0 - 180.0)
        return delta / self.yaw_rate_deg_s

    def climb_time_s(self, altitude_m: float) -> float:
        """Vertical climb from rest to rest at the climb rate (same trapezoid as a horizontal segment)."""
        return self.segment_time_s(altitude_m, self.climb_rate_m_s)

    def descent_phases(self, altitude_m: float) -> list[tuple[float, float]]:
        """(altitude to descend to, speed) of each rest-to-rest descent phase down to the ground."""
        if self.land_speed_m_s <= 0:
            return [(0.0, self.descent_rate_m_s)]
        slow, final = min(self.land_slow_alt_m, altitude_m), min(self.land_final_alt_m, altitude_m)
        ramp = 0.5 * (self.descent_rate_m_s + self.land_speed_m_s)  # PX4 interpolates between ALT1 and ALT2
        phases = [(slow, self.descent_rate_m_s), (final, ramp), (0.0, self.land_speed_m_s)]
        return [(to, v) for (to, v), start in zip(phases, [altitude_m, slow, final], strict=True) if start > to]

    def descent_time_s(self, altitude_m: float) -> float:
        """Descent and landing: each phase from rest to rest, then the land detector's delay."""
        t, alt = 0.0, altitude_m
        for to, speed in self.descent_phases(altitude_m):
            t, alt = t + self.segment_time_s(alt - to, speed), to
        return t + self.land_detect_s


def polyline_length_m(points: list[np.ndarray]) -> float:
    return float(sum(np.linalg.norm(b - a) for a, b in zip(points[:-1], points[1:], strict=True)))
