"""DJI WPML ``.kmz``: ``wpmz/template.kml`` + ``wpmz/waylines.wpml`` for DJI Fly / MSDK v5 waypoint missions.

Elements follow DJI's WPML reference (Cloud-API-Doc ``dji-wpml``: template-kml, waylines-wpml,
common-element): ``missionConfig`` (fly-to mode, finish and RC-lost actions, drone enum), one Folder
per wayline with Placemarks carrying ``executeHeight``, ``waypointSpeed``, heading and turn params and
``actionGroup``s (``gimbalRotate`` on reaching a leg entry; ``takePhoto`` with a ``multipleTiming``
trigger from entry to exit for interval legs, or on reaching each planned photo point for distance
legs). One KMZ holds one DJI mission: a chunk of one sortie of at most ``camera.max_waypoints``
points, the same chunks as the MSDK JSON. DJI Fly is reported to ignore KMZ interval triggers; the MSDK
JSON's interval shooting is the reliable path for consumer drones.
"""

from __future__ import annotations

from typing import Any

from lxml import etree

from ofs_mission.adapters.dji.msdk_json import sortie_missions
from ofs_mission.adapters.export import zip_bytes
from ofs_mission.mission import Mission

KML_NS = "http://www.opengis.net/kml/2.2"
WPML_NS = "http://www.dji.com/wpmz/1.0.2"
NSMAP = {None: KML_NS, "wpml": WPML_NS}
DEFAULT_DRONE_ENUM = 68  # Mini 4 Pro: undocumented, open projects use 68 (survey-planning.md)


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
    _w(cfg, "globalTransitionalSpeed", round(min(mission.camera.max_speed_m_s, 15.0), 3))
    _w(cfg, "globalRTHHeight", round(mission.settings.altitude_m, 3))
    drone = _w(cfg, "droneInfo")
    _w(drone, "droneEnumValue", mission.camera.wpml_drone_enum or DEFAULT_DRONE_ENUM)
    _w(drone, "droneSubEnumValue", mission.camera.wpml_drone_sub_enum or 0)
    payload = _w(cfg, "payloadInfo")
    _w(payload, "payloadPositionIndex", 0)


def _heading_param(pm: etree._Element, heading_deg: float) -> None:
    hp = _w(pm, "waypointHeadingParam")
    h = (heading_deg + 180.0) % 360.0 - 180.0  # WPML wants [-180, 180]
    _w(hp, "waypointHeadingMode", "smoothTransition")
    _w(hp, "waypointHeadingAngle", round(h, 3))
    _w(hp, "waypointPoiPoint", "0.000000,0.000000,0.000000")
    _w(hp, "waypointHeadingPathMode", "followBadArc")
    _w(hp, "waypointHeadingPoiIndex", 0)


def _turn_param(pm: etree._Element) -> None:
    tp = _w(pm, "waypointTurnParam")
    _w(tp, "waypointTurnMode", "toPointAndStopWithDiscontinuityCurvature")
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
    """go_to actions, each with the non-go_to actions that follow it (``after``) and precede it (``before``)."""
    points: list[dict[str, Any]] = []
    pending: list[dict[str, Any]] = []
    for a in actions:
        if a["type"] == "go_to":
            points.append({**a, "before": pending, "after": []})
            pending = []
        elif points:
            points[-1]["after"].append(a)
        else:
            pending.append(a)
    return points


def _placemark_actions(groups: _Groups, pm: etree._Element, k: int, p: dict[str, Any], points: list[dict],
                       pitch: float | None) -> float | None:
    """reachPoint gimbal/photo actions and interval/distance trigger groups of point ``k``; the new pitch."""
    reach: list[tuple[str, dict[str, Any]]] = []
    for a in p["before"] + p["after"]:
        if a["type"] == "gimbal_pitch":
            pitch = a["pitch_deg"]
            reach.append(("gimbalRotate", _gimbal(pitch)))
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
            photo = ("takePhoto", _photo(f"leg{k}"))
            groups.add(pm, k, end, "multipleTiming", a["interval_s"], [photo])
    return pitch


def _folder(doc: etree._Element, actions: list[dict[str, Any]], waylines: bool) -> None:
    folder = etree.SubElement(doc, f"{{{KML_NS}}}Folder")
    _w(folder, "templateId", 0)
    if waylines:
        _w(folder, "executeHeightMode", "relativeToStartPoint")
        _w(folder, "waylineId", 0)
    else:
        _w(folder, "templateType", "waypoint")
        csp = _w(folder, "waylineCoordinateSysParam")
        _w(csp, "coordinateMode", "WGS84")
        _w(csp, "heightMode", "relativeToStartPoint")
    points = _points(actions)
    _w(folder, "autoFlightSpeed", points[-1]["speed_m_s"] if points else 1.0)
    groups, pitch = _Groups(), None
    for k, p in enumerate(points):
        pm = etree.SubElement(folder, f"{{{KML_NS}}}Placemark")
        pt = etree.SubElement(pm, f"{{{KML_NS}}}Point")
        etree.SubElement(pt, f"{{{KML_NS}}}coordinates").text = f"{p['lon_deg']:.9f},{p['lat_deg']:.9f}"
        _w(pm, "index", k)
        nxt = points[k + 1]["speed_m_s"] if k + 1 < len(points) else p["speed_m_s"]  # WPML: speed to the next point
        if waylines:
            _w(pm, "executeHeight", p["alt_rel_m"])
        else:
            _w(pm, "height", p["alt_rel_m"])
            _w(pm, "useGlobalHeight", 0)
            _w(pm, "useGlobalSpeed", 0)
            _w(pm, "useGlobalHeadingParam", 0)
            _w(pm, "useGlobalTurnParam", 0)
        _w(pm, "waypointSpeed", nxt)
        _heading_param(pm, p["heading_deg"])
        _turn_param(pm)
        _w(pm, "useStraightLine", 1)
        pitch = _placemark_actions(groups, pm, k, p, points, pitch)


def _document(mission: Mission, actions: list[dict[str, Any]], last: bool, waylines: bool) -> bytes:
    root = etree.Element(f"{{{KML_NS}}}kml", nsmap=NSMAP)
    doc = etree.SubElement(root, f"{{{KML_NS}}}Document")
    if not waylines:
        _w(doc, "author", "OpenFlyScan")
        _w(doc, "createTime", 0)
        _w(doc, "updateTime", 0)
    _mission_config(doc, mission, last)
    _folder(doc, actions, waylines)
    return etree.tostring(root, xml_declaration=True, encoding="UTF-8", pretty_print=True)


def _kmz(mission: Mission, actions: list[dict[str, Any]], last: bool) -> bytes:
    return zip_bytes([(name, _document(mission, actions, last, waylines))
                      for name, waylines in (("wpmz/template.kml", False), ("wpmz/waylines.wpml", True))])


def kmz_bytes(mission: Mission, sortie: int, part: int = 0) -> bytes:
    """The KMZ of DJI mission ``part`` of ``sortie`` (see ``part_count``)."""
    chunks = sortie_missions(mission, sortie)
    return _kmz(mission, chunks[part], part == len(chunks) - 1)


def sortie_kmzs(mission: Mission, sortie: int) -> list[bytes]:
    """Every KMZ of ``sortie``, one per DJI mission, from one pass over the sortie."""
    chunks = sortie_missions(mission, sortie)
    return [_kmz(mission, actions, k == len(chunks) - 1) for k, actions in enumerate(chunks)]


def part_count(mission: Mission, sortie: int) -> int:
    """How many DJI missions (KMZ files) sortie ``sortie`` needs."""
    return len(sortie_missions(mission, sortie))
