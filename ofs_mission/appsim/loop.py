"""The field loop after a sortie, as the phone and the pilot live it: ask the workstation for its assessment,
download the reacquisition mission, fly it (``ofs sim capture`` in the synthetic world), upload those frames
and wait until the workstation has registered them into the model.
"""

from __future__ import annotations

import subprocess
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ofs_mission.appsim.client import ServiceClient
from ofs_mission.errors import ServiceError
from ofs_mission.fileio import atomic_write_bytes

Say = Callable[[str], None]
PICTURES = ("assess.png", "markers.geojson", "points.ply", "reacq.png")


@dataclass
class LoopReport:
    """What each step of the loop produced."""

    assessment: dict[str, Any] = field(default_factory=dict)
    reacq_survey: str = ""
    reacq_images: int = 0
    delivered: int = 0
    registration: dict[str, Any] = field(default_factory=dict)
    files: dict[str, str] = field(default_factory=dict)
    seconds: dict[str, float] = field(default_factory=dict)


def wait_for_job(client: ServiceClient, survey_id: str, kind: str, since: float, timeout_s: float,
                 params: dict[str, Any] | None = None) -> dict[str, Any]:
    """The newest ``kind`` job of the survey created after ``since`` (one the service started itself when
    the sortie's last frame arrived), else a new one; waits until it is done and returns it."""
    jobs = [j for j in client.get_json(f"/v1/surveys/{survey_id}/jobs?kind={kind}")["jobs"]
            if j["created_at"] >= since - 1.0 and j["state"] != "failed"]
    job_id = jobs[-1]["id"] if jobs else client.post_json(f"/v1/surveys/{survey_id}/jobs",
                                                          {"kind": kind, "params": params or {}})["id"]
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        job = client.get_json(f"/v1/jobs/{job_id}")
        if job["state"] == "done":
            return job  # type: ignore[no-any-return]
        if job["state"] == "failed":
            raise ServiceError(f"{kind} job {job_id} failed: {job['error']}")
        time.sleep(0.5)
    raise ServiceError(f"{kind} job {job_id} did not finish within {timeout_s:g} s")


def assess_and_download(client: ServiceClient, survey_id: str, since: float, out: Path, timeout_s: float,
                        report: LoopReport, say: Say) -> Path:
    """Wait for the sortie's assessment, save its pictures and the reacquisition mission; the mission path."""
    t = time.monotonic()
    job = wait_for_job(client, survey_id, "quality", since, timeout_s)
    report.seconds["assessment"] = round(time.monotonic() - t, 1)
    result = job["result"]
    report.assessment = {k: result[k] for k in ("counts", "reacquisition", "timings_s") if k in result}
    c = result["counts"]
    say(f"assessment ({job['id']}): {c['frames_arrived']} frames, {c['images_registered']} registered, "
        f"{c['regions']} regions → {c['targets']} targets → {c['strips']} strips, {c['reacq_images']} images")
    for name in PICTURES:
        atomic_write_bytes(out / name, client.get_bytes(result["links"]["files"][name]))
        report.files[name] = str(out / name)
    rid = report.reacq_survey = result["reacquisition_survey"]
    mission_path = out / "reacquisition" / "mission.json"
    atomic_write_bytes(mission_path, client.get_bytes(f"/v1/surveys/{rid}/mission"))
    for k, link in enumerate(result["links"]["sorties"]):  # what the phone flies: ofs.dji-mission/1
        data = client.get_bytes(link)
        if b'"ofs.dji-mission/1"' not in data:
            raise ServiceError(f"{link}: not an ofs.dji-mission/1 document")
        atomic_write_bytes(out / "reacquisition" / f"sortie{k + 1}.dji.json", data)
    report.files["reacquisition"] = str(mission_path)
    say(f"downloaded the reacquisition mission (survey {rid}): {mission_path}")
    return mission_path


def fly_reacquisition(mission_path: Path, scene_dir: Path, width_px: int, out: Path, say: Say) -> Path:
    """``ofs sim capture`` of the reacquisition mission in the synthetic world, at the survey's image width."""
    captures = out / "reacquisition" / "captures"
    args = [sys.executable, "-m", "ofs_mission.cli", "sim", "capture", str(mission_path), "--scene", str(scene_dir),
            "--width", str(width_px), "--no-truth-maps", "--seed", "1", "--force", "-o", str(captures)]
    done = subprocess.run(args, capture_output=True, text=True)
    if done.returncode != 0:
        raise ServiceError(f"ofs sim capture: {done.stderr.strip().splitlines()[-1] if done.stderr else 'failed'}")
    say(f"flew it in the synthetic world: {done.stdout.strip().splitlines()[-1]}")
    return captures


def wait_for_registration(client: ServiceClient, rid: str, since: float, timeout_s: float, report: LoopReport,
                          say: Say) -> None:
    """The register job of the reacquisition survey (started when its last frame arrived)."""
    t = time.monotonic()
    try:
        job = wait_for_job(client, rid, "register", since, timeout_s)
    except ServiceError as exc:
        report.registration = {"error": str(exc)}
        say(f"registration: {exc}")
        return
    report.seconds["registration"] = round(time.monotonic() - t, 1)
    r = job["result"]
    report.registration = {k: r.get(k) for k in ("accepted", "rejected", "initial_pose_max_change")}
    say(f"registered into the model: {r['accepted']} new image(s) accepted, {r['rejected']} rejected "
        f"(initial poses moved by {r['initial_pose_max_change']:.1e} at most)")
