"""DJI WPML ``.kmz``: ``wpmz/template.kml`` + ``wpmz/waylines.wpml`` for DJI Fly / MSDK v5 waypoint missions.

Elements and their order follow DJI's WPML reference (Cloud-API-Doc ``dji-wpml``: template-kml,
waylines-wpml, common-element); ``adapters/dji/wpml_spec.py`` holds the required-field tables a test checks
every KMZ against. Photo modes: ``points`` (default) puts a waypoint at every planned photo with a
``takePhoto`` on ``reachPoint`` — what DJI Fly executes; ``timed`` keeps one ``multipleTiming`` trigger per
strip, which DJI Fly is reported to ignore (the pilot starts a timed shot by hand). The gimbal is set with
``gimbalRotate`` (``absoluteAngle``) at the first waypoint of every strip and after every resume, and the
template uses ``gimbalPitchMode`` = ``usePointSetting`` with each waypoint's pitch. One KMZ holds one DJI
mission: a chunk of one sortie of at most ``camera.max_waypoints`` points.
"""

from __future__ import annotations

import os
import time
from typing import Any

from lxml import etree

from ofs_mission.adapters.dji.msdk_json import sortie_missions
from ofs_mission.adapters.export import zip_bytes
from ofs_mission.mission import Mission

KML_NS = "http://www.opengis.net/kml/2.2"
WPML_NS = "http://www.dji.com/wpmz/1.0.2"
NSMAP = {None: KML_NS, "wpml": WPML_NS}
DEFAULT_DRONE_ENUM = 68  # Mini 4 Pro: undocumented, open projects use 68 (survey-planning.md)
PAYLOAD_ENUM = 0  # the value DJI Fly-compatible open exporters write for consumer-drone cameras
MAX_TRANSITIONAL_SPEED = 10.0  # m/s; DJI Fly reportedly resets speeds at >= 12 m/s
PHOTO_MODES = ("points", "timed")
TURN_MODE = "toPointAndStopWithDiscontinuityCurvature"
TIMED_INSTRUCTION = ("timed photo mode: DJI Fly does not start the KMZ's interval trigger by itself — before "
                     "starting each mission, set the camera to Timed Shot every {interval} s and start it at the first "
                     "waypoint; stop it when the mission finishes")


def _w(parent: etree._Element, tag: str, text: Any = None) -> etree._Element:
    el = etree.SubElement(parent, f"{{{WPML_NS}}}{tag}")
    if text is not None:
        el.text = _fmt(text)
    return el


def _fmt(v: Any) -> str:
    if isinstance(v, bool):
        return "1" if v else "0"
    if isinstance(v, float):
        return format(round(v, 9), "g") if abs(v) < 1e6 else repr(v)
    return str(v)


def _mission_config(doc: etree._Element, mission: Mission, last: bool) -> None:
    cfg = _w(doc, "missionConfig")
    _w(cfg, "flyToWaylineMode", "safely")
    _w(cfg, "finishAction", "goHome" if last else "noAction")
    _w(cfg, "exitOnRCLost", "executeLostAction")
    _w(cfg, "executeRCLostAction", "goBack")
    _w(cfg, "takeOffSecurityHeight", 20)
    _w(cfg, "globalTransitionalSpeed", round(min(mission.camera.max_speed_m_s, MAX_TRANSITIONAL_SPEED), 3))
    _w(cfg, "globalRTHHeight", round(mission.settings.altitude_m, 3))
    drone = _w(cfg, "droneInfo")
    _w(drone, "droneEnumValue", mission.camera.wpml_drone_enum or DEFAULT_DRONE_ENUM)
    _w(drone, "droneSubEnumValue", mission.camera.wpml_drone_sub_enum or 0)
    payload = _w(cfg, "payloadInfo")
    _w(payload, "payloadEnumValue", PAYLOAD_ENUM)
    _w(payload, "payloadSubEnumValue", 0)
    _w(payload, "payloadPositionIndex", 0)


def _heading_param(pm: etree._Element, heading_deg: float, tag: str = "waypointHeadingParam") -> None:
    hp = _w(pm, tag)
    h = (heading_deg + 180.0) % 360.0 - 180.0  # WPML wants [-180, 180]
    _w(hp, "waypointHeadingMode", "smoothTransition")
    _w(hp, "waypointHeadingAngle", round(h, 3))
    _w(hp, "waypointPoiPoint", "0.000000,0.000000,0.000000")
    _w(hp, "waypointHeadingAngleEnable", 1)  # DJI Fly writes it, = 1 when the angle is used
    _w(hp, "waypointHeadingPathMode", "followBadArc")
    _w(hp, "waypointHeadingPoiIndex", 0)


def _turn_param(pm: etree._Element) -> None:
    tp = _w(pm, "waypointTurnParam")
    _w(tp, "waypointTurnMode", TURN_MODE)
    _w(tp, "waypointTurnDampingDist", 0)


def _action(group: etree._Element, action_id: int, func: str, params: dict[str, Any]) -> None:
    a = _w(group, "action")
    _w(a, "actionId", action_id)
    _w(a, "actionActuatorFunc", func)
    p = _w(a, "actionActuatorFuncParam")
    for k, v in params.items():
        _w(p, k, v)


def _gimbal(pitch: float) -> dict[str, Any]:
    return {"gimbalHeadingYawBase": "aircraft", "gimbalRotateMode": "absoluteAngle", "gimbalPitchRotateEnable": 1,
            "gimbalPitchRotateAngle": round(pitch, 3), "gimbalRollRotateEnable": 0, "gimbalRollRotateAngle": 0,
            "gimbalYawRotateEnable": 0, "gimbalYawRotateAngle": 0, "gimbalRotateTimeEnable": 0,
            "gimbalRotateTime": 0, "payloadPositionIndex": 0}


def _photo(suffix: str) -> dict[str, Any]:
    return {"payloadPositionIndex": 0, "fileSuffix": suffix, "useGlobalPayloadLensIndex": 0}


class _Groups:
    """Numbers action groups and actions as WPML wants (unique ids, one group per trigger)."""

    def __init__(self) -> None:
        self.group_id = 0
        self.action_id = 0

    def add(self, pm: etree._Element, start: int, end: int, trigger: str, param: float | None,
            actions: list[tuple[str, dict[str, Any]]]) -> None:
        """One actionGroup on placemark ``pm`` covering points ``start``..``end``."""
        g = _w(pm, "actionGroup")
        _w(g, "actionGroupId", self.group_id)
        _w(g, "actionGroupStartIndex", start)
        _w(g, "actionGroupEndIndex", end)
        _w(g, "actionGroupMode", "sequence")
        t = _w(g, "actionTrigger")
        _w(t, "actionTriggerType", trigger)
        if param is not None:
            _w(t, "actionTriggerParam", round(param, 3))
        for func, params in actions:
            _action(g, self.action_id, func, params)
            self.action_id += 1
        self.group_id += 1


def _points(actions: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """go_to actions, each with the non-go_to actions that follow it (``after``) and precede it (``before``).

    A gimbal pitch belongs to the next go-to (a strip's first waypoint), except right after a resume point,
    where the resumed mission sets it at its first waypoint.
    """
    points: list[dict[str, Any]] = []
    pending: list[dict[str, Any]] = []
    for a in actions:
        if a["type"] == "go_to":
            points.append({**a, "before": pending, "after": []})
            pending = []
        elif points and not (a["type"] == "gimbal_pitch" and points[-1].get("role") != "resume"):
            points[-1]["after"].append(a)
        else:
            pending.append(a)
    if pending and points:
        points[-1]["after"] += pending
    return points


def _pitches(points: list[dict[str, Any]]) -> list[float]:
    """The gimbal pitch at every point (the last one set at or before it; nadir before the first)."""
    out, pitch = [], -90.0
    for p in points:
        for a in p["before"] + p["after"]:
            if a["type"] == "gimbal_pitch":
                pitch = a["pitch_deg"]
        out.append(pitch)
    return out


def _placemark_actions(groups: _Groups, pm: etree._Element, k: int, p: dict[str, Any], points: list[dict]) -> None:
    """reachPoint gimbal/photo actions and interval trigger groups of point ``k``."""
    reach: list[tuple[str, dict[str, Any]]] = []
    for a in p["before"] + p["after"]:
        if a["type"] == "gimbal_pitch":
            reach.append(("gimbalRotate", _gimbal(a["pitch_deg"])))
        elif a["type"] == "take_photo":
            reach.append(("takePhoto", _photo(f"p{k}")))
        elif a["type"] == "hover":
            reach.append(("hover", {"hoverTime": a["duration_s"]}))
    if reach:
        groups.add(pm, k, k, "reachPoint", None, reach)
    for a in p["after"]:
        if a["type"] == "start_interval_shooting":
            end = next((j for j in range(k + 1, len(points))
                        if any(b["type"] == "stop_interval_shooting" for b in points[j]["after"])), len(points) - 1)
            groups.add(pm, k, end, "multipleTiming", a["interval_s"], [("takePhoto", _photo(f"leg{k}"))])


def _template_folder_head(folder: etree._Element, mission: Mission, speed: float, heading: float) -> None:
    """template.kml Folder elements before the Placemarks (waypoint template, spec order)."""
    _w(folder, "templateType", "waypoint")
    _w(folder, "templateId", 0)
    csp = _w(folder, "waylineCoordinateSysParam")
    _w(csp, "coordinateMode", "WGS84")
    _w(csp, "heightMode", "relativeToStartPoint")
    _w(folder, "autoFlightSpeed", speed)
    _w(folder, "globalHeight", round(mission.settings.altitude_m, 3))
    _w(folder, "gimbalPitchMode", "usePointSetting")
    _heading_param(folder, heading, "globalWaypointHeadingParam")
    _w(folder, "globalWaypointTurnMode", TURN_MODE)
    _w(folder, "globalUseStraightLine", 1)


def _placemark(folder: etree._Element, k: int, p: dict[str, Any], speed: float, pitch: float,
               waylines: bool) -> etree._Element:
    pm = etree.SubElement(folder, f"{{{KML_NS}}}Placemark")
    pt = etree.SubElement(pm, f"{{{KML_NS}}}Point")
    etree.SubElement(pt, f"{{{KML_NS}}}coordinates").text = f"{p['lon_deg']:.9f},{p['lat_deg']:.9f}"
    _w(pm, "index", k)
    if waylines:
        _w(pm, "executeHeight", p["alt_rel_m"])
    else:  # relativeToStartPoint: ellipsoidHeight = height (template-kml spec)
        _w(pm, "ellipsoidHeight", p["alt_rel_m"])
        _w(pm, "height", p["alt_rel_m"])
        _w(pm, "useGlobalHeight", 0)
        _w(pm, "useGlobalSpeed", 0)
    _w(pm, "waypointSpeed", speed)
    if not waylines:
        _w(pm, "useGlobalHeadingParam", 0)
    _heading_param(pm, p["heading_deg"])
    if not waylines:
        _w(pm, "useGlobalTurnParam", 0)
    _turn_param(pm)
    _w(pm, "useStraightLine", 1)
    if not waylines:
        _w(pm, "gimbalPitchAngle", round(pitch, 3))
    return pm


def _folder(doc: etree._Element, mission: Mission, actions: list[dict[str, Any]], waylines: bool) -> None:
    folder = etree.SubElement(doc, f"{{{KML_NS}}}Folder")
    points = _points(actions)
    speed = points[-1]["speed_m_s"] if points else 1.0
    if waylines:
        _w(folder, "templateId", 0)
        _w(folder, "executeHeightMode", "relativeToStartPoint")
        _w(folder, "waylineId", 0)
        _w(folder, "autoFlightSpeed", speed)
    else:
        _template_folder_head(folder, mission, speed, points[0]["heading_deg"] if points else 0.0)
    groups = _Groups()
    for k, (p, pitch) in enumerate(zip(points, _pitches(points), strict=True)):
        nxt = points[k + 1]["speed_m_s"] if k + 1 < len(points) else p["speed_m_s"]  # WPML: speed to the next point
        pm = _placemark(folder, k, p, nxt, pitch, waylines)
        _placemark_actions(groups, pm, k, p, points)


def _document(mission: Mission, actions: list[dict[str, Any]], last: bool, waylines: bool, created_ms: int) -> bytes:
    root = etree.Element(f"{{{KML_NS}}}kml", nsmap=NSMAP)
    doc = etree.SubElement(root, f"{{{KML_NS}}}Document")
    if not waylines:
        _w(doc, "author", "OpenFlyScan")
        _w(doc, "createTime", created_ms)
        _w(doc, "updateTime", created_ms)
    _mission_config(doc, mission, last)
    _folder(doc, mission, actions, waylines)
    return etree.tostring(root, xml_declaration=True, encoding="UTF-8", pretty_print=True)


def _now_ms(created_ms: int | None) -> int:
    """``created_ms``, else ``SOURCE_DATE_EPOCH`` (reproducible builds, in s), else now — in Unix ms."""
    if created_ms is not None:
        return int(created_ms)
    epoch = os.environ.get("SOURCE_DATE_EPOCH", "").strip()
    return int(epoch) * 1000 if epoch.isdigit() else int(time.time() * 1000)


def _check_mode(photos: str) -> None:
    if photos not in PHOTO_MODES:
        from ofs_mission.errors import MissionFormatError

        raise MissionFormatError(f"unknown KMZ photo mode {photos!r} (choose {', '.join(PHOTO_MODES)})")


def _chunks(mission: Mission, sortie: int, photos: str) -> list[list[dict[str, Any]]]:
    _check_mode(photos)
    return sortie_missions(mission, sortie, photo_points=photos == "points", gimbal_every_leg=True)


def _kmz(mission: Mission, actions: list[dict[str, Any]], last: bool, created_ms: int) -> bytes:
    """One KMZ, refused unless it passes the WPML order/required-field tables (``wpml_spec``)."""
    from ofs_mission.adapters.dji.wpml_spec import check_kmz
    from ofs_mission.errors import MissionFormatError

    data = zip_bytes([(name, _document(mission, actions, last, waylines, created_ms))
                      for name, waylines in (("wpmz/template.kml", False), ("wpmz/waylines.wpml", True))])
    problems = check_kmz(data)
    if problems:
        raise MissionFormatError(f"KMZ would not conform to WPML: {problems[0]} ({len(problems)} problem(s))")
    return data


def kmz_bytes(mission: Mission, sortie: int, part: int = 0, *, photos: str = "points",
              created_ms: int | None = None) -> bytes:
    """The KMZ of DJI mission ``part`` of ``sortie`` (0-based indices; see ``part_count``)."""
    chunks = _chunks(mission, sortie, photos)
    return _kmz(mission, chunks[part], part == len(chunks) - 1, _now_ms(created_ms))


def sortie_kmzs(mission: Mission, sortie: int, *, photos: str = "points", created_ms: int | None = None) -> list[bytes]:
    """Every KMZ of ``sortie``, one per DJI mission, from one pass over the sortie."""
    chunks = _chunks(mission, sortie, photos)
    ms = _now_ms(created_ms)
    return [_kmz(mission, actions, k == len(chunks) - 1, ms) for k, actions in enumerate(chunks)]


def part_count(mission: Mission, sortie: int, *, photos: str = "points") -> int:
    """How many DJI missions (KMZ files) sortie ``sortie`` needs."""
    return len(_chunks(mission, sortie, photos))


def waypoint_counts(mission: Mission, sortie: int, *, photos: str = "points") -> list[int]:
    """Waypoints of each KMZ of ``sortie`` (what the pilot sees in DJI Fly)."""
    return [sum(a["type"] == "go_to" for a in acts) for acts in _chunks(mission, sortie, photos)]


def point_mode_flight_time_s(mission: Mission, sortie: int) -> float:
    """The sortie's flight time when DJI Fly stops at every photo waypoint (``points`` mode, stop-and-go turn
    mode): the plan's time plus v/a per extra stop (a segment flown from rest to rest takes d/v + v/a)."""
    accel = mission.camera.max_accel_m_s2
    extra = sum(max(0, leg.photo_count - 2) * leg.speed_m_s / accel for leg in mission.sortie_legs(sortie))
    return mission.sorties[sortie].flight_time_s + extra


def timed_instruction(mission: Mission) -> str:
    """The line printed for the pilot when the KMZ uses the timed photo mode."""
    intervals = sorted({round(leg.capture.interval_s, 1) for leg in mission.legs if leg.capture.mode == "interval"})
    return TIMED_INSTRUCTION.format(interval=" or ".join(f"{v:g}" for v in intervals) or "?")
