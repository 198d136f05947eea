"""The whole field loop on a small rendered world: ``ofs serve`` assesses a sortie when its last frame
arrives, the phone (``ofs app-sim --loop``) downloads the reacquisition mission, flies it in the world,
uploads those frames, and the service registers them into the assessed model."""

from __future__ import annotations

import io
import json
import os
import re
import shutil
import subprocess

import pytest

from ofs_mission.mission import Mission

pytestmark = pytest.mark.network
REACQ_MAX_IMAGES = 60


@pytest.fixture(scope="module")
def loop(tiny_field_world, tiny_quality_model, tmp_path_factory, svc):
    root, scene, mission_file, cap = tiny_field_world
    work = tmp_path_factory.mktemp("loop")
    (work / "data").mkdir()
    service = svc.start_service(work / "data", 0, "--auto-assess", "--quality-model", str(tiny_quality_model),
                                "--reacq-max-images", str(REACQ_MAX_IMAGES))
    try:
        area = json.loads((scene / "area.geojson").read_text())
        body = {"area": area, "camera": "mini4pro", "name": "loop-block",
                "settings": {"altitude_m": 45, "directions": ["nadir", "N", "E"], "oblique_pitch_deg": -55,
                             "front_overlap": 0.7, "side_overlap": 0.45}}
        with service.client() as c:
            survey = c.post("/v1/surveys", json=body).json()
            planned = c.get(f"/v1/surveys/{survey['id']}/mission").json()
        assert planned["legs"] == json.loads(mission_file.read_text())["legs"]  # the world's sortie is this plan's
        env = {**os.environ, "OFS_TOKEN": service.token}
        run = subprocess.run([svc.OFS, "app-sim", "--server", service.url, "--survey", survey["id"], "--captures",
                              str(cap), "--backoff", "0.02", "--loop", str(work / "loop"), "--scene", str(scene),
                              "--loop-timeout", "400", "--json"], env=env, capture_output=True, text=True, timeout=900)
        assert run.returncode == 0, run.stderr[-3000:]
        yield service, survey["id"], work, json.loads(run.stdout)
    finally:
        service.stop()


def test_the_sortie_is_assessed_when_its_last_frame_arrives(loop):
    service, sid, _, report = loop
    assert report["delivery"]["delivered"] == report["delivery"]["frames"] == 87
    with service.client() as c:
        jobs = c.get(f"/v1/surveys/{sid}/jobs", params={"kind": "quality"}).json()["jobs"]
        latest = c.get(f"/v1/surveys/{sid}/assessment").json()
    assert [(j["state"], j["params"]) for j in jobs] == [("done", {"max_images": REACQ_MAX_IMAGES, "sortie": 1})]
    counts = latest["result"]["counts"]
    assert counts["frames_arrived"] == 87 and counts == report["loop"]["assessment"]["counts"]
    assert 0 < counts["reacq_images"] <= REACQ_MAX_IMAGES


def test_results_come_through_the_api(loop):
    import open3d as o3d

    service, sid, work, report = loop
    files = report["loop"]["files"]
    markers = json.loads(open(files["markers.geojson"]).read())["features"]
    assert len(markers) == report["loop"]["assessment"]["counts"]["targets"]
    assert all(0 <= m["properties"]["predicted_error"] <= 1 for m in markers)
    assert len(o3d.io.read_point_cloud(files["points.ply"]).points) == \
        report["loop"]["assessment"]["counts"]["points"]
    assert open(files["assess.png"], "rb").read(8) == b"\x89PNG\r\n\x1a\n"
    with service.client() as c:
        job = c.get(f"/v1/surveys/{sid}/assessment").json()
        served = c.get(job["result"]["links"]["files"]["markers.geojson"]).content
        unknown = c.get(f"/v1/jobs/{job['id']}/files/database.db")
    assert json.loads(served)["features"] == markers
    assert unknown.status_code == 404


def test_the_phone_gets_the_reacquisition_mission_in_every_format(loop):
    from ofs_mission.adapters.export import FORMATS, export_mission

    service, _, work, report = loop
    rid = report["loop"]["reacq_survey"]
    mission = Mission.from_dict(json.loads((work / "loop" / "reacquisition" / "mission.json").read_text()))
    assert {leg.kind for leg in mission.legs} == {"reacquisition"}
    phone = json.loads((work / "loop" / "reacquisition" / "sortie1.dji.json").read_text())
    assert phone["schema"] == "ofs.dji-mission/1"
    with service.client() as c:
        for fmt in FORMATS:
            reply = c.get(f"/v1/surveys/{rid}/sorties/1/mission", params={"format": fmt})
            assert reply.status_code == 200, (fmt, reply.text)
            if fmt != "kmz":  # a KMZ carries its creation time
                assert reply.content == export_mission(mission, fmt, 0), fmt
            else:
                import zipfile

                assert "wpmz/waylines.wpml" in zipfile.ZipFile(io.BytesIO(reply.content)).namelist() or \
                    reply.headers["content-type"] == "application/zip"


def test_reacquisition_frames_are_uploaded_and_registered(loop):
    service, _, _, report = loop
    rid, loop_report = report["loop"]["reacq_survey"], report["loop"]
    with service.client() as c:
        progress = c.get(f"/v1/surveys/{rid}/progress").json()
        jobs = c.get(f"/v1/surveys/{rid}/jobs", params={"kind": "register"}).json()["jobs"]
    assert progress["received_images"] == progress["planned_images"] == loop_report["reacq_images"] > 0
    assert loop_report["delivered"] == loop_report["reacq_images"]
    assert [j["params"] for j in jobs] == [{"sortie": 1}]  # started by the service when the last frame came in
    reg = loop_report["registration"]
    # most frames register: 56 of 60 measured (prior-guided 2D–3D matching; by image pairs alone 25 of 59)
    assert reg.get("accepted", 0) >= 0.6 * loop_report["reacq_images"], reg
    assert reg["accepted"] + reg["rejected"] == loop_report["reacq_images"]
    assert reg["initial_pose_max_change"] < 1e-9  # the assessed model's poses never move


def test_status_page_shows_targets_and_proposed_strips(loop):
    service, sid, _, report = loop
    with service.client() as c:
        page = c.get("/", params={"survey": sid}).text
    counts = report["loop"]["assessment"]["counts"]
    assert page.count("class='marker'") == counts["targets"]
    assert page.count("class='reacq-strip'") == counts["strips"]
    assert f"<b id='target-count'>{counts['targets']}</b>" in page
    assert page.count("predicted error ") >= counts["targets"]


@pytest.mark.skipif(shutil.which("chromium") is None, reason="Debian's chromium is not installed (make system-deps)")
def test_status_page_with_the_assessment_renders_in_headless_chromium(loop, tmp_path):
    service, sid, _, report = loop
    flags = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
             "--disable-background-networking", "--disable-component-update", "--disable-sync",
             f"--user-data-dir={tmp_path / 'profile'}"]
    url = f"{service.url}/?token={service.token}&survey={sid}"
    run = subprocess.run(["chromium", *flags, "--dump-dom", url], capture_output=True, text=True, timeout=90)
    assert run.returncode == 0, run.stderr[-2000:]
    counts = report["loop"]["assessment"]["counts"]
    assert run.stdout.count('class="marker"') == counts["targets"]
    assert run.stdout.count('class="reacq-strip"') == counts["strips"]
    errors = [float(e) for e in re.findall(r'class="marker"[^>]*data-error="([0-9.]+)"', run.stdout)]
    markers = json.loads(open(report["loop"]["files"]["markers.geojson"]).read())["features"]
    assert errors == pytest.approx([m["properties"]["predicted_error"] for m in markers], abs=1e-3)
