"""Every CLI error is one ``error:`` line and exit code 2, with no traceback, no library noise and no files.

The known offenders of issue 10, one by one: each failed (traceback, noise on stderr, a partial or a
replaced folder) before the CLI hardening.
"""

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

from ofs_mission.cli import main

BLOCK = {"type": "Polygon", "coordinates": [[[8.54, 47.37], [8.543, 47.37], [8.543, 47.372], [8.54, 47.372], [8.54, 47.37]]]}
CAMERA = {"sensor_width_mm": 9.6, "sensor_height_mm": 7.2, "focal_length_mm": 6.7, "image_width_px": 4032,
          "image_height_px": 3024, "min_capture_interval_s": 2.0, "max_speed_m_s": 12.0}


def _one_error_line(capsys_or_capfd) -> str:
    captured = capsys_or_capfd.readouterr()
    err = captured.err.strip()
    assert len(err.splitlines()) == 1 and err.startswith("error: "), captured.err
    assert "internal error" not in err and "Traceback" not in err
    return err


@pytest.fixture(scope="module")
def survey_mission():
    from ofs_mission.geo.area import load_area
    from ofs_mission.geo.camera import load_camera
    from ofs_mission.settings import PlanSettings
    from ofs_mission.survey import plan_survey

    return plan_survey(load_area(BLOCK), load_camera("mini4pro"), PlanSettings(directions=("nadir", "N")))


@pytest.fixture
def area(tmp_path: Path) -> Path:
    path = tmp_path / "area.geojson"
    path.write_text(json.dumps(BLOCK))
    return path


def _files(root: Path) -> set[str]:
    return {str(p.relative_to(root)) for p in root.rglob("*")}


@pytest.mark.parametrize("content, message", [
    ('{"type": "Polygon", "coordinates": {"a": 1}}', "malformed Polygon coordinates (KeyError"),
    (json.dumps({**BLOCK, "crs": {"type": "name", "properties": "EPSG:4326"}}), "'crs.properties' is 'EPSG:4326'"),
    (json.dumps({**BLOCK, "crs": {"type": "name", "properties": ["x"]}}), "'crs.properties' is ['x']"),
    ("[" * 100_000 + "]" * 100_000, "not valid JSON (nested too deeply)"),
    ('{"type": "Polygon", "coordinates": ' + "[" * 3000 + "]" * 3000 + "}", "nested too deeply"),
    (json.dumps(BLOCK).replace("8.54,", "NaN,", 1), "NaN is not a JSON number"),
])
def test_plan_refuses_hostile_geojson(tmp_path, capsys, content, message):
    (tmp_path / "a.geojson").write_text(content)
    assert main(["plan", str(tmp_path / "a.geojson"), "-o", str(tmp_path / "out")]) == 2
    assert message in _one_error_line(capsys)
    assert _files(tmp_path) == {"a.geojson"}


@pytest.mark.parametrize("make, message", [
    (lambda p: p.write_bytes(b"\xff\xfe{}"), "not valid JSON (not UTF-8 text: byte 0)"),
    (lambda p: p.mkdir(), "is a directory, not a camera profile file"),
    (lambda p: p.write_text(json.dumps({**CAMERA, "battery_wh": 0})), "battery_wh must be a positive number, got 0"),
    (lambda p: p.write_text(json.dumps({**CAMERA, "max_yaw_rate_deg_s": 0})), "max_yaw_rate_deg_s must be a positive"),
    (lambda p: p.write_text(json.dumps({**CAMERA, "hover_power_w": -1})), "hover_power_w must be ≥ 0"),
])
def test_plan_refuses_a_broken_camera_file(tmp_path, area, capsys, make, message):
    make(tmp_path / "cam.json")
    assert main(["plan", str(area), "--camera", str(tmp_path / "cam.json"), "-o", str(tmp_path / "out")]) == 2
    assert message in _one_error_line(capsys)
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("out, message", [
    ("blocker/sub", "blocker is a file, not a folder"),
    ("blocker/a/b", "blocker is a file, not a folder"),
    ("/sys/ofs-test-out", "cannot write in /sys"),  # unwritable even for root
])
def test_plan_checks_the_output_before_planning(tmp_path, capsys, out, message):
    (tmp_path / "blocker").write_text("")
    bad_area = tmp_path / "bowtie.geojson"  # an invalid area: the -o error must come first
    bad_area.write_text(json.dumps({"type": "Polygon", "coordinates": [[[8.54, 47.37], [8.542, 47.372], [8.542, 47.37],
                                                                         [8.54, 47.372], [8.54, 47.37]]]}))
    target = out if out.startswith("/") else str(tmp_path / out)
    assert main(["plan", str(bad_area), "-o", target]) == 2
    assert message in _one_error_line(capsys)
    assert _files(tmp_path) == {"blocker", "bowtie.geojson"}


@pytest.mark.parametrize("args, message", [
    (["--grid-angle", "nan"], "--grid-angle must be 'auto' or finite degrees"),
    (["--max-area-km2", "-1"], "--max-area-km2 must be a positive number, got -1"),
    (["--max-area-km2", "nan"], "Invalid value for '--max-area-km2': 'nan' is not a finite number"),
    (["--altitude", "inf"], "Invalid value for '--altitude': 'inf' is not a finite number"),
    (["--altitude", "abc"], "Invalid value for '--altitude'"),
    (["--no-such-option"], "No such option '--no-such-option'"),
])
def test_plan_option_errors_are_one_line(tmp_path, area, capsys, args, message):
    assert main(["plan", str(area), "-o", str(tmp_path / "out"), *args]) == 2
    assert message in _one_error_line(capsys)
    assert not (tmp_path / "out").exists()


def test_plan_replaces_a_mission_folder_only_with_force_and_keeps_other_files(tmp_path, area, capsys):
    out = tmp_path / "out"
    assert main(["plan", str(area), "-o", str(out), "--json"]) == 0
    first = (out / "mission.json").read_bytes()
    (out / "dryrun").mkdir()
    (out / "dryrun" / "dryrun.json").write_text("{}")
    capsys.readouterr()
    assert main(["plan", str(area), "-o", str(out), "--altitude", "60"]) == 2
    assert _one_error_line(capsys) == (f"error: {out} already holds mission.png, mission.geojson, mission.json; "
                                       "pass --force to replace it")
    assert (out / "mission.json").read_bytes() == first
    assert main(["plan", str(area), "-o", str(out), "--altitude", "60", "--force", "--json"]) == 0
    assert json.loads((out / "mission.json").read_text())["settings"]["altitude_m"] == 60.0
    assert _files(out) == {"mission.json", "mission.geojson", "mission.png", "dryrun", "dryrun/dryrun.json"}
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".")] == []  # no staging folder left


def test_plan_removes_stale_temp_files_of_crashed_runs(tmp_path, area, capsys):
    out = tmp_path / "out"
    out.mkdir()
    stale_tmp = out / ".mission.json.k3j4.tmp"
    stale_tmp.write_text('{"half')
    old = time.time() - 3600
    os.utime(stale_tmp, (old, old))
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True)
    stale_stage = tmp_path / f".out.staging-{int(dead.stdout)}-x1y2"
    stale_stage.mkdir()
    (stale_stage / "mission.json").write_text('{"half')
    assert main(["plan", str(area), "-o", str(out), "--json"]) == 0
    assert not stale_tmp.exists() and not stale_stage.exists()
    assert _files(out) == {"mission.json", "mission.geojson", "mission.png"}


def test_a_mission_that_cannot_be_written_leaves_no_folder(tmp_path, survey_mission):
    from dataclasses import replace

    from ofs_mission.fileio import NonFiniteJSONError
    from ofs_mission.mission import Home
    from ofs_mission.plan_outputs import write_plan_outputs

    broken = replace(survey_mission, home=Home(lat_deg=47.37, lon_deg=8.54, alt_amsl_m=float("nan")))
    with pytest.raises(NonFiniteJSONError, match="home.alt_amsl_m = nan"):
        write_plan_outputs(broken, tmp_path / "out")
    assert list(tmp_path.iterdir()) == []


def test_export_to_a_name_too_long_is_one_line(tmp_path, survey_mission, capsys):
    from ofs_mission.mission import save_mission

    save_mission(survey_mission, tmp_path / "m.json")
    assert main(["export", str(tmp_path / "m.json"), "--format", "plan", "--sortie", "1",
                 "-o", str(tmp_path / ("x" * 300 + ".plan"))]) == 2
    assert "File name too long" in _one_error_line(capsys)
    assert _files(tmp_path) == {"m.json"}


def test_mavsdk_banner_stays_off_the_terminal(tmp_path, survey_mission, capfd):
    pytest.importorskip("mavsdk")
    from ofs_mission.mission import save_mission

    save_mission(survey_mission, tmp_path / "m.json")
    capfd.readouterr()
    assert main(["upload", str(tmp_path / "m.json"), "--sortie", "1", "--backend", "mavsdk",
                 "--connect", "udpout:127.0.0.1:9", "--timeout", "0.3"]) == 2
    err = _one_error_line(capfd)
    assert "no vehicle heartbeat" in err and "MAVSDK version" not in err


def test_open3d_rply_lines_stay_off_the_terminal(tmp_path, capfd):
    from ofs_mission.errors import ReacquisitionError
    from ofs_mission.reacq.surface import load_surface

    (tmp_path / "bad.ply").write_text("ply\nformat ascii 1.0\nelement vertex 5\nproperty float x\nend_header\n1\n")
    with pytest.raises(ReacquisitionError, match="no normals|no points"):
        load_surface(tmp_path / "bad.ply")
    captured = capfd.readouterr()
    assert captured.err == "" and captured.out == ""


@pytest.mark.parametrize("prepare, message", [
    (lambda d: (d.mkdir(), (d / "token").write_bytes("tökén-0123456789abcdef\n".encode())),
     "token: unusable token file (not ASCII text)"),
    (lambda d: (d.mkdir(), (d / "ofs.db").write_bytes(b"garbage, not SQLite" * 10)),
     "ofs.db: cannot open the database (file is not a database)"),
    (lambda d: d.write_text(""), "is a file"),
    (lambda d: None, "cannot write in /sys"),
])
def test_serve_start_up_errors_are_one_line(tmp_path, capsys, prepare, message):
    data = tmp_path / "data"
    prepare(data)
    target = "/sys/ofs-test-data" if message.endswith("/sys") else str(data)
    before = _files(tmp_path)
    assert main(["serve", "--data", target, "--port", "0"]) == 2
    assert message in _one_error_line(capsys)
    assert _files(tmp_path) == before


def test_console_script_never_prints_a_traceback(tmp_path):
    """The installed entry point, in a fresh process: bad JSON with NaN and a directory as a mission."""
    (tmp_path / "dir.json").mkdir()
    for argv in (["export", str(tmp_path / "dir.json"), "--format", "plan", "-o", str(tmp_path / "x")],
                 ["sitl", str(tmp_path / "nope.json"), "-o", str(tmp_path / "d")]):
        proc = subprocess.run([sys.executable, "-m", "ofs_mission.cli", *argv], capture_output=True, text=True)
        assert proc.returncode == 2
        assert proc.stderr.startswith("error: ") and len(proc.stderr.strip().splitlines()) == 1, proc.stderr
    assert _files(tmp_path) == {"dir.json"}


@pytest.fixture(scope="module")
def small_world(tmp_path_factory):
    from ofs_mission.sitl.scene.io import write_scene
    from ofs_mission.sitl.scene.world import generate_scene

    root = tmp_path_factory.mktemp("world")
    write_scene(generate_scene(3, (60.0, 60.0), "block", max_height_m=20.0), root / "scene", sample_spacing_m=5.0,
                preview=False)
    assert main(["plan", str(root / "scene" / "area.geojson"), "--altitude", "40", "--directions", "nadir",
                 "-o", str(root / "m"), "--json"]) == 0
    return root


def test_sim_capture_validates_before_rendering_and_leaves_nothing(small_world, tmp_path, capsys):
    data = json.loads((small_world / "m" / "mission.json").read_text())
    data["legs"][0]["waypoints"][0]["alt_rel_m"] = -50
    (tmp_path / "bad.json").write_text(json.dumps(data))
    scene = str(small_world / "scene")
    capsys.readouterr()
    assert main(["sim", "capture", str(tmp_path / "bad.json"), "--scene", scene, "-o", str(tmp_path / "cap")]) == 2
    assert _one_error_line(capsys) == "error: legs[0].waypoints[0].alt_rel_m = -50: must be > 0"
    good = str(small_world / "m" / "mission.json")
    assert main(["sim", "capture", good, "--scene", scene, "--limit", "0", "-o", str(tmp_path / "cap")]) == 2
    assert "nothing to render" in _one_error_line(capsys)
    assert _files(tmp_path) == {"bad.json"}
    args = ["sim", "capture", good, "--scene", scene, "--limit", "2", "--width", "64", "--no-truth-maps"]
    assert main([*args, "-o", str(tmp_path / "cap")]) == 0
    assert {"captures.json", "DJI_0001.JPG", "DJI_0002.JPG"} <= _files(tmp_path / "cap")
    capsys.readouterr()
    assert main([*args, "-o", str(tmp_path / "cap")]) == 2
    assert "already holds captures.json; pass --force" in _one_error_line(capsys)
    assert main([*args, "--limit", "1", "--force", "-o", str(tmp_path / "cap")]) == 0
    assert len(json.loads((tmp_path / "cap" / "captures.json").read_text())["records"]) == 1
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".")] == []


def _float_options() -> list[tuple[str, str]]:
    """(command path, option) for every float option of the commands that read missions, areas or serve."""
    import click

    from ofs_mission.cli import cli

    ctx = click.Context(cli)
    out = []
    for name in ("plan", "export", "upload", "sitl", "sim", "serve", "app-sim", "reacquire"):
        command = cli.get_command(ctx, name)
        subs = [(f"{name} {n}", c) for n, c in command.commands.items()] if isinstance(command, click.Group) \
            else [(name, command)]
        for path, sub in subs:
            for param in sub.params:
                if isinstance(param, click.Option) and isinstance(param.type, (click.types.FloatParamType,)):
                    out.append((path, param.opts[-1]))
    return out


BASE_ARGS = {
    "plan": ["{area}", "-o", "{w}/out"],
    "export": ["{m}", "--format", "plan", "--sortie", "1", "-o", "{w}/x.plan"],
    "upload": ["{m}", "--sortie", "1", "--connect", "udpout:127.0.0.1:9"],
    "sitl": ["{m}", "-o", "{w}/dry"],
    "sim scene": ["--size", "20x20", "-o", "{w}/scene"],
    "sim capture": ["{m}", "--scene", "{w}/noscene", "-o", "{w}/cap"],
    "serve": ["--data", "{w}/data", "--port", "0"],
    "app-sim": ["--server", "http://127.0.0.1:9", "--survey", "x", "--captures", "{w}", "--token", "t" * 20],
    "reacquire": ["{w}/targets.json", "--captures", "{w}/c.json", "--surface", "{w}/s.ply", "-o", "{w}/r"],
}


def test_every_float_option_refuses_nan_and_infinity(tmp_path, area, survey_mission, capsys):
    """click's FloatRange lets nan through; `--max-upload-mb nan` used to be a traceback, `--read-timeout nan`
    a server that never times out."""
    from ofs_mission.mission import save_mission

    save_mission(survey_mission, tmp_path / "m.json")
    options = _float_options()
    assert len(options) >= 25 and ("serve", "--max-upload-mb") in options
    for path, option in options:
        for bad in ("nan", "inf"):
            args = [a.format(area=area, m=tmp_path / "m.json", w=tmp_path) for a in BASE_ARGS[path]]
            assert main([*path.split(), *args, option, bad]) == 2, (path, option)
            err = _one_error_line(capsys)
            assert f"Invalid value for '{option}'" in err or "finite" in err or "must be" in err, err
    assert _files(tmp_path) == {"area.geojson", "m.json"}
