"""`ofs plan`: the three files, the JSON summary, and one-line errors with exit code 2 and no files."""

import json

import pytest
from PIL import Image

from ofs_mission.cli import main


def test_plan_writes_three_files_and_a_json_summary(tmp_path, block_geojson, capsys):
    area = tmp_path / "area.geojson"
    area.write_text(json.dumps(block_geojson))
    out = tmp_path / "out"
    code = main(["plan", str(area), "--camera", "mini4pro", "--altitude", "80", "--front-overlap", "0.8",
                 "--side-overlap", "0.7", "--directions", "nadir,N,E,S,W", "--oblique-pitch", "-45",
                 "--grid-angle", "auto", "--reserve", "0.25", "-o", str(out), "--json"])
    assert code == 0
    summary = json.loads(capsys.readouterr().out)
    assert {"image_count", "path_length_m", "flight_time_s", "sortie_count", "directions"} <= set(summary)
    nadir = summary["directions"]["nadir"]
    for key in ("strip_spacing_m", "photo_spacing_m", "speed_m_s", "speed_limit_reason", "gsd_cm_px", "footprint_m"):
        assert key in nadir
    assert nadir["gsd_cm_px"] == pytest.approx(80 * 9.6 * 100 / (4032 * 6.7), rel=1e-6)
    mission = json.loads((out / "mission.json").read_text())
    assert mission["summary"]["image_count"] == summary["image_count"]
    geo = json.loads((out / "mission.geojson").read_text())
    photos = [f for f in geo["features"] if f["properties"]["kind"] == "photo"]
    assert len(photos) == summary["image_count"]
    with Image.open(out / "mission.png") as png:
        assert png.size[0] > 400 and png.size[1] > 400


@pytest.mark.parametrize(
    "args, message",
    [(["--oblique-pitch", "-10"], "puts the horizon in view"), (["--front-overlap", "1.2"], "front overlap"),
     (["--directions", "nadir,UP"], "unknown view direction 'UP'"), (["--camera", "phantom9"], "unknown camera"),
     (["--home", "47.3,abc"], "--home must be")],
)
def test_bad_input_is_one_line_exit_2_and_no_files(tmp_path, block_geojson, capsys, args, message):
    area = tmp_path / "area.geojson"
    area.write_text(json.dumps(block_geojson))
    out = tmp_path / "out"
    assert main(["plan", str(area), "-o", str(out), *args]) == 2
    err = capsys.readouterr().err.strip()
    assert message in err and len(err.splitlines()) == 1
    assert not out.exists() or not any(out.iterdir())


def test_invalid_polygon_via_the_console_script(tmp_path):
    import subprocess
    import sys

    bad = tmp_path / "bowtie.geojson"
    bad.write_text(json.dumps({"type": "Polygon", "coordinates": [[[8.54, 47.37], [8.542, 47.372], [8.542, 47.37], [8.54, 47.372], [8.54, 47.37]]]}))
    proc = subprocess.run([sys.executable, "-m", "ofs_mission.cli", "plan", str(bad), "-o", str(tmp_path / "o")],
                          capture_output=True, text=True)
    assert proc.returncode == 2
    assert proc.stderr.strip() == "error: invalid polygon: self-intersection at lon 8.541000, lat 47.371000"
    assert not (tmp_path / "o").exists()
