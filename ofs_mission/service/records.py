"""One ``ofs.captures/1`` record at the upload boundary: parse, canonicalise, hash."""

from __future__ import annotations

import hashlib
import json
from typing import Any

from ofs_mission.captures import CaptureRecord


def record_from_dict(data: Any) -> CaptureRecord:
    """A validated record from its JSON object; unknown keys are kept in ``extra``."""
    return CaptureRecord.from_dict(data, "capture metadata")


def record_to_dict(record: CaptureRecord) -> dict[str, Any]:
    """JSON-ready dict of a record, unknown keys included."""
    return record.to_dict()


def canonical_metadata(record: CaptureRecord, frame_sha256: str) -> tuple[dict[str, Any], str]:
    """The stored metadata (with the frame's hash filled in) and a hash of its canonical JSON."""
    meta = {**record_to_dict(record), "sha256": frame_sha256}
    text = json.dumps(meta, sort_keys=True, separators=(",", ":"), ensure_ascii=True)
    return meta, hashlib.sha256(text.encode()).hexdigest()
