"""The targets file ``ofs.targets/1``: predicted low-quality regions, in metres east/north/up of an origin.

The quality module writes it; the reacquisition planner reads it. Every type keeps unknown keys so a
file round-trips without loss: ``TargetSet.from_dict(t.to_dict()).to_dict() == t.to_dict()``.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np

from ofs_mission.errors import TargetsFormatError
from ofs_mission.fileio import atomic_write_text, read_json, strict_json_dumps
from ofs_mission.geo.frame import LocalFrame

SCHEMA = "ofs.targets/1"
SCHEMA_PATH = Path(__file__).parents[1] / "schema" / "targets-1.json"


@dataclass(frozen=True, kw_only=True)
class TargetOrigin:
    """The ENU origin; its altitude is taken as home's ground (``up`` = height above home)."""

    lat_deg: float
    lon_deg: float
    alt_m: float = 0.0

    def frame(self) -> LocalFrame:
        """Local east/north frame centred on the origin."""
        return LocalFrame(origin_lat_deg=self.lat_deg, origin_lon_deg=self.lon_deg)


@dataclass(frozen=True, kw_only=True)
class Region:
    """One predicted low-quality surface region (``error`` in [0, 1], larger = worse)."""

    id: str | int
    chunk: str | int
    enu_m: tuple[float, float, float]
    normal: tuple[float, float, float]
    radius_m: float
    error: float
    confidence: float | None = None
    extra: dict[str, Any] = field(default_factory=dict, compare=False)

    def __post_init__(self) -> None:
        if not all(math.isfinite(v) for v in (*self.enu_m, *self.normal, self.radius_m, self.error)):
            raise TargetsFormatError(f"region {self.id!r}: non-finite number")
        if math.hypot(*self.normal) < 1e-9:
            raise TargetsFormatError(f"region {self.id!r}: normal is zero")
        if not (0.0 <= self.error <= 1.0) or self.radius_m <= 0:
            raise TargetsFormatError(f"region {self.id!r}: error must be in [0, 1] and radius > 0")

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict, unknown keys kept."""
        out: dict[str, Any] = {**self.extra, "id": self.id, "chunk": self.chunk, "enu_m": list(self.enu_m),
                               "normal": list(self.normal), "radius_m": self.radius_m, "error": self.error}
        if self.confidence is not None:
            out["confidence"] = self.confidence
        return out


@dataclass(frozen=True, kw_only=True)
class TargetSet:
    """An origin and its regions."""

    origin: TargetOrigin
    regions: tuple[Region, ...]
    extra: dict[str, Any] = field(default_factory=dict, compare=False)

    def arrays(self) -> dict[str, np.ndarray]:
        """Positions (N,3), unit normals (N,3), radii, errors and confidences (1 when absent) as arrays."""
        return region_arrays(self.regions)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict, unknown keys kept."""
        o = self.origin
        return {**self.extra, "schema": SCHEMA,
                "origin": {"lat_deg": o.lat_deg, "lon_deg": o.lon_deg, "alt_m": o.alt_m},
                "regions": [r.to_dict() for r in self.regions]}

    @classmethod
    def from_dict(cls, data: Any, *, validate: bool = True) -> TargetSet:
        """Validate against the JSON schema, then build; any problem is one ``TargetsFormatError`` line.
        ``validate=False`` skips the schema for a document this process built itself (not one read from disk)."""
        if validate:
            _validate(data)
        known = {"id", "chunk", "enu_m", "normal", "radius_m", "error", "confidence"}
        regions = tuple(
            Region(id=r["id"], chunk=r["chunk"], enu_m=vec3(r["enu_m"]),
                   normal=vec3(r["normal"]), radius_m=float(r["radius_m"]),
                   error=float(r["error"]), confidence=None if r.get("confidence") is None else float(r["confidence"]),
                   extra={k: v for k, v in r.items() if k not in known})
            for r in data["regions"]
        )
        o = data["origin"]
        origin = TargetOrigin(lat_deg=float(o["lat_deg"]), lon_deg=float(o["lon_deg"]), alt_m=float(o["alt_m"]))
        extra = {k: v for k, v in data.items() if k not in ("schema", "origin", "regions")}
        return cls(origin=origin, regions=regions, extra=extra)


def vec3(values: Any) -> tuple[float, float, float]:
    """Three floats from any length-3 sequence."""
    return float(values[0]), float(values[1]), float(values[2])


def region_arrays(regions: tuple[Region, ...] | list[Region]) -> dict[str, np.ndarray]:
    """Column arrays of ``regions`` (normals normalised; confidence 1.0 where missing)."""
    pos = np.array([r.enu_m for r in regions], dtype=float).reshape(-1, 3)
    nrm = np.array([r.normal for r in regions], dtype=float).reshape(-1, 3)
    nrm = nrm / np.maximum(np.linalg.norm(nrm, axis=1, keepdims=True), 1e-12)
    return {
        "pos": pos, "normal": nrm,
        "radius": np.array([r.radius_m for r in regions], dtype=float),
        "error": np.array([r.error for r in regions], dtype=float),
        "confidence": np.array([1.0 if r.confidence is None else r.confidence for r in regions], dtype=float),
    }


def save_targets(targets: TargetSet, path: str | Path) -> None:
    """Write the targets JSON atomically."""
    atomic_write_text(Path(path), strict_json_dumps(targets.to_dict(), indent=1) + "\n")


def load_targets(path: str | Path) -> TargetSet:
    """Read and validate a targets file; errors are one readable line."""
    return TargetSet.from_dict(read_json(Path(path), TargetsFormatError, "targets file"))


@lru_cache(maxsize=1)
def _validator() -> Any:
    """The schema validator, built once per process (``from_dict`` runs on every load)."""
    import jsonschema

    return jsonschema.Draft202012Validator(json.loads(SCHEMA_PATH.read_text(encoding="utf-8")))


def _validate(data: Any) -> None:
    import jsonschema

    if not isinstance(data, dict) or data.get("schema") != SCHEMA:
        found = data.get("schema") if isinstance(data, dict) else type(data).__name__
        raise TargetsFormatError(f"not an {SCHEMA} targets file (schema: {found!r})")
    error = jsonschema.exceptions.best_match(_validator().iter_errors(data))
    if error is not None:
        where = "/".join(str(p) for p in error.absolute_path) or "top level"
        raise TargetsFormatError(f"malformed {SCHEMA} file at {where}: {error.message}")
