"""One ``ofs.captures/1`` record at the upload boundary: parse, canonicalise, hash."""

from __future__ import annotations

import hashlib
import json
from dataclasses import fields
from typing import Any

from ofs_mission.captures import CaptureRecord
from ofs_mission.errors import CaptureFormatError

_NAMES = {f.name for f in fields(CaptureRecord)} - {"extra"}
_INTS = ("width_px", "height_px", "sortie", "leg", "photo_index")


def record_from_dict(data: Any) -> CaptureRecord:
    """A validated record from its JSON object; unknown keys are kept in ``extra``."""
    if not isinstance(data, dict):
        raise CaptureFormatError(f"capture metadata must be a JSON object, got {type(data).__name__}")
    values = {k: v for k, v in data.items() if k in _NAMES}
    for name in _INTS:
        if isinstance(values.get(name), float) and values[name].is_integer():
            values[name] = int(values[name])
    try:
        return CaptureRecord(**values, extra={k: v for k, v in data.items() if k not in _NAMES})
    except TypeError as exc:
        raise CaptureFormatError(f"capture metadata: {exc}") from None


def record_to_dict(record: CaptureRecord) -> dict[str, Any]:
    """JSON-ready dict of a record, unknown keys included."""
    out = {f.name: getattr(record, f.name) for f in fields(record) if f.name != "extra"}
    return {**record.extra, **out}


def canonical_metadata(record: CaptureRecord, frame_sha256: str) -> tuple[dict[str, Any], str]:
    """The stored metadata (with the frame's hash filled in) and a hash of its canonical JSON."""
    meta = {**record_to_dict(record), "sha256": frame_sha256}
    text = json.dumps(meta, sort_keys=True, separators=(",", ":"), ensure_ascii=True)
    return meta, hashlib.sha256(text.encode()).hexdigest()
