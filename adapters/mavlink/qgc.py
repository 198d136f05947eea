"""QGroundControl files: ``.plan`` (JSON, fileType Plan v1) and QGC WPL 110 ``.waypoints`` (text).

Both hold one MAVLink mission, i.e. one sortie. Files use the float frames QGC and Mission Planner
write (MAV_FRAME_GLOBAL_RELATIVE_ALT 3 and MAV_FRAME_GLOBAL 0); the vehicle link uses their _INT twins.
"""

from __future__ import annotations

import math
from typing import Any

from ofs_mission.adapters.mavlink.items import NAV_WAYPOINT, MissionItem, mission_items
from ofs_mission.adapters.route import transit_speed_m_s
from ofs_mission.fileio import strict_json_dumps
from ofs_mission.mission import Mission

FILE_FRAME = {5: 0, 6: 3, 11: 10}  # MAV_FRAME_*_INT → the float frame files use
FIRMWARE_TYPE = {"px4": 12, "ardupilot": 3}  # MAV_AUTOPILOT_PX4, MAV_AUTOPILOT_ARDUPILOTMEGA
VEHICLE_MULTIROTOR = 2  # MAV_TYPE_QUADROTOR
ALT_MODE_RELATIVE = 1  # QGC AltitudeMode: relative to launch


def _json_float(v: float) -> float | None:
    """QGC writes NaN params as null."""
    return None if math.isnan(v) else float(v)


def _coords(it: MissionItem) -> tuple[float, float]:
    """x/y as a file shows them: degrees in global frames, raw param5/6 otherwise."""
    if it.is_global:
        return it.x / 1e7, it.y / 1e7
    return float(it.x), float(it.y)


def _without_home(items: list[MissionItem]) -> list[MissionItem]:
    """Drop ArduPilot's seq-0 home item (files carry home separately)."""
    if items and items[0].is_home:
        return items[1:]
    return items


def plan_item(it: MissionItem, jump_id: int) -> dict[str, Any]:
    """One QGC SimpleItem; coordinates only on items that have a position."""
    x, y = _coords(it)
    out: dict[str, Any] = {
        "autoContinue": bool(it.autocontinue),
        "command": it.command,
        "doJumpId": jump_id,
        "frame": FILE_FRAME.get(it.frame, it.frame),
        "params": [_json_float(v) for v in (it.param1, it.param2, it.param3, it.param4, x, y, it.z)],
        "type": "SimpleItem",
    }
    if it.is_global:
        out.update({"AMSLAltAboveTerrain": None, "Altitude": float(it.z), "AltitudeMode": ALT_MODE_RELATIVE})
    return out


def plan_dict(mission: Mission, sortie: int, firmware: str = "px4") -> dict[str, Any]:
    """The QGC ``.plan`` document of one sortie."""
    items = _without_home(mission_items(mission, sortie, firmware))
    home = mission.home
    speeds = [leg.speed_m_s for leg in mission.sortie_legs(sortie)]
    return {
        "fileType": "Plan",
        "geoFence": {"circles": [], "polygons": [], "version": 2},
        "groundStation": "OpenFlyScan",
        "mission": {
            "cruiseSpeed": round(transit_speed_m_s(mission), 3),
            "firmwareType": FIRMWARE_TYPE[firmware],
            "globalPlanAltitudeMode": ALT_MODE_RELATIVE,
            "hoverSpeed": round(max(speeds), 3),
            "items": [plan_item(it, k + 1) for k, it in enumerate(items)],
            "plannedHomePosition": [home.lat_deg, home.lon_deg, home.alt_amsl_m],
            "vehicleType": VEHICLE_MULTIROTOR,
            "version": 2,
        },
        "rallyPoints": {"points": [], "version": 2},
        "version": 1,
    }


def plan_bytes(mission: Mission, sortie: int, firmware: str = "px4") -> bytes:
    """``.plan`` file contents (QGC's 4-space JSON layout)."""
    return (strict_json_dumps(plan_dict(mission, sortie, firmware), indent=4, sort_keys=True) + "\n").encode("utf-8")


def _num(v: float) -> str:
    """Shortest text that reads back as the same float32 (``nan`` for NaN)."""
    return "nan" if math.isnan(v) else format(float(v), ".9g")


def waypoints_lines(items: list[MissionItem], home: tuple[float, float, float]) -> list[str]:
    """QGC WPL 110 lines: home as line 0 (current = 1), then the mission renumbered from 1."""
    lines = ["QGC WPL 110", "\t".join(["0", "1", "0", str(NAV_WAYPOINT), "0", "0", "0", "0",
                                       f"{home[0]:.8f}", f"{home[1]:.8f}", _num(home[2]), "1"])]
    for k, it in enumerate(_without_home(items), start=1):
        x, y = _coords(it)
        xy = [f"{x:.8f}", f"{y:.8f}"] if it.is_global else [_num(x), _num(y)]
        fields = [str(k), "0", str(FILE_FRAME.get(it.frame, it.frame)), str(it.command),
                  *(_num(v) for v in (it.param1, it.param2, it.param3, it.param4)), *xy, _num(it.z),
                  str(it.autocontinue)]
        lines.append("\t".join(fields))
    return lines


def waypoints_bytes(mission: Mission, sortie: int, firmware: str = "px4") -> bytes:
    """``.waypoints`` file contents of one sortie."""
    h = mission.home
    lines = waypoints_lines(mission_items(mission, sortie, firmware), (h.lat_deg, h.lon_deg, h.alt_amsl_m))
    return ("\n".join(lines) + "\n").encode("utf-8")
