"""Balanced sorties: the greedy sortie count is kept, the longest sortie shortened, flight order and budgets kept."""

from __future__ import annotations

from functools import partial

import numpy as np
import pytest

from ofs_mission import sorties as so
from ofs_mission import survey as survey_mod
from ofs_mission.flight_time import FlightModel
from ofs_mission.geo.area import load_area
from ofs_mission.geo.camera import load_camera
from ofs_mission.geo.frame import LocalFrame
from ofs_mission.geo.routing import NoFlyRouter
from ofs_mission.settings import PlanSettings

# a = 10 m/s², so a segment of d m at v m/s takes d/v + v/a: a 100 m strip at 5 m/s 20.5 s, the 100 m transit
# back at 10 m/s 11 s, climb/descent of 10 m at 5 m/s 2.5 s each. k strips: 2.5 + 20.5 + 31.5 (k − 1) + 11 + 2.5.
MODEL = FlightModel(accel_m_s2=10.0, yaw_rate_deg_s=90.0, climb_rate_m_s=5.0, descent_rate_m_s=5.0,
                    transit_speed_m_s=10.0)


def _strip() -> so.LegPlan:
    xs = np.arange(0.0, 101.0, 10.0)
    return so.LegPlan(direction="nadir", look_azimuth_deg=90.0, gimbal_pitch_deg=-90.0, heading_deg=90.0,
                      speed_m_s=5.0, start_xy=np.array([0.0, 0.0]), end_xy=np.array([100.0, 0.0]),
                      photos_xy=np.stack([xs, np.zeros_like(xs)], axis=1))


def _pack(balance: bool) -> list[so.SortiePlan]:
    return so.pack_sorties([_strip() for _ in range(9)], np.zeros(2), 10.0, MODEL, NoFlyRouter([]), 140.0,
                           balance=balance)


def test_nine_strips_in_three_batteries_go_three_three_three_not_four_four_one():
    greedy, balanced = _pack(False), _pack(True)
    assert [len(s.legs) for s in greedy] == [4, 4, 1]
    assert [s.flight_time_s for s in greedy] == pytest.approx([131.0, 131.0, 36.5])
    assert [len(s.legs) for s in balanced] == [3, 3, 3]
    assert [s.flight_time_s for s in balanced] == pytest.approx([99.5, 99.5, 99.5])
    assert so.battery_load(balanced, 140.0) == pytest.approx(99.5 / 140.0)


def _plan(area: dict, settings: PlanSettings, balance: bool, monkeypatch: pytest.MonkeyPatch):  # type: ignore[no-untyped-def]
    monkeypatch.setattr(survey_mod, "pack_sorties", partial(so.pack_sorties, balance=balance))
    return survey_mod.plan_survey(load_area(area), load_camera("mini4pro"), settings)


def test_a_one_km2_survey_loses_its_stub_battery(monkeypatch):
    frame = LocalFrame(origin_lat_deg=47.37, origin_lon_deg=8.54)
    ring = [list(frame.to_wgs84(x, y)) for x, y in ((0, 0), (1000, 0), (1000, 1000), (0, 1000), (0, 0))]
    area, settings = {"type": "Polygon", "coordinates": [ring]}, PlanSettings(directions=("nadir",))
    greedy = _plan(area, settings, False, monkeypatch)
    balanced = _plan(area, settings, True, monkeypatch)
    assert len(balanced.sorties) == len(greedy.sorties) == 4
    total = greedy.summary.image_count
    assert balanced.summary.image_count == total
    assert min(s.image_count for s in greedy.sorties) < 0.7 * total / 4  # the stub greedy leaves
    per_strip = max(leg.photo_count for leg in balanced.legs)
    assert all(abs(s.image_count - total / 4) <= per_strip for s in balanced.sorties)
    assert max(s.battery_fraction for s in balanced.sorties) < max(s.battery_fraction for s in greedy.sorties)
    usable = balanced.camera.flight_time_s * (1 - settings.reserve)
    assert all(s.flight_time_s <= usable + 1e-6 for s in balanced.sorties)
    flown = [p for s in balanced.sorties for leg in balanced.sortie_legs(s.index) for p in leg.photos]
    planned = [p for s in greedy.sorties for leg in greedy.sortie_legs(s.index) for p in leg.photos]
    assert flown == planned  # the same photos in the same flight order
    assert [s.resume_leg for s in balanced.sorties[:-1]] == [s.leg_indices[0] for s in balanced.sorties[1:]]
