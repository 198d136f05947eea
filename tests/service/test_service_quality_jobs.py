"""The quality job kind: parameters checked at submission, one heavy job at a time, and a job killed with
the service (SIGKILL) takes its child process with it and is marked failed with the reason at restart."""

from __future__ import annotations

import json
import os
import subprocess
import time
from pathlib import Path

import pytest

pytestmark = pytest.mark.network
SETTINGS = {"altitude_m": 45, "directions": ["nadir", "N", "E"], "oblique_pitch_deg": -55,
            "front_overlap": 0.7, "side_overlap": 0.45}


def _children(pid: int) -> list[int]:
    out = subprocess.run(["ps", "-o", "pid=", "--ppid", str(pid)], capture_output=True, text=True).stdout
    return [int(p) for p in out.split()]


def _cmdline(pid: int) -> str:
    try:
        return Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").decode()
    except OSError:
        return ""


@pytest.fixture
def uploaded(tiny_field_world, tiny_quality_model, tmp_path, svc):
    """A service holding the small world's whole sortie (no automatic jobs), and its survey id."""
    _, scene, mission_file, cap = tiny_field_world
    (tmp_path / "data").mkdir()
    service = svc.start_service(tmp_path / "data", 0, "--quality-model", str(tiny_quality_model))
    area = json.loads((scene / "area.geojson").read_text())
    with service.client() as c:
        sid = c.post("/v1/surveys", json={"area": area, "settings": SETTINGS}).json()["id"]
        planned = c.get(f"/v1/surveys/{sid}/mission").json()
    assert planned["legs"] == json.loads(mission_file.read_text())["legs"]  # the world's sortie is this plan's
    svc.app_sim(service, sid, cap, "--no-feedback")
    yield service, sid
    service.stop()


def test_quality_parameters_are_checked_when_submitted(service, svc):
    sid = svc.create_survey(service)["id"]
    with service.client() as c:
        bad = c.post(f"/v1/surveys/{sid}/jobs", json={"kind": "quality", "params": {"max_images": 0}})
        unknown = c.post(f"/v1/surveys/{sid}/jobs", json={"kind": "quality", "params": {"model": "/etc/passwd"}})
        kinds = c.get("/v1/job-kinds").json()["kinds"]
    assert bad.status_code == 422 and "max_images must be a number in [1, 10000]" in bad.json()["detail"]
    assert unknown.status_code == 422 and "unknown quality job parameter(s) model" in unknown.json()["detail"]
    assert {"coverage", "quality", "register"} <= set(kinds)


def test_a_quality_job_without_frames_fails_with_the_reason(service, svc):
    sid = svc.create_survey(service)["id"]
    with service.client() as c:
        job = c.post(f"/v1/surveys/{sid}/jobs", json={"kind": "quality"}).json()
        for _ in range(100):
            state = c.get(job["href"]).json()
            if state["state"] in ("done", "failed"):
                break
            time.sleep(0.1)
    assert state["state"] == "failed" and state["error"] == "no frame has arrived for this survey yet"


def test_jobs_run_one_at_a_time_and_a_killed_one_is_failed_at_restart(uploaded, svc):
    service, sid = uploaded
    with service.client() as c:
        first = c.post(f"/v1/surveys/{sid}/jobs", json={"kind": "quality", "params": {"max_images": 20}}).json()
        second = c.post(f"/v1/surveys/{sid}/jobs", json={"kind": "quality"}).json()
        for _ in range(300):
            if c.get(first["href"]).json()["state"] == "running":
                break
            time.sleep(0.1)
        assert c.get(second["href"]).json()["state"] == "queued"  # waits for the first
        coverage = c.post(f"/v1/surveys/{sid}/jobs", json={"kind": "coverage"}).json()
        for _ in range(200):  # the fast answer does not queue behind the heavy job
            if c.get(coverage["href"]).json()["state"] == "done":
                break
            time.sleep(0.1)
        assert c.get(coverage["href"]).json()["state"] == "done"
        assert c.get(first["href"]).json()["state"] == "running"
    child = [p for p in _children(service.proc.pid) if " assess " in _cmdline(p)]
    assert len(child) == 1 and os.getpriority(os.PRIO_PROCESS, child[0]) >= 10  # niced
    io_class = subprocess.run(["ionice", "-p", str(child[0])], capture_output=True, text=True).stdout.strip()
    assert io_class == "idle"  # and its disk writes yield to the uploads'
    service.kill()  # SIGKILL: no shutdown hook runs
    for _ in range(100):
        if not Path(f"/proc/{child[0]}").exists() or "assess" not in _cmdline(child[0]):
            break
        time.sleep(0.1)
    assert "assess" not in _cmdline(child[0])  # the kernel killed the orphaned assessment
    again = svc.start_service(service.data_dir, 0)
    try:
        with again.client() as c:
            states = [c.get(f"/v1/jobs/{j['id']}").json() for j in (first, second)]
        assert [(s["state"], s["error"]) for s in states] == [("failed", "interrupted by a restart")] * 2
    finally:
        again.stop()
