"""An upload answered 2xx is stored for good, even when a duplicate-id request sharing its bytes loses a race."""

from __future__ import annotations

import hashlib
import os
import threading
from concurrent.futures import ThreadPoolExecutor

import pytest

from ofs_mission.appsim.placeholder import placeholder_manifest

pytestmark = pytest.mark.network
ROUNDS = 200


def _frame(tag: str) -> bytes:
    """A distinct JPEG-looking frame (the service checks the magic bytes, not the picture)."""
    return b"\xff\xd8\xff\xe0" + tag.encode() + os.urandom(2000)


def test_acknowledged_frames_survive_duplicate_id_races_and_a_restart(fresh_service, svc):
    survey = svc.create_survey(fresh_service)
    sid = survey["id"]
    template = placeholder_manifest(svc.fetch_mission(fresh_service, sid)).records[0].to_dict()
    barrier = threading.Barrier(4)
    clients = [fresh_service.client() for _ in range(4)]

    def send(slot: int, capture_id: str, frame: bytes) -> tuple[str, str, int]:
        from ofs_mission.appsim.client import multipart_body

        record = {**template, "id": capture_id, "file_name": f"{capture_id}.jpg"}
        body = multipart_body("b0undary", record, frame, "image/jpeg")
        barrier.wait(timeout=30)
        reply = clients[slot].post(f"/v1/surveys/{sid}/captures", content=body,
                                   headers={"Content-Type": "multipart/form-data; boundary=b0undary"})
        return capture_id, hashlib.sha256(frame).hexdigest(), reply.status_code

    acknowledged: dict[str, str] = {}
    with ThreadPoolExecutor(4) as pool:
        for k in range(ROUNDS):
            x, y = _frame(f"X{k}"), _frame(f"Y{k}")
            jobs = [pool.submit(send, 0, f"b{k}", y), pool.submit(send, 1, f"b{k}", x),
                    pool.submit(send, 2, f"b{k}", x), pool.submit(send, 3, f"a{k}", x)]
            for capture_id, sha, status in (j.result(timeout=60) for j in jobs):
                assert status in (200, 201, 409), status
                if status in (200, 201):
                    assert acknowledged.setdefault(capture_id, sha) == sha  # one content per id ever acknowledged
    for c in clients:
        c.close()
    assert len(acknowledged) == 2 * ROUNDS
    frames = fresh_service.data_dir / "surveys" / sid / "frames"
    assert {p.stem for p in frames.iterdir()} == set(acknowledged.values())  # and no loser's file left behind

    fresh_service.stop()
    restarted = svc.start_service(fresh_service.data_dir)
    try:
        with restarted.client() as c:
            listed = {x["id"]: x for x in c.get(f"/v1/surveys/{sid}/captures").json()["captures"]}
    finally:
        restarted.stop()
    missing = sorted(set(acknowledged) - set(listed))
    assert missing == [], f"{len(missing)} acknowledged captures lost: {missing[:10]}"
    for capture_id, sha in acknowledged.items():
        assert listed[capture_id]["sha256"] == sha
        assert hashlib.sha256((frames / f"{sha}.jpg").read_bytes()).hexdigest() == sha
    log = (fresh_service.data_dir.parent / "data-serve.log").read_text()
    assert "missing_rows': 0" in log or "start-up recovery" not in log
