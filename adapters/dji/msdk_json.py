"""``ofs.dji-mission/1``: per sortie, the ordered actions a DJI Mobile SDK app executes as they are.

Two execution modes from the camera profile: ``waypoint`` (MSDK v5 waypoint missions, e.g. Mini 4 Pro)
and ``virtual_stick`` (MSDK v4 drones without waypoint missions, e.g. Mini 2: the app flies point to
point). Each sortie is cut into missions of at most ``camera.max_waypoints`` go-to actions (DJI Fly is
reported to fail above ~99); a cut never falls inside a capturing leg unless a leg alone is too long, and
the next mission resumes at the point where the last one stopped. See ``adapters/dji/README.md``.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ofs_mission.adapters.route import RoutePoint, sortie_indices, sortie_route, transit_speed_m_s
from ofs_mission.errors import MissionFormatError
from ofs_mission.fileio import strict_json_dumps
from ofs_mission.mission import Leg, Mission, Waypoint

SCHEMA = "ofs.dji-mission/1"
SCHEMA_PATH = Path(__file__).with_name("schema") / "dji-mission-1.json"
MIN_WAYPOINTS = 2  # MSDK waypoint missions need at least two


@dataclass
class _Segment:
    """A go-to and the actions that run once it is reached; ``shooting``/``pitch`` = state after them."""

    go_to: dict[str, Any]
    after: list[dict[str, Any]] = field(default_factory=list)
    before: list[dict[str, Any]] = field(default_factory=list)  # run on the way, before reaching go_to
    shooting: float | None = None  # interval_s while interval shooting runs after this segment
    pitch: float = -90.0


def execution_mode(mission: Mission) -> str:
    """``waypoint`` when the drone flies MSDK waypoint missions, else ``virtual_stick``."""
    return "waypoint" if mission.camera.supports_waypoint_mission else "virtual_stick"


def _go_to(w: Waypoint | tuple[float, float], role: str, speed: float, alt: float, heading: float) -> dict[str, Any]:
    lat, lon = (w.lat_deg, w.lon_deg) if isinstance(w, Waypoint) else w
    return {"type": "go_to", "role": role, "lat_deg": round(lat, 9), "lon_deg": round(lon, 9),
            "alt_rel_m": round(alt, 3), "speed_m_s": round(speed, 3), "heading_deg": round(heading % 360.0, 3)}


def _leg_segments(leg: Leg, transit: float, pitch_before: float, photo_points: bool = False) -> list[_Segment]:
    """Entry … exit of one leg: interval shooting between them, or a photo at every planned position.

    ``photo_points`` puts a go-to with a photo at every planned position of interval legs too (DJI Fly KMZ).
    """
    entry, exit_ = leg.waypoints[0], leg.waypoints[-1]
    pitch = leg.gimbal_pitch_deg
    before = [] if abs(pitch - pitch_before) < 1e-3 else [{"type": "gimbal_pitch", "pitch_deg": round(pitch, 3)}]
    if leg.capture.mode == "interval" and not (photo_points and leg.photos):
        first = _Segment(go_to=_go_to(entry, "entry", transit, entry.alt_rel_m, entry.heading_deg), before=before,
                         after=[{"type": "start_interval_shooting", "interval_s": round(leg.capture.interval_s, 3)}],
                         shooting=leg.capture.interval_s, pitch=pitch)
        last = _Segment(go_to=_go_to(exit_, "exit", leg.speed_m_s, exit_.alt_rel_m, exit_.heading_deg),
                        after=[{"type": "stop_interval_shooting"}], pitch=pitch)
        return [first, last]
    photos = list(leg.photos) or [(entry.lat_deg, entry.lon_deg), (exit_.lat_deg, exit_.lon_deg)]
    segs = []
    for k, p in enumerate(photos):
        role = "entry" if k == 0 else ("exit" if k == len(photos) - 1 else "photo")
        speed = transit if k == 0 else leg.speed_m_s
        segs.append(_Segment(go_to=_go_to(p, role, speed, entry.alt_rel_m, entry.heading_deg),
                             before=before if k == 0 else [], after=[{"type": "take_photo"}], pitch=pitch))
    return segs


def _sortie_segments(mission: Mission, sortie: int, photo_points: bool = False,
                     gimbal_every_leg: bool = False) -> list[_Segment]:
    transit = transit_speed_m_s(mission)
    segs: list[_Segment] = []
    pitch = 1e9  # unknown: the first leg always sets the gimbal
    for p in sortie_route(mission, sortie):
        if p.role == "exit":
            continue  # emitted with its entry
        if p.role == "entry":
            assert p.leg is not None
            segs += _leg_segments(p.leg, transit, 1e9 if gimbal_every_leg else pitch, photo_points)
            pitch = p.leg.gimbal_pitch_deg
        else:
            segs.append(_transit_segment(p, pitch))
    return segs


def _transit_segment(p: RoutePoint, pitch: float) -> _Segment:
    w = p.waypoint
    return _Segment(go_to=_go_to(w, p.role, w.speed_m_s, w.alt_rel_m, w.heading_deg), pitch=pitch)


def _cut(segs: list[_Segment], limit: int) -> list[tuple[int, int]]:
    """[start, end) index ranges of segments per mission; a resumed mission spends one go-to on the resume."""
    if limit < MIN_WAYPOINTS + 1:
        raise MissionFormatError(f"camera.max_waypoints must be at least {MIN_WAYPOINTS + 1}, got {limit}")
    ranges, a = [], 0
    while a < len(segs):
        cap = limit - (1 if a > 0 else 0)
        b = min(len(segs), a + cap)
        if b < len(segs):
            idle = [k for k in range(a + 1, b) if segs[k].shooting is None]
            b = idle[-1] + 1 if idle else b
        ranges.append((a, b))
        a = b
    return ranges


def _mission_actions(segs: list[_Segment], a: int, b: int, first: bool, last: bool, takeoff_alt: float) -> list[dict]:
    actions: list[dict[str, Any]] = []
    if first:
        actions.append({"type": "takeoff", "alt_rel_m": round(takeoff_alt, 3)})
    else:  # resume where the previous mission stopped
        prev = segs[a - 1]
        actions.append({**prev.go_to, "role": "resume"})
        actions.append({"type": "gimbal_pitch", "pitch_deg": round(prev.pitch, 3)})
        if prev.shooting is not None:
            actions.append({"type": "start_interval_shooting", "interval_s": round(prev.shooting, 3)})
    for s in segs[a:b]:
        actions += s.before + [s.go_to] + s.after
    if not last and segs[b - 1].shooting is not None:
        actions.append({"type": "stop_interval_shooting"})
    actions.append({"type": "finish", "action": "go_home" if last else "hover"})
    return actions


def sortie_missions(mission: Mission, sortie: int, *, photo_points: bool = False,
                    gimbal_every_leg: bool = False) -> list[list[dict[str, Any]]]:
    """The action lists of one sortie, one per DJI mission (chunk).

    ``photo_points``: a go-to + photo at every planned photo of interval legs too; ``gimbal_every_leg``:
    a gimbal pitch at every leg entry, not only where the pitch changes (both for the DJI Fly KMZ).
    """
    segs = _sortie_segments(mission, sortie, photo_points, gimbal_every_leg)
    ranges = _cut(segs, mission.camera.max_waypoints)
    alt = mission.settings.altitude_m
    return [_mission_actions(segs, a, b, k == 0, k == len(ranges) - 1, alt) for k, (a, b) in enumerate(ranges)]


def _sortie_dict(mission: Mission, sortie: int) -> dict[str, Any]:
    s = mission.sorties[sortie]
    chunks = sortie_missions(mission, sortie)
    return {
        "index": sortie, "number": sortie + 1, "leg_indices": list(s.leg_indices),
        "image_count": s.image_count,
        "flight_time_s": round(s.flight_time_s, 1), "battery_fraction": round(s.battery_fraction, 4),
        "missions": [{"index": k, "number": k + 1, "waypoint_count": sum(a["type"] == "go_to" for a in acts),
                      "actions": acts} for k, acts in enumerate(chunks)],
    }


def dji_mission_dict(mission: Mission, sortie: int | None = None) -> dict[str, Any]:
    """The ``ofs.dji-mission/1`` document: every sortie, or only ``sortie``."""
    cam, home = mission.camera, mission.home
    return {
        "schema": SCHEMA,
        "name": mission.name,
        "drone": {"camera": cam.name, "label": cam.label, "sdk": cam.sdk, "execution_mode": execution_mode(mission),
                  "max_waypoints": cam.max_waypoints},
        "home": {"lat_deg": home.lat_deg, "lon_deg": home.lon_deg, "alt_amsl_m": home.alt_amsl_m},
        "behaviour": {"altitude_reference": "takeoff", "finish_action": "go_home", "rc_lost_action": "go_home",
                      "go_home_height_m": round(mission.settings.altitude_m, 3),
                      "transit_speed_m_s": round(transit_speed_m_s(mission), 3)},
        "sorties": [_sortie_dict(mission, i) for i in sortie_indices(mission, sortie)],
    }


def load_schema() -> dict[str, Any]:
    """The JSON Schema every export validates against."""
    return json.loads(SCHEMA_PATH.read_text(encoding="utf-8"))


def dji_json_bytes(mission: Mission, sortie: int | None = None) -> bytes:
    """The document as UTF-8 JSON, validated against the shipped schema."""
    import jsonschema

    doc = dji_mission_dict(mission, sortie)
    jsonschema.validate(doc, load_schema())
    return (strict_json_dumps(doc, indent=1) + "\n").encode("utf-8")
