"""``export_mission`` for every format, and the ``ofs export`` / ``ofs upload`` commands."""

from __future__ import annotations

import io
import json
import zipfile

import pytest

from ofs_mission.adapters.export import FORMATS, default_filename, export_mission, is_bundle
from ofs_mission.cli import main
from ofs_mission.errors import MissionFormatError
from ofs_mission.mission import save_mission


@pytest.fixture
def mission_file(tmp_path, mav_mission):
    path = tmp_path / "mission.json"
    save_mission(mav_mission, path)
    return path


@pytest.mark.parametrize("fmt", FORMATS)
def test_every_format_for_one_sortie(mav_mission, fmt):
    data = export_mission(mav_mission, fmt, 0)
    name = default_filename(mav_mission, fmt, 0)
    assert data and name.endswith({"dji-json": ".dji.json", "kmz": ".kmz", "plan": ".plan",
                                   "waypoints": ".waypoints"}[fmt])
    if fmt == "kmz":
        assert zipfile.ZipFile(io.BytesIO(data)).namelist() == ["wpmz/template.kml", "wpmz/waylines.wpml"]


@pytest.mark.parametrize("fmt", ["plan", "waypoints", "kmz"])
def test_all_sorties_bundle(two_sorties, fmt, monkeypatch):
    monkeypatch.setenv("SOURCE_DATE_EPOCH", "1700000000")  # the KMZ's createTime, so two exports compare equal
    data = export_mission(two_sorties, fmt, None)
    assert is_bundle(two_sorties, fmt, None) and default_filename(two_sorties, fmt, None) == f"survey-{fmt}.zip"
    names = zipfile.ZipFile(io.BytesIO(data)).namelist()
    assert {n.split("-")[1].split(".")[0] for n in names} == {"sortie1", "sortie2"}
    zf = zipfile.ZipFile(io.BytesIO(data))
    for s in range(len(two_sorties.sorties)):  # every file (every KMZ part) equals its own export
        from ofs_mission.adapters.dji.wpml import sortie_kmzs

        parts = sortie_kmzs(two_sorties, s) if fmt == "kmz" else [export_mission(two_sorties, fmt, s)]
        mine = sorted(n for n in names if f"-sortie{s + 1}" in n)
        assert len(mine) == len(parts) and [zf.read(n) for n in mine] == parts


def test_dji_json_holds_every_sortie(two_sorties):
    doc = json.loads(export_mission(two_sorties, "dji-json", None))
    assert [s["index"] for s in doc["sorties"]] == [0, 1]
    assert not is_bundle(two_sorties, "dji-json", None)


def test_unknown_format_and_sortie(mav_mission):
    with pytest.raises(MissionFormatError, match="unknown export format"):
        export_mission(mav_mission, "kml", 0)
    with pytest.raises(MissionFormatError, match="does not exist"):
        export_mission(mav_mission, "plan", 5)


def test_cli_export_writes_file(tmp_path, mission_file, capsys):
    out = tmp_path / "out.plan"
    assert main(["export", str(mission_file), "--format", "plan", "--sortie", "1", "-o", str(out)]) == 0
    assert json.loads(out.read_text())["fileType"] == "Plan"
    assert main(["export", str(mission_file), "--format", "dji-json", "-o", str(tmp_path)]) == 0
    assert (tmp_path / "survey.dji.json").exists()


def test_cli_export_bad_input_exits_2(tmp_path, capsys):
    bad = tmp_path / "bad.json"
    bad.write_text("{}")
    out = tmp_path / "x.plan"
    assert main(["export", str(bad), "--format", "plan", "-o", str(out)]) == 2
    assert "error:" in capsys.readouterr().err and not out.exists()


@pytest.mark.network
def test_cli_upload_verifies(mission_file, mavsdk_vehicle, capsys):
    code = main(["upload", str(mission_file), "--sortie", "1", "--connect", f"udpout:127.0.0.1:{mavsdk_vehicle.port}"])
    assert code == 0
    assert "verified" in capsys.readouterr().out


@pytest.mark.network
def test_cli_upload_no_space_exits_2(mission_file, fake_vehicle, capsys):
    v = fake_vehicle("no_space")
    code = main(["upload", str(mission_file), "--sortie", "1", "--connect", f"udpout:127.0.0.1:{v.port}",
                 "--timeout", "2"])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and "NO_SPACE" in err


@pytest.mark.network
def test_cli_upload_silent_vehicle_exits_2(mission_file, fake_vehicle, capsys):
    v = fake_vehicle("silent")
    code = main(["upload", str(mission_file), "--sortie", "1", "--connect", f"udpout:127.0.0.1:{v.port}",
                 "--timeout", "0.5"])
    err = capsys.readouterr().err
    assert code == 2 and err.startswith("error: the vehicle stopped answering") and err.count("\n") == 1


def test_cli_choices_and_defaults_match_the_library():
    """The CLIs keep their own copies of the choices (imports stay lazy); they must not drift."""
    from ofs_mission.adapters.mavlink import transport
    from ofs_mission.adapters.mavlink.items import FIRMWARES
    from ofs_mission.cli import export as export_cli
    from ofs_mission.cli import upload as upload_cli

    exp = {p.name: p for p in export_cli.command.params}
    assert tuple(exp["fmt"].type.choices) == FORMATS
    assert tuple(exp["firmware"].type.choices) == FIRMWARES
    up = {p.name: p for p in upload_cli.command.params}
    assert tuple(up["backend"].type.choices) == tuple(transport.BACKENDS)
    assert tuple(up["firmware"].type.choices) == FIRMWARES
    assert (up["timeout_s"].default, up["retries"].default) == (transport.DEFAULT_TIMEOUT_S, transport.DEFAULT_RETRIES)


def test_negative_sortie_is_refused(mav_mission):
    with pytest.raises(MissionFormatError, match="start at 0"):
        export_mission(mav_mission, "plan", -1)
    with pytest.raises(MissionFormatError, match="start at 0"):
        export_mission(mav_mission, "dji-json", -1)
