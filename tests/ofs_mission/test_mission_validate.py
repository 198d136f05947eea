"""Missions are validated by value on load: every command that reads one refuses a hand-edited bad value.

Each case is an edit a careless or hostile user makes to a planned mission.json; before validation
these were exported, uploaded and "verified" (or crashed with IndexError / ZeroDivisionError).
"""

import copy
import json
import math

import jsonschema
import pytest

from ofs_mission.cli import main
from ofs_mission.errors import MissionFormatError
from ofs_mission.fileio import NonFiniteJSONError, strict_json_dumps
from ofs_mission.mission import SCHEMA_PATH, Mission, load_mission, save_mission
from ofs_mission.mission_validate import REGULATORY_CEILING_M, json_path, validate_mission_data


def _set(path, value):
    def edit(d):
        *parents, last = path
        for p in parents:
            d = d[p]
        d[last] = value
    return edit


# (edit, exact error line after "error: ")
BAD_EDITS = [
    (_set(["legs", 3, "waypoints", 0, "alt_rel_m"], -50), "legs[3].waypoints[0].alt_rel_m = -50: must be > 0"),
    (_set(["legs", 0, "waypoints", 1, "lat_deg"], 123), "legs[0].waypoints[1].lat_deg = 123: must be ≤ 90"),
    (_set(["legs", 2, "speed_m_s"], -5), "legs[2].speed_m_s = -5: must be > 0"),
    (_set(["legs", 2, "speed_m_s"], 40.0), "legs[2].speed_m_s = 40.0: must be in (0, 12] m/s (the camera's maximum)"),
    (_set(["legs", 0, "waypoints", 0, "gimbal_pitch_deg"], 45),
     "legs[0].waypoints[0].gimbal_pitch_deg = 45: must be in [-90, 0]° (the camera's gimbal range, looking down)"),
    (_set(["legs", 1, "capture", "mode"], "burst"), 'legs[1].capture.mode = "burst": must be one of "distance", "interval"'),
    (_set(["legs", 1, "capture", "interval_s"], 0), "legs[1].capture.interval_s = 0: must be > 0"),
    (_set(["sorties", 0, "leg_indices", 0], -1), "sorties[0].leg_indices[0] = -1: must be ≥ 0"),
    (_set(["sorties", 0, "leg_indices", 0], 999), "sorties[0].leg_indices[0] = 999: must be a leg index 0…{last}"),
    (_set(["sorties", 0, "resume_leg"], 999), "sorties[0].resume_leg = 999: must be null or a leg index 0…{last}"),
    (_set(["legs", 0, "waypoints"], []), "legs[0].waypoints: needs at least 2 item(s)"),
    (_set(["legs"], []), "legs: needs at least 1 item(s)"),
    (_set(["legs", 0, "photos", 0], [47.37]), "legs[0].photos[0] = [47.37]: must be [lat, lon] numbers"),
    (_set(["legs", 0, "photos", 2], [47.37, True]), "legs[0].photos[2] = [47.37, true]: must be [lat, lon] numbers"),
    (_set(["legs", 0, "photos", 0], [95.0, 8.54]), "legs[0].photos[0][0] = 95.0: latitude must be in [-90, 90]"),
    (_set(["legs", 5, "index"], 4), "legs[5].index = 4: must equal its position 5"),
    (_set(["sorties", 0, "approach_paths"], []), "sorties[0].approach_paths = 0 path(s): needs one path per leg ({n0})"),
    (_set(["home", "lat_deg"], "47.37"), 'home.lat_deg = "47.37": must be of type number'),
    (_set(["area", "coordinates", 0, 1], [8.54, 147.0]), "area.coordinates[0][1][1] = 147.0: latitude must be in [-90, 90]"),
    (_set(["name"], "x" * 300), 'name = "' + "x" * 36 + '...: must be at most 200 characters'),
    (_set(["legs", 0, "heading_deg"], 1), None),  # an unknown field on a leg: refused by the dataclass, one line
]


@pytest.fixture(scope="module")
def mission_dict(survey_mission):
    return json.loads(json.dumps(survey_mission.to_dict()))


def test_a_planned_mission_passes_and_its_schema_is_the_shipped_one(survey_mission, mission_dict):
    validate_mission_data(mission_dict, REGULATORY_CEILING_M)
    jsonschema.validate(mission_dict, json.loads(SCHEMA_PATH.read_text()))
    assert Mission.from_dict(mission_dict, REGULATORY_CEILING_M) == survey_mission
    assert len(mission_dict["legs"]) == 37 and mission_dict["sorties"][0]["resume_leg"] == 19  # balanced: 19 + 18 legs


@pytest.mark.parametrize("edit, message", BAD_EDITS)
def test_every_command_that_reads_a_mission_refuses_a_bad_value(tmp_path, mission_dict, capsys, edit, message):
    bad = copy.deepcopy(mission_dict)
    edit(bad)
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(bad))
    runs = [["export", str(path), "--format", "plan", "--sortie", "1", "-o", str(tmp_path / "x.plan")],
            ["export", str(path), "--format", "kmz", "-o", str(tmp_path) + "/"],
            ["sitl", str(path), "-o", str(tmp_path / "dry")],
            ["upload", str(path), "--sortie", "1", "--connect", "udpout:127.0.0.1:9", "--timeout", "0.1"],
            ["sim", "capture", str(path), "--scene", str(tmp_path / "noscene"), "-o", str(tmp_path / "cap")]]
    for argv in runs:
        assert main(argv) == 2, argv
        err = capsys.readouterr().err
        assert len(err.strip().splitlines()) == 1 and err.startswith("error: ") and "internal error" not in err, err
        if message is not None:
            expected = message.format(last=len(mission_dict["legs"]) - 1, n0=len(mission_dict["sorties"][0]["leg_indices"]))
            assert err.strip() == f"error: {expected}", argv
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.json"]  # nothing written by any command


def test_non_finite_numbers_are_refused_on_read_and_never_written(tmp_path, mission_dict, survey_mission):
    text = json.dumps(mission_dict).replace('"heading_deg": 90.0', '"heading_deg": NaN', 1)
    (tmp_path / "nan.json").write_text(text)
    with pytest.raises(MissionFormatError, match="NaN is not a JSON number"):
        load_mission(tmp_path / "nan.json")
    bad = copy.deepcopy(mission_dict)
    bad["legs"][0]["waypoints"][0]["heading_deg"] = math.nan  # a dict built in Python, not parsed
    with pytest.raises(MissionFormatError, match=r"legs\[0\]\.waypoints\[0\]\.heading_deg = nan: must be a finite"):
        Mission.from_dict(bad)
    with pytest.raises(NonFiniteJSONError, match=r"legs\[0\]\.waypoints\[0\]\.heading_deg = nan"):
        strict_json_dumps(bad)
    from dataclasses import replace

    from ofs_mission.mission import Home

    broken = replace(survey_mission, home=Home(lat_deg=47.37, lon_deg=8.54, alt_amsl_m=math.inf))
    with pytest.raises(NonFiniteJSONError, match="home.alt_amsl_m = inf"):
        save_mission(broken, tmp_path / "inf.json")
    assert not (tmp_path / "inf.json").exists() and not list(tmp_path.glob(".*.tmp"))


def test_home_nan_is_an_error_line_and_no_file(tmp_path, block_geojson, capsys):
    area = tmp_path / "area.geojson"
    area.write_text(json.dumps(block_geojson))
    for home in ("47.37,8.54,nan", "47.37,8.54,inf", "nan,8.54"):
        assert main(["plan", str(area), "--home", home, "-o", str(tmp_path / "out")]) == 2
        err = capsys.readouterr().err.strip()
        assert err.startswith("error: --home must be") and len(err.splitlines()) == 1
    assert not (tmp_path / "out").exists()


def test_the_altitude_ceiling_needs_an_explicit_override(tmp_path, block_geojson, capsys):
    area = tmp_path / "area.geojson"
    area.write_text(json.dumps(block_geojson))
    assert main(["plan", str(area), "--altitude", "150", "-o", str(tmp_path / "high")]) == 2
    assert "above the 120 m ceiling (pass --max-altitude 150" in capsys.readouterr().err
    assert not (tmp_path / "high").exists()
    assert main(["plan", str(area), "--altitude", "150", "--max-altitude", "150", "-o", str(tmp_path / "high"),
                 "--json"]) == 0
    capsys.readouterr()
    mission = tmp_path / "high" / "mission.json"
    assert main(["export", str(mission), "--format", "plan", "--sortie", "1", "-o", str(tmp_path / "a.plan")]) == 2
    assert capsys.readouterr().err.strip() == (
        "error: settings.altitude_m = 150.0: must be ≤ 120 m (the altitude ceiling; raise it with --max-altitude "
        "when authorised)")
    assert main(["export", str(mission), "--format", "plan", "--sortie", "1", "-o", str(tmp_path / "a.plan"),
                 "--max-altitude", "150"]) == 0
    assert json.loads((tmp_path / "a.plan").read_text())["mission"]["items"]


def test_json_path_formatting():
    assert json_path(["legs", 3, "waypoints", 0, "alt_rel_m"]) == "legs[3].waypoints[0].alt_rel_m"
    assert json_path([]) == ""
