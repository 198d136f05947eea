"""WPML KMZ: parsed back with lxml, every required element checked, golden XML kept."""

from __future__ import annotations

import dataclasses
import io
import zipfile

import pytest
from lxml import etree

from ofs_mission.adapters.dji import msdk_json, wpml

NS = {"kml": wpml.KML_NS, "wpml": wpml.WPML_NS}
CONFIG = ("flyToWaylineMode", "finishAction", "exitOnRCLost", "executeRCLostAction", "takeOffSecurityHeight",
          "globalTransitionalSpeed", "globalRTHHeight", "droneInfo/wpml:droneEnumValue",
          "droneInfo/wpml:droneSubEnumValue")
PLACEMARK = ("index", "executeHeight", "waypointSpeed", "waypointHeadingParam/wpml:waypointHeadingMode",
             "waypointHeadingParam/wpml:waypointHeadingAngle", "waypointTurnParam/wpml:waypointTurnMode")


def _open(data: bytes) -> dict[str, etree._Element]:
    with zipfile.ZipFile(io.BytesIO(data)) as zf:
        assert sorted(zf.namelist()) == ["wpmz/template.kml", "wpmz/waylines.wpml"]
        return {name: etree.fromstring(zf.read(name)) for name in zf.namelist()}


def _text(el: etree._Element, path: str) -> str:
    found = el.find(f"wpml:{path}", NS)
    assert found is not None, path
    return found.text


def test_waylines_have_every_required_element(dji_mission):
    docs = _open(wpml.kmz_bytes(dji_mission, 0))
    root = docs["wpmz/waylines.wpml"]
    assert root.tag == f"{{{wpml.KML_NS}}}kml"
    cfg = root.find("kml:Document/wpml:missionConfig", NS)
    for path in CONFIG:
        assert _text(cfg, path) != ""
    assert _text(cfg, "droneInfo/wpml:droneEnumValue") == "68"
    folder = root.find("kml:Document/kml:Folder", NS)
    assert _text(folder, "executeHeightMode") == "relativeToStartPoint"
    placemarks = folder.findall("kml:Placemark", NS)
    gotos = [a for a in msdk_json.sortie_missions(dji_mission, 0)[0] if a["type"] == "go_to"]
    assert len(placemarks) == len(gotos)
    for k, (pm, g) in enumerate(zip(placemarks, gotos, strict=True)):
        for path in PLACEMARK:
            _text(pm, path)
        assert _text(pm, "index") == str(k)
        lon, lat = (float(v) for v in pm.find("kml:Point/kml:coordinates", NS).text.split(","))
        assert (lat, lon) == pytest.approx((g["lat_deg"], g["lon_deg"]), abs=1e-9)
        assert float(_text(pm, "executeHeight")) == pytest.approx(g["alt_rel_m"])


def test_action_groups_trigger_photos_on_every_leg(dji_mission):
    root = _open(wpml.kmz_bytes(dji_mission, 0))["wpmz/waylines.wpml"]
    groups = root.findall(".//wpml:actionGroup", NS)
    timed = [g for g in groups if _text(g, "actionTrigger/wpml:actionTriggerType") == "multipleTiming"]
    legs = dji_mission.sortie_legs(0)
    assert len(timed) == len(legs)
    for g, leg in zip(timed, legs, strict=True):
        assert float(_text(g, "actionTrigger/wpml:actionTriggerParam")) == pytest.approx(leg.capture.interval_s)
        assert int(_text(g, "actionGroupEndIndex")) == int(_text(g, "actionGroupStartIndex")) + 1
        assert _text(g, "action/wpml:actionActuatorFunc") == "takePhoto"
    pitches = [float(_text(a, "actionActuatorFuncParam/wpml:gimbalPitchRotateAngle"))
               for a in root.findall(".//wpml:action", NS) if _text(a, "actionActuatorFunc") == "gimbalRotate"]
    assert sorted(set(pitches)) == sorted({leg.gimbal_pitch_deg for leg in legs})
    ids = [int(_text(g, "actionGroupId")) for g in groups]
    assert ids == list(range(len(groups)))


def test_template_and_finish_actions(dji_mission):
    small = dataclasses.replace(dji_mission, camera=dataclasses.replace(dji_mission.camera, max_waypoints=8))
    parts = wpml.part_count(small, 0)
    assert parts > 1
    first = _open(wpml.kmz_bytes(small, 0, 0))
    last = _open(wpml.kmz_bytes(small, 0, parts - 1))
    assert _text(first["wpmz/waylines.wpml"].find("kml:Document/wpml:missionConfig", NS), "finishAction") == "noAction"
    assert _text(last["wpmz/waylines.wpml"].find("kml:Document/wpml:missionConfig", NS), "finishAction") == "goHome"
    tpl = first["wpmz/template.kml"].find("kml:Document/kml:Folder", NS)
    assert _text(tpl, "templateType") == "waypoint"
    assert len(tpl.findall("kml:Placemark", NS)) <= 8


def test_kmz_is_deterministic_and_golden(dji_mission, golden):
    data = wpml.kmz_bytes(dji_mission, 0)
    assert data == wpml.kmz_bytes(dji_mission, 0)
    with zipfile.ZipFile(io.BytesIO(data)) as zf:
        golden("small_mini4pro-sortie1.waylines.wpml", zf.read("wpmz/waylines.wpml"))
        golden("small_mini4pro-sortie1.template.kml", zf.read("wpmz/template.kml"))
