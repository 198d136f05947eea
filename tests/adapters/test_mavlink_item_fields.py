"""MAVLink item fields a vehicle acts on: the current flag, capture parameters, wrapped headings, home
altitude, and item keys that tell different items apart."""

from __future__ import annotations

import math
from dataclasses import replace

import pytest

from ofs_mission.adapters.mavlink import items as mi
from ofs_mission.adapters.route import sortie_route


def test_only_the_first_item_is_current(dji_mission):
    for firmware in mi.FIRMWARES:
        items = mi.mission_items(dji_mission, 0, firmware)
        assert [it.current for it in items] == [1] + [0] * (len(items) - 1)


def test_interval_capture_is_unlimited_on_every_camera(dji_mission):
    """IMAGE_START_CAPTURE: p1 = 0 (all cameras), p2 = interval, p3 = 0 (no image limit), p4 = 0."""
    starts = [it for it in mi.mission_items(dji_mission, 0, "ardupilot") if it.command == mi.IMAGE_START_CAPTURE]
    assert starts and all((it.param1, it.param3, it.param4) == (0.0, 0.0, 0.0) for it in starts)
    stops = [it for it in mi.mission_items(dji_mission, 0, "ardupilot") if it.command == mi.IMAGE_STOP_CAPTURE]
    assert all((it.param1, it.param2, it.param3, it.param4) == (0.0, 0.0, 0.0, 0.0) for it in stops)


def test_waypoint_headings_are_the_route_headings_wrapped(mav_mission):
    west = replace(mav_mission, legs=tuple(
        replace(leg, waypoints=tuple(replace(w, heading_deg=w.heading_deg - 360.0) for w in leg.waypoints))
        for leg in mav_mission.legs))  # the same headings written as negative angles
    navs = [it for it in mi.mission_items(west, 0) if it.command == mi.NAV_WAYPOINT]
    route = [q for p in sortie_route(mav_mission, 0)  # + run-ins and run-outs, headed as their strip
             for q in ([p, p] if p.role in ("entry", "exit") else [p])]
    assert len(navs) == len(route)
    for it, p in zip(navs, route, strict=True):
        if p.leg is not None:
            assert it.param4 == pytest.approx(mi.f32(p.waypoint.heading_deg % 360.0), abs=1e-4)


def test_ardupilot_home_item_carries_the_home_altitude(mav_mission):
    m = replace(mav_mission, home=replace(mav_mission.home, alt_amsl_m=412.5))
    home = mi.mission_items(m, 0, "ardupilot")[0]
    assert home.is_home and (home.x, home.y) == (round(m.home.lat_deg * 1e7), round(m.home.lon_deg * 1e7))
    assert home.z == pytest.approx(412.5)


def test_item_keys_tell_items_apart_and_treat_nan_as_equal(mav_mission):
    it = next(i for i in mi.mission_items(mav_mission, 0) if i.command == mi.NAV_WAYPOINT)
    assert it.key() == replace(it).key()
    for field in ("param1", "param2", "param3", "param4", "z"):
        assert replace(it, **{field: getattr(it, field) + 1.0}).key() != it.key(), field
    nan = replace(it, param3=math.nan)
    assert nan.key() == replace(nan).key() and nan.key() != it.key()
