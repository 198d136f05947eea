"""The mission model: ``ofs.mission/1``, the one file every adapter and simulator reads.

A mission is a home, an area, a camera, the settings it was planned with, an ordered list of legs
(one straight strip each, with its capture action and planned photo positions) and the sorties that
split those legs into battery-sized flights. ``Mission.from_dict(m.to_dict()) == m`` exactly.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

from ofs_mission.errors import CameraError, MissionFormatError, PlanningError
from ofs_mission.fileio import atomic_write_text, read_json, strict_json_dumps
from ofs_mission.geo.camera import Camera
from ofs_mission.geo.frame import LocalFrame
from ofs_mission.mission_validate import HARD_CEILING_M, SCHEMA_PATH, validate_mission_data
from ofs_mission.settings import PlanSettings

SCHEMA = "ofs.mission/1"
__all__ = ["SCHEMA", "SCHEMA_PATH", "Mission", "load_mission", "save_mission"]


@dataclass(frozen=True, kw_only=True)
class Waypoint:
    """A point the drone flies through; altitude relative to home (take-off)."""

    lat_deg: float
    lon_deg: float
    alt_rel_m: float
    speed_m_s: float
    heading_deg: float
    gimbal_pitch_deg: float


@dataclass(frozen=True, kw_only=True)
class CaptureAction:
    """How photos are triggered along a leg: every ``distance_m`` or every ``interval_s``."""

    mode: str  # "distance" | "interval"
    distance_m: float
    interval_s: float


@dataclass(frozen=True, kw_only=True)
class Leg:
    """One straight strip flown at constant heading, gimbal pitch and speed while capturing."""

    index: int
    direction: str  # "nadir", "N", "E", "S", "W", … or "az123.0"
    look_azimuth_deg: float  # where the camera looks (for nadir: the flight heading)
    gimbal_pitch_deg: float
    speed_m_s: float
    length_m: float
    waypoints: tuple[Waypoint, ...]  # entry first, exit last
    capture: CaptureAction
    photos: tuple[tuple[float, float], ...]  # (lat_deg, lon_deg) of each planned capture
    kind: str = "survey"  # "survey" | "reacquisition"

    @property
    def photo_count(self) -> int:
        return len(self.photos)


@dataclass(frozen=True, kw_only=True)
class Sortie:
    """One battery: take off at home, fly ``leg_indices`` (with detours), return home."""

    index: int
    leg_indices: tuple[int, ...]
    approach_paths: tuple[tuple[Waypoint, ...], ...]  # per leg: detour points flown before its entry
    return_path: tuple[Waypoint, ...]  # detour points from the last leg back to home
    image_count: int
    path_length_m: float
    flight_time_s: float
    battery_fraction: float  # the larger of flight time / rated time and energy / battery energy
    resume_leg: int | None  # first leg of the next sortie (None for the last)
    energy_wh: float = 0.0  # estimated battery energy (ofs_mission.power model); 0 = not estimated


@dataclass(frozen=True, kw_only=True)
class Home:
    lat_deg: float
    lon_deg: float
    alt_amsl_m: float = 0.0


@dataclass(frozen=True, kw_only=True)
class DirectionSummary:
    """What the planner decided for one view direction, and why (the binding speed limit)."""

    direction: str
    look_azimuth_deg: float
    gimbal_pitch_deg: float
    grid_angle_deg: float
    strip_spacing_m: float
    photo_spacing_m: float
    speed_m_s: float
    speed_limit_reason: str  # "user" | "max_speed" | "capture_interval" | "whole_second_interval"
    gsd_cm_px: float
    footprint_m: tuple[float, float]  # (across track, along track) chords through the image centre
    strip_count: int
    image_count: int


@dataclass(frozen=True, kw_only=True)
class MissionSummary:
    image_count: int
    path_length_m: float
    flight_time_s: float
    sortie_count: int
    area_m2: float
    directions: tuple[DirectionSummary, ...]


@dataclass(frozen=True, kw_only=True)
class Mission:
    """A complete, serialisable survey (or reacquisition) mission."""

    home: Home
    frame: LocalFrame
    area: dict[str, Any]  # GeoJSON geometry, WGS84
    camera: Camera
    settings: PlanSettings
    legs: tuple[Leg, ...]
    sorties: tuple[Sortie, ...]
    summary: MissionSummary
    name: str = "survey"
    extra: dict[str, Any] = field(default_factory=dict, compare=False)

    def sortie_legs(self, sortie_index: int) -> list[Leg]:
        """The legs of sortie ``sortie_index`` (0-based) in flight order."""
        if not 0 <= sortie_index < len(self.sorties):  # a Python index would accept -1
            raise MissionFormatError(f"sortie {sortie_index + 1} of {len(self.sorties)} does not exist "
                                     f"(sorties are numbered 1…{len(self.sorties)})")
        sortie = self.sorties[sortie_index]
        return [self.legs[i] for i in sortie.leg_indices]

    def to_dict(self) -> dict[str, Any]:
        return {
            **self.extra,
            "schema": SCHEMA,
            "name": self.name,
            "home": _plain(self.home),
            "frame": self.frame.to_dict(),
            "area": self.area,
            "camera": self.camera.to_dict(),
            "settings": self.settings.to_dict(),
            "legs": [_plain(leg) for leg in self.legs],
            "sorties": [_plain(s) for s in self.sorties],
            "summary": _plain(self.summary),
        }

    @classmethod
    def from_dict(cls, data: dict[str, Any], ceiling_m: float = HARD_CEILING_M) -> Mission:
        """Validate (schema + values, altitudes ≤ ``ceiling_m``) and build; errors name the JSON path."""
        validate_mission_data(data, ceiling_m)
        known = {"schema", "name", "home", "frame", "area", "camera", "settings", "legs", "sorties", "summary"}
        try:
            summary = data["summary"]
            return cls(
                name=data.get("name", "survey"),
                home=Home(**data["home"]),
                frame=LocalFrame.from_dict(data["frame"]),
                area=data["area"],
                camera=Camera.from_dict(data["camera"]),
                settings=PlanSettings.from_dict(data["settings"]),
                legs=tuple(_leg_from_dict(leg) for leg in data["legs"]),
                sorties=tuple(_sortie_from_dict(s) for s in data["sorties"]),
                summary=MissionSummary(
                    **{
                        **summary,
                        "directions": tuple(
                            DirectionSummary(**{**d, "footprint_m": tuple(d["footprint_m"])})
                            for d in summary["directions"]
                        ),
                    }
                ),
                extra={k: v for k, v in data.items() if k not in known},
            )
        except (CameraError, PlanningError) as exc:
            where = "camera" if isinstance(exc, CameraError) else "settings"
            raise MissionFormatError(f"{where}: {exc}") from None
        except (KeyError, TypeError, ValueError) as exc:
            if isinstance(exc, MissionFormatError):
                raise
            raise MissionFormatError(f"malformed {SCHEMA} mission: {exc!r}") from None


def save_mission(mission: Mission, path: str | Path) -> None:
    """Write the mission JSON atomically (temp file + rename)."""
    atomic_write_text(Path(path), strict_json_dumps(mission.to_dict(), indent=1) + "\n")


def load_mission(path: str | Path, ceiling_m: float = HARD_CEILING_M) -> Mission:
    """Read and validate a mission file (schema, values, altitudes ≤ ``ceiling_m``); errors are one line."""
    return Mission.from_dict(read_json(Path(path), MissionFormatError, "mission file"), ceiling_m)


def _waypoints(items: list[dict]) -> tuple[Waypoint, ...]:
    return tuple(Waypoint(**w) for w in items)


def _leg_from_dict(d: dict) -> Leg:
    return Leg(
        **{
            **d,
            "waypoints": _waypoints(d["waypoints"]),
            "capture": CaptureAction(**d["capture"]),
            "photos": tuple((float(p[0]), float(p[1])) for p in d["photos"]),
        }
    )


def _sortie_from_dict(d: dict) -> Sortie:
    return Sortie(
        **{
            **d,
            "leg_indices": tuple(d["leg_indices"]),
            "approach_paths": tuple(_waypoints(p) for p in d["approach_paths"]),
            "return_path": _waypoints(d["return_path"]),
        }
    )


def _plain(obj: Any) -> Any:
    """Dataclass → JSON-ready dict/list tree (tuples become lists)."""
    if hasattr(obj, "__dataclass_fields__"):
        return {f.name: _plain(getattr(obj, f.name)) for f in fields(obj)}
    if isinstance(obj, (list, tuple)):
        return [_plain(v) for v in obj]
    return obj
