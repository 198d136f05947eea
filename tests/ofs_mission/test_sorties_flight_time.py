"""Flight-time model known answers and the battery split."""

import math
from dataclasses import replace

import numpy as np
import pytest

from ofs_mission.flight_time import FlightModel
from ofs_mission.geo.area import load_area
from ofs_mission.geo.camera import load_camera
from ofs_mission.settings import PlanSettings
from ofs_mission.survey import plan_survey

MODEL = FlightModel(accel_m_s2=2.0, yaw_rate_deg_s=60.0, climb_rate_m_s=4.0, descent_rate_m_s=2.0, transit_speed_m_s=10.0)


def test_segment_time_trapezoid_and_triangle():
    assert MODEL.segment_time_s(100.0, 10.0) == pytest.approx(100 / 10 + 10 / 2)  # reaches 10 m/s
    assert MODEL.segment_time_s(10.0, 10.0) == pytest.approx(2 * math.sqrt(10 / 2))  # never reaches it
    assert MODEL.turn_time_s(350.0, 20.0) == pytest.approx(30.0 / 60.0)  # the short way round
    assert MODEL.climb_time_s(80.0) == 80 / 4 + 4 / 2 and MODEL.descent_time_s(80.0) == 80 / 2 + 2 / 2


def test_each_sortie_fits_the_battery_and_resumes_where_the_last_stopped(survey_mission):
    cam, reserve = survey_mission.camera, survey_mission.settings.reserve
    legs_seen = []
    for i, sortie in enumerate(survey_mission.sorties):
        assert sortie.flight_time_s <= cam.flight_time_s * (1 - reserve) + 1e-6
        energy_fraction = sortie.energy_wh / cam.battery_wh
        assert energy_fraction <= 1 - reserve + 1e-6
        assert sortie.battery_fraction == pytest.approx(max(sortie.flight_time_s / cam.flight_time_s, energy_fraction), rel=1e-4)
        legs_seen += list(sortie.leg_indices)
        if i + 1 < len(survey_mission.sorties):
            assert sortie.resume_leg == survey_mission.sorties[i + 1].leg_indices[0]
        else:
            assert sortie.resume_leg is None
    assert legs_seen == list(range(len(survey_mission.legs)))
    assert sum(s.image_count for s in survey_mission.sorties) == survey_mission.summary.image_count


def rest_to_rest(distance_m: float, v_max: float, accel: float, power=lambda v: 0.0) -> tuple[float, float]:  # type: ignore[no-untyped-def]
    """(time, energy) over ``distance_m`` from rest to rest, integrating dt = ds / v(s) and P dt = P(v) ds / v
    numerically, with v(s) = min(v_max, √(2a·s), √(2a·(d − s))) (accelerate, cruise, brake; no closed form)."""
    from scipy.integrate import quad

    if distance_m <= 0:
        return 0.0, 0.0

    def speed(s: float) -> float:
        return max(min(v_max, math.sqrt(2 * accel * s), math.sqrt(2 * accel * (distance_m - s))), 1e-12)

    ramp = min(v_max * v_max / (2 * accel), distance_m / 2)  # where the profile has its kinks
    cuts = [0.0, ramp, distance_m - ramp, distance_m]
    pieces = [(a, b) for a, b in zip(cuts[:-1], cuts[1:], strict=True) if b > a]
    time = sum(quad(lambda s: 1.0 / speed(s), a, b, limit=200, epsabs=1e-10)[0] for a, b in pieces)
    energy = sum(quad(lambda s: power(speed(s)) / speed(s), a, b, limit=200, epsabs=1e-8)[0] for a, b in pieces)
    return time, energy


def rest_to_rest_time_s(distance_m: float, v_max: float, accel: float) -> float:
    return rest_to_rest(distance_m, v_max, accel)[0]


def test_rest_to_rest_integration_known_answers():
    assert rest_to_rest_time_s(100.0, 10.0, 2.0) == pytest.approx(15.0, abs=1e-6)  # 5 s up, 5 s cruise, 5 s down
    assert rest_to_rest_time_s(8.0, 10.0, 2.0) == pytest.approx(4.0, abs=1e-6)  # 4 m up in 2 s, 4 m down in 2 s


@pytest.mark.parametrize("directions", [("nadir",), ("nadir", "N")])
def test_sortie_time_and_energy_match_an_integrated_speed_profile(block_geojson, directions):
    """Climb + transits + legs (each from rest to rest) + yaw turns + return + descent, each straight piece
    integrated along its speed profile (not the planner's d/v + v/a), turns at the camera's yaw rate; energy
    is P = P_hover · (1 + 0.10 (v / v_max)² + 0.20 v_z / v_climb) integrated over the same profiles (hover
    power while turning, descending and during the 1 s gimbal settle at each pitch change)."""
    from ofs_mission.power import CLIMB_POWER_FRACTION, SPEED_POWER_FRACTION

    cam = load_camera("generic")
    area = load_area(block_geojson)
    m = plan_survey(area, cam, PlanSettings(directions=directions, grid_angle_deg=0.0))
    assert len(m.sorties) == 1 and all(not p for p in m.sorties[0].approach_paths)
    # a MAVLink airframe is timed as PX4 flies it in SITL: 0.6 × MPC_ACC_HOR, yaw during the transits, PX4's landing
    a, transit = 0.6 * cam.max_accel_m_s2, min(m.settings.transit_speed_m_s or cam.max_speed_m_s, cam.max_speed_m_s)
    p_hover = cam.hover_power_estimate_w
    horizontal = lambda v: p_hover * (1 + SPEED_POWER_FRACTION * (v / cam.max_speed_m_s) ** 2)  # noqa: E731
    climbing = lambda vz: p_hover * (1 + CLIMB_POWER_FRACTION * vz / cam.climb_rate_m_s)  # noqa: E731
    xy = lambda w: np.array(area.frame.to_local(w.lon_deg, w.lat_deg))  # noqa: E731
    pos, heading, pitch = xy(m.home), None, None
    time, energy = rest_to_rest(80.0, cam.climb_rate_m_s, a, climbing)
    turns = settles = 0
    for leg in m.sortie_legs(0):
        entry, exit_ = xy(leg.waypoints[0]), xy(leg.waypoints[-1])
        pieces = [rest_to_rest(float(np.linalg.norm(entry - pos)), transit, a, horizontal)]
        if heading is not None:  # PX4 yaws while it flies the transit: no time in place
            delta = abs(leg.waypoints[0].heading_deg - heading) % 360.0
            turns += delta > 1.0
        if pitch is not None and pitch != leg.gimbal_pitch_deg:
            pieces.append((1.0, p_hover * 1.0))
            settles += 1
        pieces.append(rest_to_rest(float(np.linalg.norm(exit_ - entry)), leg.speed_m_s, a, horizontal))
        time, energy = time + sum(t for t, _ in pieces), energy + sum(e for _, e in pieces)
        pos, heading, pitch = exit_, leg.waypoints[0].heading_deg, leg.gimbal_pitch_deg
    back = rest_to_rest(float(np.linalg.norm(xy(m.home) - pos)), transit, a, horizontal)
    # PX4 land: descent rate to MPC_LAND_ALT1 (10 m), the mean of it and MPC_LAND_SPEED (0.7 m/s) down to ALT2 (5 m),
    # then 0.7 m/s to the ground and 4 s until the land detector fires
    down = (rest_to_rest_time_s(70.0, cam.descent_rate_m_s, a) + rest_to_rest_time_s(5.0, (cam.descent_rate_m_s + 0.7) / 2, a)
            + rest_to_rest_time_s(5.0, 0.7, a) + 4.0)
    time, energy = time + back[0] + down, energy + back[1] + p_hover * down
    assert turns >= sum(leg.direction == "nadir" for leg in m.legs) - 1  # nadir legs turn round (obliques don't)
    assert settles == len(directions) - 1
    assert m.sorties[0].flight_time_s == pytest.approx(time, abs=0.01)
    assert m.sorties[0].energy_wh == pytest.approx(energy / 3600.0, abs=2e-4)


def test_a_strip_longer_than_a_battery_is_split_without_losing_photos(block_geojson):
    cam = replace(load_camera("generic"), flight_time_s=200.0)  # 180 s usable: climb + PX4 landing take 83 s
    settings = PlanSettings(directions=("nadir",), grid_angle_deg=0.0, reserve=0.1, capture_mode="distance")
    m = plan_survey(load_area(block_geojson), cam, settings)
    roomy = plan_survey(load_area(block_geojson), replace(cam, flight_time_s=3600.0), settings)
    assert len(m.sorties) > len(roomy.sorties) and len(m.legs) > len(roomy.legs)
    assert m.summary.image_count == roomy.summary.image_count
    assert all(s.flight_time_s <= 180.0 + 1e-6 for s in m.sorties)


def test_segment_energy_matches_a_numerical_integral():
    from ofs_mission.power import PowerModel

    power = PowerModel(hover_power_w=100.0, max_speed_m_s=12.0, climb_rate_m_s=5.0)
    for distance in (100.0, 10.0):
        t_end = MODEL.segment_time_s(distance, 10.0)
        t = np.linspace(0.0, t_end, 200_001)
        v_peak = min(10.0, math.sqrt(2.0 * distance))
        v = np.minimum.reduce([2.0 * t, np.full_like(t, v_peak), 2.0 * (t_end - t)])
        numeric = np.trapezoid(power.power_w(v, np.zeros_like(v)), t)
        assert power.segment_energy_j(distance, 10.0, 2.0) == pytest.approx(numeric, rel=1e-5)


def test_a_leg_that_fits_no_battery_even_split_is_a_readable_error(block_geojson):
    from ofs_mission.errors import PlanningError

    cam = replace(load_camera("generic"), flight_time_s=20.0)  # climbing 80 m and back alone takes longer
    with pytest.raises(PlanningError, match=r"^a single strip does not fit in one battery even alone: lower the "
                                            r"altitude, move home closer, or reduce the reserve$"):
        plan_survey(load_area(block_geojson), cam, PlanSettings(directions=("nadir",), capture_mode="distance"))
