"""``dryrun.json`` (``ofs.dryrun/1``): planned vs flown, the same for every engine.

Per sortie: photos planned/taken/missed, capture-position error, flight time planned vs flown, battery
planned vs used vs usable, largest deviation from the planned path. Per direction: requested vs realised front and
side overlap. Then the missed photos with their reasons, and the problems the operator must fix
before flying (any problem makes ``ofs sitl`` exit with code 3). Round trip: ``from_dict(to_dict(r)) == r``.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

import numpy as np

from ofs_mission.errors import MissionFormatError
from ofs_mission.fileio import strict_json_dumps
from ofs_mission.mission import Mission
from ofs_mission.power import PowerModel
from ofs_mission.sitl.dryrun_overlap import (
    DirectionOverlap,
    direction_overlaps,
    flown_xyz_m,
    max_path_deviation_m,
    position_errors_m,
)
from ofs_mission.sitl.flightlog import SortieFlight

SCHEMA = "ofs.dryrun/1"
OVERLAP_TOLERANCE = 0.02  # realised overlap may fall this far (absolute) below the request
WARN_FRACTION = 0.10  # flown vs planned flight time or battery energy beyond this is worth a warning


@dataclass(frozen=True, kw_only=True)
class SortieResult:
    """Planned vs flown for one sortie."""

    index: int
    completed: bool
    photos_planned: int
    photos_taken: int
    photos_missed: int
    planned_photos_uncovered: int  # planned photos on legs where no photo was taken at all
    position_error_median_m: float | None
    position_error_max_m: float | None
    flight_time_planned_s: float
    flight_time_flown_s: float
    battery_planned_wh: float = 0.0  # the planner's estimate (same PowerModel); 0 when the mission has none
    battery_used_wh: float
    battery_usable_wh: float  # battery_wh × (1 − reserve)
    battery_wh: float
    max_path_deviation_m: float
    log_start_s: float
    log_end_s: float


@dataclass(frozen=True, kw_only=True)
class MissedPhoto:
    sortie: int
    leg: int
    time_s: float
    lat_deg: float
    lon_deg: float
    reason: str


@dataclass(frozen=True, kw_only=True)
class Problem:
    """Something the operator must fix before the real flight."""

    kind: str  # "missed_photos" | "front_overlap" | "side_overlap" | "battery" | "incomplete"
    message: str
    sortie: int | None = None
    direction: str | None = None


@dataclass(frozen=True, kw_only=True)
class DryRunReport:
    mission: str
    engine: str
    power_model: dict[str, float]
    sorties: tuple[SortieResult, ...]
    directions: tuple[DirectionOverlap, ...]
    missed: tuple[MissedPhoto, ...]
    problems: tuple[Problem, ...]
    warnings: tuple[str, ...] = ()
    extra: dict[str, Any] = field(default_factory=dict, compare=False)

    @property
    def ok(self) -> bool:
        """True when the dry run found nothing the operator must fix."""
        return not self.problems

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict; unknown keys read earlier are written back."""
        return {
            **self.extra, "schema": SCHEMA, "mission": self.mission, "engine": self.engine, "ok": self.ok,
            "power_model": dict(self.power_model),
            "sorties": [{**_plain(s), "number": s.index + 1} for s in self.sorties],
            "directions": [_plain(d) for d in self.directions],
            "missed": [_plain(m) for m in self.missed], "problems": [_plain(p) for p in self.problems],
            "warnings": list(self.warnings),
        }

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> DryRunReport:
        """Parse a report dict; a wrong schema or a malformed entry is one readable error."""
        if not isinstance(data, dict) or data.get("schema") != SCHEMA:
            raise MissionFormatError(f"not an {SCHEMA} dry-run report")
        known = {"schema", "mission", "engine", "ok", "power_model", "sorties", "directions", "missed",
                 "problems", "warnings"}
        try:
            return cls(
                mission=data["mission"], engine=data["engine"], power_model=dict(data["power_model"]),
                sorties=tuple(SortieResult(**_without_number(s)) for s in data["sorties"]),
                directions=tuple(DirectionOverlap(**d) for d in data["directions"]),
                missed=tuple(MissedPhoto(**m) for m in data["missed"]),
                problems=tuple(Problem(**p) for p in data["problems"]),
                warnings=tuple(data.get("warnings", ())),
                extra={k: v for k, v in data.items() if k not in known},
            )
        except (KeyError, TypeError) as exc:
            raise MissionFormatError(f"malformed {SCHEMA} report: {exc}") from None


def _without_number(entry: Any) -> Any:
    """A sortie entry without its ``number`` (= index + 1, written for people, derived on read)."""
    return {k: v for k, v in entry.items() if k != "number"} if isinstance(entry, dict) else entry


def save_report(report: DryRunReport, path: str | Path) -> None:
    """Write ``dryrun.json`` atomically."""
    from ofs_mission.fileio import atomic_write_text

    atomic_write_text(Path(path), strict_json_dumps(report.to_dict(), indent=1) + "\n")


def load_report(path: str | Path) -> DryRunReport:
    """Read a ``dryrun.json``."""
    try:
        return DryRunReport.from_dict(json.loads(Path(path).read_text(encoding="utf-8")))
    except FileNotFoundError:
        raise MissionFormatError(f"{path}: no such dry-run report") from None
    except json.JSONDecodeError as exc:
        raise MissionFormatError(f"{path}: not valid JSON ({exc})") from None


def build_report(mission: Mission, flights: list[SortieFlight], engine: str) -> DryRunReport:
    """Compare what was flown with what was planned and list what the operator must fix."""
    power = PowerModel.from_camera(mission.camera)
    sorties = tuple(_sortie_result(mission, f, power) for f in flights)
    directions = tuple(direction_overlaps(mission, flights))
    missed = tuple(_missed(mission, f) for f in flights)
    problems = _sortie_problems(mission, sorties, flights) + _overlap_problems(directions)
    return DryRunReport(
        mission=mission.name, engine=engine,
        power_model={"hover_power_w": round(power.hover_power_w, 6), "speed_fraction": power.speed_fraction,
                     "climb_fraction": power.climb_fraction, "max_speed_m_s": power.max_speed_m_s},
        sorties=sorties, directions=directions, missed=tuple(m for group in missed for m in group),
        problems=tuple(problems), warnings=tuple(w for s in sorties for w in _plan_warnings(s)),
    )


def _plan_warnings(s: SortieResult) -> list[str]:
    """Flight time or battery energy of a completed sortie more than ``WARN_FRACTION`` off the plan."""
    out = []
    for flown, planned, unit, digits in ((s.flight_time_flown_s, s.flight_time_planned_s, "s", 0),
                                         (s.battery_used_wh, s.battery_planned_wh, "Wh", 2)):
        if s.completed and planned > 0 and abs(flown / planned - 1.0) > WARN_FRACTION:
            out.append(f"sortie {s.index + 1}: flew {flown:.{digits}f} {unit}, planned {planned:.{digits}f} {unit}")
    return out


def _sortie_result(mission: Mission, flight: SortieFlight, power: PowerModel) -> SortieResult:
    sortie, cam = mission.sorties[flight.sortie_index], mission.camera
    median, worst, uncovered = position_errors_m(mission, flight)
    rows, xyz = flight.rows, flown_xyz_m(mission, flight)
    return SortieResult(
        index=flight.sortie_index, completed=flight.completed,
        photos_planned=sum(mission.legs[i].photo_count for i in sortie.leg_indices),
        photos_taken=len(flight.taken), photos_missed=len(flight.missed), planned_photos_uncovered=uncovered,
        position_error_median_m=median, position_error_max_m=worst,
        flight_time_planned_s=sortie.flight_time_s, flight_time_flown_s=round(flight.duration_s, 3),
        battery_planned_wh=sortie.energy_wh,
        battery_used_wh=round(power.energy_wh(np.array([r.time_s for r in rows]), xyz), 4),
        battery_usable_wh=round(cam.battery_wh * (1.0 - mission.settings.reserve), 4), battery_wh=cam.battery_wh,
        max_path_deviation_m=max_path_deviation_m(mission, flight.sortie_index, xyz),
        log_start_s=rows[0].time_s if rows else 0.0, log_end_s=rows[-1].time_s if rows else 0.0,
    )


def _missed(mission: Mission, flight: SortieFlight) -> list[MissedPhoto]:
    if not flight.missed:
        return []
    xy = np.array([[s.x_m, s.y_m] for s in flight.missed])
    lonlat = mission.frame.to_wgs84_array(xy)
    return [MissedPhoto(sortie=flight.sortie_index, leg=s.leg_index, time_s=round(s.time_s, 3),
                        lat_deg=round(float(ll[1]), 9), lon_deg=round(float(ll[0]), 9), reason=s.reason)
            for s, ll in zip(flight.missed, lonlat, strict=True)]


def _sortie_problems(mission: Mission, sorties: tuple[SortieResult, ...], flights: list[SortieFlight]) -> list[Problem]:
    out = []
    cam = mission.camera
    for s, f in zip(sorties, flights, strict=True):
        n = s.index + 1  # people count sorties from 1
        if not s.completed:
            out.append(Problem(kind="incomplete", sortie=s.index,
                               message=f"sortie {n} did not land within the time limit ({'; '.join(f.notes)})"))
        if s.photos_planned and not s.photos_taken:  # else it would read as "0 missed" and odd overlaps
            out.append(Problem(kind="no_photos", sortie=s.index, message=(
                f"sortie {n}: no photo taken of {s.photos_planned} planned: the camera never triggered (check "
                "that the autopilot executes the mission's trigger commands; PX4 needs DO_SET_CAM_TRIGG_DIST)")))
        if s.photos_missed:
            legs = sorted({m.leg_index for m in f.missed})
            fast = max(mission.legs[i].speed_m_s for i in legs if i >= 0) if any(i >= 0 for i in legs) else 0.0
            out.append(Problem(kind="missed_photos", sortie=s.index, message=(
                f"sortie {n}: {s.photos_missed} photos missed on {len(legs)} legs ({f.missed[0].reason}); "
                f"legs flown at up to {fast:.1f} m/s trigger faster than the camera's "
                f"{cam.min_capture_interval_s:g} s minimum interval: replan at a lower speed")))
        if s.battery_used_wh > s.battery_usable_wh:
            out.append(Problem(kind="battery", sortie=s.index, message=(
                f"sortie {n} uses {s.battery_used_wh:.2f} Wh, more than the {s.battery_usable_wh:.2f} Wh usable "
                f"({s.battery_wh:g} Wh battery, {mission.settings.reserve:.0%} reserve): split it into more sorties")))
    return out


def _overlap_problems(directions: tuple[DirectionOverlap, ...]) -> list[Problem]:
    out = []
    for d in directions:
        for kind, realised, requested in (("front_overlap", d.front_overlap_min, d.front_overlap_requested),
                                          ("side_overlap", d.side_overlap_min, d.side_overlap_requested)):
            if realised is not None and realised < requested - OVERLAP_TOLERANCE:
                out.append(Problem(kind=kind, direction=d.direction, message=(
                    f"direction {d.direction}: realised {kind.replace('_', ' ')} {realised:.0%} is below the "
                    f"requested {requested:.0%}")))
    return out


def _plain(obj: Any) -> dict[str, Any]:
    return {f.name: getattr(obj, f.name) for f in fields(obj)}
