"""``run_app_sim``: behave like the phone for one survey.

Download the mission (the whole ``ofs.mission/1`` and the sortie in the app's format), then upload
each frame in flight order with its ``ofs.captures/1`` record, retrying with exponential backoff and
jitter on dropped connections and server errors, and report what was delivered.
"""

from __future__ import annotations

import logging
import random
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from functools import partial
from pathlib import Path
from typing import Any

import httpx

from ofs_mission.appsim.client import InjectedDrop, ServiceClient
from ofs_mission.captures import CaptureManifest, CaptureRecord, load_captures
from ofs_mission.errors import CaptureFormatError, ServiceError

log = logging.getLogger(__name__)
RETRY_STATUS = {408, 425, 429, 500, 502, 503, 504}
CONTENT_TYPES = {".jpg": "image/jpeg", ".jpeg": "image/jpeg", ".png": "image/png"}


@dataclass(frozen=True, kw_only=True)
class SimSettings:
    """How the simulated phone behaves."""

    sortie: int | None = None  # None = every sortie in the capture set
    realtime: bool = False  # wait the capture timestamps' gaps between uploads
    drop: float = 0.0  # probability that an upload attempt fails on purpose
    seed: int = 0
    backoff_s: float = 0.25  # first retry delay; doubles each attempt
    backoff_max_s: float = 4.0
    max_attempts: int = 12
    mission_format: str = "dji-json"


@dataclass
class DeliveryReport:
    """What the simulator delivered, and what it took."""

    survey: str
    frames: int = 0
    stored: int = 0  # 201
    already_stored: int = 0  # 200: an earlier attempt had landed
    conflicts: int = 0  # 409
    rejected: list[dict[str, Any]] = field(default_factory=list)  # other 4xx
    failed: list[str] = field(default_factory=list)  # gave up after max_attempts
    attempts: int = 0
    injected: dict[str, int] = field(default_factory=lambda: {"cut": 0, "lost-ack": 0})
    transport_errors: int = 0
    server_errors: int = 0
    mission_bytes: int = 0
    elapsed_s: float = 0.0

    @property
    def delivered(self) -> int:
        """Frames the server confirmed, new or already stored."""
        return self.stored + self.already_stored

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready report."""
        return {**asdict(self), "delivered": self.delivered}


def flight_order(records: tuple[CaptureRecord, ...], sortie: int | None) -> list[CaptureRecord]:
    """The records of ``sortie`` (or all) in the order they were shot."""
    chosen = [r for r in records if sortie is None or r.sortie == sortie]
    return sorted(chosen, key=lambda r: (r.timestamp_s, r.sortie, r.leg, r.photo_index or 0, r.id))


def run_app_sim(server: str, token: str, survey_id: str, captures_dir: Path, settings: SimSettings,
                progress: Callable[[int], None] | None = None,
                manifest: CaptureManifest | None = None) -> DeliveryReport:
    """Download the mission, upload every frame of the chosen sortie, return the delivery report.

    ``manifest`` is ``captures_dir``'s ``captures.json`` when the caller has already read it.
    """
    manifest = load_captures(captures_dir) if manifest is None else manifest
    records = flight_order(manifest.records, settings.sortie)
    if not records:
        raise CaptureFormatError(f"{captures_dir}: no capture of sortie {(settings.sortie or 0) + 1} in the manifest")
    rng = random.Random(settings.seed)
    report = DeliveryReport(survey=survey_id, frames=len(records))
    start = time.monotonic()
    with ServiceClient(server, token) as client:
        report.mission_bytes = _download(client, survey_id, settings, {r.sortie for r in records})
        previous_t = records[0].timestamp_s
        for rec in records:
            if settings.realtime:
                time.sleep(max(0.0, rec.timestamp_s - previous_t))
            previous_t = rec.timestamp_s
            _deliver(client, survey_id, rec, Path(captures_dir), settings, rng, report)
            if progress:
                progress(1)
    report.elapsed_s = round(time.monotonic() - start, 3)
    return report


def check_access(server: str, token: str, survey_id: str, settings: SimSettings) -> dict[str, Any]:
    """The survey as the service describes it; a wrong token or survey id is one ``ServiceError`` line."""
    with ServiceClient(server, token) as client:
        return _with_retries(lambda: client.get_json(f"/v1/surveys/{survey_id}"), settings)  # type: ignore[no-any-return]


def _download(client: ServiceClient, survey_id: str, settings: SimSettings, sorties: set[int]) -> int:
    """Fetch the full mission and each flown sortie in the app's format (as the phone does before take-off)."""
    size = len(_with_retries(partial(client.get_bytes, f"/v1/surveys/{survey_id}/mission"), settings))
    for s in sorted(sorties):
        path = f"/v1/surveys/{survey_id}/sorties/{s + 1}/mission?format={settings.mission_format}"  # from 1
        size += len(_with_retries(partial(client.get_bytes, path), settings))
    return size


def _with_retries(call: Callable[[], Any], settings: SimSettings) -> Any:
    for attempt in range(settings.max_attempts):
        try:
            return call()
        except httpx.TransportError as exc:
            log.info("retrying after %s", exc)
            time.sleep(_delay(settings, attempt, random))
    raise ServiceError(f"the service did not answer after {settings.max_attempts} attempts")


def _deliver(client: ServiceClient, survey_id: str, rec: CaptureRecord, folder: Path, settings: SimSettings,
             rng: random.Random, report: DeliveryReport) -> None:
    """Upload one frame until the server confirms it (201/200), refuses it (4xx) or attempts run out."""
    from ofs_mission.service.records import record_to_dict

    path = folder / rec.file_name
    try:
        frame = path.read_bytes()
    except FileNotFoundError:
        report.rejected.append({"id": rec.id, "status": 0, "detail": f"{path}: no such image"})
        return
    content_type = CONTENT_TYPES.get(path.suffix.lower(), "application/octet-stream")
    meta = record_to_dict(rec)
    for attempt in range(settings.max_attempts):
        report.attempts += 1
        drop = rng.choice(("cut", "lost-ack")) if rng.random() < settings.drop else None
        try:
            reply = client.upload(survey_id, meta, frame, content_type, drop=drop)
        except InjectedDrop:
            report.injected[drop or "cut"] += 1
        except httpx.TransportError as exc:
            report.transport_errors += 1
            log.info("%s: %s; retrying", rec.id, exc)
        else:
            if reply.status == 401:
                raise ServiceError("the service refused the token (401)")
            if reply.status in (200, 201):
                report.stored += reply.status == 201
                report.already_stored += reply.status == 200
                return
            if reply.status == 409:
                report.conflicts += 1
                return
            if reply.status not in RETRY_STATUS:
                report.rejected.append({"id": rec.id, "status": reply.status, "detail": reply.detail})
                return
            report.server_errors += 1
        time.sleep(_delay(settings, attempt, rng))
    report.failed.append(rec.id)


def _delay(settings: SimSettings, attempt: int, rng: Any) -> float:
    """Exponential backoff with full jitter in [½, 1] of the step."""
    step = min(settings.backoff_max_s, settings.backoff_s * 2 ** attempt)
    return step * (0.5 + 0.5 * rng.random())


def request_feedback(server: str, token: str, survey_id: str, kind: str = "coverage",
                     timeout_s: float = 120.0) -> dict[str, Any]:
    """Start an assessment job and wait for its result (the workstation's answer to the phone)."""
    with ServiceClient(server, token) as client:
        job = client.post_json(f"/v1/surveys/{survey_id}/jobs", {"kind": kind, "params": {}})
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            state = client.get_json(job["href"])
            if state["state"] in ("done", "failed"):
                if state["state"] == "failed":
                    raise ServiceError(f"{kind} job {job['id']} failed: {state['error']}")
                return state["result"]  # type: ignore[no-any-return]
            time.sleep(0.2)
    raise ServiceError(f"{kind} job {job['id']} did not finish within {timeout_s:g} s")
