"""ofs.captures/1: round trip, schema validation, unknown keys kept, bad input refused in one line."""

from __future__ import annotations

import json

import jsonschema
import pytest

from ofs_mission.captures import (
    SCHEMA_PATH,
    CaptureCamera,
    CaptureManifest,
    CaptureOrigin,
    CaptureRecord,
    load_captures,
    save_captures,
)
from ofs_mission.errors import CaptureFormatError, OfsError


def _record(i: int, **over: object) -> CaptureRecord:
    values: dict = dict(
        id=f"S00_L002_P{i:04d}", file_name=f"IMG_{i:04d}.jpg", timestamp_s=1.8e9 + 2.0 * i, sortie=0, leg=2,
        lat_deg=47.37 + 1e-5 * i, lon_deg=8.54, alt_m=468.2, alt_rel_m=60.0, heading_deg=90.0,
        gimbal_pitch_deg=-45.0, gimbal_yaw_deg=90.0, camera_model="mini4pro", width_px=320, height_px=240,
        fx_px=232.5, fy_px=232.5, cx_px=160.0, cy_px=120.0, photo_index=i,
    )
    values.update(over)
    return CaptureRecord(**values)


@pytest.fixture
def manifest() -> CaptureManifest:
    camera = CaptureCamera(model="mini4pro", width_px=320, height_px=240, fx_px=232.5, fy_px=232.5,
                           cx_px=160.0, cy_px=120.0)
    records = (_record(0), _record(1, sha256="ab" * 32), _record(2, photo_index=None))
    return CaptureManifest(origin=CaptureOrigin(lat_deg=47.37, lon_deg=8.54, alt_amsl_m=408.0), camera=camera,
                           records=records, mission="survey")


def test_capture_manifest_round_trips_through_file_and_validates(manifest, tmp_path):
    path = tmp_path / "captures.json"
    save_captures(manifest, path)
    data = json.loads(path.read_text())
    jsonschema.validate(data, json.loads(SCHEMA_PATH.read_text()))
    back = load_captures(tmp_path)  # a directory means its captures.json
    assert back == manifest
    assert back.to_dict() == manifest.to_dict()
    assert back.records[0].time_iso == "2027-01-15T08:00:00.000Z"
    assert back.records[1].sha256 == "ab" * 32


def test_capture_manifest_keeps_unknown_keys(manifest):
    data = manifest.to_dict()
    data["app_version"] = "2.1"
    data["origin"]["datum"] = "WGS84"
    data["camera"]["distortion"] = [0.01, 0.0]
    data["records"][1]["exposure_s"] = 0.001
    back = CaptureManifest.from_dict(json.loads(json.dumps(data)))
    assert back.to_dict() == data
    assert back.records[1].extra == {"exposure_s": 0.001}


def test_capture_record_intrinsics_and_local_position(manifest):
    rec = manifest.records[1]
    k = rec.matrix()
    assert k[0, 0] == 232.5 and k[0, 2] == 160.0 and k[1, 2] == 120.0 and k[2, 2] == 1.0
    xyz = rec.position_local(manifest.frame())
    assert xyz[0] == pytest.approx(0.0, abs=1e-6)
    assert xyz[1] == pytest.approx(1.112, abs=0.01)  # 1e-5° of latitude ≈ 1.11 m
    assert xyz[2] == 60.0


def test_capture_record_round_trips_alone_and_takes_the_cameras_fields(manifest):
    rec = manifest.records[1]
    data = {**rec.to_dict(), "exposure_s": 0.001}
    back = CaptureRecord.from_dict(json.loads(json.dumps(data)))
    assert back == rec and back.to_dict() == data and back.extra == {"exposure_s": 0.001}
    with pytest.raises(CaptureFormatError, match="^upload: expected an object"):
        CaptureRecord.from_dict([1, 2], "upload")
    fields = manifest.camera.record_fields()
    assert fields == {"camera_model": "mini4pro", "width_px": 320, "height_px": 240, "fx_px": 232.5,
                      "fy_px": 232.5, "cx_px": 160.0, "cy_px": 120.0}
    values = {k: v for k, v in rec.to_dict().items() if k not in fields}
    assert CaptureRecord(**values, **fields) == rec


@pytest.mark.parametrize("over, message", [
    ({"file_name": "../etc/passwd"}, "plain file name"),
    ({"lat_deg": 95.0}, "out of range"),
    ({"width_px": 0}, "positive integer"),
    ({"fx_px": float("nan")}, "finite"),
    ({"sha256": "xyz"}, "64 hex"),
    ({"leg": -1}, "≥ 0"),
])
def test_capture_record_refuses_bad_values(over, message):
    with pytest.raises(CaptureFormatError, match=message):
        _record(0, **over)


def test_capture_manifest_refuses_bad_files(manifest, tmp_path):
    data = manifest.to_dict()
    del data["records"][0]["alt_rel_m"]
    with pytest.raises(CaptureFormatError, match="record 0"):
        CaptureManifest.from_dict(data)
    with pytest.raises(CaptureFormatError, match="schema"):
        CaptureManifest.from_dict({**manifest.to_dict(), "schema": "ofs.mission/1"})
    dup = manifest.to_dict()
    dup["records"][1]["file_name"] = dup["records"][0]["file_name"]
    with pytest.raises(CaptureFormatError, match="twice"):
        CaptureManifest.from_dict(dup)
    bad = tmp_path / "captures.json"
    bad.write_text("{not json")
    with pytest.raises(OfsError, match="not valid JSON"):
        load_captures(bad)
    with pytest.raises(ValueError, match="no such"):
        load_captures(tmp_path / "missing.json")


def test_capture_schema_rejects_what_the_model_rejects(manifest):
    schema = json.loads(SCHEMA_PATH.read_text())
    data = manifest.to_dict()
    data["records"][0]["width_px"] = 0
    with pytest.raises(jsonschema.ValidationError):
        jsonschema.validate(data, schema)
