"""The speed a MAVLink vehicle flies towards each waypoint: transit speed to a strip entry and home,
survey speed along the strip (replaying DO_CHANGE_SPEED as the autopilot applies it)."""

from __future__ import annotations

import pytest

from ofs_mission.adapters.mavlink import items as mi
from ofs_mission.adapters.route import sortie_route, transit_speed_m_s


def _speeds_towards_waypoints(items: list[mi.MissionItem]) -> tuple[list[float | None], float | None]:
    """Ground speed in force while flying to each NAV_WAYPOINT, and the speed in force at RTL."""
    speed, out = None, []
    for it in items:
        if it.command == mi.DO_CHANGE_SPEED:
            assert (it.param1, it.param3) == (1.0, -1.0)  # ground speed, throttle unchanged
            speed = it.param2
        elif it.command == mi.NAV_WAYPOINT and not it.is_home:
            out.append(speed)
        elif it.command == mi.NAV_RETURN_TO_LAUNCH:
            return out, speed
    raise AssertionError("no RTL item")


@pytest.mark.parametrize("firmware", ["px4", "ardupilot"])
@pytest.mark.parametrize("fixture", ["mav_mission", "dji_mission"])
def test_transit_to_entries_and_survey_speed_along_strips(fixture, firmware, request):
    mission = request.getfixturevalue(fixture)
    transit = mi.f32(transit_speed_m_s(mission))
    assert transit > max(leg.speed_m_s for leg in mission.legs) + 0.5  # else the test could not tell them apart
    for s in range(len(mission.sorties)):
        route = sortie_route(mission, s)
        roles = [p.role for p in route]
        if firmware == "px4":  # a run-in (at transit speed) before each entry, a run-out past each exit
            route = [q for p in route for q in ([p, p] if p.role in ("entry", "exit") else [p])]
            roles = [r for p in sortie_route(mission, s)
                     for r in {"entry": ["entry", "run-in-to-entry"], "exit": ["exit", "exit"]}.get(p.role, [p.role])]
        speeds, rtl = _speeds_towards_waypoints(mi.mission_items(mission, s, firmware))
        assert len(speeds) == len(route) == len(roles)
        for point, speed, role in zip(route, speeds, roles, strict=True):
            if role == "run-in-to-entry":  # from the run-in on, the strip speed: the entry is crossed, not stopped at
                assert speed == pytest.approx(point.leg.speed_m_s, rel=1e-6), f"leg {point.leg.index} run-in"
            elif point.role == "exit":
                assert speed == pytest.approx(point.leg.speed_m_s, rel=1e-6), f"leg {point.leg.index} along-strip"
            elif point.role == "entry":
                assert speed == pytest.approx(transit, rel=1e-6), f"leg {point.leg.index}: transit to its entry"
            else:
                assert speed == pytest.approx(point.waypoint.speed_m_s, rel=1e-6)
                assert speed == pytest.approx(transit, rel=1e-6)
        assert rtl == pytest.approx(transit, rel=1e-6)
