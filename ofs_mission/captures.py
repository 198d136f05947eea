"""The capture manifest ``ofs.captures/1``: what the phone app (or the simulator) uploads with the images.

One record per image: file name, time, the drone's noisy GPS fix and barometric relative altitude,
heading, gimbal angles, and the camera model with its pinhole intrinsics in pixels of *that* image.
Altitudes: ``alt_m`` is GPS altitude above mean sea level; ``alt_rel_m`` is height above the origin
(home, take-off point). Every type keeps unknown keys (``extra``) so files round-trip without loss:
``CaptureManifest.from_dict(m.to_dict()).to_dict() == m.to_dict()``.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field, fields
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np

from ofs_mission.errors import CaptureFormatError
from ofs_mission.fileio import strict_json_dumps
from ofs_mission.geo.frame import LocalFrame

SCHEMA = "ofs.captures/1"
SCHEMA_PATH = Path(__file__).with_name("schema") / "captures-1.json"
DEFAULT_FILE_NAME = "captures.json"


def iso_from_timestamp(timestamp_s: float) -> str:
    """UNIX seconds → ISO 8601 UTC with milliseconds, e.g. ``2026-12-13T10:41:11.250Z``."""
    moment = datetime.fromtimestamp(timestamp_s, tz=UTC)
    return moment.strftime("%Y-%m-%dT%H:%M:%S.") + f"{moment.microsecond // 1000:03d}Z"


@dataclass(frozen=True, kw_only=True)
class CaptureOrigin:
    """Home / scene anchor: ``alt_rel_m`` of every record is relative to ``alt_amsl_m`` here."""

    lat_deg: float
    lon_deg: float
    alt_amsl_m: float = 0.0
    extra: dict[str, Any] = field(default_factory=dict, compare=False)

    def __post_init__(self) -> None:
        _check_lat_lon("origin", self.lat_deg, self.lon_deg)
        _check_finite("origin", alt_amsl_m=self.alt_amsl_m)

    def frame(self) -> LocalFrame:
        """The local east/north metric frame centred on this origin."""
        return LocalFrame(origin_lat_deg=self.lat_deg, origin_lon_deg=self.lon_deg)


@dataclass(frozen=True, kw_only=True)
class CaptureCamera:
    """The camera of the upload: model name and pinhole intrinsics (pixels) of the stored images."""

    model: str
    width_px: int
    height_px: int
    fx_px: float
    fy_px: float
    cx_px: float
    cy_px: float
    extra: dict[str, Any] = field(default_factory=dict, compare=False)

    def __post_init__(self) -> None:
        _check_intrinsics("camera", self.model, self.width_px, self.height_px,
                          self.fx_px, self.fy_px, self.cx_px, self.cy_px)

    def matrix(self) -> np.ndarray:
        """3×3 intrinsic matrix K (pixel centres at integer + 0.5 when cx = width / 2)."""
        return _k(self.fx_px, self.fy_px, self.cx_px, self.cy_px)

    def record_fields(self) -> dict[str, Any]:
        """The camera keys every record repeats (records are flat): ``CaptureRecord(..., **cam.record_fields())``."""
        return {"camera_model": self.model, "width_px": self.width_px, "height_px": self.height_px,
                "fx_px": self.fx_px, "fy_px": self.fy_px, "cx_px": self.cx_px, "cy_px": self.cy_px}


@dataclass(frozen=True, kw_only=True)
class CaptureRecord:
    """One image as the drone reported it (poses are measurements, not truth)."""

    id: str
    file_name: str
    timestamp_s: float  # UNIX seconds, UTC
    sortie: int
    leg: int
    lat_deg: float  # GPS, noisy
    lon_deg: float
    alt_m: float  # GPS altitude AMSL, noisy
    alt_rel_m: float  # barometric height above the origin
    heading_deg: float  # drone heading, clockwise from north
    gimbal_pitch_deg: float  # −90 = nadir
    gimbal_yaw_deg: float  # absolute gimbal yaw, clockwise from north
    camera_model: str
    width_px: int
    height_px: int
    fx_px: float
    fy_px: float
    cx_px: float
    cy_px: float
    time_iso: str = ""  # filled from timestamp_s when empty
    photo_index: int | None = None  # index into the mission leg's planned photos, when known
    sha256: str | None = None
    extra: dict[str, Any] = field(default_factory=dict, compare=False)

    def __post_init__(self) -> None:
        where = f"capture {self.id!r}"
        if not isinstance(self.id, str) or not self.id:
            raise CaptureFormatError(f"capture id must be a non-empty string, got {self.id!r}")
        if not isinstance(self.file_name, str) or not self.file_name or "/" in self.file_name \
                or "\\" in self.file_name or self.file_name in (".", ".."):
            raise CaptureFormatError(f"{where}: file_name must be a plain file name, got {self.file_name!r}")
        _check_lat_lon(where, self.lat_deg, self.lon_deg)
        _check_finite(where, timestamp_s=self.timestamp_s, alt_m=self.alt_m, alt_rel_m=self.alt_rel_m,
                      heading_deg=self.heading_deg, gimbal_pitch_deg=self.gimbal_pitch_deg,
                      gimbal_yaw_deg=self.gimbal_yaw_deg)
        _check_intrinsics(where, self.camera_model, self.width_px, self.height_px,
                          self.fx_px, self.fy_px, self.cx_px, self.cy_px)
        for name in ("sortie", "leg"):
            if not isinstance(getattr(self, name), int) or getattr(self, name) < 0:
                raise CaptureFormatError(f"{where}: {name} must be an integer ≥ 0")
        if self.sha256 is not None and (len(self.sha256) != 64 or not _is_hex(self.sha256)):
            raise CaptureFormatError(f"{where}: sha256 must be 64 hex digits")
        if not self.time_iso:
            object.__setattr__(self, "time_iso", iso_from_timestamp(self.timestamp_s))

    def matrix(self) -> np.ndarray:
        """3×3 intrinsic matrix K of this image."""
        return _k(self.fx_px, self.fy_px, self.cx_px, self.cy_px)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict of this record, unknown keys read earlier included."""
        return _plain(self)

    @classmethod
    def from_dict(cls, data: Any, where: str = "capture record") -> CaptureRecord:
        """Parse and validate one record (unknown keys into ``extra``); problems are one ``CaptureFormatError``."""
        return _build(cls, data, where)

    def position_local(self, frame: LocalFrame) -> np.ndarray:
        """(x east, y north, z = alt_rel_m) of the reported position in ``frame``."""
        x, y = frame.to_local(self.lon_deg, self.lat_deg)
        return np.array([float(x), float(y), self.alt_rel_m])


@dataclass(frozen=True, kw_only=True)
class CaptureManifest:
    """All images of one upload (one or more sorties of one mission)."""

    origin: CaptureOrigin
    camera: CaptureCamera
    records: tuple[CaptureRecord, ...]
    mission: str = ""  # name of the mission flown, when known
    extra: dict[str, Any] = field(default_factory=dict, compare=False)

    def __post_init__(self) -> None:
        seen: set[str] = set()
        for rec in self.records:
            if rec.file_name in seen:
                raise CaptureFormatError(f"file name {rec.file_name!r} appears twice in the manifest")
            seen.add(rec.file_name)

    @property
    def schema(self) -> str:
        """Always ``ofs.captures/1``."""
        return SCHEMA

    def frame(self) -> LocalFrame:
        """The local frame of the origin (x east, y north metres)."""
        return self.origin.frame()

    def by_file_name(self) -> dict[str, CaptureRecord]:
        """Records keyed by image file name."""
        return {r.file_name: r for r in self.records}

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict; unknown keys read earlier are written back."""
        return {
            **self.extra,
            "schema": SCHEMA,
            "mission": self.mission,
            "origin": _plain(self.origin),
            "camera": _plain(self.camera),
            "records": [r.to_dict() for r in self.records],
        }

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> CaptureManifest:
        """Parse and validate; any problem is one ``CaptureFormatError`` line."""
        if not isinstance(data, dict) or data.get("schema") != SCHEMA:
            found = data.get("schema") if isinstance(data, dict) else type(data).__name__
            raise CaptureFormatError(f"not an {SCHEMA} capture manifest (schema: {found!r})")
        known = {"schema", "mission", "origin", "camera", "records"}
        try:
            records = data["records"]
            if not isinstance(records, list):
                raise CaptureFormatError("'records' must be a list")
            return cls(
                origin=_build(CaptureOrigin, data["origin"], "origin"),
                camera=_build(CaptureCamera, data["camera"], "camera"),
                records=tuple(CaptureRecord.from_dict(r, f"record {i}") for i, r in enumerate(records)),
                mission=str(data.get("mission", "")),
                extra={k: v for k, v in data.items() if k not in known},
            )
        except KeyError as exc:
            raise CaptureFormatError(f"malformed {SCHEMA} manifest: missing {exc}") from None


def save_captures(manifest: CaptureManifest, path: str | Path) -> None:
    """Write the manifest JSON atomically (temp file + rename)."""
    from ofs_mission.fileio import atomic_write_text

    atomic_write_text(Path(path), strict_json_dumps(manifest.to_dict(), indent=1) + "\n")


def load_captures(path: str | Path) -> CaptureManifest:
    """Read a manifest file, or ``captures.json`` inside a directory; errors are one readable line."""
    path = Path(path)
    if path.is_dir():
        path = path / DEFAULT_FILE_NAME
    from ofs_mission.fileio import read_json

    return CaptureManifest.from_dict(read_json(path, CaptureFormatError, "capture manifest"))


def _build(cls: type, data: Any, where: str) -> Any:
    """Dataclass from a dict: known fields by name, unknown keys into ``extra``."""
    if not isinstance(data, dict):
        raise CaptureFormatError(f"{where}: expected an object, got {type(data).__name__}")
    names = {f.name for f in fields(cls)} - {"extra"}
    values = {k: v for k, v in data.items() if k in names}
    for name in ("width_px", "height_px", "sortie", "leg", "photo_index"):
        if isinstance(values.get(name), float) and values[name].is_integer():
            values[name] = int(values[name])
    if "extra" in {f.name for f in fields(cls)}:
        values["extra"] = {k: v for k, v in data.items() if k not in names}
    try:
        return cls(**values)
    except TypeError as exc:
        raise CaptureFormatError(f"{where}: {exc}") from None


def _plain(obj: Any) -> dict[str, Any]:
    out = {f.name: getattr(obj, f.name) for f in fields(obj) if f.name != "extra"}
    return {**getattr(obj, "extra", {}), **out}


def _k(fx: float, fy: float, cx: float, cy: float) -> np.ndarray:
    return np.array([[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]])


def _is_hex(text: str) -> bool:
    return all(c in "0123456789abcdefABCDEF" for c in text)


def _check_lat_lon(where: str, lat: Any, lon: Any) -> None:
    _check_finite(where, lat_deg=lat, lon_deg=lon)
    if not (-90.0 <= lat <= 90.0 and -180.0 <= lon <= 180.0):
        raise CaptureFormatError(f"{where}: lat/lon out of range ({lat}, {lon})")


def _check_finite(where: str, **values: Any) -> None:
    for name, value in values.items():
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            raise CaptureFormatError(f"{where}: {name} must be a finite number, got {value!r}")


def _check_intrinsics(where: str, model: Any, width: Any, height: Any,
                      fx: Any, fy: Any, cx: Any, cy: Any) -> None:
    if not isinstance(model, str) or not model:
        raise CaptureFormatError(f"{where}: camera model must be a non-empty string")
    for name, value in (("width_px", width), ("height_px", height)):
        if isinstance(value, bool) or not isinstance(value, int) or value <= 0:
            raise CaptureFormatError(f"{where}: {name} must be a positive integer, got {value!r}")
    _check_finite(where, fx_px=fx, fy_px=fy, cx_px=cx, cy_px=cy)
    if fx <= 0 or fy <= 0:
        raise CaptureFormatError(f"{where}: focal lengths must be positive, got fx={fx}, fy={fy}")


def capture_tag(directory: str | Path) -> str:
    """The image-name prefix ``ofs recon register`` files a capture directory under (without the ``/``)."""
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", Path(directory).resolve().name) or "new"
