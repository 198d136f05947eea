"""The whole loop: create survey → download DJI JSON → app-sim uploads → coverage feedback."""

from __future__ import annotations

import json
import shutil
import subprocess
import time
from dataclasses import replace
from pathlib import Path

import pytest

from ofs_mission.appsim.placeholder import write_placeholder_captures
from ofs_mission.captures import load_captures, save_captures
from ofs_mission.mission import Mission

pytestmark = pytest.mark.network


def _wait_job(service, href: str) -> dict:
    with service.client() as c:
        for _ in range(300):
            job = c.get(href).json()
            if job["state"] in ("done", "failed"):
                return job
            time.sleep(0.1)
    raise AssertionError("job did not finish")


@pytest.fixture(scope="module")
def rendered(service, svc, tmp_path_factory):
    """A survey of a procedural scene's area and its capture rendered by ``ofs sim capture`` (64×48 px)."""
    root = tmp_path_factory.mktemp("rendered")
    subprocess.run([svc.OFS, "sim", "scene", "--size", "120x100", "--seed", "3", "-o", str(root / "scene")],
                   check=True, capture_output=True, timeout=120)
    area = json.loads((root / "scene" / "area.geojson").read_text())
    survey = svc.create_survey(service, area=area)
    with service.client() as c:
        (root / "mission.json").write_text(c.get(survey["links"]["mission"]).text)
    subprocess.run([svc.OFS, "sim", "capture", str(root / "mission.json"), "--scene", str(root / "scene"),
                    "--width", "64", "--no-truth-maps", "-o", str(root / "full")],
                   check=True, capture_output=True, timeout=120)
    return survey, root


def _thinned(full: Path, out: Path, nth: int) -> int:
    """A copy of the rendered capture with only every ``nth`` photo of each strip."""
    manifest = load_captures(full)
    kept = tuple(r for r in manifest.records if (r.photo_index or 0) % nth == 0)
    out.mkdir()
    for rec in kept:
        shutil.copyfile(full / rec.file_name, out / rec.file_name)
    save_captures(replace(manifest, records=kept), out / "captures.json")
    return len(kept)


def test_whole_loop_with_a_rendered_capture(service, svc, rendered, tmp_path):
    survey, root = rendered
    with service.client() as c:
        dji = c.get(survey["links"]["sorties"][0])
    assert dji.status_code == 200 and json.loads(dji.content)["schema"].startswith("ofs.dji")
    n_full = len(load_captures(root / "full").records)
    assert n_full == survey["summary"]["image_count"]
    got = svc.app_sim(service, survey["id"], root / "full", "--drop", "0.05")
    assert got["delivery"]["delivered"] == got["delivery"]["stored"] + got["delivery"]["already_stored"] == n_full
    feedback = got["feedback"]
    assert feedback["received_images"] == n_full and feedback["unusable_records"] == []
    assert feedback["gap_count"] == 0 and feedback["reacquisition"] is None
    nadir = feedback["directions"]["nadir"]  # GNSS noise (1.5 m) moves the realised overlap a little
    assert nadir["front_overlap"]["median"] == pytest.approx(0.8, abs=0.05)
    assert nadir["side_overlap"]["median"] == pytest.approx(0.7, abs=0.05)

    thin = svc.create_survey(service, area=json.loads((root / "scene" / "area.geojson").read_text()))
    n_thin = _thinned(root / "full", tmp_path / "thin", 6)
    thin_fb = svc.app_sim(service, thin["id"], tmp_path / "thin")["feedback"]
    assert thin_fb["received_images"] == n_thin
    assert thin_fb["gap_count"] >= 1 and thin_fb["directions"]["nadir"]["gap_area_m2"] > 100
    assert thin_fb["directions"]["nadir"]["front_overlap"]["median"] == pytest.approx(1 - 6 * 0.2, abs=0.1)
    assert "nadir" in thin_fb["reacquisition"]["directions"] and thin_fb["reacquisition"]["image_count"] > 0
    with service.client() as c:  # the job's full result carries the gap polygons and a flyable mission
        job = c.post(f"/v1/surveys/{thin['id']}/jobs", json={"kind": "coverage"}).json()
    result = _wait_job(service, job["href"])["result"]
    assert result["gaps"]["features"][0]["geometry"]["type"] == "Polygon"
    suggested = Mission.from_dict(result["reacquisition"]["mission"])
    assert {leg.direction for leg in suggested.legs} <= set(result["reacquisition"]["directions"])


def test_one_sortie_progress(service, svc, tmp_path):
    survey = svc.create_survey(service, area=svc.BLOCK_AREA)
    mission = svc.fetch_mission(service, survey["id"])
    assert len(mission.sorties) >= 2
    write_placeholder_captures(mission, tmp_path / "caps")  # every sortie: --sortie must pick one
    last = len(mission.sorties) - 1
    report = svc.app_sim(service, survey["id"], tmp_path / "caps", "--sortie", str(last + 1), "--no-feedback",
                         "--format", "plan")
    assert report["feedback"] is None
    assert report["delivery"]["delivered"] == mission.sorties[last].image_count
    with service.client() as c:
        progress = c.get(f"/v1/surveys/{survey['id']}/progress").json()
    by_index = {s["index"]: s for s in progress["sorties"]}
    assert by_index[last]["fraction"] == 1.0 and by_index[last]["legs_complete"] == by_index[last]["legs_total"]
    assert all(by_index[i]["received_images"] == 0 for i in range(last))
    assert [s["number"] for s in progress["sorties"]] == [s["index"] + 1 for s in progress["sorties"]]
    with service.client() as c:  # the status page counts sorties from 1, as the pilot does
        page = c.get("/", params={"survey": survey["id"]}).text
    n = len(mission.sorties)
    row = f"<tr><td>{n}</td><td>{mission.sorties[last].image_count} / {mission.sorties[last].image_count}</td>"
    assert row in page and "<tr><td>0</td>" not in page


def test_realtime_paces_uploads_by_the_capture_timestamps(service, svc, tmp_path):
    from ofs_mission.appsim.placeholder import placeholder_manifest
    from ofs_mission.appsim.simulate import SimSettings, run_app_sim

    survey = svc.create_survey(service)
    mission = svc.fetch_mission(service, survey["id"])
    manifest = write_placeholder_captures(mission, tmp_path / "all")
    first = manifest.records[:3]
    paced = tuple(replace(r, timestamp_s=1_800_000_000.0 + 0.25 * i) for i, r in enumerate(first))
    save_captures(replace(placeholder_manifest(mission), records=paced), tmp_path / "all" / "captures.json")
    t0 = time.monotonic()
    report = run_app_sim(service.url, service.token, survey["id"], tmp_path / "all", SimSettings(realtime=True))
    assert report.delivered == 3 and time.monotonic() - t0 >= 0.5  # two gaps of 0.25 s were waited out


def test_cli_errors_are_one_line(service, svc, tmp_path):
    import os
    import socket

    busy = socket.socket()
    busy.bind(("127.0.0.1", 0))
    busy.listen(1)
    run = subprocess.run([svc.OFS, "serve", "--data", str(tmp_path / "d"), "--port", str(busy.getsockname()[1])],
                         capture_output=True, text=True, timeout=60)
    busy.close()
    assert run.returncode == 2 and run.stderr.strip().startswith("error: cannot listen on 127.0.0.1:")
    assert not (tmp_path / "d").exists()
    survey = svc.create_survey(service)
    write_placeholder_captures(svc.fetch_mission(service, survey["id"]), tmp_path / "caps", sortie=0)
    env = {**os.environ, "OFS_TOKEN": "not-the-token"}
    run = subprocess.run([svc.OFS, "app-sim", "--server", service.url, "--survey", survey["id"], "--captures",
                          str(tmp_path / "caps")], env=env, capture_output=True, text=True, timeout=60)
    assert run.returncode == 2 and run.stderr.strip().splitlines() == [
        f"error: /v1/surveys/{survey['id']}: the service refused the token (401)"]
