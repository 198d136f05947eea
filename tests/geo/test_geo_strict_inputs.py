"""Lenient inputs are explicit errors: unclosed rings, strings and booleans as numbers, repeated
directions, antimeridian-crossing and country-sized areas, ``max_waypoints: 0``."""

import json

import pytest

from ofs_mission.errors import CameraError, InvalidAreaError, PlanningError
from ofs_mission.geo.area import load_area
from ofs_mission.geo.camera import load_camera
from ofs_mission.settings import PlanSettings

RING = [[8.54, 47.37], [8.543, 47.37], [8.543, 47.372], [8.54, 47.372], [8.54, 47.37]]
PHANTOM = {"sensor_width_mm": 13.2, "sensor_height_mm": 8.8, "focal_length_mm": 8.8, "image_width_px": 5472,
           "image_height_px": 3648, "min_capture_interval_s": 2.5, "max_speed_m_s": 14}


def _polygon(*rings):  # type: ignore[no-untyped-def]
    return {"type": "Polygon", "coordinates": list(rings)}


@pytest.mark.parametrize(("geojson", "message"), [
    (_polygon(RING[:-1]), r"^ring 0 is not closed: it starts at \[8.54, 47.37\] and ends at \[8.54, 47.372\] "
                          r"\(a truncated file\?\)"),
    (_polygon(RING, [[8.541, 47.371], [8.542, 47.371], [8.542, 47.3715]]), "^ring 1 is not closed"),
    ({"type": "MultiPolygon", "coordinates": [[RING], [RING[:-1]]]}, "^polygon 1, ring 0 is not closed"),
    (_polygon([["8.54", 47.37], *RING[1:-1], ["8.54", 47.37]]), r'^ring 0, position 0 is \["8.54", 47.37\]: '
                                                                  "a position must be an array of numbers"),
    (_polygon([*RING[:2], [True, 47.372], *RING[3:]]), r"^ring 0, position 2 is \[true, 47.372\]"),
    (_polygon([*RING[:2], [8.543, None], *RING[3:]]), r"^ring 0, position 2 is \[8.543, null\]"),
    (_polygon([*RING[:2], "8.543,47.372", *RING[3:]]), r'^ring 0, position 2 is "8.543,47.372"'),
    (_polygon([[179.99, 10.0], [-179.99, 10.0], [-179.99, 10.01], [179.99, 10.01], [179.99, 10.0]]),
     r"^the area crosses the antimeridian \(longitudes on both sides of ±180°\): split it"),
    (_polygon([[5.0, 45.0], [10.0, 45.0], [10.0, 50.0], [5.0, 50.0], [5.0, 45.0]]),
     r"^the area spans about 6\d\d km: country-sized, not a survey block"),
])
def test_lenient_areas_are_refused(geojson, message):
    with pytest.raises(InvalidAreaError, match=message) as err:
        load_area(geojson)
    assert "\n" not in str(err.value)


def test_one_stray_vertex_is_still_a_typo_and_a_closed_ring_still_loads():
    typo = _polygon([[8.54, 47.37], [8.543, 47.37], [0.0, 0.0], [8.54, 47.372], [8.54, 47.37]])
    with pytest.raises(InvalidAreaError, match=r"vertex 2 \(0.000000, 0.000000\) is 53\d\d km from the rest"):
        load_area(typo)
    near_180 = _polygon([[179.99, 10.0], [179.995, 10.0], [179.995, 10.005], [179.99, 10.005], [179.99, 10.0]])
    assert load_area(near_180).area_m2 == pytest.approx(547.8 * 552.9, rel=0.01)  # east of 180 only: fine
    assert load_area(_polygon(RING, [[8.541, 47.371], [8.542, 47.371], [8.542, 47.3715], [8.541, 47.371]])).area_m2 > 0


@pytest.mark.parametrize(("directions", "message"), [
    (("N", "0"), r"view directions 'N' and '0' are the same \(azimuth 0°\)"),
    (("nadir", "E", "NADIR"), r"'nadir' and 'NADIR' are the same \(nadir\)"),
    (("W", "az-90"), r"'W' and 'az-90' are the same \(azimuth 270°\)"),
    (("E", "450"), r"'E' and '450' are the same \(azimuth 90°\)"),
])
def test_repeated_directions_are_refused(directions, message):
    with pytest.raises(PlanningError, match=message):
        PlanSettings(directions=directions)
    assert PlanSettings(directions=("nadir", "N", "45", "E")).directions == ("nadir", "N", "45", "E")


@pytest.mark.parametrize(("field", "value", "message"), [
    ("image_width_px", True, "image_width_px must be a positive integer, got True"),
    ("image_height_px", False, "image_height_px must be a positive integer, got False"),
    ("max_waypoints", 0, "max_waypoints must be a positive integer, got 0"),
    ("max_waypoints", True, "max_waypoints must be a positive integer, got True"),
    ("focal_length_mm", True, "focal_length_mm must be a positive number, got True"),
    ("hover_power_w", -50, "hover_power_w must be ≥ 0"),
    ("min_capture_interval_s", True, "min_capture_interval_s must be ≥ 0"),
])
def test_camera_json_is_strict(tmp_path, field, value, message):
    path = tmp_path / "cam.json"
    path.write_text(json.dumps({**PHANTOM, field: value}))
    with pytest.raises(CameraError, match=message.replace("(", r"\(")):
        load_camera(path)
    path.write_text(json.dumps({**PHANTOM, "max_waypoints": 99.0, "hover_power_w": 0}))
    assert load_camera(path).max_waypoints == 99


def test_cli_plan_refuses_max_waypoints_zero(tmp_path, capsys):
    from ofs_mission.cli import main

    area, cam = tmp_path / "a.geojson", tmp_path / "cam.json"
    area.write_text(json.dumps(_polygon(RING)))
    cam.write_text(json.dumps({**PHANTOM, "max_waypoints": 0}))
    code = main(["plan", str(area), "--camera", str(cam), "-o", str(tmp_path / "out")])
    err = capsys.readouterr().err
    assert code == 2 and err == "error: camera 'cam': max_waypoints must be a positive integer, got 0\n"
    assert not (tmp_path / "out" / "mission.json").exists()
