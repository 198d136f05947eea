"""Durability: SIGKILL the server mid-stream and restart it; kill a writer at each step of a store."""

from __future__ import annotations

import hashlib
import os
import subprocess
import sys
import textwrap
import time

import pytest

from ofs_mission.appsim.placeholder import write_placeholder_captures
from ofs_mission.service.storage import Store

pytestmark = pytest.mark.network


def _assert_whole(service, survey_id: str) -> list[dict]:
    """Every listed capture has its complete frame on disk (hash and size match)."""
    with service.client() as c:
        listed = c.get(f"/v1/surveys/{survey_id}/captures").json()["captures"]
    frames = service.data_dir / "surveys" / survey_id / "frames"
    for item in listed:
        data = (frames / f"{item['sha256']}.jpg").read_bytes()
        assert len(data) == item["size_bytes"] and hashlib.sha256(data).hexdigest() == item["sha256"]
    assert len({x["id"] for x in listed}) == len(listed)
    return listed


def test_sigkill_mid_stream_then_restart_completes_the_set(fresh_service, svc, tmp_path):
    survey = svc.create_survey(fresh_service)
    sid = survey["id"]
    mission = svc.fetch_mission(fresh_service, sid)
    manifest = write_placeholder_captures(mission, tmp_path / "caps")
    sim = subprocess.Popen([svc.OFS, "app-sim", "--server", fresh_service.url, "--survey", sid, "--captures",
                            str(tmp_path / "caps"), "--backoff", "0.05", "--max-attempts", "40", "--no-feedback",
                            "--json"], env={**os.environ, "OFS_TOKEN": fresh_service.token},
                           stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    with fresh_service.client() as c:
        for _ in range(600):
            if c.get(f"/v1/surveys/{sid}/progress").json()["received_images"] >= 60:
                break
            time.sleep(0.02)
    fresh_service.kill()  # SIGKILL while the phone keeps uploading
    assert sim.poll() is None, "the simulator finished before the kill"
    frames = fresh_service.data_dir / "surveys" / sid / "frames"
    (frames / ".leftover.tmp").write_bytes(b"half a frame")  # what a kill inside a write leaves
    (frames / ("ab" * 32 + ".jpg")).write_bytes(b"\xff\xd8\xff orphan")  # killed after rename, before commit
    stray = fresh_service.data_dir / "surveys" / "0123456789ab"  # killed before a survey row was committed
    stray.mkdir()
    (stray / "mission.json").write_text("{}")

    restarted = svc.start_service(fresh_service.data_dir, fresh_service.port)
    try:
        before = _assert_whole(restarted, sid)
        assert len(before) >= 60
        log = (fresh_service.data_dir.parent / "data-serve.log").read_text()
        assert log.count("listening on") == 2 and log.split("listening on")[2].count(restarted.token) == 0
        assert not (frames / ".leftover.tmp").exists() and not (frames / ("ab" * 32 + ".jpg")).exists()
        assert not stray.exists()
        out, err = sim.communicate(timeout=120)
        assert sim.returncode == 0, err[-2000:]
        after = _assert_whole(restarted, sid)
        assert {x["id"] for x in after} == {r.id for r in manifest.records}
        assert len(list(frames.iterdir())) == len(manifest.records)
    finally:
        restarted.stop()
        if sim.poll() is None:
            sim.kill()


CRASHER = textwrap.dedent("""
    import os, sys, hashlib
    from pathlib import Path
    import ofs_mission.service.storage as storage
    point, data_dir, survey_id = sys.argv[1], Path(sys.argv[2]), sys.argv[3]
    real_replace = os.replace
    if point == "during-write":
        def dying_fsync(fd):
            os._exit(9)
        os.fsync = dying_fsync  # the os module is shared: this reaches the store's writer
    elif point == "before-commit":
        def dying_replace(a, b):
            real_replace(a, b)
            os._exit(9)
        os.replace = dying_replace
    store = storage.Store(data_dir)
    data = b"\\xff\\xd8\\xff" + os.urandom(5000)
    store.add_capture(survey_id, "c1", 0, 0, hashlib.sha256(data).hexdigest(), "m", {}, data, "image/jpeg", ".jpg")
    print("committed")
""")


@pytest.mark.parametrize("point", ["during-write", "before-commit", "after-commit"])
def test_a_killed_writer_leaves_no_capture_or_a_whole_one(tmp_path, point):
    store = Store(tmp_path)
    sid = store.add_survey("x", {"schema": "none"}, {})
    store.close()
    run = subprocess.run([sys.executable, "-c", CRASHER, point, str(tmp_path), sid], capture_output=True, text=True,
                         timeout=60)
    assert (run.returncode == 9) == (point != "after-commit"), run.stderr
    store = Store(tmp_path)
    counts = store.recover()
    captures = store.list_captures(sid)
    files = list((tmp_path / "surveys" / sid / "frames").iterdir())
    if point == "after-commit":
        assert len(captures) == 1 and [f.name for f in files] == [captures[0].stored_name]
    else:
        assert captures == [] and files == []
        assert counts["temp_files" if point == "during-write" else "orphan_files"] == 1
    store.close()


def test_jobs_cut_short_by_a_restart_are_marked_failed(tmp_path):
    store = Store(tmp_path)
    sid = store.add_survey("x", {"schema": "none"}, {})
    queued, running = store.add_job(sid, "coverage", {}), store.add_job(sid, "coverage", {})
    store.set_job(running, "running")
    store.close()
    store = Store(tmp_path)
    assert store.recover()["interrupted_jobs"] == 2
    for job in (queued, running):
        assert store.get_job(job)["state"] == "failed" and "restart" in store.get_job(job)["error"]
    store.close()
