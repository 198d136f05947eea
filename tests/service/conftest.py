"""A real ``ofs serve`` in a subprocess on loopback, an httpx client, and small planned missions."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import httpx
import pytest

OFS = str(Path(sys.executable).with_name("ofs"))
# 100 m × 85 m at 60 m with mini4pro: ~250 photos in 1-2 sorties; plans in well under a second.
SMALL_AREA = {"type": "Polygon", "coordinates": [[[8.5400, 47.3700], [8.5413, 47.3700], [8.5413, 47.37077],
                                                  [8.5400, 47.37077], [8.5400, 47.3700]]]}
BLOCK_AREA = {"type": "Polygon", "coordinates": [[[8.54, 47.37], [8.542, 47.37], [8.542, 47.3715],
                                                  [8.54, 47.3715], [8.54, 47.37]]]}


@dataclass
class Service:
    """One server process and what a client needs to talk to it."""

    data_dir: Path
    proc: subprocess.Popen
    url: str
    token: str
    port: int

    def client(self, token: str | None = None) -> httpx.Client:
        """A client with the service's token, another one, or none at all (``token=""``)."""
        token = self.token if token is None else token
        return httpx.Client(base_url=self.url, timeout=30.0,
                            headers={"Authorization": f"Bearer {token}"} if token else {})

    def stop(self) -> None:
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            try:
                self.proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(timeout=5)

    def kill(self) -> None:
        self.proc.send_signal(signal.SIGKILL)
        self.proc.wait(timeout=5)


def start_service(data_dir: Path, port: int = 0, *extra: str) -> Service:
    """Start ``ofs serve`` and wait until it answers its health check."""
    info = data_dir / "service.json"
    info.unlink(missing_ok=True)
    log = open(data_dir.parent / f"{data_dir.name}-serve.log", "ab")  # noqa: SIM115 - closed with the process
    if "--auto-assess" not in extra:  # heavy jobs only where a test asks for them
        extra = ("--no-auto-assess", *extra)
    proc = subprocess.Popen([OFS, "serve", "--data", str(data_dir), "--port", str(port), *extra],
                            stdout=log, stderr=subprocess.STDOUT)
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            raise RuntimeError(f"ofs serve exited with {proc.returncode}: "
                               f"{(data_dir.parent / f'{data_dir.name}-serve.log').read_text()[-2000:]}")
        if info.exists():
            meta = json.loads(info.read_text())
            if meta["pid"] == proc.pid:
                try:
                    if httpx.get(meta["url"] + "/v1/health", timeout=2).status_code == 200:
                        token = (data_dir / "token").read_text().strip()
                        return Service(data_dir, proc, meta["url"], token, meta["port"])
                except httpx.TransportError:
                    pass
        time.sleep(0.1)
    proc.kill()
    raise RuntimeError("ofs serve did not come up within 30 s")


@pytest.fixture(scope="module")
def service(tmp_path_factory: pytest.TempPathFactory):
    """A server shared by the tests of one module (uploads limited to 1 MiB)."""
    data = tmp_path_factory.mktemp("svc") / "data"
    data.mkdir()
    svc = start_service(data, 0, "--max-upload-mb", "1")
    yield svc
    svc.stop()


@pytest.fixture
def fresh_service(tmp_path: Path):
    """A server of its own for one test."""
    data = tmp_path / "data"
    data.mkdir()
    svc = start_service(data)
    yield svc
    svc.stop()


def create_survey(svc: Service, area: dict | None = None, **settings: object) -> dict:
    """POST a survey (60 m, mini4pro by default) and return the service's answer."""
    body = {"area": area or SMALL_AREA, "camera": "mini4pro", "settings": {"altitude_m": 60, **settings},
            "name": "test-block"}
    with svc.client() as c:
        reply = c.post("/v1/surveys", json=body)
    assert reply.status_code == 201, reply.text
    return reply.json()


def fetch_mission(svc: Service, survey_id: str):  # type: ignore[no-untyped-def]
    from ofs_mission.mission import Mission

    with svc.client() as c:
        return Mission.from_dict(c.get(f"/v1/surveys/{survey_id}/mission").json())


def app_sim(svc: Service, survey_id: str, captures: Path, *args: str, timeout: float = 120) -> dict:
    """Run ``ofs app-sim --json`` to completion and return its report."""
    env = {**os.environ, "OFS_TOKEN": svc.token}
    out = subprocess.run([OFS, "app-sim", "--server", svc.url, "--survey", survey_id, "--captures", str(captures),
                          "--json", "--backoff", "0.02", *args], env=env, capture_output=True, text=True,
                         timeout=timeout)
    assert out.returncode == 0, out.stderr[-3000:]
    return json.loads(out.stdout)


@pytest.fixture(scope="session")
def svc():
    """The helpers above, as a fixture (test modules cannot import a conftest under importlib mode)."""
    import types

    return types.SimpleNamespace(start_service=start_service, create_survey=create_survey,
                                 fetch_mission=fetch_mission, app_sim=app_sim, OFS=OFS, SMALL_AREA=SMALL_AREA,
                                 BLOCK_AREA=BLOCK_AREA)
