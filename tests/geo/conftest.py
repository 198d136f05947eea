"""Named areas and cameras for the geo tests."""

import pytest

from ofs_mission.geo.area import load_area
from ofs_mission.geo.camera import Camera, load_camera

# The QGroundControl CameraCalc worked oracle (shared/reference/survey-planning.md).
ORACLE = dict(sensor_width_mm=6.3, sensor_height_mm=4.7, focal_length_mm=4.5, image_width_px=4000,
              image_height_px=3000, min_capture_interval_s=2.0, max_speed_m_s=15.0)


@pytest.fixture
def oracle_camera() -> Camera:
    return Camera(name="oracle", **ORACLE)


@pytest.fixture
def mini4pro() -> Camera:
    return load_camera("mini4pro")


def rectangle(lon0: float, lat0: float, dlon: float, dlat: float, holes=()) -> dict:
    ring = [[lon0, lat0], [lon0 + dlon, lat0], [lon0 + dlon, lat0 + dlat], [lon0, lat0 + dlat], [lon0, lat0]]
    return {"type": "Polygon", "coordinates": [ring, *holes]}


@pytest.fixture(name="rectangle")
def rectangle_factory():
    """``rectangle(lon0, lat0, dlon, dlat, holes=())`` → GeoJSON Polygon."""
    return rectangle


@pytest.fixture
def block_area():
    """A 230 × 220 m block in Zurich."""
    return load_area(rectangle(8.54, 47.37, 0.003, 0.002))
