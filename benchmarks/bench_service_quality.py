"""Uploads while a quality job runs: ``ofs serve`` must keep taking frames at ≥ 100/s during an assessment.

A quality job (``ofs assess`` in a niced child process) runs on one survey's rendered sortie while 1 and
then 4 clients (threads with one connection each, as the phones of a fleet) upload 640×480 JPEG frames to
other surveys; the same upload runs without a job are the baseline. The job is checked to be running from
the first to the last upload. Besides uploads/s the table gives the server process's CPU ms per upload
(all its threads, the job's child excluded): on a machine shared by other work that is the comparable
figure. Run:

    .venv/bin/python benchmarks/bench_service_quality.py [--frames 400] [--capture-width 640] [--no-wait]

Measured 2026-12-15 on the 2 shared cores (ext4, load average 15–20 from other work, so rates are set by
the CPU share the server gets), HEAD before group commit → after, two runs each, job running: 4 clients
43, 42 → 36, 55 uploads/s (server 3.1, 3.7 → 3.2, 2.4 CPU ms per upload); 1 client 45, 18 → 42, 56/s.
Interleaved A/B runs with the same niced ``ofs assess`` running (medians of 3 and 10 runs): 4 clients
63 → 92/s, 2.95 → 2.30 CPU ms; 1 client 33 → 26/s, 3.55 → 3.6 CPU ms (no change beyond the noise).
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
from bench_service import AREA, TARGET_PER_S, Rate, run, start  # noqa: E402

from ofs_mission.appsim.placeholder import noise_jpeg, placeholder_manifest  # noqa: E402
from ofs_mission.mission import Mission  # noqa: E402
from ofs_mission.service.records import record_to_dict  # noqa: E402

OFS = str(Path(sys.executable).with_name("ofs"))
CLIENTS = (1, 4)  # one phone, and a fleet of four uploading at once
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
    parser.add_argument("--model", default=None, help="Quality model (default: the bundled one)")
    parser.add_argument("--no-wait", action="store_true", help="stop once measured, not when the job is done")
    args = parser.parse_args()
    root = Path(tempfile.mkdtemp(prefix="ofs-bench-quality-"))
    model = args.model  # None: the service's bundled model
    (root / "data").mkdir()
    proc, url, token = start(root / "data", *(["--quality-model", model] if model else []))
    rows: list[tuple[str, int, Rate]] = []
    try:
        with httpx.Client(base_url=url, headers={"Authorization": f"Bearer {token}"}, timeout=60) as c:
            assessed, cap = world(root, c, args.capture_width)
            env = {**os.environ, "OFS_TOKEN": token}
            subprocess.run([OFS, "app-sim", "--server", url, "--survey", assessed, "--captures", str(cap),
                            "--no-feedback", "--json"], env=env, check=True, capture_output=True)
            for clients in CLIENTS:
                base_sid, jobs = upload_jobs(c, args.frames)
                rows.append(("no job", clients, run(url, token, base_sid, jobs, clients, proc.pid)))
            job = c.post(f"/v1/surveys/{assessed}/jobs", json={"kind": "quality"}).json()["id"]
            while c.get(f"/v1/jobs/{job}").json()["state"] == "queued":
                time.sleep(0.2)
            time.sleep(3.0)  # into the geometry stage
            for clients in CLIENTS:
                busy_sid, jobs = upload_jobs(c, args.frames)
                rate = run(url, token, busy_sid, jobs, clients, proc.pid)
                state = c.get(f"/v1/jobs/{job}").json()["state"]
                if state != "running":
                    raise SystemExit(f"the quality job was {state} before the uploads ended: use fewer --frames")
                rows.append(("quality job running", clients, rate))
            t0 = time.monotonic()
            while not args.no_wait and (done := c.get(f"/v1/jobs/{job}").json())["state"] not in ("done", "failed"):
                time.sleep(1.0)
            if not args.no_wait:
                print(f"quality job {done['state']} {time.monotonic() - t0:.0f} s after the uploads ended"
                      + (f": {done['error']}" if done["state"] == "failed" else ""))
    finally:
        proc.send_signal(signal.SIGTERM)
        proc.wait(timeout=20)
        shutil.rmtree(root, ignore_errors=True)
    load = os.getloadavg()[0]
    table = Table(title=f"uploads of {args.frames} frames 640×480 while ofs assess runs on "
                        f"{args.capture_width}-px frames of another survey; load average {load:.1f} on "
                        f"{os.cpu_count()} cores")
    for col in ("during", "clients", "uploads/s", "÷ target 100/s", "÷ no job", "server CPU ms / upload"):
        table.add_column(col, justify="right")
    alone = {clients: r.per_s for label, clients, r in rows if label == "no job"}
    for label, clients, r in rows:
        table.add_row(label, str(clients), f"{r.per_s:.0f}", f"{r.per_s / TARGET_PER_S:.2f}",
                      f"{r.per_s / alone[clients]:.2f}", f"{r.cpu_ms:.2f}")
    Console(width=130).print(table)


if __name__ == "__main__":
    main()
