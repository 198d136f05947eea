"""Camera + airframe profiles: the numbers that fix footprints, speeds and sortie length.

Field names are the JSON names a user's own profile file uses (``--camera my_drone.json``).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields
from pathlib import Path
from typing import Any

from ofs_mission.errors import CameraError
from ofs_mission.fileio import read_json

REQUIRED_FIELDS = (
    "sensor_width_mm",
    "sensor_height_mm",
    "focal_length_mm",
    "image_width_px",
    "image_height_px",
    "min_capture_interval_s",
    "max_speed_m_s",
)


@dataclass(frozen=True, kw_only=True)
class Camera:
    """Sensor, lens and airframe limits of one drone/camera mode (landscape: width ≥ height)."""

    name: str
    sensor_width_mm: float
    sensor_height_mm: float
    focal_length_mm: float
    image_width_px: int
    image_height_px: int
    min_capture_interval_s: float
    max_speed_m_s: float
    label: str = ""
    gimbal_pitch_min_deg: float = -90.0
    gimbal_pitch_max_deg: float = 0.0
    flight_time_s: float = 25 * 60.0
    battery_wh: float = 20.0
    hover_power_w: float = 0.0  # 0 = derive from battery_wh / flight_time_s
    max_accel_m_s2: float = 2.0
    max_yaw_rate_deg_s: float = 60.0
    climb_rate_m_s: float = 3.0
    descent_rate_m_s: float = 2.0
    sdk: str = "mavlink"  # "msdk-v5-waypoint", "msdk-v4-virtual-stick" or "mavlink"
    supports_waypoint_mission: bool = True
    max_waypoints: int = 65535
    wpml_drone_enum: int | None = None
    wpml_drone_sub_enum: int | None = None

    def __post_init__(self) -> None:
        for name in ("sensor_width_mm", "sensor_height_mm", "focal_length_mm", "max_speed_m_s",
                     "flight_time_s", "max_accel_m_s2", "climb_rate_m_s", "descent_rate_m_s", "battery_wh",
                     "max_yaw_rate_deg_s"):
            value = getattr(self, name)
            if not (_is_number(value) and math.isfinite(value) and value > 0):
                raise CameraError(f"camera {self.name!r}: {name} must be a positive number, got {value!r}")
        for name in ("image_width_px", "image_height_px", "max_waypoints"):  # true is not 1 pixel / waypoint
            value = getattr(self, name)
            if not (isinstance(value, int) and not isinstance(value, bool) and value > 0):
                raise CameraError(f"camera {self.name!r}: {name} must be a positive integer, got {value!r}")
        if not (_is_number(self.hover_power_w) and self.hover_power_w >= 0
                and math.isfinite(self.hover_power_w)):
            raise CameraError(f"camera {self.name!r}: hover_power_w must be ≥ 0 (0 = derived), "
                              f"got {self.hover_power_w!r}")
        if not (_is_number(self.min_capture_interval_s) and self.min_capture_interval_s >= 0
                and math.isfinite(self.min_capture_interval_s)):
            raise CameraError(f"camera {self.name!r}: min_capture_interval_s must be ≥ 0")
        if self.gimbal_pitch_min_deg > self.gimbal_pitch_max_deg:
            raise CameraError(f"camera {self.name!r}: gimbal_pitch_min_deg > gimbal_pitch_max_deg")

    @property
    def hfov_deg(self) -> float:
        return math.degrees(2 * math.atan(self.sensor_width_mm / (2 * self.focal_length_mm)))

    @property
    def pixel_pitch_mm(self) -> float:
        """Square pixels from the sensor width, as QGC's CameraCalc assumes (published heights are rounded)."""
        return self.sensor_width_mm / self.image_width_px

    @property
    def effective_sensor_height_mm(self) -> float:
        return self.pixel_pitch_mm * self.image_height_px

    @property
    def vfov_deg(self) -> float:
        return math.degrees(2 * math.atan(self.effective_sensor_height_mm / (2 * self.focal_length_mm)))

    @property
    def focal_length_px(self) -> float:
        return self.focal_length_mm * self.image_width_px / self.sensor_width_mm

    @property
    def hover_power_estimate_w(self) -> float:
        """Mean electrical power in hover, from the rated flight time when not given."""
        return self.hover_power_w or self.battery_wh * 3600.0 / self.flight_time_s

    def gsd_cm_px(self, distance_m: float) -> float:
        """Ground sample distance at ``distance_m`` along the optical axis (QGC CameraCalc formula)."""
        return distance_m * self.sensor_width_mm * 100.0 / (self.image_width_px * self.focal_length_mm)

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> Camera:
        missing = [f for f in REQUIRED_FIELDS if f not in data]
        if missing:
            raise CameraError(f"camera profile lacks {', '.join(missing)}")
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(data) - known)
        if unknown:
            raise CameraError(f"camera profile has unknown field(s) {', '.join(unknown)}")
        values = dict(data)
        values.setdefault("name", "custom")
        for name in ("image_width_px", "image_height_px", "max_waypoints"):
            if name in values and isinstance(values[name], float) and values[name].is_integer():
                values[name] = int(values[name])
        try:
            return cls(**values)
        except TypeError as exc:
            raise CameraError(f"camera profile: {exc}") from None


def _is_number(value: Any) -> bool:
    """An int or float, not a bool (JSON ``true`` would otherwise read as 1)."""
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def load_camera(name_or_path: str | Path) -> Camera:
    """A built-in profile by name (``ofs cameras`` lists them) or a JSON profile file."""
    from ofs_mission.geo.camera_profiles import PROFILES

    key = str(name_or_path)
    if key in PROFILES:
        return PROFILES[key]
    path = Path(key)
    if path.suffix.lower() == ".json" or path.exists():
        data = read_json(path, CameraError, "camera profile file")  # not UTF-8, a directory, ...: one line
        if not isinstance(data, dict):
            raise CameraError(f"{path}: a camera profile must be a JSON object")
        data.setdefault("name", path.stem)
        return Camera.from_dict(data)
    raise CameraError(f"unknown camera {key!r}; built-in: {', '.join(PROFILES)} (or a .json profile)")
