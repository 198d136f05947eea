"""Known answers worked out by hand: strip and photo counts, flight order, path length, DJI interval rounding.

Nothing here calls the planner's layout helpers: the footprint comes from the sensor, focal length and
altitude (QGC oracle camera: 6.3 × 4.725 mm effective, f = 4.5 mm, so 112 × 84 m at 80 m; 80/70 %
overlap gives 33.6 m between strips and 16.8 m between photos), and the counts follow from the layout
rule stated in words: lines are centred on the area, spaced 33.6 m, as many as fit while the footprint
still reaches the area; photos are spaced 16.8 m and centred on the grown strip; an end photo whose
footprint misses the area by more than 1 m is not taken.
"""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pytest
import shapely

from ofs_mission.geo.area import load_area
from ofs_mission.geo.camera import load_camera
from ofs_mission.settings import PlanSettings
from ofs_mission.survey import plan_survey

README = Path(__file__).resolve().parents[2] / "README.md"
ACROSS, ALONG = 80 * 6.3 / 4.5, 80 * 4.725 / 4.5  # footprint 112 × 84 m
STRIP, PHOTO = 0.3 * ACROSS, 0.2 * ALONG  # 33.6 m, 16.8 m


def _rect(dlon: float, dlat: float) -> dict:
    lon0, lat0 = 8.54, 47.37
    ring = [[lon0, lat0], [lon0 + dlon, lat0], [lon0 + dlon, lat0 + dlat], [lon0, lat0 + dlat], [lon0, lat0]]
    return {"type": "Polygon", "coordinates": [ring]}


def _nadir(area, camera, grid: float):
    settings = PlanSettings(altitude_m=80, directions=("nadir",), grid_angle_deg=grid, capture_mode="distance")
    return plan_survey(area, camera, settings)


# (dlon, dlat, grid angle, area size across × along the lines [m], strips, photos per strip), by hand:
#  a) 226.59 across: (226.59 + 112) / 33.6 = 10.08 → 10 lines inside the grown width;
#     (222.36 + 84) / 16.8 = 18.24 → 19 gaps, 20 photos over 319.2 m, 6.4 m overshoot at each end:
#     the end footprints miss the area by 6.4 m → 18 photos.
#  b) the same block with east-west lines: (222.36 + 112) / 33.6 = 9.95 → 9 lines;
#     (226.59 + 84) / 16.8 = 18.49 → 20 photos, 4.3 m overshoot at each end → 18.
#  c) a long thin strip: (111.18 + 112) / 33.6 = 6.64 → 6 lines; (453.18 + 84) / 16.8 = 31.97 → 32 gaps,
#     33 photos, 0.2 m overshoot at each end (within the 1 m margin) → 33.
RECTANGLES = [
    (0.003, 0.002, 0.0, (226.59, 222.36), 10, 18),
    (0.003, 0.002, 90.0, (222.36, 226.59), 9, 18),
    (0.006, 0.001, 90.0, (111.18, 453.18), 6, 33),
]


@pytest.mark.parametrize(("dlon", "dlat", "grid", "size", "strips", "per_strip"), RECTANGLES)
def test_rectangle_counts_match_the_hand_computation(oracle_camera, dlon, dlat, grid, size, strips, per_strip):
    area = load_area(_rect(dlon, dlat))
    x0, y0, x1, y1 = area.polygon_local.bounds
    across, along = (x1 - x0, y1 - y0) if grid == 0.0 else (y1 - y0, x1 - x0)
    assert (across, along) == pytest.approx(size, abs=0.01)
    # the rule in words, as arithmetic (non-integer ratios, so no boundary case)
    assert math.floor((across + ACROSS) / STRIP) == strips
    gaps = math.ceil((along + ALONG) / PHOTO)
    overshoot = (gaps * PHOTO - (along + ALONG)) / 2
    assert (gaps + 1 if overshoot <= 1.0 else gaps - 1) == per_strip
    m = _nadir(area, oracle_camera, grid)
    assert len(m.legs) == strips
    assert [len(leg.photos) for leg in m.legs] == [per_strip] * strips
    assert m.summary.image_count == strips * per_strip
    assert [(d.strip_count, d.image_count) for d in m.summary.directions] == [(strips, strips * per_strip)]


def _xy(area, w) -> np.ndarray:
    return np.array(area.frame.to_local(w.lon_deg, w.lat_deg))


@pytest.mark.parametrize("directions", [("nadir",), ("nadir", "N", "E")])
def test_adjacent_legs_of_a_direction_alternate(block_area, oracle_camera, directions):
    """Lawnmower: each leg flies back against the previous one, and starts one strip over from its exit."""
    m = plan_survey(block_area, oracle_camera, PlanSettings(altitude_m=80, directions=directions))
    spacing = {d.direction: d.strip_spacing_m for d in m.summary.directions}
    for direction in directions:
        legs = [leg for leg in m.legs if leg.direction == direction]
        assert len(legs) >= 3
        for a, b in zip(legs[:-1], legs[1:], strict=True):
            va = _xy(block_area, a.waypoints[-1]) - _xy(block_area, a.waypoints[0])
            vb = _xy(block_area, b.waypoints[-1]) - _xy(block_area, b.waypoints[0])
            cos = float(va @ vb) / (np.linalg.norm(va) * np.linalg.norm(vb))
            assert cos == pytest.approx(-1.0, abs=1e-6), f"{direction}: legs {a.index}, {b.index} fly the same way"
            hop = float(np.linalg.norm(_xy(block_area, b.waypoints[0]) - _xy(block_area, a.waypoints[-1])))
            assert hop <= spacing[direction] + PHOTO, f"{direction}: {hop:.1f} m from leg {a.index} to {b.index}"


def test_path_length_matches_strips_turns_and_transits(block_area, oracle_camera):
    """Case a): 10 strips of 17 × 16.8 m, 9 turns of 33.6 m, home (bottom edge middle, 111.18 m south of
    the centre) to the first corner (±151.2, −142.8) and back from the last (10 lines end on the same side)."""
    m = _nadir(block_area, oracle_camera, 0.0)
    assert len(m.sorties) == 1
    x0, y0, x1, y1 = block_area.polygon_local.bounds
    centre = np.array([(x0 + x1) / 2, (y0 + y1) / 2])
    home = _xy(block_area, m.home) - centre
    assert home == pytest.approx([0.0, -(y1 - y0) / 2], abs=0.05)
    corner = np.array([9 * STRIP / 2, -17 * PHOTO / 2])
    transit = float(np.linalg.norm(corner - home))
    expected = 10 * 17 * PHOTO + 9 * STRIP + 2 * transit  # 2856 + 302.4 + 2 × 154.5 = 3467.3 m
    assert m.sorties[0].path_length_m == pytest.approx(expected, rel=0.002)


def test_readme_example_rows(mini4pro):
    """The README's ``ofs plan examples/zurich_block.geojson`` table is what the planner gives."""
    import json

    area = load_area(json.loads((README.parent / "examples" / "zurich_block.geojson").read_text()))
    m = plan_survey(area, load_camera("mini4pro"), PlanSettings(altitude_m=80))
    expected = {"nadir": (8, 140), "N": (6, 83), "E": (6, 76), "S": (6, 82), "W": (6, 76)}
    got = {d.direction: (d.strip_count, sum(len(leg.photos) for leg in m.legs if leg.direction == d.direction))
           for d in m.summary.directions}
    assert got == expected
    assert m.summary.image_count == sum(p for _, p in expected.values()) == 457
    rows = {}
    for line in README.read_text().splitlines():
        cells = [c.strip() for c in line.strip("│").split("│")]
        if len(cells) == 10 and cells[0] in expected:
            rows[cells[0]] = cells
    assert set(rows) == set(expected)
    for d in m.summary.directions:
        row = rows[d.direction]
        assert (int(row[8]), int(row[9])) == expected[d.direction] == (d.strip_count, d.image_count)
        assert float(row[4]) == pytest.approx(d.strip_spacing_m, abs=0.05)
        assert float(row[5]) == pytest.approx(d.photo_spacing_m, abs=0.05)
        assert float(row[6]) == pytest.approx(d.speed_m_s, abs=0.005)
        assert row[7] == d.speed_limit_reason
    # nadir: 17.19 m / 2 s = 8.60 m/s is already a whole-second interval; obliques round 2.6 s / 2.9 s up to 3 s
    assert [d.speed_limit_reason for d in m.summary.directions] == ["capture_interval"] + ["whole_second_interval"] * 4
    total = re.search(r"^(\d+) photos, ", README.read_text(), re.M)
    assert total and int(total.group(1)) == 457


AREA_SMALL = _rect(0.0015, 0.001)


@pytest.mark.parametrize("altitude", [30, 40, 50, 55, 60, 70, 80, 90, 100, 110, 120])
def test_dji_interval_is_the_next_whole_second_at_every_altitude(mini4pro, altitude):
    """v·T = s_photo with T the smallest whole second ≥ s_photo / min(v_max, s_photo / T_min)."""
    m = plan_survey(load_area(AREA_SMALL), mini4pro, PlanSettings(altitude_m=altitude))
    spacing = {d.direction: d.photo_spacing_m for d in m.summary.directions}
    assert spacing["nadir"] == pytest.approx(0.2 * altitude * 7.2 / 6.7, abs=1e-5)  # 4:3 sensor, f 6.7 mm
    for leg in m.legs:
        s = spacing[leg.direction]
        v_limit = min(mini4pro.max_speed_m_s, s / mini4pro.min_capture_interval_s)
        whole = math.ceil(s / v_limit - 1e-9)
        assert leg.capture.mode == "interval"
        assert leg.capture.interval_s == pytest.approx(whole, abs=1e-6), f"{leg.direction} at {altitude} m"
        assert leg.speed_m_s == pytest.approx(s / whole, rel=1e-6)
        assert leg.speed_m_s <= mini4pro.max_speed_m_s + 1e-9
        assert leg.speed_m_s * leg.capture.interval_s == pytest.approx(s, rel=1e-6)


def test_nadir_headings_follow_each_leg_both_ways(mini4pro):
    """A nadir leg heads along its own track (the lawnmower flies half of them backwards, i.e. west of north
    for a 30° grid: 210°)."""
    area = load_area(_rect(0.003, 0.002))
    m = plan_survey(area, mini4pro, PlanSettings(altitude_m=80, directions=("nadir",), grid_angle_deg=30.0))
    seen = set()
    for leg in m.legs:
        d = _xy(area, leg.waypoints[-1]) - _xy(area, leg.waypoints[0])
        azimuth = math.degrees(math.atan2(d[0], d[1])) % 360.0
        assert leg.waypoints[0].heading_deg == pytest.approx(azimuth, abs=1e-3)
        seen.add(round(azimuth))
    assert seen == {30, 210}


def test_guaranteed_views_at_exact_fractions():
    from ofs_mission.geo.strips import guaranteed_views

    assert guaranteed_views(0.5, 0.5) == 2 * 2
    assert guaranteed_views(0.8, 0.75) == 5 * 4
    assert guaranteed_views(0.8, 0.7) == 5 * 3  # ⌊3.33⌋
    assert guaranteed_views(0.6, 0.0) == 2 * 1  # ⌊2.5⌋


def test_default_home_is_the_boundary_point_nearest_the_centre():
    """An L-shaped (concave) block, 136 × 200 m: the nearest boundary point is by the inner corner, 20.2 m
    from the centroid (the convex hull's nearest point would be 56.6 m away, on the west edge)."""
    from ofs_mission.geo.camera import load_camera

    lon0, lat0, d = 8.54, 47.37, 0.0009  # ≈ 68 × 100 m squares of the L
    ring = [[lon0, lat0], [lon0 + 2 * d, lat0], [lon0 + 2 * d, lat0 + d], [lon0 + d, lat0 + d],
            [lon0 + d, lat0 + 2 * d], [lon0, lat0 + 2 * d], [lon0, lat0]]
    area = load_area({"type": "Polygon", "coordinates": [ring]})
    m = plan_survey(area, load_camera("generic"), PlanSettings(directions=("nadir",)))
    home = shapely.Point(_xy(area, m.home))
    poly = area.polygon_local
    assert poly.exterior.distance(home) < 0.01
    assert home.distance(poly.centroid) == pytest.approx(poly.exterior.distance(poly.centroid), abs=0.01)
    assert home.distance(poly.centroid) == pytest.approx(20.16, abs=0.05)


def test_a_user_speed_binds_every_leg(oracle_camera):
    m = plan_survey(load_area(_rect(0.003, 0.002)), oracle_camera,
                    PlanSettings(altitude_m=80, directions=("nadir", "N"), speed_m_s=3.0, capture_mode="distance"))
    assert {leg.speed_m_s for leg in m.legs} == {3.0}
    assert {d.speed_limit_reason for d in m.summary.directions} == {"user"}
