"""Four simulated phones upload 500 frames at once with 10 % injected failures: each stored exactly once."""

from __future__ import annotations

import hashlib
import json
import os
import sqlite3
import subprocess

import numpy as np
import pytest

from ofs_mission.appsim.placeholder import noise_jpeg, placeholder_manifest
from ofs_mission.captures import CaptureManifest, save_captures
from ofs_mission.fileio import atomic_write_bytes

pytestmark = pytest.mark.network
FRAMES = 500
PHONES = 4


def _split_captures(mission, root, frames: int, phones: int) -> list:
    """The first ``frames`` planned photos, dealt round-robin into one capture directory per phone."""
    manifest = placeholder_manifest(mission)
    records = manifest.records[:frames]
    assert len(records) == frames
    rng = np.random.default_rng(7)
    dirs = []
    for k in range(phones):
        folder = root / f"phone{k}"
        mine = records[k::phones]
        for rec in mine:
            atomic_write_bytes(folder / rec.file_name, noise_jpeg(rng, (64, 48)))
        save_captures(CaptureManifest(origin=manifest.origin, camera=manifest.camera, records=mine), folder / "captures.json")
        dirs.append(folder)
    return dirs


def test_four_phones_500_frames_10_percent_failures(fresh_service, svc, tmp_path):
    survey = svc.create_survey(fresh_service, area=svc.BLOCK_AREA, altitude_m=55)
    mission = svc.fetch_mission(fresh_service, survey["id"])
    dirs = _split_captures(mission, tmp_path, FRAMES, PHONES)
    env = {**os.environ, "OFS_TOKEN": fresh_service.token}
    procs = [subprocess.Popen([svc.OFS, "app-sim", "--server", fresh_service.url, "--survey", survey["id"],
                               "--captures", str(d), "--drop", "0.1", "--seed", str(k), "--backoff", "0.02",
                               "--no-feedback", "--json"], env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                              text=True) for k, d in enumerate(dirs)]
    reports = []
    for p in procs:
        out, err = p.communicate(timeout=120)
        assert p.returncode == 0, err[-2000:]
        reports.append(json.loads(out)["delivery"])

    print("reports", [{k: r[k] for k in ("delivered", "stored", "already_stored", "attempts", "injected", "transport_errors")} for r in reports])
    assert sum(r["delivered"] for r in reports) == FRAMES
    injected = {kind: sum(r["injected"][kind] for r in reports) for kind in ("cut", "lost-ack")}
    assert injected["cut"] > 5 and injected["lost-ack"] > 5  # ~10 % of ~550 attempts, split in two kinds
    # a lost reply hid a stored frame: its retry is answered "already stored", never stored twice
    already = sum(r["already_stored"] for r in reports)
    assert 0 < already <= injected["lost-ack"]
    assert sum(r["stored"] for r in reports) + already == FRAMES

    with fresh_service.client() as c:
        listed = c.get(f"/v1/surveys/{survey['id']}/captures").json()["captures"]
    expected = {rec.id for rec in placeholder_manifest(mission).records[:FRAMES]}
    assert len(listed) == FRAMES and {x["id"] for x in listed} == expected
    db = sqlite3.connect(fresh_service.data_dir / "ofs.db")
    total, distinct = db.execute("SELECT COUNT(*), COUNT(DISTINCT capture_id) FROM captures").fetchone()
    db.close()
    assert total == distinct == FRAMES
    frames_dir = fresh_service.data_dir / "surveys" / survey["id"] / "frames"
    files = sorted(frames_dir.iterdir())
    assert len(files) == FRAMES  # no temp file, no duplicate, no orphan
    for path in files:
        assert hashlib.sha256(path.read_bytes()).hexdigest() == path.stem
