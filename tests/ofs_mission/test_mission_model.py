"""The ofs.mission/1 file: exact round trip, schema, and readable errors."""

import json

import jsonschema
import pytest

from ofs_mission.errors import MissionFormatError
from ofs_mission.mission import SCHEMA_PATH, Mission, load_mission, save_mission


def test_round_trip_is_exact(survey_mission, tmp_path):
    path = tmp_path / "mission.json"
    save_mission(survey_mission, path)
    again = load_mission(path)
    assert again == survey_mission
    assert again.to_dict() == survey_mission.to_dict()
    assert json.loads(path.read_text()) == survey_mission.to_dict()


def test_unknown_top_level_keys_survive(survey_mission):
    data = survey_mission.to_dict() | {"x-operator": {"name": "Ada"}}
    assert Mission.from_dict(data).to_dict()["x-operator"] == {"name": "Ada"}


def test_schema_validates_a_plan_and_rejects_a_broken_one(survey_mission):
    schema = json.loads(SCHEMA_PATH.read_text())
    data = json.loads(json.dumps(survey_mission.to_dict()))
    jsonschema.validate(data, schema)
    data["legs"][0]["capture"]["mode"] = "whenever"
    with pytest.raises(jsonschema.ValidationError):
        jsonschema.validate(data, schema)


def test_summary_is_consistent_with_the_legs(survey_mission):
    s = survey_mission.summary
    assert s.image_count == sum(leg.photo_count for leg in survey_mission.legs)
    assert s.image_count == sum(d.image_count for d in s.directions)
    assert s.sortie_count == len(survey_mission.sorties) >= 1
    assert {d.direction for d in s.directions} == {"nadir", "N", "E", "S", "W"}


@pytest.mark.parametrize(
    "content, message",
    [("[]", "not an ofs.mission/1 mission"), ('{"schema": "ofs.mission/9"}', "schema: 'ofs.mission/9'"),
     ('{"schema": "ofs.mission/1"}', "mission: missing required field 'name', 'home'"), ("{oops", "not valid JSON")],
)
def test_bad_mission_files(tmp_path, content, message):
    path = tmp_path / "m.json"
    path.write_text(content)
    with pytest.raises(MissionFormatError, match=message):
        load_mission(path)


def test_sortie_lookup_error(survey_mission):
    n = len(survey_mission.sorties)  # index 9 is the 10th sortie: messages count from 1
    with pytest.raises(MissionFormatError, match=f"sortie 10 of {n} does not exist \\(sorties are numbered 1…{n}\\)"):
        survey_mission.sortie_legs(9)
    with pytest.raises(MissionFormatError, match=f"sortie 0 of {n} does not exist"):
        survey_mission.sortie_legs(-1)
