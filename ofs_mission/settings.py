"""Survey plan settings: what the operator asks for, validated once at the boundary."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields
from typing import Any

from ofs_mission.errors import PlanningError

COMPASS_AZIMUTHS = {"N": 0.0, "NE": 45.0, "E": 90.0, "SE": 135.0, "S": 180.0, "SW": 225.0, "W": 270.0, "NW": 315.0}


@dataclass(frozen=True, kw_only=True)
class PlanSettings:
    """Altitude, overlaps, directions and limits of a survey plan."""

    altitude_m: float = 80.0
    front_overlap: float = 0.8
    side_overlap: float = 0.7
    directions: tuple[str, ...] = ("nadir", "N", "E", "S", "W")
    oblique_pitch_deg: float = -45.0
    nadir_pitch_deg: float = -90.0
    grid_angle_deg: float | None = None  # None = automatic (fewest turns)
    speed_m_s: float | None = None  # None = as fast as camera and overlap allow
    reserve: float = 0.25  # battery fraction kept in reserve
    keepout_m: float = 0.0  # extra buffer around no-fly holes
    capture_mode: str | None = None  # "distance" | "interval"; None = chosen from the camera's SDK
    transit_speed_m_s: float | None = None  # None = the camera's max speed

    def __post_init__(self) -> None:
        _check(0 < self.altitude_m <= 500, f"altitude must be in (0, 500] m, got {self.altitude_m}")
        for name in ("front_overlap", "side_overlap"):
            v = getattr(self, name)
            _check(0.0 <= v < 0.98, f"{name.replace('_', ' ')} must be in [0, 0.98), got {v}")
        _check(len(self.directions) > 0, "at least one view direction is needed")
        for d in self.directions:
            direction_azimuth(d)
        _check(len(set(self.directions)) == len(self.directions), "view directions repeat")
        pitch = self.oblique_pitch_deg
        _check(-90.0 <= pitch < 0.0, f"oblique pitch must be in [-90, 0), got {pitch}")
        _check(0.0 <= self.reserve < 0.9, f"reserve must be in [0, 0.9), got {self.reserve}")
        _check(self.keepout_m >= 0, "keep-out buffer must be ≥ 0 m")
        if self.speed_m_s is not None:
            _check(self.speed_m_s > 0 and math.isfinite(self.speed_m_s), "speed must be > 0 m/s")
        _check(self.capture_mode in (None, "distance", "interval"), "capture mode must be distance or interval")

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["directions"] = list(self.directions)
        return d

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> PlanSettings:
        known = {f.name for f in fields(cls)}
        values = {k: v for k, v in data.items() if k in known}
        if "directions" in values:
            values["directions"] = tuple(values["directions"])
        return cls(**values)


def direction_azimuth(direction: str) -> float | None:
    """Look azimuth of a direction name: None for nadir, compass names or ``az<deg>`` / ``<deg>``."""
    name = direction.strip()
    if name.lower() == "nadir":
        return None
    if name.upper() in COMPASS_AZIMUTHS:
        return COMPASS_AZIMUTHS[name.upper()]
    number = name[2:] if name.lower().startswith("az") else name
    try:
        value = float(number)
    except ValueError:
        raise PlanningError(
            f"unknown view direction {direction!r}: use nadir, N, NE, E, SE, S, SW, W, NW or an azimuth in degrees"
        ) from None
    _check(math.isfinite(value), f"bad azimuth {direction!r}")
    return value % 360.0


def _check(ok: bool, message: str) -> None:
    if not ok:
        raise PlanningError(message)
