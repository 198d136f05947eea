"""No request is answered 500: every route, fed malformed bodies, answers 4xx with one readable line; 401 first."""

from __future__ import annotations

import json
import os

import pytest

from ofs_mission.appsim.client import multipart_body
from ofs_mission.appsim.placeholder import placeholder_manifest

pytestmark = pytest.mark.network
NAN_AREA = b'{"type": "Polygon", "coordinates": [[[NaN, 47.37], [8.541, 47.37], [8.541, 47.371], [NaN, 47.37]]]}'
GENERIC_BODIES = [b"{not json", b"[]", b"null", b'{"a": NaN}', b"[" * 3000 + b"]" * 3000, b"\xff\xfe\x00",
                  b'{"x": ' + b"9" * 5000 + b"}"]


@pytest.fixture(scope="module")
def ctx(service, svc):
    """A survey, one of its capture records and a finished job id on the module's server."""
    survey = svc.create_survey(service)
    record = placeholder_manifest(svc.fetch_mission(service, survey["id"])).records[0].to_dict()
    with service.client() as c:
        job = c.post(f"/v1/surveys/{survey['id']}/jobs", json={"kind": "coverage"}).json()
        spec = c.get("/openapi.json").json()
    return {"sid": survey["id"], "record": record, "job": job["id"], "paths": spec["paths"]}


def _camera(**changes: object) -> dict:
    from ofs_mission.geo.camera_profiles import PROFILES

    return {**PROFILES["mini4pro"].to_dict(), **changes}


def _readable(reply, data_dir) -> str:
    assert 400 <= reply.status_code < 500, (reply.status_code, reply.text[:300])
    detail = reply.json()["detail"]
    assert isinstance(detail, str) and detail and "\n" not in detail and "Traceback" not in detail, detail
    assert str(data_dir) not in detail, detail  # no server paths in what a client reads
    return detail


def _concrete(path: str, ctx: dict) -> str:
    return (path.replace("{survey_id}", ctx["sid"]).replace("{sortie}", "1").replace("{job_id}", ctx["job"])
            .replace("{name}", "markers.geojson"))


# GETs of what only a finished quality job has: this module's survey has none, so a readable 404 / 409
NEEDS_ASSESSMENT = {"/v1/jobs/{job_id}/files/{name}", "/v1/surveys/{survey_id}/assessment"}


def test_every_route_with_malformed_bodies_is_4xx_or_ignores_the_body(service, ctx):
    walked = 0
    with service.client() as c:
        for path, methods in ctx["paths"].items():
            for method in methods:
                for body in GENERIC_BODIES:
                    for ctype in ("application/json", "multipart/form-data; boundary=zz", "text/plain"):
                        reply = c.request(method.upper(), _concrete(path, ctx), content=body,
                                          headers={"Content-Type": ctype})
                        walked += 1
                        if method == "get" and path in NEEDS_ASSESSMENT:
                            assert reply.status_code in (404, 409), (path, reply.status_code)
                            _readable(reply, service.data_dir)
                        elif method == "get":
                            assert reply.status_code == 200, (path, reply.status_code)  # a GET ignores its body
                        else:
                            _readable(reply, service.data_dir)
    assert walked >= 10 * len(GENERIC_BODIES) * 3


def test_no_token_is_401_before_any_validation(service, ctx):
    with service.client(token="") as c:
        for path, methods in ctx["paths"].items():
            if path == "/v1/health":
                continue
            for method in methods:
                for body in GENERIC_BODIES[:3]:
                    reply = c.request(method.upper(), _concrete(path, ctx), content=body,
                                      headers={"Content-Type": "application/json"})
                    assert reply.status_code == 401, (method, path, reply.status_code)
        # a malformed path parameter is not looked at either
        assert c.get("/v1/surveys/not-an-id/sorties/minus-one/mission").status_code == 401


@pytest.mark.parametrize("name, body", [
    ("inline camera battery_wh 0", {"camera": _camera(battery_wh=0)}),
    ("inline camera max_yaw_rate_deg_s 0", {"camera": _camera(max_yaw_rate_deg_s=0)}),
    ("inline camera battery_wh a string", {"camera": _camera(battery_wh="20")}),
    ("crs.properties a string", {"area": {"type": "Polygon", "crs": {"type": "name", "properties": "CRS84"},
                                          "coordinates": [[[8.54, 47.37], [8.541, 47.37], [8.541, 47.371],
                                                           [8.54, 47.37]]]}}),
    ("crs.properties a list", {"area": {"type": "Polygon", "crs": {"type": "name", "properties": ["x"]},
                                        "coordinates": [[[8.54, 47.37], [8.541, 47.37], [8.541, 47.371],
                                                         [8.54, 47.37]]]}}),
    ("coordinates an object", {"area": {"type": "Polygon", "coordinates": {"0": [8.54, 47.37]}}}),
    ("settings of the wrong type", {"settings": {"altitude_m": "60"}}),
    ("settings not an object", {"settings": [60]}),
    ("camera a number", {"camera": 5}),
])
def test_malformed_survey_requests_are_422(service, svc, name, body):
    request = {"area": svc.SMALL_AREA, "camera": "mini4pro", "settings": {"altitude_m": 60}, **body}
    with service.client() as c:
        before = len(c.get("/v1/surveys").json()["surveys"])
        reply = c.post("/v1/surveys", json=request)
        detail = _readable(reply, service.data_dir)
        assert reply.status_code == 422, detail
        assert len(c.get("/v1/surveys").json()["surveys"]) == before  # nothing was stored


@pytest.mark.parametrize("raw", [
    b'{"area": AREA, "home": {"lat_deg": NaN, "lon_deg": 8.54}}',
    b'{"area": AREA, "home": {"lat_deg": 47.37, "lon_deg": 8.54, "alt_amsl_m": Infinity}}',
    b'{"area": AREA, "max_area_km2": NaN}',
    b'{"area": ' + NAN_AREA + b'}',
    b'{"area": AREA, "settings": {"altitude_m": 1e400}}',
], ids=["home lat NaN", "home alt Infinity", "max_area NaN", "area NaN", "altitude 1e400"])
def test_non_finite_numbers_in_a_survey_request_are_422_and_never_written(service, svc, raw):
    body = raw.replace(b"AREA", json.dumps(svc.SMALL_AREA).encode())
    with service.client() as c:
        reply = c.post("/v1/surveys", content=body, headers={"Content-Type": "application/json"})
        detail = _readable(reply, service.data_dir)
        assert reply.status_code == 422 and ("finite" in detail or "altitude" in detail), detail
        # every stored mission stays strict JSON, so the status page and every GET keep working
        for survey in c.get("/v1/surveys").json()["surveys"]:
            assert c.get(f"/v1/surveys/{survey['id']}/mission").status_code == 200


@pytest.mark.parametrize("change, needle", [
    ({"timestamp_s": 1e20}, "timestamp_s"),
    ({"timestamp_s": -5.0}, "timestamp_s"),
    ({"width_px": 10**30}, "width_px"),
    ({"leg": "0"}, "leg"),
    ({"sha256": 5}, "capture"),
])
def test_malformed_capture_records_are_422(service, ctx, change, needle):
    record = {**ctx["record"], "id": f"bad-{needle}-{abs(hash(str(change))) % 10**6}", **change}
    frame = b"\xff\xd8\xff\xe0" + os.urandom(64)
    with service.client() as c:
        reply = c.post(f"/v1/surveys/{ctx['sid']}/captures", content=multipart_body("zz", record, frame, "image/jpeg"),
                       headers={"Content-Type": "multipart/form-data; boundary=zz"})
        assert reply.status_code == 422 and needle in _readable(reply, service.data_dir), reply.text
        assert record["id"] not in {x["id"] for x in c.get(f"/v1/surveys/{ctx['sid']}/captures").json()["captures"]}


def test_capture_metadata_that_breaks_the_json_parser_is_422(service, ctx):
    frame = b"\xff\xd8\xff\xe0" + os.urandom(64)
    for meta in (b"[" * 20000, b'{"leg": ' + b"9" * 5000 + b"}"):
        body = (b'--zz\r\nContent-Disposition: form-data; name="metadata"\r\n\r\n' + meta +
                b'\r\n--zz\r\nContent-Disposition: form-data; name="frame"; filename="f.jpg"\r\n'
                b"Content-Type: image/jpeg\r\n\r\n" + frame + b"\r\n--zz--\r\n")
        with service.client() as c:
            reply = c.post(f"/v1/surveys/{ctx['sid']}/captures", content=body,
                           headers={"Content-Type": "multipart/form-data; boundary=zz"})
        assert reply.status_code == 422 and "not valid JSON" in _readable(reply, service.data_dir)


@pytest.mark.parametrize("params, needle", [
    ({"min_views": "2"}, "min_views"), ({"min_views": 2.5}, "min_views"), ({"min_views": 0}, "min_views"),
    ({"min_gap_m2": "x"}, "min_gap_m2"), ({"min_gap_m2": -1}, "min_gap_m2"), ({"min_views": None}, "min_views"),
    ({"cell": 1}, "unknown"),
])
def test_job_params_of_the_wrong_type_are_422_before_the_job_runs(service, ctx, params, needle):
    with service.client() as c:
        reply = c.post(f"/v1/surveys/{ctx['sid']}/jobs", json={"kind": "coverage", "params": params})
        assert reply.status_code == 422 and needle in _readable(reply, service.data_dir), reply.text
        ok = c.post(f"/v1/surveys/{ctx['sid']}/jobs", json={"kind": "coverage", "params": {"min_views": 3}})
        assert ok.status_code == 202
