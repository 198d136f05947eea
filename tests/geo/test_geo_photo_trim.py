"""No photo that sees nothing of the area: strip ends are trimmed, and no area point loses a view."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
import shapely
from shapely.geometry import Polygon

from ofs_mission.geo import strips
from ofs_mission.geo.area import load_area
from ofs_mission.geo.footprint import compute_footprint
from ofs_mission.settings import PlanSettings
from ofs_mission.survey import plan_survey

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"


def _footprints(mission, area, camera, direction):
    """Each photo's ground footprint, from the leg's own heading and pitch."""
    out = []
    for leg in (leg for leg in mission.legs if leg.direction == direction):
        fp = compute_footprint(camera, mission.settings.altitude_m, leg.gimbal_pitch_deg, leg.waypoints[0].heading_deg)
        for lat, lon in leg.photos:
            out.append(Polygon(fp.corners_m + np.array(area.frame.to_local(lon, lat))))
    return out


def _views(footprints, pts):
    return sum(shapely.contains_xy(f, pts[:, 0], pts[:, 1]).astype(int) for f in footprints)


@pytest.fixture(scope="module")
def eixample():
    return load_area(json.loads((EXAMPLES / "eixample_block.geojson").read_text()))


@pytest.fixture(scope="module")
def untrimmed(eixample, request):
    """The same plan with trimming off (every photo kept, as before trimming existed). The 15-view
    guarantee itself is ``test_geo_strips``'s sampling test (this block's courtyard is a no-fly hole, so
    nadir views near it are fewer, trimmed or not)."""
    from ofs_mission.geo.camera import load_camera

    mp = pytest.MonkeyPatch()
    mp.setattr(strips, "KEEP_MARGIN_M", math.inf)
    try:
        return plan_survey(eixample, load_camera("mini4pro"), PlanSettings())
    finally:
        mp.undo()


@pytest.mark.parametrize("example", ["eixample_block.geojson", "zurich_block.geojson"])
def test_every_photo_sees_the_area(mini4pro, example):
    area = load_area(json.loads((EXAMPLES / example).read_text()))
    mission = plan_survey(area, mini4pro, PlanSettings())
    for d in mission.settings.directions:
        gaps = [f.distance(area.polygon_local) for f in _footprints(mission, area, mini4pro, d)]
        assert max(gaps) <= strips.KEEP_MARGIN_M + 1e-6, f"{d}: a photo {max(gaps):.1f} m off the area"


def test_trimming_drops_only_photos_that_see_nothing(eixample, untrimmed, mini4pro):
    mission = plan_survey(eixample, mini4pro, PlanSettings())
    nadir = lambda m: sum(len(leg.photos) for leg in m.legs if leg.direction == "nadir")  # noqa: E731
    assert (nadir(untrimmed), nadir(mission)) == (68, 60)  # 8 nadir photos missed the block by > 1 m
    assert mission.summary.image_count < untrimmed.summary.image_count
    poly = eixample.polygon_local
    x0, y0, x1, y1 = poly.bounds
    gx, gy = np.meshgrid(np.linspace(x0, x1, 45), np.linspace(y0, y1, 45))
    pts = np.column_stack([gx.ravel(), gy.ravel()])
    pts = pts[shapely.contains_xy(poly, pts[:, 0], pts[:, 1])]
    pts = np.vstack([pts, np.asarray(poly.exterior.coords)[:-1]])  # and the corners, where views are fewest
    for d in mission.settings.directions:
        before = _views(_footprints(untrimmed, eixample, mini4pro, d), pts)
        after = _views(_footprints(mission, eixample, mini4pro, d), pts)
        assert np.array_equal(before, after), f"{d}: trimming took a view from an area point"
    for leg in mission.legs:  # a trimmed strip still flies its photos at the planned spacing, end to end
        xy = np.array([eixample.frame.to_local(lon, lat) for lat, lon in leg.photos])
        if len(xy) > 1:
            assert np.allclose(np.linalg.norm(np.diff(xy, axis=0), axis=1), leg.capture.distance_m, atol=1e-3)
        ends = np.array([eixample.frame.to_local(w.lon_deg, w.lat_deg) for w in (leg.waypoints[0], leg.waypoints[-1])])
        assert np.allclose(ends, xy[[0, -1]], atol=1e-3)
