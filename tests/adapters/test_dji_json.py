"""``ofs.dji-mission/1``: schema-valid, chunked at the waypoint limit, detours without photos."""

from __future__ import annotations

import dataclasses
import json

import jsonschema
import pytest

from ofs_mission.adapters.dji import msdk_json as dj
from ofs_mission.adapters.route import sortie_route
from ofs_mission.geo.camera import load_camera


def _doc(mission, sortie=None):
    return json.loads(dj.dji_json_bytes(mission, sortie))


def _with_camera(mission, **changes):
    return dataclasses.replace(mission, camera=dataclasses.replace(mission.camera, **changes))


def test_export_validates_and_matches_golden(dji_mission, golden):
    data = dj.dji_json_bytes(dji_mission)
    doc = json.loads(data)
    jsonschema.validate(doc, dj.load_schema())
    assert doc["schema"] == "ofs.dji-mission/1" and doc["drone"]["execution_mode"] == "waypoint"
    assert len(doc["sorties"]) == len(dji_mission.sorties)
    assert [(s["index"], s["number"]) for s in doc["sorties"]] == [(k, k + 1) for k in range(len(dji_mission.sorties))]
    assert all(p["number"] == p["index"] + 1 for s in doc["sorties"] for p in s["missions"])
    golden("small_mini4pro.dji.json", data)


def test_schema_rejects_a_broken_action(dji_mission):
    doc = _doc(dji_mission)
    doc["sorties"][0]["missions"][0]["actions"][2]["speed_m_s"] = -1
    with pytest.raises(jsonschema.ValidationError):
        jsonschema.validate(doc, dj.load_schema())


def test_mini2_flies_virtual_stick(dji_mission):
    mini2 = dataclasses.replace(dji_mission, camera=load_camera("mini2"))
    assert _doc(mini2)["drone"]["execution_mode"] == "virtual_stick"


def test_interval_shooting_brackets_each_leg(dji_mission):
    actions = [a for m in _doc(dji_mission, 0)["sorties"][0]["missions"] for a in m["actions"]]
    legs = dji_mission.sortie_legs(0)
    starts = [a for a in actions if a["type"] == "start_interval_shooting"]
    assert [a["interval_s"] for a in starts] == pytest.approx([leg.capture.interval_s for leg in legs], abs=1e-3)
    shooting = False
    for a in actions:
        if a["type"] in ("start_interval_shooting", "stop_interval_shooting"):
            assert shooting == (a["type"] == "stop_interval_shooting")
            shooting = not shooting
        if a["type"] == "go_to" and a["role"] in ("approach", "return", "entry"):
            assert not shooting  # detours and the flight to a strip entry take no photos
    assert not shooting


def test_route_order_is_kept(dji_mission):
    actions = [a for a in _doc(dji_mission, 0)["sorties"][0]["missions"][0]["actions"] if a["type"] == "go_to"]
    route = sortie_route(dji_mission, 0)
    assert any(p.role == "approach" for p in route)
    assert [(a["lat_deg"], a["lon_deg"]) for a in actions] == [
        (round(p.waypoint.lat_deg, 9), round(p.waypoint.lon_deg, 9)) for p in route]


@pytest.mark.parametrize("limit", [5, 12])
def test_chunks_respect_the_waypoint_limit_and_resume(dji_mission, limit):
    small = _with_camera(dji_mission, max_waypoints=limit)
    missions = _doc(small, 0)["sorties"][0]["missions"]
    assert len(missions) > 1
    flat = []
    for k, m in enumerate(missions):
        gotos = [a for a in m["actions"] if a["type"] == "go_to"]
        assert len(gotos) == m["waypoint_count"] <= limit
        assert m["actions"][-1] == {"type": "finish", "action": "go_home" if k == len(missions) - 1 else "hover"}
        if k:  # a resumed mission starts where the previous one stopped
            assert gotos[0]["role"] == "resume" and gotos[0]["lat_deg"] == flat[-1]["lat_deg"]
            gotos = gotos[1:]
        flat += gotos
    full = [a for a in _doc(dji_mission, 0)["sorties"][0]["missions"][0]["actions"] if a["type"] == "go_to"]
    assert [(a["lat_deg"], a["lon_deg"]) for a in flat] == [(a["lat_deg"], a["lon_deg"]) for a in full]


def test_distance_mode_takes_a_photo_at_every_planned_position(mav_mission):
    dji = _with_camera(mav_mission, max_waypoints=99, sdk="msdk-v5-waypoint")
    actions = [a for m in _doc(dji, 0)["sorties"][0]["missions"] for a in m["actions"]]
    photos = sum(a["type"] == "take_photo" for a in actions)
    assert photos == sum(len(leg.photos) for leg in dji.sortie_legs(0))


def test_too_small_limit_is_an_error(dji_mission):
    from ofs_mission.errors import MissionFormatError

    with pytest.raises(MissionFormatError, match="max_waypoints"):
        dj.dji_json_bytes(_with_camera(dji_mission, max_waypoints=2))
