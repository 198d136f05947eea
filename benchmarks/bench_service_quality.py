"""Uploads while a quality job runs: ``ofs serve`` must keep taking frames at ≥ 100/s during an assessment.

A quality job (``ofs assess`` in a niced child process) runs on one survey's rendered sortie while a
client uploads 640×480 JPEG frames to another survey; the same upload run without a job is the baseline.
The job is checked to be running from the first to the last upload. Run:

    .venv/bin/python benchmarks/bench_service_quality.py [--frames 400] [--capture-width 640]
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import httpx
import numpy as np
from rich.console import Console
from rich.table import Table

sys.path.insert(0, str(Path(__file__).parent))
from bench_service import AREA, TARGET_PER_S, run, start  # noqa: E402

from ofs_mission.appsim.placeholder import noise_jpeg, placeholder_manifest  # noqa: E402
from ofs_mission.mission import Mission  # noqa: E402
from ofs_mission.service.records import record_to_dict  # noqa: E402

OFS = str(Path(sys.executable).with_name("ofs"))
SETTINGS = {"altitude_m": 45, "directions": ["nadir", "N", "E"], "oblique_pitch_deg": -55,
            "front_overlap": 0.7, "side_overlap": 0.45}


def world(root: Path, client: httpx.Client, width: int) -> tuple[str, Path]:
    """A survey of a procedural block and its sortie rendered at ``width`` px (what the quality job assesses)."""
    subprocess.run([OFS, "sim", "scene", "--size", "80x80", "--seed", "7", "-o", str(root / "scene")], check=True,
                   capture_output=True)
    area = json.loads((root / "scene" / "area.geojson").read_text())
    sid = client.post("/v1/surveys", json={"area": area, "settings": SETTINGS, "name": "assessed"}).json()["id"]
    (root / "mission.json").write_text(client.get(f"/v1/surveys/{sid}/mission").text)
    subprocess.run([OFS, "sim", "capture", str(root / "mission.json"), "--scene", str(root / "scene"), "--width",
                    str(width), "--no-truth-maps", "-o", str(root / "cap")], check=True, capture_output=True)
    return sid, root / "cap"


def upload_jobs(client: httpx.Client, frames: int) -> tuple[str, list[tuple[dict, bytes]]]:
    """A second survey and ``frames`` distinct 640×480 noise JPEGs with records of its mission."""
    sid = client.post("/v1/surveys", json={"area": AREA, "settings": {"altitude_m": 50}}).json()["id"]
    mission = Mission.from_dict(client.get(f"/v1/surveys/{sid}/mission").json())
    records = [record_to_dict(r) for r in placeholder_manifest(mission, size_px=(640, 480)).records]
    records = (records * (frames // len(records) + 1))[:frames]
    rng = np.random.default_rng(0)
    return sid, [({**r, "id": f"{r['id']}-{i}", "file_name": f"f{i}.jpg"}, noise_jpeg(rng, (640, 480)))
                 for i, r in enumerate(records)]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=400)
    parser.add_argument("--capture-width", type=int, default=640)
    parser.add_argument("--model", default=None, help="Quality model (default: bundled, else a stand-in)")
    args = parser.parse_args()
    root = Path(tempfile.mkdtemp(prefix="ofs-bench-quality-"))
    model = args.model
    if model is None:
        try:
            from ofs_mission.quality.predict import bundled_model_path

            bundled_model_path()
        except Exception:  # no bundled model in this checkout: the demo's stand-in
            model = str(root / "standin.pt")
            subprocess.run([sys.executable, "examples/standin_quality_model.py", model], check=True)
    (root / "data").mkdir()
    proc, url, token = start(root / "data", *(["--quality-model", model] if model else []))
    rows: list[tuple[str, float]] = []
    try:
        with httpx.Client(base_url=url, headers={"Authorization": f"Bearer {token}"}, timeout=60) as c:
            assessed, cap = world(root, c, args.capture_width)
            env = {**os.environ, "OFS_TOKEN": token}
            subprocess.run([OFS, "app-sim", "--server", url, "--survey", assessed, "--captures", str(cap),
                            "--no-feedback", "--json"], env=env, check=True, capture_output=True)
            base_sid, jobs = upload_jobs(c, args.frames)
            rows.append(("no job", run(url, token, base_sid, jobs, 1)))
            job = c.post(f"/v1/surveys/{assessed}/jobs", json={"kind": "quality"}).json()["id"]
            while c.get(f"/v1/jobs/{job}").json()["state"] == "queued":
                time.sleep(0.2)
            time.sleep(3.0)  # into the geometry stage
            busy_sid, jobs = upload_jobs(c, args.frames)
            rate = run(url, token, busy_sid, jobs, 1)
            state = c.get(f"/v1/jobs/{job}").json()["state"]
            if state != "running":
                raise SystemExit(f"the quality job was {state} before the uploads ended: use more --frames")
            rows.append(("quality job running", rate))
            t0 = time.monotonic()
            while (done := c.get(f"/v1/jobs/{job}").json())["state"] not in ("done", "failed"):
                time.sleep(1.0)
            print(f"quality job {done['state']} {time.monotonic() - t0:.0f} s after the uploads ended"
                  + (f": {done['error']}" if done["state"] == "failed" else ""))
    finally:
        proc.send_signal(signal.SIGTERM)
        proc.wait(timeout=20)
        shutil.rmtree(root, ignore_errors=True)
    load = os.getloadavg()[0]
    table = Table(title=f"uploads of {args.frames} frames 640×480 (1 client) while ofs assess runs on "
                        f"{args.capture_width}-px frames of another survey; load average {load:.1f} on "
                        f"{os.cpu_count()} cores")
    for col in ("during", "uploads/s", "÷ target 100/s", "÷ no job"):
        table.add_column(col, justify="right")
    for label, r in rows:
        table.add_row(label, f"{r:.0f}", f"{r / TARGET_PER_S:.2f}", f"{r / rows[0][1]:.2f}")
    Console(width=130).print(table)


if __name__ == "__main__":
    main()
