"""Plans no battery set can fly are refused before the strips are laid out; caps can be raised."""

from __future__ import annotations

from pathlib import Path

import pytest

from ofs_mission import survey
from ofs_mission.cli import main
from ofs_mission.errors import PlanningError
from ofs_mission.geo.area import load_area
from ofs_mission.geo.camera import load_camera
from ofs_mission.geo.strips import auto_grid_angle
from ofs_mission.settings import PlanLimits, PlanSettings
from ofs_mission.survey import estimate_size, plan_survey

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"
EIXAMPLE = EXAMPLES / "eixample_block.geojson"


@pytest.fixture
def no_strips(monkeypatch):
    """Fail the test if the planner starts laying out strips (the refusal must come first)."""
    def refuse(*args, **kwargs):  # type: ignore[no-untyped-def]
        raise AssertionError("strips were laid out before the cap was checked")

    monkeypatch.setattr(survey, "layout_strips", refuse)


def test_one_metre_altitude_is_refused_before_planning(no_strips):
    with pytest.raises(PlanningError, match=r"at least [\d,]+ photos, more than the 100,000 limit") as err:
        plan_survey(load_area(EIXAMPLE), load_camera("mini4pro"), PlanSettings(altitude_m=1.0))
    assert "--max-photos" in str(err.value) and "\n" not in str(err.value)


def test_sortie_cap_is_checked_before_planning(no_strips):
    settings = PlanSettings(altitude_m=6.0)  # the Eixample block at 6 m needs 13 sorties (at least 8 estimated)
    with pytest.raises(PlanningError, match=r"needs at least \d+ sorties, more than the 5 limit"):
        plan_survey(load_area(EIXAMPLE), load_camera("mini4pro"), settings, limits=PlanLimits(max_sorties=5))


def test_estimate_is_a_lower_bound_and_the_result_is_checked_exactly():
    camera, area = load_camera("mini4pro"), load_area(EIXAMPLE)
    for alt, low in ((12.0, 1505), (30.0, 240), (80.0, 33)):  # area / (strip × photo spacing) × 5 directions
        settings = PlanSettings(altitude_m=alt)
        photos, sorties = estimate_size(area, camera, settings, auto_grid_angle(area.planning_polygon), True)
        mission = plan_survey(area, camera, settings)
        assert photos == low and photos <= mission.summary.image_count
        assert sorties <= mission.summary.sortie_count
    n = mission.summary.image_count  # 80 m: over the estimate, so only the planned count can exceed the cap
    with pytest.raises(PlanningError, match=rf"the plan would take {n:,} photos, more than the {n - 1:,} limit"):
        plan_survey(area, camera, settings, limits=PlanLimits(max_photos=n - 1))


def test_raised_cap_lets_the_plan_through():
    camera, area = load_camera("mini4pro"), load_area(EIXAMPLE)
    settings = PlanSettings(altitude_m=12.0)  # 5 sorties; at least 2 estimated, so the result is what is refused
    with pytest.raises(PlanningError, match=r"the plan needs 5 sorties, more than the 3 limit"):
        plan_survey(area, camera, settings, limits=PlanLimits(max_sorties=3))
    assert plan_survey(area, camera, settings, limits=PlanLimits(max_sorties=5)).summary.sortie_count == 5


@pytest.mark.parametrize("speed", [1e-6, 0.49, float("nan")])
def test_speed_below_half_a_metre_per_second_is_refused(speed):
    with pytest.raises(PlanningError, match="speed must be at least 0.5 m/s"):
        PlanSettings(speed_m_s=speed)
    assert PlanSettings(speed_m_s=0.5).speed_m_s == 0.5


@pytest.mark.parametrize("bad", [0, -1, True, 1.5])
def test_caps_must_be_positive_integers(bad):
    with pytest.raises(PlanningError, match="must be a positive integer"):
        PlanLimits(max_photos=bad)


def test_cli_refuses_with_one_line_and_the_flag_raises_the_cap(tmp_path, capsys):
    code = main(["plan", str(EIXAMPLE), "--altitude", "1", "-o", str(tmp_path / "m")])
    err = capsys.readouterr().err
    assert code == 2 and err.startswith("error: the plan would take at least") and err.count("\n") == 1
    assert not (tmp_path / "m" / "mission.json").exists()
    code = main(["plan", str(EIXAMPLE), "--altitude", "6", "--max-sorties", "5", "-o", str(tmp_path / "m")])
    assert code == 2 and "more than the 5 limit" in capsys.readouterr().err
    code = main(["plan", str(EIXAMPLE), "--altitude", "30", "--max-sorties", "2", "-o", str(tmp_path / "m2")])
    assert code == 0 and (tmp_path / "m2" / "mission.json").exists()
    code = main(["plan", str(EIXAMPLE), "--speed", "1e-6", "-o", str(tmp_path / "m3")])
    assert code == 2 and "speed must be at least 0.5 m/s, got 1e-06" in capsys.readouterr().err
