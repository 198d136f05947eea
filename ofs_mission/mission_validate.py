"""Value checks of an ``ofs.mission/1`` document: the shipped JSON Schema, then the physical limits.

A hand-edited or truncated mission must never reach an exporter, a vehicle or a simulator: every
command that reads a mission runs ``validate_mission_data`` first. A violation is one line naming the
JSON path, e.g. ``legs[3].waypoints[0].alt_rel_m = -50: must be > 0``.
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterator
from functools import lru_cache
from pathlib import Path
from typing import Any

from ofs_mission.errors import MissionFormatError

SCHEMA_PATH = Path(__file__).with_name("schema") / "mission-1.json"
REGULATORY_CEILING_M = 120.0  # EU open category / FAA part 107 (400 ft): the CLI default ceiling
HARD_CEILING_M = 500.0  # the planner's own limit (PlanSettings.altitude_m); nothing above it is a mission
_SPEED_TOLERANCE = 1e-6  # planned speeds are rounded to 6 decimals


def validate_mission_data(data: Any, ceiling_m: float = HARD_CEILING_M) -> None:
    """Raise ``MissionFormatError`` naming the first bad JSON path; altitudes must be in (0, ``ceiling_m``]."""
    for path, value in _non_finite(data, "", 0):
        raise MissionFormatError(f"{path or 'mission'} = {value!r}: must be a finite number")
    _check_schema(_without_bulk(data))
    _check_values(data, ceiling_m)


def _without_bulk(data: Any) -> Any:
    """``data`` with each leg's photo list cut to one entry after checking every photo here (the schema walk
    over thousands of ``[lat, lon]`` pairs costs ~70 µs each; this loop a fraction of that)."""
    legs = data.get("legs") if isinstance(data, dict) else None
    if not isinstance(legs, list):
        return data
    cut = []
    for i, leg in enumerate(legs):
        photos = leg.get("photos") if isinstance(leg, dict) else None
        if not isinstance(photos, list) or len(photos) <= 1:
            cut.append(leg)
            continue
        for j, photo in enumerate(photos):
            ok = isinstance(photo, list) and len(photo) == 2 and all(_is_number(c) for c in photo)
            _check(ok, f"legs[{i}].photos[{j}]", _short(photo), "must be [lat, lon] numbers")
        cut.append({**leg, "photos": photos[:1]})
    return {**data, "legs": cut}


def json_path(parts: Any) -> str:
    """``["legs", 3, "waypoints", 0]`` → ``legs[3].waypoints[0]``."""
    out = ""
    for p in parts:
        out += f"[{p}]" if isinstance(p, int) else (f".{p}" if out else str(p))
    return out


def _non_finite(value: Any, path: str, depth: int) -> Iterator[tuple[str, Any]]:
    if depth > 64:  # no mission field nests deeper than ~8; deeper is a malformed document
        raise MissionFormatError(f"{path}: nested deeper than 64 levels")
    if isinstance(value, float) and not math.isfinite(value):
        yield path, value
    elif isinstance(value, dict):
        for k, v in value.items():
            yield from _non_finite(v, f"{path}.{k}" if path else str(k), depth + 1)
    elif isinstance(value, (list, tuple)):
        for i, v in enumerate(value):
            yield from _non_finite(v, f"{path}[{i}]", depth + 1)


@lru_cache(maxsize=1)
def _validator() -> Any:
    import jsonschema

    return jsonschema.Draft202012Validator(json.loads(SCHEMA_PATH.read_text(encoding="utf-8")))


def _check_schema(data: Any) -> None:
    import jsonschema

    if not isinstance(data, dict) or data.get("schema") != "ofs.mission/1":
        found = data.get("schema") if isinstance(data, dict) else type(data).__name__
        raise MissionFormatError(f"not an ofs.mission/1 mission (schema: {found!r})")
    error = jsonschema.exceptions.best_match(_validator().iter_errors(data))
    if error is None:
        return
    path = json_path(error.absolute_path) or "mission"
    raise MissionFormatError(f"{path}{_shown(error)}: {_reason(error)}")


def _shown(error: Any) -> str:
    """`` = VALUE`` for scalars (what the operator typed), nothing for objects and arrays."""
    if error.validator in ("required", "additionalProperties") or isinstance(error.instance, (dict, list)):
        return ""
    text = json.dumps(error.instance)
    return f" = {text if len(text) <= 40 else text[:37] + '...'}"


def _reason(error: Any) -> str:
    v, arg = error.validator, error.validator_value
    if v in _BOUNDS and isinstance(arg, (int, float)):
        return f"must be {_BOUNDS[v]} {arg:g}"
    if v == "type":
        return f"must be of type {arg if isinstance(arg, str) else ' or '.join(arg)}"
    if v == "enum":
        return f"must be one of {', '.join(json.dumps(a) for a in arg)}"
    if v == "const":
        return f"must be {json.dumps(arg)}"
    if v == "required":
        missing = [k for k in arg if isinstance(error.instance, dict) and k not in error.instance]
        return f"missing required field {', '.join(map(repr, missing or arg))}"
    if v == "additionalProperties" and isinstance(error.instance, dict):
        allowed = error.schema.get("properties", {})
        return f"unknown field(s) {', '.join(repr(k) for k in error.instance if k not in allowed)}"
    if v == "minItems":
        return f"needs at least {arg} item(s)"
    if v == "maxItems":
        return f"allows at most {arg} item(s)"
    if v == "maxLength":
        return f"must be at most {arg} characters"
    return str(error.message)


_BOUNDS = {"exclusiveMinimum": ">", "minimum": "≥", "maximum": "≤", "exclusiveMaximum": "<"}


def _check_values(data: dict[str, Any], ceiling_m: float) -> None:
    """Limits the schema cannot express: camera-relative speeds and pitches, the ceiling, indices."""
    camera = data["camera"]
    v_max = camera["max_speed_m_s"]
    # a survey camera looks down: the gimbal's upward travel (+60° on some drones) is never planned
    pitch_range = (camera.get("gimbal_pitch_min_deg", -90.0), min(camera.get("gimbal_pitch_max_deg", 0.0), 0.0))
    _check(data["settings"]["altitude_m"] <= ceiling_m, "settings.altitude_m", data["settings"]["altitude_m"],
           _ceiling_reason(ceiling_m))
    _check_area(data["area"])
    legs = data["legs"]  # the schema asks for ≥ 1 leg, ≥ 1 sortie and ≥ 2 waypoints per leg
    for i, leg in enumerate(legs):
        where = f"legs[{i}]"
        _check(leg["index"] == i, f"{where}.index", leg["index"], f"must equal its position {i}")
        _check(0 < leg["speed_m_s"] <= v_max + _SPEED_TOLERANCE, f"{where}.speed_m_s", leg["speed_m_s"],
               f"must be in (0, {v_max:g}] m/s (the camera's maximum)")
        _check_pitch(leg["gimbal_pitch_deg"], f"{where}.gimbal_pitch_deg", pitch_range)
        for j, wp in enumerate(leg["waypoints"]):
            _check_waypoint(wp, f"{where}.waypoints[{j}]", ceiling_m, v_max, pitch_range)
        for j, (lat, lon) in enumerate(leg["photos"]):
            _check_lat_lon(lat, lon, f"{where}.photos[{j}]")
    for i, sortie in enumerate(data["sorties"]):
        _check_sortie(sortie, f"sorties[{i}]", len(legs), ceiling_m, v_max, pitch_range)


def _check_sortie(sortie: dict[str, Any], where: str, n_legs: int, ceiling_m: float, v_max: float,
                  pitch_range: tuple[float, float]) -> None:
    indices = sortie["leg_indices"]
    for k, index in enumerate(indices):
        _check(isinstance(index, int) and 0 <= index < n_legs, f"{where}.leg_indices[{k}]", index,
               f"must be a leg index 0…{n_legs - 1}")
    paths = sortie["approach_paths"]
    _check(len(paths) == len(indices), f"{where}.approach_paths", f"{len(paths)} path(s)",
           f"needs one path per leg ({len(indices)})")
    resume = sortie["resume_leg"]
    _check(resume is None or (isinstance(resume, int) and 0 <= resume < n_legs), f"{where}.resume_leg", resume,
           f"must be null or a leg index 0…{n_legs - 1}")
    for k, path in enumerate(paths):
        for j, wp in enumerate(path):
            _check_waypoint(wp, f"{where}.approach_paths[{k}][{j}]", ceiling_m, v_max, pitch_range)
    for j, wp in enumerate(sortie["return_path"]):
        _check_waypoint(wp, f"{where}.return_path[{j}]", ceiling_m, v_max, pitch_range)


def _check_waypoint(wp: dict[str, Any], where: str, ceiling_m: float, v_max: float,
                    pitch_range: tuple[float, float]) -> None:
    alt = wp["alt_rel_m"]
    _check(alt > 0, f"{where}.alt_rel_m", alt, "must be > 0")
    _check(alt <= ceiling_m, f"{where}.alt_rel_m", alt, _ceiling_reason(ceiling_m))
    _check(wp["speed_m_s"] <= v_max + _SPEED_TOLERANCE, f"{where}.speed_m_s", wp["speed_m_s"],
           f"must be ≤ {v_max:g} m/s (the camera's maximum)")
    _check_pitch(wp["gimbal_pitch_deg"], f"{where}.gimbal_pitch_deg", pitch_range)


def _check_pitch(pitch: float, where: str, pitch_range: tuple[float, float]) -> None:
    lo, hi = pitch_range
    _check(lo <= pitch <= hi, where, pitch, f"must be in [{lo:g}, {hi:g}]° (the camera's gimbal range, looking down)")


def _check_area(area: dict[str, Any]) -> None:
    polygons = [area["coordinates"]] if area["type"] == "Polygon" else area["coordinates"]
    prefix = "area.coordinates" + ("" if area["type"] == "Polygon" else "[{}]")
    for p, polygon in enumerate(polygons):
        base = prefix.format(p)
        _check(isinstance(polygon, list) and len(polygon) > 0, base, "[]", "needs at least one ring")
        for r, ring in enumerate(polygon):
            _check(isinstance(ring, list) and len(ring) >= 4, f"{base}[{r}]", _short(ring),
                   "a ring needs at least 4 positions")
            for k, pos in enumerate(ring):
                ok = isinstance(pos, list) and len(pos) >= 2 and all(_is_number(c) for c in pos)
                _check(ok, f"{base}[{r}][{k}]", _short(pos), "must be [lon, lat] numbers")
                _check_lat_lon(pos[1], pos[0], f"{base}[{r}][{k}]", lon_first=True)


def _check_lat_lon(lat: float, lon: float, where: str, lon_first: bool = False) -> None:
    first, second = (f"{where}[1]", f"{where}[0]") if lon_first else (f"{where}[0]", f"{where}[1]")
    _check(-90 <= lat <= 90, first, lat, "latitude must be in [-90, 90]")
    _check(-180 <= lon <= 180, second, lon, "longitude must be in [-180, 180]")


def _ceiling_reason(ceiling_m: float) -> str:
    return f"must be ≤ {ceiling_m:g} m (the altitude ceiling; raise it with --max-altitude when authorised)"


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def _short(value: Any) -> str:
    text = json.dumps(value)
    return text if len(text) <= 40 else text[:37] + "..."


def _check(ok: bool, where: str, value: Any, reason: str) -> None:
    if not ok:
        raise MissionFormatError(f"{where} = {value}: {reason}")
