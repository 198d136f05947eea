"""The service's data is private: ofs.db, its WAL, frames, missions and folders are 0600/0700; no token in logs."""

from __future__ import annotations

import hashlib
import os
import stat
from pathlib import Path

import pytest

pytestmark = pytest.mark.network


def _modes(root: Path) -> dict[str, int]:
    found = {".": stat.S_IMODE(root.stat().st_mode)}
    for path in root.rglob("*"):
        found[str(path.relative_to(root))] = stat.S_IMODE(path.stat().st_mode)
    return found


def _upload_one(service, svc, survey_id: str) -> None:
    from ofs_mission.appsim.client import multipart_body
    from ofs_mission.appsim.placeholder import placeholder_manifest

    record = placeholder_manifest(svc.fetch_mission(service, survey_id)).records[0].to_dict()
    frame = b"\xff\xd8\xff\xe0" + os.urandom(500)
    with service.client() as c:
        reply = c.post(f"/v1/surveys/{survey_id}/captures", content=multipart_body("bb", record, frame, "image/jpeg"),
                       headers={"Content-Type": "multipart/form-data; boundary=bb"})
    assert reply.status_code == 201, reply.text
    assert reply.json()["capture"]["sha256"] == hashlib.sha256(frame).hexdigest()


def test_every_file_and_folder_of_the_data_dir_is_private(tmp_path, svc):
    data = tmp_path / "data"  # created by ofs serve itself, under the default umask (022)
    service = svc.start_service(data)
    try:
        sid = svc.create_survey(service)["id"]
        _upload_one(service, svc, sid)
        modes = _modes(data)
    finally:
        service.stop()
    for name in ("ofs.db", "ofs.db-wal", "ofs.db-shm", "token", "service.json", f"surveys/{sid}/mission.json"):
        assert name in modes, sorted(modes)
    assert any(name.startswith(f"surveys/{sid}/frames/") for name in modes)
    loose = {name: oct(mode) for name, mode in modes.items()
             if mode != (0o700 if (data / name).is_dir() else 0o600)}
    assert loose == {}, loose


def test_a_data_dir_left_readable_by_an_older_version_is_tightened(tmp_path, svc):
    data = tmp_path / "data"
    service = svc.start_service(data)
    sid = svc.create_survey(service)["id"]
    service.stop()
    for path in [data, *data.rglob("*")]:
        path.chmod(0o755 if path.is_dir() else 0o644)
    restarted = svc.start_service(data)
    try:
        with restarted.client() as c:
            assert c.get(f"/v1/surveys/{sid}").status_code == 200
        modes = _modes(data)
    finally:
        restarted.stop()
    for name in ("ofs.db", "ofs.db-wal", "token", f"surveys/{sid}/mission.json"):
        assert modes[name] == 0o600, name
    for folder in (".", "surveys", f"surveys/{sid}", f"surveys/{sid}/frames"):
        assert modes[folder] == 0o700, folder


def test_the_token_is_not_copied_into_a_redirected_log(tmp_path, svc):
    data = tmp_path / "data"
    service = svc.start_service(data)  # stdout and stderr go to a file, as in `make demo`
    service.stop()
    log = (tmp_path / "data-serve.log").read_text()
    assert "listening on" in log and f"token: in {data / 'token'}" in log
    assert service.token not in log
