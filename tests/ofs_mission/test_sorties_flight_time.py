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


def test_sortie_time_adds_up_from_its_parts(block_geojson):
    """Climb + transits + legs (from rest to rest) + yaw turns + return + descent, recomputed by hand."""
    cam = load_camera("generic")
    area = load_area(block_geojson)
    m = plan_survey(area, cam, PlanSettings(directions=("nadir",), grid_angle_deg=0.0))
    assert len(m.sorties) == 1 and all(not p for p in m.sorties[0].approach_paths)
    fm = FlightModel.from_camera(cam)
    xy = lambda w: np.array(area.frame.to_local(w.lon_deg, w.lat_deg))  # noqa: E731
    pos, heading = xy(m.home), None
    expected = fm.climb_time_s(80.0)
    for leg in m.sortie_legs(0):
        entry, exit_ = xy(leg.waypoints[0]), xy(leg.waypoints[-1])
        expected += fm.segment_time_s(float(np.linalg.norm(entry - pos)), fm.transit_speed_m_s)
        expected += fm.turn_time_s(heading, leg.waypoints[0].heading_deg) if heading is not None else 0.0
        expected += fm.segment_time_s(float(np.linalg.norm(exit_ - entry)), leg.speed_m_s)
        pos, heading = exit_, leg.waypoints[0].heading_deg
    expected += fm.segment_time_s(float(np.linalg.norm(xy(m.home) - pos)), fm.transit_speed_m_s)
    expected += fm.descent_time_s(80.0)
    assert m.sorties[0].flight_time_s == pytest.approx(expected, abs=0.01)


def test_a_strip_longer_than_a_battery_is_split_without_losing_photos(block_geojson):
    cam = replace(load_camera("generic"), flight_time_s=150.0)
    settings = PlanSettings(directions=("nadir",), grid_angle_deg=0.0, reserve=0.1, capture_mode="distance")
    m = plan_survey(load_area(block_geojson), cam, settings)
    roomy = plan_survey(load_area(block_geojson), replace(cam, flight_time_s=3600.0), settings)
    assert len(m.sorties) > len(roomy.sorties) and len(m.legs) > len(roomy.legs)
    assert m.summary.image_count == roomy.summary.image_count
    assert all(s.flight_time_s <= 135.0 + 1e-6 for s in m.sorties)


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
