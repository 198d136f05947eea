"""QGC files: ``.waypoints`` read back by pymavlink's MAVWPLoader item by item; ``.plan`` structure + golden."""

from __future__ import annotations

import json
import math

import pytest
from pymavlink import mavwp

from ofs_mission.adapters.mavlink import qgc
from ofs_mission.adapters.mavlink.items import FRAME_GLOBAL, f32, mission_items


def _same(a: float, b: float) -> bool:
    return (math.isnan(a) and math.isnan(b)) or a == pytest.approx(b, rel=1e-6, abs=1e-6)


@pytest.mark.parametrize("firmware", ["px4", "ardupilot"])
def test_waypoints_round_trip_through_mavwploader(tmp_path, mav_mission, firmware):
    path = tmp_path / "m.waypoints"
    path.write_bytes(qgc.waypoints_bytes(mav_mission, 0, firmware))
    loader = mavwp.MAVWPLoader()
    n = loader.load(str(path))
    items = mission_items(mav_mission, 0, firmware)
    body = items[1:] if firmware == "ardupilot" else items
    assert n == len(body) + 1
    home = loader.wp(0)
    assert (home.seq, home.current, home.frame, home.command) == (0, 1, FRAME_GLOBAL, 16)
    assert home.x == pytest.approx(mav_mission.home.lat_deg, abs=1e-8)
    for k, it in enumerate(body, start=1):
        w = loader.wp(k)
        assert (w.seq, w.command, w.autocontinue) == (k, it.command, it.autocontinue)
        assert w.frame == qgc.FILE_FRAME.get(it.frame, it.frame)
        for name in ("param1", "param2", "param3", "param4", "z"):
            assert _same(f32(getattr(w, name)), getattr(it, name)), (k, name)
        if it.is_global:
            assert round(w.x * 1e7) == it.x and round(w.y * 1e7) == it.y
        else:
            assert (w.x, w.y) == (it.x, it.y)


def test_plan_has_qgc_structure(mav_mission):
    plan = json.loads(qgc.plan_bytes(mav_mission, 0))
    assert (plan["fileType"], plan["version"]) == ("Plan", 1)
    assert plan["geoFence"] == {"circles": [], "polygons": [], "version": 2}
    assert plan["rallyPoints"] == {"points": [], "version": 2}
    m = plan["mission"]
    assert (m["version"], m["firmwareType"], m["vehicleType"]) == (2, 12, 2)
    assert m["plannedHomePosition"] == [mav_mission.home.lat_deg, mav_mission.home.lon_deg, mav_mission.home.alt_amsl_m]
    items = mission_items(mav_mission, 0)
    assert len(m["items"]) == len(items)
    for k, (si, it) in enumerate(zip(m["items"], items, strict=True)):
        assert si["type"] == "SimpleItem" and si["doJumpId"] == k + 1 and si["command"] == it.command
        assert len(si["params"]) == 7
        if it.is_global:
            assert si["AltitudeMode"] == 1 and si["Altitude"] == pytest.approx(it.z)
            assert si["params"][4] == pytest.approx(it.x / 1e7, abs=1e-9) and si["frame"] == 3
        else:
            assert "Altitude" not in si and si["frame"] == 2
    gimbal = next(si for si in m["items"] if si["command"] == 1000)
    assert gimbal["params"][2] is None  # NaN rates are written as null, as QGC does


def test_ardupilot_plan_keeps_home_out_of_items(mav_mission):
    plan = json.loads(qgc.plan_bytes(mav_mission, 0, "ardupilot"))
    assert plan["mission"]["firmwareType"] == 3
    assert plan["mission"]["items"][0]["command"] == 22  # take-off first; home is plannedHomePosition


def test_qgc_goldens(mav_mission, golden):
    golden("small_generic-sortie1.plan", qgc.plan_bytes(mav_mission, 0))
    golden("small_generic-sortie1-ardupilot.waypoints", qgc.waypoints_bytes(mav_mission, 0, "ardupilot"))
