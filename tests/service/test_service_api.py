"""The /v1 API against a real server: auth, planning errors, downloads, uploads, limits, path traversal."""

from __future__ import annotations

import hashlib
import io
import json
import zipfile
from pathlib import Path

import numpy as np
import pytest

from ofs_mission.appsim.client import ServiceClient, multipart_body
from ofs_mission.appsim.placeholder import noise_jpeg, placeholder_manifest
from ofs_mission.cli import main
from ofs_mission.service.records import record_to_dict

pytestmark = pytest.mark.network


@pytest.fixture(scope="module")
def survey(service, svc):
    return svc.create_survey(service)


@pytest.fixture(scope="module")
def records(service, survey, svc):
    return [record_to_dict(r) for r in placeholder_manifest(svc.fetch_mission(service, survey["id"])).records]


def _frame(seed: int = 0) -> bytes:
    return noise_jpeg(np.random.default_rng(seed), (64, 48))


def test_health_needs_no_token_and_everything_else_does(service, survey, svc):
    with service.client(token="") as anon, service.client(token="wrong-token-of-some-length") as bad:
        assert anon.get("/v1/health").json() == {"status": "ok", "api": "v1"}
        sid = survey["id"]
        for path in ("/v1/surveys", f"/v1/surveys/{sid}", f"/v1/surveys/{sid}/mission",
                     f"/v1/surveys/{sid}/captures", f"/v1/surveys/{sid}/progress",
                     f"/v1/surveys/{sid}/sorties/1/mission"):
            assert anon.get(path).status_code == 401, path
            assert bad.get(path).status_code == 401, path
        assert bad.post("/v1/surveys", json={"area": svc.BLOCK_AREA}).status_code == 401
        assert bad.post(f"/v1/surveys/{sid}/jobs", json={"kind": "coverage"}).status_code == 401
        assert bad.get("/").status_code == 401
        assert anon.get("/openapi.json").status_code == 401 and anon.get("/docs").status_code == 401
    with service.client() as c:  # the OpenAPI document describes every /v1 route
        paths = c.get("/openapi.json").json()["paths"]
        assert c.get("/docs").status_code == 200
    assert "/v1/surveys/{survey_id}/captures" in paths and "/v1/health" in paths
    assert "multipart/form-data" in paths["/v1/surveys/{survey_id}/captures"]["post"]["requestBody"]["content"]


def test_token_file_is_private_and_loopback_is_the_default(service):
    assert (service.data_dir / "token").stat().st_mode & 0o777 == 0o600
    assert len(service.token) >= 40
    assert service.url.startswith("http://127.0.0.1:")


def test_survey_round_trip_matches_the_cli_planner(service, survey, svc):
    from ofs_mission.geo.area import load_area
    from ofs_mission.geo.camera import load_camera
    from ofs_mission.settings import PlanSettings
    from ofs_mission.survey import plan_survey

    local = plan_survey(load_area(svc.SMALL_AREA), load_camera("mini4pro"), PlanSettings(altitude_m=60))
    served = svc.fetch_mission(service, survey["id"])
    assert served.name == "test-block"
    assert served.summary == local.summary and served.legs == local.legs
    assert survey["summary"]["image_count"] == local.summary.image_count
    with service.client() as c:
        listed = c.get("/v1/surveys").json()["surveys"]
    assert survey["id"] in [s["id"] for s in listed]


def test_sortie_download_in_every_adapter_format(service, survey):
    sid = survey["id"]
    with service.client() as c:
        dji = c.get(f"/v1/surveys/{sid}/sorties/1/mission", params={"format": "dji-json"})
        kmz = c.get(f"/v1/surveys/{sid}/sorties/1/mission", params={"format": "kmz"})
        plan = c.get(f"/v1/surveys/{sid}/sorties/1/mission", params={"format": "plan"})
        wpl = c.get(f"/v1/surveys/{sid}/sorties/1/mission", params={"format": "waypoints"})
        assert c.get(f"/v1/surveys/{sid}/sorties/1/mission", params={"format": "gpx"}).status_code == 422
        assert c.get(f"/v1/surveys/{sid}/sorties/99/mission").status_code == 404
        zero = c.get(f"/v1/surveys/{sid}/sorties/0/mission")  # sorties are numbered from 1
        assert zero.status_code == 404 and "numbered 1…" in zero.json()["detail"]
    assert dji.status_code == 200 and "attachment" in dji.headers["content-disposition"]
    assert json.loads(dji.content)["schema"].startswith("ofs.dji")
    assert zipfile.ZipFile(io.BytesIO(kmz.content)).namelist()
    assert json.loads(plan.content)["fileType"] == "Plan"
    assert wpl.text.startswith("QGC WPL 110")


def test_bad_geojson_is_422_with_the_cli_message(service, svc, tmp_path, capsys):
    bad = {"type": "Polygon", "coordinates": [[[8.54, 97.37], [8.542, 97.37], [8.542, 97.3715], [8.54, 97.37]]]}
    bowtie = {"type": "Polygon", "coordinates": [[[8.54, 47.37], [8.542, 47.3715], [8.542, 47.37],
                                                  [8.54, 47.3715], [8.54, 47.37]]]}
    for area in (bad, bowtie, {"type": "Point", "coordinates": [8.54, 47.37]}, {"type": "Polygon", "coordinates": []}):
        with service.client() as c:
            reply = c.post("/v1/surveys", json={"area": area})
        path = tmp_path / "area.geojson"
        path.write_text(json.dumps(area))
        assert main(["plan", str(path), "-o", str(tmp_path / "out")]) == 2
        cli_line = capsys.readouterr().err.strip()
        assert reply.status_code == 422
        assert cli_line == f"error: {reply.json()['detail']}"
    block = svc.BLOCK_AREA
    with service.client() as c:
        assert c.post("/v1/surveys", json={"area": block, "settings": {"altitude_m": 900}}).status_code == 422
        assert c.post("/v1/surveys", json={"area": block, "camera": "/etc/passwd"}).status_code == 422
        assert "unknown plan setting" in c.post("/v1/surveys", json={"area": block, "settings": {"x": 1}}).text
        for bad in ({"altitude_m": "high"}, {"altitude_m": None}, {"directions": "nadir"}, {"front_overlap": True}):
            reply = c.post("/v1/surveys", json={"area": block, "settings": bad})
            assert reply.status_code == 422 and "plan setting" in reply.json()["detail"], bad


def test_upload_is_idempotent_by_id_and_content(service, survey, records):
    sid, rec, frame = survey["id"], records[0], _frame(1)
    with ServiceClient(service.url, service.token) as c:
        first = c.upload(sid, rec, frame)
        again = c.upload(sid, rec, frame)
        other_frame = c.upload(sid, rec, _frame(2))
        other_meta = c.upload(sid, {**rec, "gimbal_pitch_deg": rec["gimbal_pitch_deg"] + 1}, frame)
        with_hash = c.upload(sid, {**rec, "sha256": hashlib.sha256(frame).hexdigest()}, frame)
        wrong_hash = c.upload(sid, {**records[1], "sha256": "0" * 64}, frame)
    assert (first.status, again.status, other_frame.status, other_meta.status) == (201, 200, 409, 409)
    assert with_hash.status == 200  # the hash it sends is the hash the server computed
    assert wrong_hash.status == 422 and "does not match" in wrong_hash.detail
    with service.client() as c:
        listed = c.get(f"/v1/surveys/{sid}/captures").json()
    mine = [x for x in listed["captures"] if x["id"] == rec["id"]]
    assert len(mine) == 1 and mine[0]["sha256"] == hashlib.sha256(frame).hexdigest()


def _post(service, survey_id: str, body: bytes, content_type: str, headers: dict | None = None):
    with service.client() as c:
        return c.post(f"/v1/surveys/{survey_id}/captures", content=body,
                      headers={"Content-Type": content_type, **(headers or {})})


def test_limits_413_and_415(service, survey, records):
    sid = survey["id"]
    big = b"\xff\xd8\xff" + bytes(2 * 1024 * 1024)  # 2 MiB > the 1 MiB limit of this server
    body = multipart_body("b0undary", records[2], big, "image/jpeg")
    assert _post(service, sid, body, "multipart/form-data; boundary=b0undary").status_code == 413

    def chunks():
        for i in range(0, len(body), 65536):
            yield body[i:i + 65536]

    with service.client() as c:  # no Content-Length: refused while reading
        chunked = c.post(f"/v1/surveys/{sid}/captures", content=chunks(),
                         headers={"Content-Type": "multipart/form-data; boundary=b0undary"})
    assert chunked.status_code == 413
    assert _post(service, sid, json.dumps(records[2]).encode(), "application/json").status_code == 415
    text = multipart_body("b0undary", records[2], b"not an image", "text/plain")
    assert _post(service, sid, text, "multipart/form-data; boundary=b0undary").status_code == 415
    liar = multipart_body("b0undary", records[2], b"GIF89a....", "image/jpeg")
    assert _post(service, sid, liar, "multipart/form-data; boundary=b0undary").status_code == 415
    with service.client() as c:
        huge_area = {"area": {"type": "Polygon", "coordinates": [[[0.0, 0.0]] * 500_000]}}
        assert c.post("/v1/surveys", json=huge_area).status_code == 413  # 4 MiB JSON limit


def test_bad_metadata_is_422(service, survey, records):
    sid, frame = survey["id"], _frame(3)
    with ServiceClient(service.url, service.token) as c:
        assert c.upload(sid, {**records[3], "lat_deg": 123.0}, frame).status == 422
        assert c.upload(sid, {**records[3], "leg": 9999}, frame).status == 422
        missing = {k: v for k, v in records[3].items() if k != "gimbal_pitch_deg"}
        assert c.upload(sid, missing, frame).status == 422
    body = multipart_body("b0undary", records[3], frame, "image/jpeg").replace(b'name="metadata"', b'name="x"')
    assert _post(service, sid, body, "multipart/form-data; boundary=b0undary").status_code == 422


def test_path_traversal_ids_are_refused(service, survey, records):
    sid, frame = survey["id"], _frame(4)
    with service.client() as c:
        for bad in ("..", "..%2F..%2Fetc", "%2e%2e", "../../etc/passwd", "0000000000000"):
            assert c.get(f"/v1/surveys/{bad}/captures").status_code in (404, 422), bad
        assert c.get("/v1/jobs/..%2F..%2Fofs.db").status_code == 404
    with ServiceClient(service.url, service.token) as c:
        for bad_id in ("../../evil", "..", "/abs", "a/b", "a\\b", ""):
            assert c.upload(sid, {**records[4], "id": bad_id}, frame).status == 422, bad_id
        assert c.upload(sid, {**records[4], "file_name": "../../evil.jpg"}, frame).status == 422
    # a hostile multipart file name is never used: the frame is stored under its hash
    body = multipart_body("b0undary", records[5], frame, "image/jpeg").replace(
        records[5]["file_name"].encode(), b"../../../../tmp/evil.jpg", 1)
    reply = _post(service, sid, body, "multipart/form-data; boundary=b0undary")
    assert reply.status_code in (201, 422)
    stored = [p for p in service.data_dir.rglob("*") if p.is_file()]
    for path in stored:
        rel = path.relative_to(service.data_dir)
        assert rel.parts[0] in ("ofs.db", "ofs.db-wal", "ofs.db-shm", "token", "service.json", "surveys"), rel
        if rel.parts[0] == "surveys" and rel.parts[-2] == "frames":
            assert len(rel.stem) == 64 and hashlib.sha256(path.read_bytes()).hexdigest() == rel.stem
    assert not Path("/tmp/evil.jpg").exists()


def test_progress_and_jobs(service, survey, records):
    sid = survey["id"]
    with service.client() as c:
        progress = c.get(f"/v1/surveys/{sid}/progress").json()
        listed = c.get(f"/v1/surveys/{sid}/captures").json()["count"]
        assert progress["received_images"] == listed
        assert sum(s["planned_images"] for s in progress["sorties"]) == progress["planned_images"]
        assert c.post(f"/v1/surveys/{sid}/jobs", json={"kind": "nope"}).status_code == 422
        assert c.get("/v1/jobs/0123456789ab").status_code == 404
        assert "coverage" in c.get("/v1/job-kinds").json()["kinds"]
