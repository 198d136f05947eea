"""Planned missions shared by the model tests."""

import pytest

from ofs_mission.geo.area import load_area
from ofs_mission.geo.camera import load_camera
from ofs_mission.settings import PlanSettings
from ofs_mission.survey import plan_survey

BLOCK = {"type": "Polygon", "coordinates": [[[8.54, 47.37], [8.543, 47.37], [8.543, 47.372], [8.54, 47.372], [8.54, 47.37]]]}


@pytest.fixture(scope="session")
def survey_mission():
    """Five-direction Mini 4 Pro survey of a 230 × 220 m block (two sorties)."""
    return plan_survey(load_area(BLOCK), load_camera("mini4pro"), PlanSettings())


@pytest.fixture
def block_geojson():
    return dict(BLOCK)
