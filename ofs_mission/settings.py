"""Survey plan settings: what the operator asks for, validated once at the boundary."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields
from typing import Any

from ofs_mission.errors import PlanningError

MIN_SPEED_M_S = 0.5  # slower legs only drain batteries hovering (and a typo like 1e-6 makes hundreds of sorties)
DEFAULT_MAX_PHOTOS = 100_000
DEFAULT_MAX_SORTIES = 200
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
        _check_distinct_directions(self.directions)
        pitch = self.oblique_pitch_deg
        _check(-90.0 <= pitch < 0.0, f"oblique pitch must be in [-90, 0), got {pitch}")
        _check(0.0 <= self.reserve < 0.9, f"reserve must be in [0, 0.9), got {self.reserve}")
        _check(self.keepout_m >= 0, "keep-out buffer must be ≥ 0 m")
        if self.speed_m_s is not None:
            _check(math.isfinite(self.speed_m_s) and self.speed_m_s >= MIN_SPEED_M_S,
                   f"speed must be at least {MIN_SPEED_M_S:g} m/s, got {self.speed_m_s:g}")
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


@dataclass(frozen=True, kw_only=True)
class PlanLimits:
    """Caps on what one plan may produce, checked on an estimate before the strips are laid out.

    No battery set flies 100k photos or 200 sorties in a day; such a plan is a unit or altitude
    mistake, and building it costs gigabytes. ``--max-photos`` / ``--max-sorties`` raise the caps.
    """

    max_photos: int = DEFAULT_MAX_PHOTOS
    max_sorties: int = DEFAULT_MAX_SORTIES

    def __post_init__(self) -> None:
        for name in ("max_photos", "max_sorties"):
            v = getattr(self, name)
            _check(isinstance(v, int) and not isinstance(v, bool) and v > 0, f"{name} must be a positive integer")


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


def _check_distinct_directions(directions: tuple[str, ...]) -> None:
    """Each direction once: ``N`` and ``0`` (or ``nadir`` and ``NADIR``) would fly the same strips twice."""
    seen: dict[float | None, str] = {}
    for d in directions:
        _check(isinstance(d, str), f"a view direction must be a name or azimuth, got {d!r}")
        az = direction_azimuth(d)
        key = None if az is None else round(az, 9)
        if key in seen:
            what = "nadir" if key is None else f"azimuth {key:g}°"
            raise PlanningError(f"view directions {seen[key]!r} and {d!r} are the same ({what}): list each once")
        seen[key] = d


def _check(ok: bool, message: str) -> None:
    if not ok:
        raise PlanningError(message)
