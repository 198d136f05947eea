"""Mission items: PX4's frame rules, camera triggers per leg, detours as plain waypoints."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ofs_mission.adapters.mavlink import items as mi
from ofs_mission.adapters.route import sortie_route, transit_speed_m_s
from ofs_mission.errors import MissionFormatError

POSITIONAL = {mi.NAV_WAYPOINT, mi.NAV_TAKEOFF}


@pytest.mark.parametrize("firmware", ["px4", "ardupilot"])
def test_frames_follow_px4_rules(mav_mission, firmware):
    items = mi.mission_items(mav_mission, 0, firmware)
    body = items[1:] if firmware == "ardupilot" else items
    assert [it.seq for it in items] == list(range(len(items)))
    for it in body:
        expected = mi.FRAME_GLOBAL_RELATIVE_ALT_INT if it.command in POSITIONAL else mi.FRAME_MISSION
        assert it.frame == expected, it
    assert body[0].command == mi.NAV_TAKEOFF
    assert items[-1].command == mi.NAV_RETURN_TO_LAUNCH and items[-1].frame == mi.FRAME_MISSION
    if firmware == "ardupilot":
        assert (items[0].command, items[0].frame) == (mi.NAV_WAYPOINT, mi.FRAME_GLOBAL)
        assert items[0].x == round(mav_mission.home.lat_deg * 1e7)
        assert items[0].y == round(mav_mission.home.lon_deg * 1e7)
        assert items[0].z == pytest.approx(mav_mission.home.alt_amsl_m)


def test_distance_triggers_bracket_every_leg(mav_mission):
    items = mi.mission_items(mav_mission, 0)
    legs = mav_mission.sortie_legs(0)
    starts = [k for k, it in enumerate(items) if it.command == mi.DO_SET_CAM_TRIGG_DIST and it.param1 > 0]
    stops = [k for k, it in enumerate(items) if it.command == mi.DO_SET_CAM_TRIGG_DIST and it.param1 == 0]
    assert len(starts) == len(stops) == len(legs)
    for leg, a, b in zip(legs, starts, stops, strict=True):
        # the spacing itself: asking PX4 less would eat the strip speed's margin under T_min (SIH flies up to 2 % fast)
        assert items[a].param1 == pytest.approx(leg.capture.distance_m, rel=1e-6)
        assert items[a].param3 == 1.0  # first photo at the strip entry (ArduPilot #13779)
        navs = [it for it in items[a:b] if it.command == mi.NAV_WAYPOINT]
        assert len(navs) == 2  # the exit waypoint, then the run-out, are flown while triggering
        assert navs[0].x == round(leg.waypoints[-1].lat_deg * 1e7)
        assert navs[0].y == round(leg.waypoints[-1].lon_deg * 1e7)
        exit_xy, run_xy, entry_xy = (np.array(mav_mission.frame.to_local(it.y / 1e7, it.x / 1e7))
                                     for it in (navs[0], navs[1], items[a - 1] if items[a - 1].command == mi.NAV_WAYPOINT
                                                else items[a - 2]))
        # PX4's 2 m acceptance radius + 5 m (≤ half a spacing) past the exit, straight on along the strip
        run = min(5.0, 0.5 * leg.capture.distance_m) + 2.0
        assert np.linalg.norm(run_xy - exit_xy) == pytest.approx(run, abs=0.03)
        along = (exit_xy - entry_xy) / np.linalg.norm(exit_xy - entry_xy)
        assert (run_xy - exit_xy) @ along == pytest.approx(np.linalg.norm(run_xy - exit_xy), abs=0.03)
        entry = items[a - 2] if items[a - 1].command == mi.DO_CHANGE_SPEED else items[a - 1]
        assert entry.command == mi.NAV_WAYPOINT and entry.x == round(leg.waypoints[0].lat_deg * 1e7)
        runin = next(it for it in reversed(items[:a - 1]) if it.command == mi.NAV_WAYPOINT)
        run_in_xy, at_entry, at_exit = (np.array(mav_mission.frame.to_local(it.y / 1e7, it.x / 1e7))
                                        for it in (runin, entry, navs[0]))
        back = (at_entry - at_exit) / np.linalg.norm(at_entry - at_exit)  # 15 m before the entry, on the strip line
        assert (run_in_xy - at_entry) @ back == pytest.approx(15.0, abs=0.03)
        assert np.linalg.norm(run_in_xy - at_entry) == pytest.approx(15.0, abs=0.03)
        speed = next(it for it in reversed(items[:a]) if it.command == mi.DO_CHANGE_SPEED)
        assert (speed.param1, speed.param3) == (1.0, -1.0)
        assert speed.param2 == pytest.approx(leg.speed_m_s, rel=1e-6)


def test_obliques_looking_across_their_track_fly_nose_first_with_the_camera_yawed():
    """On N-S lines, E/W obliques look 90° across the track: PX4 flies them nose along the line (north for E, south
    for W: the camera yawed 90° right) instead of sideways; nadir and N/S head where they look, gimbal yaw 0. Every
    strip gets the 15 m run-in: obliques stop there for 1 s (accepted at NAV_ACC_RAD), nadir strips turn onto their line
    5 m early; ArduPilot keeps the planned headings and pitch-only commands."""
    from ofs_mission.geo.area import load_area
    from ofs_mission.geo.camera import load_camera
    from ofs_mission.settings import PlanSettings
    from ofs_mission.survey import plan_survey

    area = {"type": "Polygon", "coordinates": [[[8.54, 47.37], [8.5402, 47.37], [8.5402, 47.37015], [8.54, 47.37015],
                                                [8.54, 47.37]]]}
    m = plan_survey(load_area(area), load_camera("generic"),
                    PlanSettings(altitude_m=50, grid_angle_deg=0.0, directions=("nadir", "N", "E", "S", "W")))
    assert {leg.direction: mi.looks_across_track(leg) for leg in m.legs} == {
        "nadir": False, "N": False, "S": False, "E": True, "W": True}
    items = mi.mission_items(m, 0, "px4")
    gimbal_yaw = 0.0
    for it in items[:next(k for k, it in enumerate(items) if it.command == mi.NAV_WAYPOINT and it.seq > 0)]:
        assert it.command != mi.DO_GIMBAL_MANAGER_PITCHYAW or it.param2 == 0.0
    seen = set()
    for k, it in enumerate(items):
        if it.command == mi.DO_GIMBAL_MANAGER_PITCHYAW:
            gimbal_yaw = it.param2
        if it.command != mi.NAV_WAYPOINT:
            continue
        leg = next((leg for leg in m.legs if (it.x, it.y) == (round(leg.waypoints[0].lat_deg * 1e7),
                                                              round(leg.waypoints[0].lon_deg * 1e7))), None)
        if leg is None:
            continue
        want_nose, want_yaw = {"E": (0.0, 90.0), "W": (180.0, 90.0)}.get(leg.direction,
                                                                          (leg.waypoints[0].heading_deg % 360, 0.0))
        runin = next(r for r in reversed(items[:k]) if r.command == mi.NAV_WAYPOINT)
        for wp in (runin, it):  # run-in and entry: nose along the line, camera yawed to the look azimuth
            assert abs((wp.param4 - want_nose + 180.0) % 360.0 - 180.0) < 0.01, (leg.direction, wp.param4)
        assert gimbal_yaw == pytest.approx(want_yaw, abs=0.01)
        if leg.direction != "nadir":  # nose + gimbal yaw = where the oblique looks
            assert abs((want_nose + gimbal_yaw - leg.look_azimuth_deg + 180.0) % 360.0 - 180.0) < 0.01
        xy = [np.array(m.frame.to_local(p[1], p[0])) for p in ((runin.x / 1e7, runin.y / 1e7),
                                                                (leg.waypoints[0].lat_deg, leg.waypoints[0].lon_deg))]
        assert np.linalg.norm(xy[0] - xy[1]) == pytest.approx(15.0, abs=0.03)
        want_hold = (0.0, 5.0) if leg.direction == "nadir" else (1.0, 0.0)  # (hold s, acceptance m; 0: NAV_ACC_RAD)
        assert (runin.param1, runin.param2) == want_hold
        seen.add(leg.direction)
    assert seen == {"nadir", "N", "E", "S", "W"}
    yaws = [it.param2 for it in items if it.command == mi.DO_GIMBAL_MANAGER_PITCHYAW]
    assert yaws == pytest.approx([0.0, 0.0, 90.0, 0.0, 90.0], abs=0.01)  # one command per change, E/W strips alike
    apm = mi.mission_items(m, 0, "ardupilot")
    assert [it.param2 for it in apm if it.command == mi.DO_MOUNT_CONTROL] == [0.0, 0.0]  # pitch only
    heads = {round(it.param4) % 360 for it in apm if it.command == mi.NAV_WAYPOINT and it.seq > 1}
    assert {90, 270} <= heads  # ArduPilot still heads where the camera looks


def test_interval_legs_use_the_distance_trigger_on_px4(dji_mission):
    """PX4's camera_trigger ignores IMAGE_START_CAPTURE (no MAVLink camera): distance trigger at the photo spacing."""
    items = mi.mission_items(dji_mission, 0, "px4")
    assert not any(it.command in (mi.IMAGE_START_CAPTURE, mi.IMAGE_STOP_CAPTURE) for it in items)
    trig = [it for it in items if it.command == mi.DO_SET_CAM_TRIGG_DIST]
    legs = dji_mission.sortie_legs(0)
    assert [it.param1 for it in trig] == pytest.approx(
        [v for leg in legs for v in (leg.capture.interval_s * leg.speed_m_s, 0.0)], rel=1e-6)
    assert [it.param3 for it in trig] == [1.0, 0.0] * len(legs)  # one shot at each entry
    # no single shot at the exit (it came < T_min after the trigger's last): the trigger stops after the run-out
    assert not any(it.command == mi.DO_DIGICAM_CONTROL for it in items)
    stops = [k for k, it in enumerate(items) if it.command == mi.DO_SET_CAM_TRIGG_DIST and it.param1 == 0.0]
    assert all(items[k - 1].command == items[k - 2].command == mi.NAV_WAYPOINT for k in stops)


def test_interval_legs_use_image_capture(dji_mission):
    items = mi.mission_items(dji_mission, 0, "ardupilot")
    starts = [it for it in items if it.command == mi.IMAGE_START_CAPTURE]
    stops = [it for it in items if it.command == mi.IMAGE_STOP_CAPTURE]
    legs = dji_mission.sortie_legs(0)
    assert len(starts) == len(stops) == len(legs)
    assert [s.param2 for s in starts] == pytest.approx([leg.capture.interval_s for leg in legs], rel=1e-6)
    assert not any(it.command == mi.DO_SET_CAM_TRIGG_DIST for it in items)


def test_detours_are_plain_waypoints_without_capture(mav_mission):
    s = 0
    route = sortie_route(mav_mission, s)
    detours = [p for p in route if p.role in ("approach", "return")]
    assert detours, "the fixture's no-fly hole should force approach detours"
    items = mi.mission_items(mav_mission, s)
    capturing, flown = False, 0
    for it in items:
        if it.command == mi.DO_SET_CAM_TRIGG_DIST:
            capturing, flown = it.param1 > 0, 0
        if it.command == mi.NAV_WAYPOINT and capturing:  # the exit, then its run-out
            flown += 1
            assert flown == 2 or any(it.x == round(p.waypoint.lat_deg * 1e7) and p.role == "exit" for p in route)
    navs = [(it.x, it.y) for it in items if it.command == mi.NAV_WAYPOINT]
    expected = [(round(p.waypoint.lat_deg * 1e7), round(p.waypoint.lon_deg * 1e7)) for p in route]
    roles = [r for p in route for r in {"entry": ["run-in", "entry"], "exit": ["exit", "run-out"]}.get(p.role, [p.role])]
    assert len(navs) == len(roles)  # on PX4 each strip gets a run-in before its entry and a run-out past its exit
    assert [n for n, r in zip(navs, roles, strict=True) if r not in ("run-in", "run-out")] == expected  # in order
    apm = [(it.x, it.y) for it in mi.mission_items(mav_mission, s, "ardupilot")[1:] if it.command == mi.NAV_WAYPOINT]
    assert apm == expected


def test_gimbal_command_per_firmware(dji_mission):
    px4 = [it for it in mi.mission_items(dji_mission, 0, "px4") if it.command == mi.DO_GIMBAL_MANAGER_PITCHYAW]
    apm = [it for it in mi.mission_items(dji_mission, 0, "ardupilot") if it.command == mi.DO_MOUNT_CONTROL]
    pitches = sorted({leg.gimbal_pitch_deg for leg in dji_mission.sortie_legs(0)})
    assert len(px4) == len(apm) >= len(pitches)
    assert sorted({it.param1 for it in px4}) == pytest.approx(pitches)
    assert all(it.x == mi.GIMBAL_FLAGS_ROLL_PITCH_LOCK and math.isnan(it.param3) for it in px4)
    assert all(it.z == mi.MOUNT_MODE_MAVLINK_TARGETING for it in apm)
    items = mi.mission_items(dji_mission, 0, "px4")
    configure = [k for k, it in enumerate(items) if it.command == mi.DO_GIMBAL_MANAGER_CONFIGURE]
    first_pitch = next(k for k, it in enumerate(items) if it.command == mi.DO_GIMBAL_MANAGER_PITCHYAW)
    assert configure == [first_pitch - 1]  # PX4 denies pitch commands unless the mission took control first
    assert (items[configure[0]].param1, items[configure[0]].param2) == (-2.0, -2.0)
    assert not any(it.command == mi.DO_GIMBAL_MANAGER_CONFIGURE
                   for it in mi.mission_items(dji_mission, 0, "ardupilot"))


def test_headings_and_transit_speed(mav_mission):
    items = mi.mission_items(mav_mission, 0)
    assert all(0.0 <= it.param4 < 360.0 for it in items if it.command == mi.NAV_WAYPOINT)
    speeds = {round(it.param2, 3) for it in items if it.command == mi.DO_CHANGE_SPEED}
    assert round(mi.f32(transit_speed_m_s(mav_mission)), 3) in speeds


def test_bad_sortie_and_firmware(mav_mission):
    with pytest.raises(MissionFormatError, match="sortie 10 of 1 does not exist"):
        mi.mission_items(mav_mission, 9)
    with pytest.raises(MissionFormatError, match="firmware must be one of px4, ardupilot, got 'inav'"):
        mi.mission_items(mav_mission, 0, "inav")


def test_fields_round_trip_through_pymavlink_and_mavsdk_items(dji_mission):
    """``as_fields``/``from_fields`` carry every field through the real wire and MissionRaw types."""
    from mavsdk.plugins import mission_raw
    from pymavlink import mavutil

    mav = mavutil.mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
    for it in mi.mission_items(dji_mission, 0, "px4")[:12]:
        msg = mavutil.mavlink.MAVLink_mission_item_int_message(1, 1, **it.as_fields())
        decoded = mav.decode(bytearray(msg.pack(mav)))
        assert mi.MissionItem.from_fields(decoded).key() == it.key()
        assert mi.MissionItem.from_fields(mission_raw.MissionItem(**it.as_fields())) == it


def test_home_item_only_for_ardupilot(mav_mission):
    apm, px4 = mi.mission_items(mav_mission, 0, "ardupilot"), mi.mission_items(mav_mission, 0, "px4")
    assert [it.seq for it in apm if it.is_home] == [0]
    assert not any(it.is_home for it in px4)
