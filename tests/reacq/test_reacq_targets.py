"""ofs.targets/1: round trip, schema validation, readable errors."""

import json

import pytest

from ofs_mission.errors import TargetsFormatError
from ofs_mission.reacq.targets import TargetSet, load_targets, save_targets

DOC = {
    "schema": "ofs.targets/1", "origin": {"lat_deg": 47.37, "lon_deg": 8.54, "alt_m": 400.0},
    "producer": "quality/0.1",
    "regions": [
        {"id": "a", "chunk": 0, "enu_m": [1.0, 2.0, 3.0], "normal": [0, -2, 0], "radius_m": 2.0, "error": 0.8,
         "confidence": 0.6, "n_views": 12},
        {"id": 7, "chunk": "c1", "enu_m": [5.0, 2.0, 0.0], "normal": [0, 0, 1], "radius_m": 1.5, "error": 0.2},
    ],
}


def test_round_trip_keeps_unknown_keys(tmp_path):
    t = TargetSet.from_dict(json.loads(json.dumps(DOC)))
    save_targets(t, tmp_path / "targets.json")
    back = load_targets(tmp_path / "targets.json")
    assert back.to_dict() == t.to_dict()
    assert back.to_dict()["producer"] == "quality/0.1"
    assert back.regions[0].extra == {"n_views": 12}


def test_arrays_normalise_normals_and_default_confidence():
    a = TargetSet.from_dict(DOC).arrays()
    assert a["normal"][0].tolist() == pytest.approx([0.0, -1.0, 0.0])
    assert a["confidence"].tolist() == [0.6, 1.0]
    assert a["pos"].shape == (2, 3)


@pytest.mark.parametrize("patch, where", [
    ({"error": 1.5}, "regions/0/error"),
    ({"enu_m": [1.0, 2.0]}, "regions/0/enu_m"),
    ({"radius_m": 0}, "regions/0/radius_m"),
])
def test_schema_errors_name_the_field(patch, where):
    bad = json.loads(json.dumps(DOC))
    bad["regions"][0].update(patch)
    with pytest.raises(TargetsFormatError, match=where):
        TargetSet.from_dict(bad)


def test_wrong_schema_and_missing_file(tmp_path):
    with pytest.raises(TargetsFormatError, match="not an ofs.targets/1"):
        TargetSet.from_dict({**DOC, "schema": "ofs.mission/1"})
    with pytest.raises(TargetsFormatError, match="no such targets file"):
        load_targets(tmp_path / "nope.json")
    (tmp_path / "bad.json").write_text("{")
    with pytest.raises(TargetsFormatError, match="not valid JSON"):
        load_targets(tmp_path / "bad.json")


def test_zero_normal_rejected():
    bad = json.loads(json.dumps(DOC))
    bad["regions"][0]["normal"] = [0, 0, 0]
    with pytest.raises(TargetsFormatError, match="normal is zero"):
        TargetSet.from_dict(bad)
