"""Camera profiles: built-ins, user JSON files, and validation messages."""

import json

import pytest

from ofs_mission.errors import CameraError
from ofs_mission.geo.camera import REQUIRED_FIELDS, load_camera
from ofs_mission.geo.camera_profiles import PROFILES


def test_builtin_profiles_cover_the_design_card():
    assert {"mini2", "mini4pro", "mini4pro-48mp", "mini3pro", "air3", "generic"} <= set(PROFILES)
    m4 = PROFILES["mini4pro"]
    assert (m4.image_width_px, m4.image_height_px, m4.min_capture_interval_s) == (4032, 3024, 2.0)
    assert PROFILES["mini4pro-48mp"].min_capture_interval_s == 5.0
    assert 6.66 <= m4.focal_length_mm <= 6.89
    assert m4.hfov_deg == pytest.approx(71.2, abs=0.5)  # horizontal; the 82.1° of the spec is diagonal
    assert not PROFILES["mini2"].supports_waypoint_mission and PROFILES["mini2"].sdk == "msdk-v4-virtual-stick"
    assert m4.supports_waypoint_mission and m4.max_waypoints == 99


def test_json_profile_with_the_required_fields(tmp_path):
    data = {"sensor_width_mm": 13.2, "sensor_height_mm": 8.8, "focal_length_mm": 8.8, "image_width_px": 5472,
            "image_height_px": 3648, "min_capture_interval_s": 2.5, "max_speed_m_s": 14}
    path = tmp_path / "phantom4.json"
    path.write_text(json.dumps(data))
    cam = load_camera(path)
    assert cam.name == "phantom4" and cam.gsd_cm_px(100) == pytest.approx(100 * 13.2 * 100 / (5472 * 8.8))
    assert set(REQUIRED_FIELDS) <= set(cam.to_dict())


@pytest.mark.parametrize(
    "patch, message",
    [({"focal_length_mm": None}, "lacks focal_length_mm"), ({"image_width_px": -4}, "positive integer"),
     ({"wings": 2}, "unknown field"), ({"max_speed_m_s": 0}, "positive number")],
)
def test_bad_json_profiles(tmp_path, patch, message):
    data = {"sensor_width_mm": 6.3, "sensor_height_mm": 4.7, "focal_length_mm": 4.5, "image_width_px": 4000,
            "image_height_px": 3000, "min_capture_interval_s": 2, "max_speed_m_s": 10}
    data.update(patch)
    data = {k: v for k, v in data.items() if v is not None}
    path = tmp_path / "cam.json"
    path.write_text(json.dumps(data))
    with pytest.raises(CameraError, match=message):
        load_camera(path)


def test_unknown_name_lists_the_builtins():
    with pytest.raises(CameraError, match="built-in: mini2, mini4pro"):
        load_camera("phantom9")


def test_ofs_cameras_lists_every_profile(capsys):
    from ofs_mission.cli import main

    assert main(["cameras", "--json"]) == 0
    listed = json.loads(capsys.readouterr().out)
    assert set(listed) == set(PROFILES)
    assert listed["mini2"]["flight_time_s"] == 31 * 60
