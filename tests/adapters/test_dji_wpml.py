"""WPML KMZ: parsed back with lxml, checked against the spec tables (``wpml_spec``), golden XML kept."""

from __future__ import annotations

import dataclasses
import io
import time
import zipfile

import numpy as np
import pytest
from lxml import etree

from ofs_mission.adapters.dji import msdk_json, wpml, wpml_spec
from ofs_mission.errors import MissionFormatError

NS = {"kml": wpml.KML_NS, "wpml": wpml.WPML_NS}
FIXED_MS = 1_700_000_000_000


def _open(data: bytes) -> dict[str, etree._Element]:
    with zipfile.ZipFile(io.BytesIO(data)) as zf:
        assert sorted(zf.namelist()) == ["wpmz/template.kml", "wpmz/waylines.wpml"]
        return {name: etree.fromstring(zf.read(name)) for name in zf.namelist()}


def _text(el: etree._Element, path: str) -> str:
    found = el.find(f"wpml:{path}", NS)
    assert found is not None, path
    return found.text


def _placemarks(root: etree._Element) -> list[etree._Element]:
    return root.findall("kml:Document/kml:Folder/kml:Placemark", NS)


def _lonlat(pm: etree._Element) -> tuple[float, float]:
    lon, lat = (float(v) for v in pm.find("kml:Point/kml:coordinates", NS).text.split(","))
    return lon, lat


def _funcs(pm: etree._Element, trigger: str = "reachPoint") -> list[str]:
    return [_text(a, "actionActuatorFunc") for g in pm.findall("wpml:actionGroup", NS)
            if _text(g, "actionTrigger/wpml:actionTriggerType") == trigger for a in g.findall("wpml:action", NS)]


@pytest.mark.parametrize("photos", wpml.PHOTO_MODES)
def test_every_kmz_conforms_to_the_spec_tables(dji_mission, two_sorties, photos):
    small = dataclasses.replace(dji_mission, camera=dataclasses.replace(dji_mission.camera, max_waypoints=8))
    count = 0
    for m in (dji_mission, two_sorties, small):
        for s in range(len(m.sorties)):
            for data in wpml.sortie_kmzs(m, s, photos=photos, created_ms=FIXED_MS):
                assert wpml_spec.check_kmz(data) == []
                count += 1
    assert count >= 5


def test_the_spec_check_finds_missing_misordered_and_out_of_range_fields(dji_mission):
    data = wpml.kmz_bytes(dji_mission, 0, created_ms=FIXED_MS)
    tpl = _open(data)["wpmz/template.kml"]
    folder = tpl.find("kml:Document/kml:Folder", NS)
    folder.remove(folder.find("wpml:globalHeight", NS))
    pm = _placemarks(tpl)[0]
    pm.remove(pm.find("wpml:ellipsoidHeight", NS))
    idx = pm.find("wpml:index", NS)
    pm.remove(idx)
    pm.append(idx)  # now after the action groups
    tpl.find(".//wpml:globalTransitionalSpeed", NS).text = "12"
    problems = wpml_spec.check_document(tpl, "template")
    assert "template:Folder: missing required <globalHeight>" in problems
    assert "template:Placemark: missing required <ellipsoidHeight>" in problems
    assert any("<index> out of order" in p for p in problems)
    assert "template:globalTransitionalSpeed: <globalTransitionalSpeed> '12' outside [1, 11.99]" in problems


def test_waylines_have_every_required_element(dji_mission):
    root = _open(wpml.kmz_bytes(dji_mission, 0, created_ms=FIXED_MS))["wpmz/waylines.wpml"]
    cfg = root.find("kml:Document/wpml:missionConfig", NS)
    assert _text(cfg, "droneInfo/wpml:droneEnumValue") == "68"
    assert _text(cfg, "payloadInfo/wpml:payloadEnumValue") == "0"
    folder = root.find("kml:Document/kml:Folder", NS)
    assert _text(folder, "executeHeightMode") == "relativeToStartPoint"
    gotos = [a for a in msdk_json.sortie_missions(dji_mission, 0, photo_points=True, gimbal_every_leg=True)[0]
             if a["type"] == "go_to"]
    placemarks = _placemarks(root)
    assert len(placemarks) == len(gotos) == dji_mission.camera.max_waypoints == 99
    for k, (pm, g) in enumerate(zip(placemarks, gotos, strict=True)):
        assert _text(pm, "index") == str(k)
        assert _lonlat(pm) == pytest.approx((g["lon_deg"], g["lat_deg"]), abs=1e-9)
        assert float(_text(pm, "executeHeight")) == pytest.approx(g["alt_rel_m"])
        assert _text(pm, "waypointHeadingParam/wpml:waypointHeadingAngleEnable") == "1"


def test_point_mode_has_a_waypoint_with_a_photo_at_every_planned_photo(dji_mission):
    """248 planned photos of the golden sortie = 248 reachPoint takePhoto, at the planned positions, in order."""
    parts = [_open(d)["wpmz/waylines.wpml"] for d in wpml.sortie_kmzs(dji_mission, 0, created_ms=FIXED_MS)]
    assert [len(_placemarks(r)) for r in parts] == wpml.waypoint_counts(dji_mission, 0) == [99, 99, 55]
    shots = [_lonlat(pm) for r in parts for pm in _placemarks(r) if "takePhoto" in _funcs(pm)]
    planned = [(lon, lat) for leg in dji_mission.sortie_legs(0) for lat, lon in leg.photos]
    assert len(shots) == len(planned) == 248
    assert np.abs(np.array(shots) - np.array(planned)).max() < 1e-9
    assert not parts[0].findall(".//wpml:actionTrigger[wpml:actionTriggerType='multipleTiming']", NS)


def test_gimbal_is_set_at_every_strip_entry_and_after_every_resume(dji_mission):
    legs = dji_mission.sortie_legs(0)
    starts = {sum(leg.photo_count for leg in legs[:k]): leg for k, leg in enumerate(legs)}  # shot number → leg
    shot = 0
    for k, data in enumerate(wpml.sortie_kmzs(dji_mission, 0, created_ms=FIXED_MS)):
        docs = _open(data)
        for i, pm in enumerate(_placemarks(docs["wpmz/waylines.wpml"])):
            rotates = [a for g in pm.findall("wpml:actionGroup", NS) for a in g.findall("wpml:action", NS)
                       if _text(a, "actionActuatorFunc") == "gimbalRotate"]
            if k > 0 and i == 0:
                assert rotates, "a resumed mission sets the gimbal at its first waypoint"
            if "takePhoto" not in _funcs(pm):
                continue
            if shot in starts:
                leg = starts[shot]
                assert _lonlat(pm) == pytest.approx((leg.photos[0][1], leg.photos[0][0]), abs=1e-9)
                assert _funcs(pm) == ["gimbalRotate", "takePhoto"]  # sequence: pitch first, then the photo
                assert float(_text(rotates[0], "actionActuatorFuncParam/wpml:gimbalPitchRotateAngle")) == \
                    pytest.approx(leg.gimbal_pitch_deg)
                assert _text(rotates[0], "actionActuatorFuncParam/wpml:gimbalRotateMode") == "absoluteAngle"
            else:
                assert _funcs(pm) == ["takePhoto"]
            shot += 1
        tpl = docs["wpmz/template.kml"]
        assert _text(tpl.find("kml:Document/kml:Folder", NS), "gimbalPitchMode") == "usePointSetting"
        pitches = {float(_text(pm, "gimbalPitchAngle")) for pm in _placemarks(tpl)}
        assert pitches <= {leg.gimbal_pitch_deg for leg in legs} | {-90.0}
    assert shot == sum(leg.photo_count for leg in legs)
    assert len({leg.gimbal_pitch_deg for leg in legs}) == 2  # nadir and oblique strips both checked


def test_timed_mode_keeps_one_interval_trigger_per_leg(dji_mission):
    root = _open(wpml.kmz_bytes(dji_mission, 0, photos="timed", created_ms=FIXED_MS))["wpmz/waylines.wpml"]
    groups = root.findall(".//wpml:actionGroup", NS)
    timed = [g for g in groups if _text(g, "actionTrigger/wpml:actionTriggerType") == "multipleTiming"]
    legs = dji_mission.sortie_legs(0)
    assert len(timed) == len(legs)
    for g, leg in zip(timed, legs, strict=True):
        assert float(_text(g, "actionTrigger/wpml:actionTriggerParam")) == pytest.approx(leg.capture.interval_s)
        assert int(_text(g, "actionGroupEndIndex")) == int(_text(g, "actionGroupStartIndex")) + 1
    rotates = [a for a in root.findall(".//wpml:action", NS) if _text(a, "actionActuatorFunc") == "gimbalRotate"]
    assert len(rotates) == len(legs)  # one per strip, not only where the pitch changes
    assert [int(_text(g, "actionGroupId")) for g in groups] == list(range(len(groups)))
    assert "Timed Shot every 2 or 3 s" in wpml.timed_instruction(dji_mission)
    with pytest.raises(MissionFormatError, match="photo mode"):
        wpml.kmz_bytes(dji_mission, 0, photos="video")


def test_template_fields_and_finish_actions(dji_mission):
    fast = dataclasses.replace(dji_mission.camera, max_speed_m_s=15.0, max_waypoints=8)
    small = dataclasses.replace(dji_mission, camera=fast)
    parts = wpml.part_count(small, 0)
    assert parts > 1
    before = int(time.time() * 1000)
    first = _open(wpml.kmz_bytes(small, 0, 0))
    last = _open(wpml.kmz_bytes(small, 0, parts - 1))
    cfg = first["wpmz/waylines.wpml"].find("kml:Document/wpml:missionConfig", NS)
    assert _text(cfg, "finishAction") == "noAction"
    assert float(_text(cfg, "globalTransitionalSpeed")) == 10.0  # < 12 m/s even for a 15 m/s drone
    assert _text(last["wpmz/waylines.wpml"].find("kml:Document/wpml:missionConfig", NS), "finishAction") == "goHome"
    doc = first["wpmz/template.kml"].find("kml:Document", NS)
    assert before <= int(_text(doc, "createTime")) <= int(time.time() * 1000)
    assert _text(doc, "updateTime") == _text(doc, "createTime")
    tpl = doc.find("kml:Folder", NS)
    assert _text(tpl, "templateType") == "waypoint"
    assert float(_text(tpl, "globalHeight")) == dji_mission.settings.altitude_m
    assert _text(tpl, "globalWaypointTurnMode") == wpml.TURN_MODE
    pms = tpl.findall("kml:Placemark", NS)
    assert len(pms) <= 8
    for pm in pms:
        assert _text(pm, "useGlobalHeight") == "0"
        assert _text(pm, "ellipsoidHeight") == _text(pm, "height")


def test_kmz_is_deterministic_and_golden(dji_mission, golden):
    data = wpml.kmz_bytes(dji_mission, 0, created_ms=FIXED_MS)
    assert data == wpml.kmz_bytes(dji_mission, 0, created_ms=FIXED_MS)
    with zipfile.ZipFile(io.BytesIO(data)) as zf:
        golden("small_mini4pro-sortie1.waylines.wpml", zf.read("wpmz/waylines.wpml"))
        golden("small_mini4pro-sortie1.template.kml", zf.read("wpmz/template.kml"))
