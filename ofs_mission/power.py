"""A simple multirotor power model: hover power plus a speed term plus a climb term.

``P = P_hover · (1 + k_speed · (v / v_max)² + k_climb · max(v_z, 0) / v_climb)``.
``P_hover`` is the profile's ``hover_power_estimate_w`` (battery energy over the rated flight time,
unless the profile gives it). Rated flight times are measured in slow forward flight, so the speed
term is a small penalty for flying fast (drag force grows with v²): ``k_speed = 0.10`` adds 10 % at
the profile's top speed, 2.5 % at half of it. Climbing at the full climb rate adds ``k_climb = 0.20``.
These two factors are estimates, not measurements; the dry-run report names them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ofs_mission.geo.camera import Camera

SPEED_POWER_FRACTION = 0.10
CLIMB_POWER_FRACTION = 0.20


@dataclass(frozen=True, kw_only=True)
class PowerModel:
    """Electrical power as a function of horizontal and vertical speed."""

    hover_power_w: float
    max_speed_m_s: float
    climb_rate_m_s: float
    speed_fraction: float = SPEED_POWER_FRACTION
    climb_fraction: float = CLIMB_POWER_FRACTION

    @classmethod
    def from_camera(cls, camera: Camera) -> PowerModel:
        """The model for one drone profile."""
        return cls(hover_power_w=camera.hover_power_estimate_w, max_speed_m_s=camera.max_speed_m_s,
                   climb_rate_m_s=camera.climb_rate_m_s)

    def power_w(self, speed_h_m_s: np.ndarray, speed_z_m_s: np.ndarray) -> np.ndarray:
        """Power at the given horizontal speed and vertical speed (up positive)."""
        v = np.asarray(speed_h_m_s, dtype=float) / self.max_speed_m_s
        climb = np.clip(np.asarray(speed_z_m_s, dtype=float), 0.0, None) / self.climb_rate_m_s
        return self.hover_power_w * (1.0 + self.speed_fraction * v * v + self.climb_fraction * climb)

    def energy_wh(self, time_s: np.ndarray, xyz_m: np.ndarray) -> float:
        """Energy along a sampled track (times ascending, (N, 3) local positions), from finite differences."""
        t = np.asarray(time_s, dtype=float)
        if len(t) < 2:
            return 0.0
        dt = np.diff(t)
        step = np.diff(np.asarray(xyz_m, dtype=float), axis=0)
        ok = dt > 1e-9
        vh = np.zeros_like(dt)
        vz = np.zeros_like(dt)
        vh[ok] = np.hypot(step[ok, 0], step[ok, 1]) / dt[ok]
        vz[ok] = step[ok, 2] / dt[ok]
        return float(np.sum(self.power_w(vh, vz) * dt) / 3600.0)

    def segment_energy_j(self, distance_m: float, speed_m_s: float, accel_m_s2: float) -> float:
        """Energy of a straight segment flown from rest to rest (the trapezoid of ``FlightModel``), in J.

        ∫P dt = P_hover · (T + k_speed/v_max² · ∫v² dt), with ∫v² dt = v²·t_cruise + 2·v³/(3a) on a
        trapezoid, or 2·v_peak³/(3a) on a triangle (v_peak = √(a·d)).
        """
        if distance_m <= 0:
            return 0.0
        a, v = accel_m_s2, speed_m_s
        if distance_m >= v * v / a:
            duration = distance_m / v + v / a
            v2_integral = v * v * (distance_m - v * v / a) / v + 2 * v**3 / (3 * a)
        else:
            peak = (a * distance_m) ** 0.5
            duration = 2 * peak / a
            v2_integral = 2 * peak**3 / (3 * a)
        return self.hover_power_w * (duration + self.speed_fraction * v2_integral / self.max_speed_m_s**2)

    def climb_energy_j(self, altitude_m: float, duration_s: float) -> float:
        """Energy of the climb to ``altitude_m`` taking ``duration_s``: hover plus the climb term."""
        return self.hover_power_w * (duration_s + self.climb_fraction * altitude_m / self.climb_rate_m_s)

    def hover_energy_j(self, duration_s: float) -> float:
        """Energy while hovering, turning or descending."""
        return self.hover_power_w * duration_s
