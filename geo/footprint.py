"""Camera footprint on the local ground plane for any gimbal pitch and heading.

The four image-corner rays are intersected with the plane ``altitude_m`` below the camera, giving a
rectangle at nadir and a trapezoid for obliques. Conventions: x east, y north, z up; heading in
degrees clockwise from north (the image top points along it); pitch −90° = nadir, 0° = horizon.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from shapely.geometry import LineString, Polygon

from ofs_mission.errors import GeometryError
from ofs_mission.geo.camera import Camera


@dataclass(frozen=True)
class Footprint:
    """Ground footprint relative to the drone's ground point (metres, local x/y)."""

    corners_m: np.ndarray  # (4, 2): top-left, top-right, bottom-right, bottom-left of the image
    centre_m: np.ndarray  # (2,): where the optical axis meets the ground
    slant_range_m: float  # camera → centre point distance
    gsd_cm_px: float  # ground sample distance at the image centre

    @property
    def polygon(self) -> Polygon:
        return Polygon(self.corners_m)

    def chord_m(self, azimuth_deg: float) -> float:
        """Length of the footprint's chord through the centre point along ``azimuth_deg``."""
        a = math.radians(azimuth_deg)
        d = np.array([math.sin(a), math.cos(a)])
        reach = 4.0 * float(np.max(np.linalg.norm(self.corners_m - self.centre_m, axis=1)))
        line = LineString([self.centre_m - reach * d, self.centre_m + reach * d])
        return float(self.polygon.intersection(line).length)


def camera_axes(heading_deg: float, pitch_deg: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Unit forward, right and image-up vectors of a camera in ENU."""
    h, p = math.radians(heading_deg), math.radians(pitch_deg)
    forward = np.array([math.sin(h) * math.cos(p), math.cos(h) * math.cos(p), math.sin(p)])
    right = np.array([math.cos(h), -math.sin(h), 0.0])
    up = np.cross(right, forward)
    return forward, right, up


def compute_footprint(camera: Camera, altitude_m: float, pitch_deg: float, heading_deg: float) -> Footprint:
    """Project the image corners onto the ground; refuse a pitch that puts the horizon in view."""
    if altitude_m <= 0:
        raise GeometryError(f"altitude must be above the ground, got {altitude_m} m")
    if not camera.gimbal_pitch_min_deg <= pitch_deg <= camera.gimbal_pitch_max_deg:
        raise GeometryError(
            f"gimbal pitch {pitch_deg:g}° is outside {camera.name}'s range "
            f"{camera.gimbal_pitch_min_deg:g}° … {camera.gimbal_pitch_max_deg:g}°"
        )
    top_edge_deg = pitch_deg + camera.vfov_deg / 2.0
    if top_edge_deg >= -1.0:
        raise GeometryError(
            f"gimbal pitch {pitch_deg:g}° puts the horizon in view (the image top looks {top_edge_deg:+.1f}° "
            f"from horizontal with a {camera.vfov_deg:.1f}° vertical FOV); use a pitch below "
            f"{-camera.vfov_deg / 2 - 1:.1f}°"
        )
    forward, right, up = camera_axes(heading_deg, pitch_deg)
    half_w = camera.sensor_width_mm / (2 * camera.focal_length_mm)
    half_h = camera.effective_sensor_height_mm / (2 * camera.focal_length_mm)
    signs = [(-1, 1), (1, 1), (1, -1), (-1, -1)]  # TL, TR, BR, BL
    rays = np.array([forward + sx * half_w * right + sy * half_h * up for sx, sy in signs])
    corners = _hit_ground(rays, altitude_m)
    centre = _hit_ground(forward[None, :], altitude_m)[0]
    slant = float(altitude_m / -forward[2])
    return Footprint(corners_m=corners, centre_m=centre, slant_range_m=slant, gsd_cm_px=float(camera.gsd_cm_px(slant)))


def _hit_ground(rays: np.ndarray, altitude_m: float) -> np.ndarray:
    t = altitude_m / -rays[:, 2]
    return rays[:, :2] * t[:, None]
