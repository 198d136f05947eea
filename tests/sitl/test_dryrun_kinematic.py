"""Kinematic dry run: missed photos when too fast, exact overlap when flown as planned, flight time, battery."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from ofs_mission.errors import SitlError
from ofs_mission.flight_time import FlightModel
from ofs_mission.geo.area import load_area
from ofs_mission.geo.camera import load_camera
from ofs_mission.mission import Mission, Sortie, Waypoint
from ofs_mission.settings import PlanSettings
from ofs_mission.sitl.dryrun_report import OVERLAP_TOLERANCE, build_report
from ofs_mission.sitl.kinematic import Move, fly_kinematic
from ofs_mission.survey import plan_survey

AREA = {"type": "Polygon", "coordinates": [[[8.54, 47.37], [8.5413, 47.37], [8.5413, 47.3709], [8.54, 47.3709],
                                            [8.54, 47.37]]]}


def plan(camera: str, **settings) -> Mission:
    values = {"altitude_m": 50.0, "directions": ("nadir", "N", "E"), **settings}
    return plan_survey(load_area(AREA), load_camera(camera), PlanSettings(**values))


def fly_all(mission: Mission):
    flights = [fly_kinematic(mission, i) for i in range(len(mission.sorties))]
    return flights, build_report(mission, flights, "kinematic")


@pytest.fixture(scope="module")
def distance_mission() -> Mission:
    """MAVLink-style distance triggers, one sortie (generic camera)."""
    return plan("generic")


@pytest.fixture(scope="module")
def interval_mission() -> Mission:
    """DJI-style timed shots (Mini 4 Pro: 2 s minimum interval)."""
    return plan("mini4pro")


def expected_overlaps(camera, altitude_m: float, d) -> tuple[float, float]:
    """(front, side) overlap worked out by hand from the footprint cuts through the optical axis: at nadir
    the image rectangle; at −45° the cut across the look is H·√2·w/f (slant range × sensor / focal) and the
    cut along it runs from H / tan(45° + v/2) to H / tan(45° − v/2), v/2 = atan(h / 2f)."""
    w, h, f = camera.sensor_width_mm, camera.effective_sensor_height_mm, camera.focal_length_mm
    if d.gimbal_pitch_deg == -90.0:
        across_look, along_look = altitude_m * w / f, altitude_m * h / f  # image top along the track
        track_along_look = True
    else:
        assert d.gimbal_pitch_deg == -45.0
        half_v = math.atan(h / (2 * f))
        across_look = altitude_m * math.sqrt(2) * w / f
        along_look = altitude_m / math.tan(math.pi / 4 - half_v) - altitude_m / math.tan(math.pi / 4 + half_v)
        track_along_look = abs(math.cos(math.radians(d.look_azimuth_deg - d.grid_angle_deg))) > 0.5
    cut_along, cut_across = (along_look, across_look) if track_along_look else (across_look, along_look)
    return 1 - d.photo_spacing_m / cut_along, 1 - d.strip_spacing_m / cut_across


def too_fast(mission: Mission, factor: float = 1.6) -> Mission:
    """Every leg flown ``factor`` × faster than s_photo / T_min allows (distance triggers come too early)."""
    t_min = mission.camera.min_capture_interval_s
    legs = tuple(replace(leg, speed_m_s=factor * leg.capture.distance_m / t_min) for leg in mission.legs)
    return replace(mission, legs=legs)


def test_move_profile_known_answers() -> None:
    m = Move(0.0, np.zeros(3), np.array([100.0, 0.0, 0.0]), 10.0, 2.0)
    assert m.duration == pytest.approx(100 / 10 + 10 / 2)  # d/v + v/a, as the planner's model
    s = np.linspace(0, 100, 41)
    assert np.allclose(m.distance_at(m.time_at(s)), s, atol=1e-9)
    short = Move(0.0, np.zeros(3), np.array([0.0, 8.0, 0.0]), 10.0, 2.0)  # never reaches 10 m/s
    assert short.duration == pytest.approx(2 * math.sqrt(8 / 2))
    assert FlightModel(accel_m_s2=2.0, yaw_rate_deg_s=60, climb_rate_m_s=3, descent_rate_m_s=2,
                       transit_speed_m_s=10).segment_time_s(100.0, 10.0) == pytest.approx(m.duration)


def test_correct_distance_mission_realises_requested_overlap(distance_mission: Mission) -> None:
    flights, report = fly_all(distance_mission)
    assert sum(len(f.missed) for f in flights) == 0
    assert [s.photos_taken for s in report.sorties] == [s.image_count for s in distance_mission.sorties]
    assert len(report.directions) == 3
    summary = {d.direction: d for d in distance_mission.summary.directions}
    for d in report.directions:
        assert d.front_overlap_min >= d.front_overlap_requested - 1e-4
        assert d.side_overlap_min >= d.side_overlap_requested - 1e-4
        expected = expected_overlaps(distance_mission.camera, 50.0, summary[d.direction])
        assert (d.front_overlap_min, d.side_overlap_min) == pytest.approx(expected, abs=2e-3), d.direction
    assert (report.directions[0].front_overlap_min, report.directions[0].side_overlap_min) == pytest.approx(
        (0.8, 0.7), abs=1e-4)  # nadir: footprint cuts are the spacing rectangle itself
    assert report.sorties[0].position_error_max_m < 0.01  # distance triggers land on the planned spots
    assert report.sorties[0].max_path_deviation_m < 0.01
    assert report.ok, report.problems


def test_correct_interval_mission_misses_nothing(interval_mission: Mission) -> None:
    flights, report = fly_all(interval_mission)
    assert sum(len(f.missed) for f in flights) == 0
    for d in report.directions:
        assert d.front_overlap_min >= d.front_overlap_requested - OVERLAP_TOLERANCE
        assert d.side_overlap_min >= d.side_overlap_requested - OVERLAP_TOLERANCE
    taken = sum(s.photos_taken for s in report.sorties)
    assert taken >= interval_mission.summary.image_count  # timed shots keep firing while the drone brakes
    assert report.ok, report.problems


@pytest.mark.parametrize("fixture", ["distance_mission", "interval_mission"])
def test_flight_time_within_ten_percent_of_planner(fixture: str, request: pytest.FixtureRequest) -> None:
    mission = request.getfixturevalue(fixture)
    flights, report = fly_all(mission)
    for s in report.sorties:
        assert s.flight_time_flown_s == pytest.approx(s.flight_time_planned_s, rel=0.10)
        # the planner models the same ramps and yaw; only its 1 s gimbal allowance differs
        assert s.flight_time_flown_s == pytest.approx(s.flight_time_planned_s, rel=0.02)
        # the same PowerModel on the same trapezoids: sampled energy meets the planner's closed form
        assert s.battery_planned_wh == mission.sorties[s.index].energy_wh > 0
        assert s.battery_used_wh == pytest.approx(s.battery_planned_wh, rel=0.01)
    assert report.warnings == ()


def test_energy_far_from_the_plan_is_a_warning(distance_mission: Mission) -> None:
    sortie = replace(distance_mission.sorties[0], energy_wh=distance_mission.sorties[0].energy_wh / 2)
    _, report = fly_all(replace(distance_mission, sorties=(sortie,)))
    assert len(report.warnings) == 1 and report.warnings[0].endswith(f"planned {sortie.energy_wh:.2f} Wh")
    assert report.ok  # a warning, not a problem


def test_sortie_without_legs_is_a_readable_error(distance_mission: Mission) -> None:
    empty = replace(distance_mission.sorties[0], leg_indices=(), approach_paths=())
    with pytest.raises(SitlError, match="sortie 1 has no legs"):
        fly_kinematic(replace(distance_mission, sorties=(empty,)), 0)


def test_too_fast_mission_misses_photos(distance_mission: Mission) -> None:
    fast = too_fast(distance_mission)
    flights, report = fly_all(fast)
    missed = sum(len(f.missed) for f in flights)
    assert missed > 0.3 * fast.summary.image_count  # every other trigger comes 1/1.6 T_min after a photo
    assert all("the camera needs 2.00 s" in m.reason for m in report.missed)
    assert len(report.missed) == missed
    assert {"missed_photos", "front_overlap"} <= {p.kind for p in report.problems}
    nadir = next(d for d in report.directions if d.direction == "nadir")
    assert nadir.front_overlap_min == pytest.approx(1 - 2 * (1 - 0.8), abs=0.01)  # two spacings between photos


def test_too_short_interval_misses_photos(interval_mission: Mission) -> None:
    t_min = interval_mission.camera.min_capture_interval_s
    legs = tuple(replace(leg, capture=replace(leg.capture, interval_s=t_min / 2)) for leg in interval_mission.legs)
    flights, report = fly_all(replace(interval_mission, legs=legs))
    taken = sum(len(f.taken) for f in flights)
    assert sum(len(f.missed) for f in flights) == pytest.approx(taken, rel=0.1)  # every second trigger
    assert "missed_photos" in {p.kind for p in report.problems}


def test_sortie_too_long_for_the_battery_is_flagged() -> None:
    mission = plan("mini4pro", directions=("nadir", "N", "E", "S", "W"), altitude_m=30.0)
    assert len(mission.sorties) >= 2
    every = tuple(range(len(mission.legs)))
    merged = Sortie(index=0, leg_indices=every, approach_paths=tuple(() for _ in every), return_path=(),
                    image_count=mission.summary.image_count, path_length_m=mission.summary.path_length_m,
                    flight_time_s=mission.summary.flight_time_s, battery_fraction=1.0, resume_leg=None)
    flights, report = fly_all(replace(mission, sorties=(merged,)))
    s = report.sorties[0]
    assert s.battery_used_wh > s.battery_usable_wh
    assert [p.kind for p in report.problems] == ["battery"]
    assert "split it into more sorties" in report.problems[0].message


def test_detours_are_flown(distance_mission: Mission) -> None:
    """Approach and return detours (around no-fly zones) are flown, not cut short."""
    frame, m = distance_mission.frame, distance_mission
    first = m.legs[m.sorties[0].leg_indices[0]].waypoints[0]
    fx, fy = frame.to_local(first.lon_deg, first.lat_deg)
    detour_xy = [(fx - 80.0, fy + 60.0), (fx - 20.0, fy + 90.0)]
    back_xy = (fx + 150.0, fy - 120.0)

    def wp(xy):
        lon, lat = frame.to_wgs84(*xy)
        return Waypoint(lat_deg=lat, lon_deg=lon, alt_rel_m=50.0, speed_m_s=8.0, heading_deg=0.0,
                        gimbal_pitch_deg=-90.0)

    approaches = (tuple(wp(p) for p in detour_xy),) + m.sorties[0].approach_paths[1:]
    sortie = replace(m.sorties[0], approach_paths=approaches, return_path=(wp(back_xy),))
    flight = fly_kinematic(replace(m, sorties=(sortie,)), 0)
    xy = frame.to_local_array(np.array([[r.lon_deg, r.lat_deg] for r in flight.rows]))
    for p in (*detour_xy, back_xy):
        assert np.min(np.linalg.norm(xy - np.array(p), axis=1)) < 0.01  # the drone stops at each detour point
    report = build_report(replace(m, sorties=(sortie,)), [flight], "kinematic")
    assert report.sorties[0].max_path_deviation_m < 0.01
    baseline = fly_kinematic(m, 0)
    assert flight.duration_s > baseline.duration_s + 20.0
