"""Strip geometry: the QGC oracle numbers, automatic grid angle, and coverage checked by sampling."""

import math

import numpy as np
import pytest
import shapely
from shapely.geometry import LineString, Polygon

from ofs_mission.geo.area import load_area
from ofs_mission.geo.footprint import compute_footprint
from ofs_mission.geo.strips import auto_grid_angle, guaranteed_views
from ofs_mission.settings import PlanSettings
from ofs_mission.survey import choose_speed, plan_survey


def test_nadir_oracle_numbers(block_area, oracle_camera):
    settings = PlanSettings(altitude_m=80, front_overlap=0.8, side_overlap=0.7, directions=("nadir",),
                            grid_angle_deg=0.0, capture_mode="distance")
    d = plan_survey(block_area, oracle_camera, settings).summary.directions[0]
    assert d.gsd_cm_px == pytest.approx(2.800, abs=5e-4)
    assert d.footprint_m == pytest.approx((112.0, 84.0), abs=1e-6)
    assert d.strip_spacing_m == pytest.approx(33.6, abs=1e-6)
    assert d.photo_spacing_m == pytest.approx(16.8, abs=1e-6)
    # the oracle's v ≤ s_photo / T_min = 8.4 m/s, flown 2 % under it so a slightly fast vehicle keeps T ≥ T_min
    assert d.speed_m_s == pytest.approx(8.4 / 1.02, abs=1e-6) and d.speed_limit_reason == "capture_interval"
    assert d.photo_spacing_m / d.speed_m_s == pytest.approx(2.04, abs=1e-6)  # speeds are rounded to µm/s


def test_speed_is_the_smallest_of_three_limits(oracle_camera):
    assert choose_speed(oracle_camera, 16.8, None) == (pytest.approx(8.4), "capture_interval")
    assert choose_speed(oracle_camera, 16.8, None, margin=0.02) == (pytest.approx(8.4 / 1.02), "capture_interval")
    assert choose_speed(oracle_camera, 16.8, 5.0) == (5.0, "user")
    assert choose_speed(oracle_camera, 40.0, 30.0) == (15.0, "max_speed")


def test_interval_capture_rounds_the_interval_to_whole_seconds(block_area, mini4pro):
    m = plan_survey(block_area, mini4pro, PlanSettings(directions=("nadir", "N")))
    for leg in m.legs:
        assert leg.capture.mode == "interval"
        assert leg.capture.interval_s == pytest.approx(round(leg.capture.interval_s), abs=1e-6)
        assert leg.capture.interval_s >= mini4pro.min_capture_interval_s
        assert leg.speed_m_s * leg.capture.interval_s == pytest.approx(leg.capture.distance_m, rel=1e-6)


def test_auto_grid_angle_follows_the_long_side():
    long_side = Polygon([(0, 0), (400, 0), (400, 100), (0, 100)])
    assert auto_grid_angle(long_side) == pytest.approx(90.0)  # lines east-west: 2 turns, not 10
    rotated = shapely.affinity.rotate(long_side, -30, origin=(0, 0))  # clockwise: long side at azimuth 120°
    assert auto_grid_angle(rotated) == pytest.approx(120.0, abs=1e-6)


def _coverage_counts(mission, area, camera, direction, pts):
    counts = np.zeros(len(pts), dtype=int)
    for leg in (leg for leg in mission.legs if leg.direction == direction):
        fp = compute_footprint(camera, mission.settings.altitude_m, leg.gimbal_pitch_deg, leg.waypoints[0].heading_deg)
        for lat, lon in leg.photos:
            x, y = area.frame.to_local(lon, lat)
            counts += shapely.contains_xy(Polygon(fp.corners_m + [x, y]), pts[:, 0], pts[:, 1])
    return counts


def _sample_points(area, n=35):
    minx, miny, maxx, maxy = area.polygon_local.bounds
    gx, gy = np.meshgrid(np.linspace(minx, maxx, n), np.linspace(miny, maxy, n))
    pts = np.column_stack([gx.ravel(), gy.ravel()])
    return pts[shapely.contains_xy(area.polygon_local, pts[:, 0], pts[:, 1])]


@pytest.mark.parametrize("grid_angle", [None, 30.0])
def test_every_point_is_seen_by_the_required_images_per_direction(mini4pro, grid_angle):
    gj = {"type": "Polygon", "coordinates": [[[8.54, 47.37], [8.543, 47.37], [8.5435, 47.372], [8.54, 47.3722], [8.54, 47.37]]]}
    area = load_area(gj)
    settings = PlanSettings(grid_angle_deg=grid_angle)
    mission = plan_survey(area, mini4pro, settings)
    pts = _sample_points(area)
    need = guaranteed_views(settings.front_overlap, settings.side_overlap)
    assert need == 15
    for direction in settings.directions:
        counts = _coverage_counts(mission, area, mini4pro, direction, pts)
        assert counts.min() >= need, f"{direction}: a point seen by only {counts.min()} images"


def test_obliques_are_shifted_outward_so_the_optical_axis_covers_the_area(block_area, mini4pro):
    mission = plan_survey(block_area, mini4pro, PlanSettings(directions=("N", "E")))
    area_y = np.mean(block_area.polygon_local.exterior.coords, axis=0)
    for direction, axis, sign in (("N", 1, -1), ("E", 0, -1)):
        legs = [leg for leg in mission.legs if leg.direction == direction]
        fp = compute_footprint(mini4pro, 80, -45, legs[0].waypoints[0].heading_deg)
        drone = np.array([block_area.frame.to_local(lon, lat) for leg in legs for lat, lon in leg.photos])
        shift = sign * (drone[:, axis].mean() - area_y[axis])
        depth = np.ptp(fp.corners_m[:, axis])
        assert 80.0 <= shift <= 80.0 + depth / 2  # H / tan 45°, plus up to half a footprint
        axis_hits = shapely.MultiPoint(drone + fp.centre_m).convex_hull
        spacing = next(d.strip_spacing_m for d in mission.summary.directions if d.direction == direction)
        assert axis_hits.buffer(spacing).contains(block_area.polygon_local)  # within one strip of the axis
        assert not axis_hits.buffer(spacing / 4).contains(block_area.polygon_local.buffer(spacing))


def test_holes_are_not_overflown_and_transits_go_around(rectangle, mini4pro):
    hole = [[8.5405, 47.3705], [8.5405, 47.3715], [8.5425, 47.3715], [8.5425, 47.3705], [8.5405, 47.3705]]
    area = load_area(rectangle(8.54, 47.37, 0.003, 0.002, holes=[hole]))
    mission = plan_survey(area, mini4pro, PlanSettings(directions=("nadir", "N"), keepout_m=5.0))
    no_fly = area.holes_local[0].buffer(5.0 - 1e-3)
    xy = lambda w: area.frame.to_local(w.lon_deg, w.lat_deg)  # noqa: E731
    for leg in mission.legs:
        assert LineString([xy(w) for w in leg.waypoints]).intersection(no_fly).length < 1e-2
    home = area.frame.to_local(mission.home.lon_deg, mission.home.lat_deg)
    for sortie in mission.sorties:
        pos = home
        for leg_index, approach in zip(sortie.leg_indices, sortie.approach_paths, strict=True):
            path = [pos, *[xy(w) for w in approach], xy(mission.legs[leg_index].waypoints[0])]
            assert LineString(path).intersection(no_fly).length < 1e-2
            pos = xy(mission.legs[leg_index].waypoints[-1])
        path = [pos, *[xy(w) for w in sortie.return_path], home]
        assert LineString(path).intersection(no_fly).length < 1e-2


def test_entry_is_the_corner_nearest_home(block_area, oracle_camera):
    from ofs_mission.mission import Home

    for lon, lat in ((8.5432, 47.3721), (8.5398, 47.3699)):
        m = plan_survey(block_area, oracle_camera, PlanSettings(directions=("nadir",)), Home(lat_deg=lat, lon_deg=lon))
        home = np.array(block_area.frame.to_local(lon, lat))
        entries = [np.array(block_area.frame.to_local(w.lon_deg, w.lat_deg))
                   for leg in m.legs for w in leg.waypoints]
        first = entries[0]
        assert np.linalg.norm(first - home) <= min(np.linalg.norm(e - home) for e in entries) + 1e-6
        assert math.isclose(m.legs[0].waypoints[0].alt_rel_m, 80.0)
