"""Upload throughput of ``ofs serve``: 640×480 JPEG frames with their metadata over loopback, 1 and 4 clients.

Target (issue 7): ≥ 100 uploads/s. The phone sends one frame every ~2 s per drone, so the ratio to
the target is the headroom for a fleet. Every upload is durable (fsync of the frame, its directory
and the SQLite commit) before the 201; concurrent uploads share the directory fsync and the commit
(``ofs_mission/service/commits.py``). The server process's CPU ms per upload is the figure to compare
on a shared machine. Run:

    .venv/bin/python benchmarks/bench_service.py [--frames 400] [--size 640x480]

Interleaved A/B against HEAD before group commit (2026-12-15, ext4, 2 cores at load 15; medians of 4
runs of 200 frames): 1 client 32 → 40 uploads/s, 3.20 → 2.63 server CPU ms per upload (0.82×);
4 clients 55 → 91/s, 3.08 → 2.28 ms (0.74×). uvicorn's httptools parser instead of h11 gave a further
2.48 / 1.93 ms (not adopted: the header-timeout guard in ``server.py`` is written for h11).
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
import threading
import time
from dataclasses import dataclass
from pathlib import Path

import httpx
import numpy as np
from rich.console import Console
from rich.table import Table

from ofs_mission.appsim.client import ServiceClient
from ofs_mission.appsim.placeholder import noise_jpeg, placeholder_manifest
from ofs_mission.mission import Mission
from ofs_mission.service.records import record_to_dict

TARGET_PER_S = 100.0
AREA = {"type": "Polygon", "coordinates": [[[8.54, 47.37], [8.543, 47.37], [8.543, 47.372], [8.54, 47.372],
                                           [8.54, 47.37]]]}


def start(data: Path, *extra: str) -> tuple[subprocess.Popen, str, str]:
    """``ofs serve --port 0`` (no automatic assessments) in a subprocess; returns it with its URL and token."""
    proc = subprocess.Popen([str(Path(sys.executable).with_name("ofs")), "serve", "--data", str(data), "--port", "0",
                             "--no-auto-assess", *extra], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    for _ in range(300):
        info = data / "service.json"
        if info.exists() and json.loads(info.read_text())["pid"] == proc.pid:
            url = json.loads(info.read_text())["url"]
            try:
                httpx.get(url + "/v1/health", timeout=1)
                return proc, url, (data / "token").read_text().strip()
            except httpx.TransportError:
                pass
        time.sleep(0.1)
    proc.kill()
    raise SystemExit("the service did not start")


@dataclass(frozen=True)
class Rate:
    """One upload run: uploads per second, and the server process's CPU milliseconds per upload."""

    per_s: float
    cpu_ms: float


def cpu_s(pid: int) -> float:
    """CPU seconds (user + system, all threads) the process ``pid`` has used so far (Linux /proc)."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def run(url: str, token: str, survey: str, jobs: list[tuple[dict, bytes]], clients: int, pid: int) -> Rate:
    """Upload ``jobs`` with ``clients`` threads (one connection each, as phones of a fleet), server ``pid``."""
    shares = [jobs[k::clients] for k in range(clients)]
    failures: list[int] = []

    def worker(share: list[tuple[dict, bytes]]) -> None:
        with ServiceClient(url, token) as c:
            for meta, frame in share:
                status = c.upload(survey, meta, frame).status
                if status != 201:
                    failures.append(status)

    threads = [threading.Thread(target=worker, args=(s,)) for s in shares]
    cpu0, t0 = cpu_s(pid), time.perf_counter()
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    elapsed, cpu = time.perf_counter() - t0, cpu_s(pid) - cpu0
    if failures:
        raise SystemExit(f"{len(failures)} uploads failed: {sorted(set(failures))}")
    return Rate(len(jobs) / elapsed, 1000 * cpu / len(jobs))


def measure(root: Path, frames: int, size: tuple[int, int]) -> tuple[list[tuple[int, Rate]], float]:
    """(clients, uploads/s) for 1 and 4 clients against a fresh server with its data under ``root``."""
    proc, url, token = start(root / "data")
    try:
        with httpx.Client(base_url=url, headers={"Authorization": f"Bearer {token}"}, timeout=60) as c:
            surveys = [c.post("/v1/surveys", json={"area": AREA, "settings": {"altitude_m": 50}}).json()["id"]
                       for _ in range(2)]
            mission = Mission.from_dict(c.get(f"/v1/surveys/{surveys[0]}/mission").json())
        records = [record_to_dict(r) for r in placeholder_manifest(mission, size_px=size).records]
        records = (records * (frames // len(records) + 1))[:frames]
        records = [{**r, "id": f"{r['id']}-{i}", "file_name": f"f{i}.jpg"} for i, r in enumerate(records)]
        rng = np.random.default_rng(0)
        jobs = [(r, noise_jpeg(rng, size)) for r in records]
        mean_kib = sum(len(f) for _, f in jobs) / len(jobs) / 1024
        return [(n, run(url, token, s, jobs, n, proc.pid)) for n, s in zip((1, 4), surveys, strict=True)], mean_kib
    finally:
        proc.send_signal(signal.SIGTERM)
        proc.wait(timeout=10)


def main() -> None:
    """Upload with 1 and 4 clients to a server on disk (and on tmpfs, to show what the fsyncs cost)."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=400)
    parser.add_argument("--size", default="640x480")
    args = parser.parse_args()
    size = (int(args.size.split("x")[0]), int(args.size.split("x")[1]))
    roots = {"disk": Path(tempfile.mkdtemp(prefix="ofs-bench-"))}
    if Path("/dev/shm").is_dir():
        roots["tmpfs"] = Path(tempfile.mkdtemp(prefix="ofs-bench-", dir="/dev/shm"))
    table = Table(title=f"ofs serve uploads: {args.frames} frames {size[0]}×{size[1]} JPEG + metadata over "
                        "loopback; 201 only after fsync(frame), fsync(dir), SQLite FULL commit; load average "
                        f"{os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")
    for col in ("data on", "clients", "uploads/s", "÷ target 100/s", "ms per upload per client",
                "server CPU ms / upload", "frame KiB"):
        table.add_column(col, justify="right")
    try:
        for label, root in roots.items():
            rows, kib = measure(root, args.frames, size)
            for clients, rate in rows:
                table.add_row(label, str(clients), f"{rate.per_s:.0f}", f"{rate.per_s / TARGET_PER_S:.2f}",
                              f"{1000 * clients / rate.per_s:.1f}", f"{rate.cpu_ms:.2f}", f"{kib:.0f}")
    finally:
        for root in roots.values():
            shutil.rmtree(root, ignore_errors=True)
    Console(width=130).print(table)


if __name__ == "__main__":
    main()
