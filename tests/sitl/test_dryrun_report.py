"""The dry-run files: flight-log CSV, dryrun.json and dryrun.png parse back and round-trip; the CLI's exit codes."""

from __future__ import annotations

import csv
import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from ofs_mission.cli import main
from ofs_mission.errors import MissionFormatError
from ofs_mission.geo.area import load_area
from ofs_mission.geo.camera import load_camera
from ofs_mission.mission import Mission, save_mission
from ofs_mission.power import PowerModel
from ofs_mission.settings import PlanSettings
from ofs_mission.sitl.dryrun import dry_run
from ofs_mission.sitl.dryrun_report import DryRunReport, load_report
from ofs_mission.sitl.flightlog import (
    FLIGHT_LOG_COLUMNS,
    LogRow,
    apply_capture_interval,
    flight_log_text,
    read_flight_log,
    write_flight_log,
)
from ofs_mission.survey import plan_survey

AREA = {"type": "Polygon", "coordinates": [[[8.54, 47.37], [8.5408, 47.37], [8.5408, 47.3706], [8.54, 47.3706],
                                            [8.54, 47.37]]]}


@pytest.fixture(scope="module")
def small_mission() -> Mission:
    """Two directions over a 60 × 67 m block, distance triggers, one sortie."""
    return plan_survey(load_area(AREA), load_camera("generic"), PlanSettings(altitude_m=50, directions=("nadir", "E")))


@pytest.fixture(scope="module")
def dryrun_dir(small_mission: Mission, tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("dryrun")
    dry_run(small_mission, [0], out)
    return out


def test_flight_log_has_exactly_the_agreed_columns(dryrun_dir: Path, small_mission: Mission) -> None:
    with open(dryrun_dir / "flightlog.csv", newline="") as fh:
        reader = csv.DictReader(fh)
        assert tuple(reader.fieldnames) == FLIGHT_LOG_COLUMNS
        records = list(reader)
    photos = [r for r in records if r["event"] == "photo"]
    assert len(photos) == small_mission.summary.image_count
    assert {r["event"] for r in records} >= {"", "photo", "takeoff", "leg_start", "leg_end", "land"}
    times = [float(r["time_s"]) for r in records]
    assert times == sorted(times) and times[0] == 0.0
    assert all(abs(float(r["gimbal_pitch_deg"]) + 90.0) < 1e-9 or abs(float(r["gimbal_pitch_deg"]) + 45.0) < 1e-9
               for r in photos)


def test_flight_log_round_trips(dryrun_dir: Path, tmp_path: Path) -> None:
    rows = read_flight_log(dryrun_dir / "flightlog.csv")
    again = tmp_path / "again.csv"
    write_flight_log(rows, again)
    assert again.read_bytes() == (dryrun_dir / "flightlog.csv").read_bytes()
    assert read_flight_log(again) == rows
    row = LogRow(time_s=1.23456, lat_deg=47.1234567891, lon_deg=8.5, alt_m=50.00049, heading_deg=359.9996,
                 gimbal_pitch_deg=-45.0, event="photo")
    write_flight_log([row], again)
    assert read_flight_log(again) == [row.rounded()]


def test_flight_log_rejects_wrong_columns(tmp_path: Path) -> None:
    bad = tmp_path / "bad.csv"
    bad.write_text("time,lat,lon\n0,1,2\n")
    with pytest.raises(MissionFormatError, match="columns must be"):
        read_flight_log(bad)


def test_report_json_round_trips(dryrun_dir: Path, small_mission: Mission) -> None:
    data = json.loads((dryrun_dir / "dryrun.json").read_text())
    assert data["schema"] == "ofs.dryrun/1" and data["ok"] is True
    assert [(e["index"], e["number"]) for e in data["sorties"]] == [(0, 1)]  # explicit, for people
    report = DryRunReport.from_dict(data)
    assert DryRunReport.from_dict(report.to_dict()) == report
    assert report.to_dict() == data
    data["future_field"] = {"kept": True}
    assert DryRunReport.from_dict(data).to_dict()["future_field"] == {"kept": True}
    assert load_report(dryrun_dir / "dryrun.json") == report
    s = report.sorties[0]
    assert s.photos_taken == s.photos_planned and s.photos_missed == 0
    assert s.battery_planned_wh == small_mission.sorties[0].energy_wh > 0
    assert 0 < s.battery_used_wh < s.battery_usable_wh
    for sortie in data["sorties"]:  # a report written before battery_planned_wh existed still loads
        del sortie["battery_planned_wh"]
    assert DryRunReport.from_dict(data).sorties[0].battery_planned_wh == 0.0


def test_dryrun_png_is_a_picture(dryrun_dir: Path) -> None:
    with Image.open(dryrun_dir / "dryrun.png") as img:
        assert img.format == "PNG" and img.width > 400 and img.height > 400


def test_camera_interval_rule() -> None:
    verdicts = apply_capture_interval([0.0, 1.0, 2.0, 2.5, 4.0, 5.9995], 2.0)
    assert [taken for taken, _ in verdicts] == [True, False, True, False, True, True]  # 1 ms timing tolerance
    assert "1.00 s after the previous photo" in verdicts[1][1]


def test_power_model_known_answers() -> None:
    cam = load_camera("mini4pro")
    pm = PowerModel.from_camera(cam)
    t = np.array([0.0, 600.0])
    hover = pm.energy_wh(t, np.zeros((2, 3)))
    assert hover == pytest.approx(cam.battery_wh * 600.0 / cam.flight_time_s)  # hover for 10 min
    top_speed = pm.energy_wh(t, np.array([[0.0, 0.0, 0.0], [cam.max_speed_m_s * 600.0, 0.0, 0.0]]))
    assert top_speed == pytest.approx(1.10 * hover)


def test_cli_writes_files_and_exits_zero(small_mission: Mission, tmp_path: Path) -> None:
    save_mission(small_mission, tmp_path / "m.json")
    assert main(["sitl", str(tmp_path / "m.json"), "--sortie", "1", "-o", str(tmp_path / "out")]) == 0
    assert {p.name for p in (tmp_path / "out").iterdir()} >= {"flightlog.csv", "dryrun.json", "dryrun.png"}


def test_cli_exit_code_3_with_reason_for_a_too_fast_mission(small_mission: Mission, tmp_path: Path,
                                                              capsys: pytest.CaptureFixture[str]) -> None:
    t_min = small_mission.camera.min_capture_interval_s
    v_max = small_mission.camera.max_speed_m_s  # faster than the airframe is refused on load (exit 2)
    fast = replace(small_mission, legs=tuple(replace(leg, speed_m_s=min(v_max, 1.6 * leg.capture.distance_m / t_min))
                                             for leg in small_mission.legs))
    save_mission(fast, tmp_path / "fast.json")
    capsys.readouterr()
    assert main(["sitl", str(tmp_path / "fast.json"), "-o", str(tmp_path / "out")]) == 3
    err = capsys.readouterr().err
    assert "photos missed" in err and "replan at a lower speed" in err
    assert load_report(tmp_path / "out" / "dryrun.json").ok is False


@pytest.mark.parametrize("args, message", [
    (["--sortie", "5"], "--sortie 5 of 1 does not exist"), (["--sortie", "0"], "--sortie 0 of 1 does not exist"),
    (["--sortie", "first"], "--sortie must be"),
    (["--engine", "px4", "--px4", "/nonexistent/px4"], "is not a PX4 SITL build"),
])
def test_cli_user_errors_exit_2(small_mission: Mission, tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                args: list[str], message: str) -> None:
    save_mission(small_mission, tmp_path / "m.json")
    capsys.readouterr()
    assert main(["sitl", str(tmp_path / "m.json"), *args, "-o", str(tmp_path / "out")]) == 2
    assert message in capsys.readouterr().err
    assert not (tmp_path / "out" / "dryrun.json").exists()


def test_flight_log_text_header_only_for_no_rows() -> None:
    assert flight_log_text([]) == ",".join(FLIGHT_LOG_COLUMNS) + "\n"


def test_a_flight_without_any_photo_is_a_named_problem(small_mission: Mission) -> None:
    """The camera never fired: a 'no_photos' problem for the sortie, and no negative front overlap."""
    from ofs_mission.sitl.dryrun_report import build_report
    from ofs_mission.sitl.kinematic import fly_kinematic

    flight = fly_kinematic(small_mission, 0)
    flight.shots = []
    report = build_report(small_mission, [flight], "kinematic")
    s = report.sorties[0]
    assert (s.photos_planned, s.photos_taken) == (small_mission.summary.image_count, 0) and s.photos_planned > 0
    no_photos = [p for p in report.problems if p.kind == "no_photos"]
    assert len(no_photos) == 1 and no_photos[0].sortie == 0
    assert no_photos[0].message.startswith(f"sortie 1: no photo taken of {s.photos_planned} planned")
    assert not report.ok
    assert all(d.front_overlap_min is None or d.front_overlap_min >= 0.0 for d in report.directions)
