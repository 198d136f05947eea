"""Flight-time model: climb, cruise with acceleration limits, yaw turns, transit and landing.

Every straight segment starts and ends at rest (a multirotor stops at each waypoint of a survey), so a
segment of length d at cruise speed v with acceleration a takes d/v + v/a when it reaches v, else 2√(d/a).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ofs_mission.geo.camera import Camera

GIMBAL_SETTLE_S = 1.0  # time allowed for a gimbal pitch change between directions


@dataclass(frozen=True, kw_only=True)
class FlightModel:
    accel_m_s2: float
    yaw_rate_deg_s: float
    climb_rate_m_s: float
    descent_rate_m_s: float
    transit_speed_m_s: float

    @classmethod
    def from_camera(cls, camera: Camera, transit_speed_m_s: float | None = None) -> FlightModel:
        return cls(
            accel_m_s2=camera.max_accel_m_s2,
            yaw_rate_deg_s=camera.max_yaw_rate_deg_s,
            climb_rate_m_s=camera.climb_rate_m_s,
            descent_rate_m_s=camera.descent_rate_m_s,
            transit_speed_m_s=min(transit_speed_m_s or camera.max_speed_m_s, camera.max_speed_m_s),
        )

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
        delta = abs((to_heading_deg - from_heading_deg + 180.0) % 360.0 - 180.0)
        return delta / self.yaw_rate_deg_s

    def climb_time_s(self, altitude_m: float) -> float:
        """Vertical climb from rest to rest at the climb rate (same trapezoid as a horizontal segment)."""
        return self.segment_time_s(altitude_m, self.climb_rate_m_s)

    def descent_time_s(self, altitude_m: float) -> float:
        return self.segment_time_s(altitude_m, self.descent_rate_m_s)


def polyline_length_m(points: list[np.ndarray]) -> float:
    return float(sum(np.linalg.norm(b - a) for a, b in zip(points[:-1], points[1:], strict=True)))
