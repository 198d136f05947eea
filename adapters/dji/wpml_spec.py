"""WPML element order and required fields, as small tables from DJI's Cloud-API-Doc ``dji-wpml`` pages.

Each table lists, for one parent element, its children in the order DJI's reference and examples give
them, with ``True`` (required), ``False`` (optional) or a condition on the parent (required when it holds,
e.g. ``ellipsoidHeight`` when ``useGlobalHeight`` is 0). ``check_kmz`` returns every violation (unknown or
out-of-order element, missing required one, value out of its documented range); the exporter refuses a
KMZ with any, and the tests run it on every KMZ written.
"""

from __future__ import annotations

import io
import zipfile
from collections.abc import Callable

from lxml import etree

KML_NS = "http://www.opengis.net/kml/2.2"
WPML_NS = "http://www.dji.com/wpmz/1.0.2"
Need = bool | Callable[[etree._Element], bool]


def _child_text(el: etree._Element, tag: str) -> str | None:
    found = el.find(f"{{{WPML_NS}}}{tag}")
    return None if found is None else (found.text or "").strip()


def _is(tag: str, value: str) -> Callable[[etree._Element], bool]:
    return lambda el: _child_text(el, tag) == value


def _continuity(el: etree._Element) -> bool:
    mode = _child_text(el, "globalWaypointTurnMode") or ""
    return "ContinuityCurvature" in mode and "Discontinuity" not in mode


MISSION_CONFIG: list[tuple[str, Need]] = [
    ("flyToWaylineMode", True), ("finishAction", True), ("exitOnRCLost", True),
    ("executeRCLostAction", _is("exitOnRCLost", "executeLostAction")), ("takeOffSecurityHeight", True),
    ("takeOffRefPoint", False), ("takeOffRefPointAGLHeight", False), ("globalTransitionalSpeed", True),
    ("globalRTHHeight", True), ("droneInfo", True), ("payloadInfo", True)]
TABLES: dict[tuple[str, str], list[tuple[str, Need]]] = {
    ("template", "Document"): [("author", False), ("createTime", True), ("updateTime", True),
                               ("missionConfig", True), ("Folder", True)],
    ("waylines", "Document"): [("missionConfig", True), ("Folder", True)],
    ("*", "missionConfig"): MISSION_CONFIG,
    ("*", "droneInfo"): [("droneEnumValue", True), ("droneSubEnumValue", True)],
    ("*", "payloadInfo"): [("payloadEnumValue", True), ("payloadSubEnumValue", False),
                           ("payloadPositionIndex", True)],
    ("template", "Folder"): [
        ("templateType", True), ("templateId", True), ("waylineCoordinateSysParam", True),
        ("autoFlightSpeed", True), ("globalHeight", True), ("gimbalPitchMode", True),
        ("globalWaypointHeadingParam", False), ("globalWaypointTurnMode", True),
        ("globalUseStraightLine", _continuity), ("Placemark", True)],
    ("waylines", "Folder"): [("templateId", True), ("executeHeightMode", True), ("waylineId", True),
                             ("distance", False), ("duration", False), ("autoFlightSpeed", True), ("Placemark", True)],
    ("*", "waylineCoordinateSysParam"): [("coordinateMode", True), ("heightMode", True),
                                         ("positioningType", False)],
    ("template", "Placemark"): [
        ("isRisky", False), ("Point", True), ("index", True), ("ellipsoidHeight", _is("useGlobalHeight", "0")),
        ("height", _is("useGlobalHeight", "0")), ("useGlobalHeight", True), ("useGlobalSpeed", True),
        ("waypointSpeed", _is("useGlobalSpeed", "0")), ("useGlobalHeadingParam", True),
        ("waypointHeadingParam", _is("useGlobalHeadingParam", "0")), ("useGlobalTurnParam", True),
        ("waypointTurnParam", _is("useGlobalTurnParam", "0")), ("useStraightLine", False),
        ("gimbalPitchAngle", lambda pm: _child_text(pm.getparent(), "gimbalPitchMode") == "usePointSetting"),
        ("actionGroup", False)],
    ("waylines", "Placemark"): [
        ("isRisky", False), ("Point", True), ("index", True), ("executeHeight", True), ("waypointSpeed", True),
        ("waypointHeadingParam", True), ("waypointTurnParam", True), ("useStraightLine", False),
        ("actionGroup", False)],
    ("*", "waypointHeadingParam"): [
        ("waypointHeadingMode", True), ("waypointHeadingAngle", _is("waypointHeadingMode", "smoothTransition")),
        ("waypointPoiPoint", False), ("waypointHeadingAngleEnable", False), ("waypointHeadingPathMode", False),
        ("waypointHeadingPoiIndex", False)],
    ("*", "waypointTurnParam"): [("waypointTurnMode", True), ("waypointTurnDampingDist", False)],
    ("*", "actionGroup"): [("actionGroupId", True), ("actionGroupStartIndex", True), ("actionGroupEndIndex", True),
                           ("actionGroupMode", True), ("actionTrigger", True), ("action", True)],
    ("*", "actionTrigger"): [("actionTriggerType", True), ("actionTriggerParam", lambda t: _child_text(
        t, "actionTriggerType") in ("multipleTiming", "multipleDistance"))],
    ("*", "action"): [("actionId", True), ("actionActuatorFunc", True), ("actionActuatorFuncParam", True)],
}
TABLES[("*", "globalWaypointHeadingParam")] = TABLES[("*", "waypointHeadingParam")]
ACTION_PARAMS = {  # required parameters per actuator function (common-element)
    "takePhoto": ("payloadPositionIndex",),
    "gimbalRotate": ("gimbalRotateMode", "gimbalPitchRotateEnable", "gimbalPitchRotateAngle", "gimbalRollRotateEnable",
                     "gimbalYawRotateEnable", "gimbalRotateTimeEnable", "payloadPositionIndex"),
    "hover": ("hoverTime",),
}
RANGES = {"globalTransitionalSpeed": (1.0, 11.99), "autoFlightSpeed": (1.0, 15.0), "waypointSpeed": (1.0, 15.0),
          "takeOffSecurityHeight": (1.2, 1500.0), "globalRTHHeight": (2.0, 1500.0),
          "waypointHeadingAngle": (-180.0, 180.0), "gimbalPitchRotateAngle": (-90.0, 35.0),
          "gimbalPitchAngle": (-90.0, 35.0)}
ENUMS = {"gimbalPitchMode": ("manual", "usePointSetting"), "gimbalRotateMode": ("absoluteAngle",),
         "actionTriggerType": ("reachPoint", "betweenAdjacentPoints", "multipleTiming", "multipleDistance"),
         "templateType": ("waypoint",), "executeHeightMode": ("WGS84", "relativeToStartPoint")}


def _local(el: etree._Element) -> str:
    return etree.QName(el).localname


def _check_children(el: etree._Element, table: list[tuple[str, Need]], where: str) -> list[str]:
    order = [tag for tag, _ in table]
    problems, last = [], -1
    names = [_local(c) for c in el if isinstance(c.tag, str)]
    for name in names:
        if name not in order:
            problems.append(f"{where}: unexpected <{name}>")
            continue
        pos = order.index(name)
        if pos < last:
            problems.append(f"{where}: <{name}> out of order (after <{order[last]}>)")
        last = max(last, pos)
    for tag, need in table:
        required = need(el) if callable(need) else need
        if required and tag not in names:
            problems.append(f"{where}: missing required <{tag}>")
    return problems


def _check_values(el: etree._Element, where: str) -> list[str]:
    name, text = _local(el), (el.text or "").strip()
    if name in RANGES:
        lo, hi = RANGES[name]
        try:
            ok = lo <= float(text) <= hi
        except ValueError:
            ok = False
        if not ok:
            return [f"{where}: <{name}> {text!r} outside [{lo:g}, {hi:g}]"]
    if name in ENUMS and text not in ENUMS[name]:
        return [f"{where}: <{name}> {text!r} not one of {', '.join(ENUMS[name])}"]
    if name == "action":
        func = _child_text(el, "actionActuatorFunc") or ""
        params = el.find(f"{{{WPML_NS}}}actionActuatorFuncParam")
        have = set() if params is None else {_local(c) for c in params}
        return [f"{where}: {func} lacks <{p}>" for p in ACTION_PARAMS.get(func, ()) if p not in have]
    return []


def check_document(root: etree._Element, kind: str) -> list[str]:
    """Every violation in one parsed ``template.kml`` (kind ``template``) or ``waylines.wpml`` (``waylines``)."""
    problems: list[str] = []
    for el in root.iter():
        if not isinstance(el.tag, str):
            continue
        name = _local(el)
        where = f"{kind}:{name}"
        table = TABLES.get((kind, name)) or TABLES.get(("*", name))
        if table is not None:
            problems += _check_children(el, table, where)
        problems += _check_values(el, where)
    folder = root.find(f"{{{KML_NS}}}Document/{{{KML_NS}}}Folder")
    if folder is not None:
        idx = [_child_text(pm, "index") for pm in folder.findall(f"{{{KML_NS}}}Placemark")]
        if idx != [str(k) for k in range(len(idx))]:
            problems.append(f"{kind}: Placemark indices are not 0, 1, 2, …")
    return problems


def check_kmz(data: bytes) -> list[str]:
    """Every violation in a KMZ's ``wpmz/template.kml`` and ``wpmz/waylines.wpml``."""
    with zipfile.ZipFile(io.BytesIO(data)) as zf:
        names = set(zf.namelist())
        missing = [n for n in ("wpmz/template.kml", "wpmz/waylines.wpml") if n not in names]
        if missing:
            return [f"KMZ lacks {', '.join(missing)}"]
        return (check_document(etree.fromstring(zf.read("wpmz/template.kml")), "template")
                + check_document(etree.fromstring(zf.read("wpmz/waylines.wpml")), "waylines"))
