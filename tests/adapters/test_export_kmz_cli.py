"""``ofs export --format kmz``: one KMZ per DJI mission in a folder (never a ZIP named .kmz), counts per sortie,
the timed mode's instruction for the pilot, and sorties numbered from 1."""

from __future__ import annotations

import io
import zipfile

import pytest

from ofs_mission.adapters.dji import wpml, wpml_spec
from ofs_mission.cli import main
from ofs_mission.mission import save_mission


@pytest.fixture
def mission_file(tmp_path, dji_mission):
    path = tmp_path / "mission.json"
    save_mission(dji_mission, path)
    return path


def test_a_multi_part_export_to_a_kmz_name_is_refused_without_writing(tmp_path, mission_file, capsys):
    out = tmp_path / "x.kmz"
    assert main(["export", str(mission_file), "--format", "kmz", "-o", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: this export is 3 KMZ files") and err.count("\n") == 1
    assert not out.exists() and list(tmp_path.iterdir()) == [mission_file]


def test_a_folder_gets_one_conforming_kmz_per_part_and_the_counts_are_printed(tmp_path, mission_file, capsys):
    out = tmp_path / "kmz"
    assert main(["export", str(mission_file), "--format", "kmz", "-o", str(out)]) == 0
    names = sorted(p.name for p in out.iterdir())
    assert names == [f"survey-sortie1-part{k}of3.kmz" for k in (1, 2, 3)]
    for name in names:
        data = (out / name).read_bytes()
        assert zipfile.ZipFile(io.BytesIO(data)).namelist() == ["wpmz/template.kml", "wpmz/waylines.wpml"]
        assert wpml_spec.check_kmz(data) == []
    captured = capsys.readouterr()
    assert "sortie 1 of 1: 3 KMZ file(s), waypoints 99 + 99 + 55, 248 planned photos" in captured.out
    # stop-and-go at 248 photo waypoints: + (n - 2) v / a per strip over the 862 s planned, above 25.5 min usable
    assert ("warning: sortie 1: DJI Fly stops at every photo waypoint, about 27.5 min of flight (planned 14.4 min "
            "for continuous flight), more than the 25.5 min the battery allows") in captured.err


def test_stop_and_go_time_is_the_plan_plus_v_over_a_per_extra_stop(dji_mission):
    legs = dji_mission.sortie_legs(0)
    extra = sum((leg.photo_count - 2) * leg.speed_m_s / dji_mission.camera.max_accel_m_s2 for leg in legs)
    assert wpml.point_mode_flight_time_s(dji_mission, 0) == pytest.approx(dji_mission.sorties[0].flight_time_s + extra)
    assert extra == pytest.approx(1648.614 - 862.054, abs=0.01)


def test_timed_mode_is_one_file_with_the_pilot_instruction(tmp_path, mission_file, dji_mission, capsys):
    out = tmp_path / "t.kmz"
    assert main(["export", str(mission_file), "--format", "kmz", "--kmz-photos", "timed", "--sortie", "1",
                 "-o", str(out)]) == 0
    text = capsys.readouterr().out
    assert "waypoints 37, 248 planned photos" in text and "Timed Shot every 2 or 3 s" in text
    assert out.read_bytes().startswith(b"PK") and wpml_spec.check_kmz(out.read_bytes()) == []
    assert wpml.waypoint_counts(dji_mission, 0, photos="timed") == [37]


@pytest.mark.parametrize(("arg", "message"), [
    ("0", "--sortie 0 of 1 does not exist (sorties are numbered 1…1 or all)"),
    ("2", "--sortie 2 of 1 does not exist"), ("first", "--sortie must be a sortie number (1…1 or all)")])
def test_sorties_are_numbered_from_one(tmp_path, mission_file, capsys, arg, message):
    out = tmp_path / "o.kmz"
    assert main(["export", str(mission_file), "--format", "kmz", "--sortie", arg, "-o", str(out)]) == 2
    assert message in capsys.readouterr().err and not out.exists()
