"""Capture routes: upload one frame with its ``ofs.captures/1`` record while flying, and list them.

An upload is idempotent by capture id and content: the same frame and metadata again → 200 and
nothing duplicated; the same id with anything different → 409. The multipart body is parsed here
(not by FastAPI) so a wrong content type is 415 rather than a validation error.
"""

from __future__ import annotations

import hashlib
import json
import logging
from typing import Any

from fastapi import APIRouter, HTTPException, Request
from fastapi.concurrency import run_in_threadpool
from fastapi.responses import JSONResponse
from starlette.datastructures import UploadFile
from starlette.requests import ClientDisconnect

from ofs_mission.errors import CaptureFormatError
from ofs_mission.service.app import state_of
from ofs_mission.service.config import IMAGE_MAGIC, IMAGE_TYPES
from ofs_mission.service.records import canonical_metadata, record_from_dict
from ofs_mission.service.storage import CAPTURE_ID

log = logging.getLogger(__name__)
router = APIRouter(tags=["captures"])
EARLIEST_TIMESTAMP_S = 946_684_800.0  # 2000-01-01T00:00:00Z
LATEST_TIMESTAMP_S = 4_102_444_800.0  # 2100-01-01T00:00:00Z
MAX_IMAGE_SIDE_PX = 100_000
UPLOAD_DOC = {"requestBody": {"required": True, "content": {"multipart/form-data": {"schema": {
    "type": "object", "required": ["metadata", "frame"],
    "properties": {"metadata": {"type": "string", "description": "one ofs.captures/1 record as JSON"},
                   "frame": {"type": "string", "format": "binary", "description": "image/jpeg or image/png"}}}}}}}


@router.post("/surveys/{survey_id}/captures", openapi_extra=UPLOAD_DOC,
             responses={200: {"description": "already stored, same content"}, 201: {"description": "stored"},
                        409: {"description": "same id, different content"}, 413: {}, 415: {}, 422: {}})
async def upload_capture(survey_id: str, request: Request) -> JSONResponse:
    """Store one frame and its record durably (temp file, fsync, rename, then the row)."""
    state = state_of(request)
    mission = state.cached_mission(survey_id) or await run_in_threadpool(state.mission, survey_id)
    ctype = request.headers.get("content-type", "")
    if not ctype.lower().startswith("multipart/form-data"):
        raise HTTPException(415, f"upload must be multipart/form-data, got {ctype or 'no content type'!r}")
    try:
        form = await request.form(max_files=1, max_fields=4, max_part_size=state.config.max_metadata_bytes)
    except ClientDisconnect:  # the link dropped mid-body: nothing was written, the phone will retry
        log.info("upload to %s: client disconnected before the body was complete", survey_id)
        return JSONResponse({"detail": "client disconnected"}, status_code=400)
    try:
        metadata_text, frame = form.get("metadata"), form.get("frame")
        if not isinstance(frame, UploadFile):
            raise HTTPException(422, "the upload needs a 'frame' file part")
        if isinstance(metadata_text, UploadFile):
            metadata_text = (await metadata_text.read()).decode("utf-8", errors="replace")
        if not metadata_text:
            raise HTTPException(422, "the upload needs a 'metadata' part (one ofs.captures/1 record)")
        content_type = (frame.content_type or "").split(";")[0].strip().lower()
        data = await frame.read()
    finally:
        await form.close()
    return await run_in_threadpool(_store, state, survey_id, mission, metadata_text, content_type, data)


def _store(state: Any, survey_id: str, mission: Any, metadata_text: str, content_type: str,
           data: bytes) -> JSONResponse:
    """Check, hash and durably store one upload, then start the job its sortie's last frame calls for.

    One thread-pool call for all of it: the checks are cheap, hashing releases the GIL, the store waits
    for its batch's fsyncs.
    """
    record = _record(metadata_text, mission)
    _check_image(content_type, data)
    sha = hashlib.sha256(data).hexdigest()
    if record.sha256 is not None and record.sha256.lower() != sha:
        raise HTTPException(422, f"capture {record.id!r}: sha256 in the metadata does not match the frame "
                                 "(damaged in transit?)")
    meta, meta_hash = canonical_metadata(record, sha)
    stored, created = state.store.add_capture(survey_id, record.id, record.sortie, record.leg, sha, meta_hash,
                                              meta, data, content_type, IMAGE_TYPES[content_type])
    if created:
        state.auto_jobs.on_capture(survey_id, mission, record.sortie, record.leg, record.photo_index)
        return JSONResponse({"status": "stored", "capture": stored.to_dict()}, status_code=201)
    if stored.sha256 == sha and stored.meta_hash == meta_hash:
        return JSONResponse({"status": "already stored", "capture": stored.to_dict()}, status_code=200)
    raise HTTPException(409, f"capture {record.id!r} already exists with different content")


@router.get("/surveys/{survey_id}/captures")
def list_captures(survey_id: str, request: Request, sortie: int | None = None) -> dict[str, Any]:
    """The committed captures in arrival order (optionally of one sortie)."""
    state = state_of(request)
    state.mission(survey_id)
    captures = [c.to_dict() for c in state.store.list_captures(survey_id) if sortie is None or c.sortie == sortie]
    return {"count": len(captures), "captures": captures}


def _record(text: str | Any, mission: Any) -> Any:
    try:
        data = json.loads(text)
    except (ValueError, TypeError, RecursionError) as exc:  # also too deep, or an integer of 5000 digits
        raise HTTPException(422, f"metadata is not valid JSON ({str(exc)[:200]})") from None
    if isinstance(data, dict) and not (isinstance(data.get("id"), str) and CAPTURE_ID.match(data["id"])):
        raise HTTPException(422, "capture id must be 1-128 letters, digits, '.', '_' or '-', starting with a "
                                 f"letter or digit; got {data.get('id')!r:.80}")
    if isinstance(data, dict):
        _check_plausible(data)
    try:
        record = record_from_dict(data)
    except CaptureFormatError as exc:
        raise HTTPException(422, str(exc)) from None
    if not 0 <= record.leg < len(mission.legs):
        raise HTTPException(422, f"capture {record.id!r}: leg {record.leg} is not in this survey's mission")
    if not 0 <= record.sortie < len(mission.sorties):
        raise HTTPException(422, f"capture {record.id!r}: sortie {record.sortie} is not in this survey's mission")
    return record


def _check_plausible(data: dict[str, Any]) -> None:
    """Bounds the record format leaves open but a phone never sends (a year-3e12 clock, a 1e30-pixel frame)."""
    where = f"capture {data.get('id')!r}"
    stamp = data.get("timestamp_s")
    if isinstance(stamp, (int, float)) and not isinstance(stamp, bool) and not (
            EARLIEST_TIMESTAMP_S <= stamp <= LATEST_TIMESTAMP_S):
        raise HTTPException(422, f"{where}: timestamp_s = {stamp!r} is not a UNIX time between 2000 and 2100")
    for name in ("width_px", "height_px"):
        size = data.get(name)
        if isinstance(size, int) and size > MAX_IMAGE_SIDE_PX:
            raise HTTPException(422, f"{where}: {name} = {size} is over {MAX_IMAGE_SIDE_PX} px")


def _check_image(content_type: str, data: bytes) -> None:
    if content_type not in IMAGE_TYPES:
        raise HTTPException(415, f"frame must be {' or '.join(IMAGE_TYPES)}, got {content_type or 'none'!r}")
    if not data:
        raise HTTPException(422, "the frame is empty")
    if not data.startswith(IMAGE_MAGIC[content_type]):
        raise HTTPException(415, f"the frame's bytes are not {content_type}")
