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
