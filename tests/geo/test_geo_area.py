"""Area loading: every GeoJSON container, holes, and each validation error with its message."""

import json

import pytest

from ofs_mission.errors import InvalidAreaError
from ofs_mission.geo.area import load_area


def test_polygon_area_in_square_metres(rectangle):
    area = load_area(rectangle(8.54, 47.37, 0.003, 0.002))
    # 0.003° lon × cos(47.37°) × 111.32 km ≈ 226.0 m; 0.002° lat ≈ 222.4 m (Geod gives 50,270 m²)
    assert area.area_m2 == pytest.approx(50_270, rel=0.003)


def test_feature_collection_and_multipolygon_and_file(tmp_path, rectangle):
    a = rectangle(8.54, 47.37, 0.001, 0.001)
    b = rectangle(8.543, 47.37, 0.001, 0.001)
    fc = {"type": "FeatureCollection", "features": [{"type": "Feature", "properties": {}, "geometry": g} for g in (a, b)]}
    path = tmp_path / "area.geojson"
    path.write_text(json.dumps(fc))
    area = load_area(path)
    assert area.polygon_local.geom_type == "MultiPolygon"
    mp = {"type": "MultiPolygon", "coordinates": [a["coordinates"], b["coordinates"]]}
    assert load_area(mp).area_m2 == pytest.approx(area.area_m2, rel=1e-9)


def test_holes_are_kept_as_no_fly_polygons(rectangle):
    hole = [[8.541, 47.3705], [8.541, 47.3715], [8.542, 47.3715], [8.542, 47.3705], [8.541, 47.3705]]
    area = load_area(rectangle(8.54, 47.37, 0.003, 0.002, holes=[hole]))
    assert len(area.holes_local) == 1
    assert area.holes_local[0].area == pytest.approx(75.4 * 111.2, rel=0.01)


def test_self_intersection_is_located():
    bowtie = {"type": "Polygon", "coordinates": [[[8.54, 47.37], [8.542, 47.372], [8.542, 47.37], [8.54, 47.372], [8.54, 47.37]]]}
    with pytest.raises(InvalidAreaError, match=r"self-intersection at lon 8\.541000, lat 47\.371000"):
        load_area(bowtie)


def _rect(lon0, lat0, dlon, dlat):
    ring = [[lon0, lat0], [lon0 + dlon, lat0], [lon0 + dlon, lat0 + dlat], [lon0, lat0 + dlat], [lon0, lat0]]
    return {"type": "Polygon", "coordinates": [ring]}


@pytest.mark.parametrize(
    "geojson, message",
    [
        ({"type": "Polygon", "coordinates": [[[47.37, 8.54], [47.37, 98.5], [47.38, 98.5], [47.37, 8.54]]]}, "coordinates look swapped"),
        (_rect(8.54, 47.37, 0.003, 0.002) | {"coordinates": [[[8.54, 47.37], [8.543, 47.37], [0.0, 0.0], [8.54, 47.372], [8.54, 47.37]]]}, "km from the rest"),
        ({"type": "Polygon", "coordinates": []}, "empty geometry"),
        ({"type": "FeatureCollection", "features": []}, "empty geometry"),
        ({"type": "Feature", "geometry": None, "properties": {}}, "empty geometry"),
        ({"type": "Point", "coordinates": [8.54, 47.37]}, "must be a \\(Multi\\)Polygon"),
        (_rect(8.5, 47.3, 0.04, 0.03), "larger than the 5 km² limit"),
        (_rect(8.54, 47.37, 0.003, 0.002) | {"crs": {"type": "name", "properties": {"name": "urn:ogc:def:crs:EPSG::2056"}}}, "only WGS84"),
        ([1, 2], "not a GeoJSON object"),
    ],
)
def test_bad_areas_give_one_clear_line(geojson, message):
    with pytest.raises(InvalidAreaError, match=message) as info:
        load_area(geojson if isinstance(geojson, dict) else {"list": geojson})
    assert "\n" not in str(info.value)


def test_wgs84_crs_member_is_accepted_and_area_limit_is_configurable(rectangle):
    gj = rectangle(8.5, 47.3, 0.04, 0.03) | {"crs": {"type": "name", "properties": {"name": "urn:ogc:def:crs:OGC:1.3:CRS84"}}}
    assert load_area(gj, max_area_km2=12).area_m2 == pytest.approx(10.09e6, rel=0.01)


def test_missing_file_and_bad_json(tmp_path):
    with pytest.raises(InvalidAreaError, match="no such file"):
        load_area(tmp_path / "nope.geojson")
    bad = tmp_path / "bad.geojson"
    bad.write_text("{not json")
    with pytest.raises(InvalidAreaError, match="not valid JSON"):
        load_area(bad)


def _l_block(frame, vertices: int = 0, jitter_m: float = 0.005) -> dict:
    """A 0.84 km² L block: its 6 corners, or ``vertices`` points along its edges, alternately ±jitter off them."""
    import numpy as np
    from shapely.geometry import Polygon

    corners = np.array([(-500, -500), (500, -500), (500, 100), (100, 100), (100, 500), (-500, 500)], float)
    ring = corners
    if vertices:
        outline = Polygon(corners).exterior
        ring = np.asarray(outline.segmentize(outline.length / vertices).coords)[:-1]
        corner = (ring[:, None, :] == corners[None]).all(axis=2).any(axis=1)
        edge = np.roll(ring, -1, axis=0) - ring
        normal = np.column_stack([-edge[:, 1], edge[:, 0]]) / np.linalg.norm(edge, axis=1)[:, None]
        sign = np.where(np.arange(len(ring)) % 2 == 0, 1.0, -1.0)[:, None]
        ring = ring + np.where(corner[:, None], 0.0, jitter_m * sign * normal)
    coords = frame.to_wgs84_array(ring).tolist()
    return {"type": "Polygon", "coordinates": [coords + [coords[0]]]}


def test_densified_polygon_plans_the_strips_of_the_original():
    """20k vertices 5 mm off the edges of a 6-vertex block plan exactly its strips (1e-9° ≈ 0.1 mm rounding)."""
    import numpy as np

    from ofs_mission.geo.camera import load_camera
    from ofs_mission.geo.frame import LocalFrame
    from ofs_mission.settings import PlanSettings
    from ofs_mission.survey import plan_survey

    frame = LocalFrame(origin_lat_deg=47.37, origin_lon_deg=8.54)
    dense = load_area(_l_block(frame, 20_000))
    assert len(dense.polygon_local.exterior.coords) == 20_001 and len(dense.planning_polygon.exterior.coords) == 7
    settings, camera = PlanSettings(altitude_m=80.0, directions=("nadir", "E")), load_camera("mini4pro")
    plans = [plan_survey(a, camera, settings) for a in (load_area(_l_block(frame)), dense)]
    ends = [np.array([[w.lat_deg, w.lon_deg] for leg in m.legs for w in leg.waypoints]) for m in plans]
    photos = [np.array([p for leg in m.legs for p in leg.photos]) for m in plans]
    assert ends[0].shape == ends[1].shape and photos[0].shape == photos[1].shape
    assert np.abs(ends[0] - ends[1]).max() <= 2e-9 and np.abs(photos[0] - photos[1]).max() <= 2e-9
    assert dense.to_geojson()["coordinates"][0][:2] == _l_block(frame, 20_000)["coordinates"][0][:2]
