"""``ofs.regions/1``: regions as JSON (round-trips, unknown keys kept) and a PLY of their centres.

The PLY is binary little-endian with x y z, nx ny nz, red green blue (a colour per region, e.g. by
predicted error), radius, point_count and confidence (mean); open3d and CloudCompare read it.
"""

from __future__ import annotations

import json
from dataclasses import fields
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np

from ofs_mission.fileio import atomic_write_bytes, atomic_write_text, read_json, strict_json_dumps
from ofs_mission.ply import ply_bytes
from ofs_mission.quality.errors import QualityError
from ofs_mission.quality.regions import ConfidenceStats, Region, RegionSet

SCHEMA = "ofs.regions/1"
SCHEMA_PATH = Path(__file__).with_name("schema") / "regions-1.json"
_REGION_KEYS = {f.name for f in fields(Region)} - {"extra"}
PLY_DTYPE = np.dtype([("x", "<f8"), ("y", "<f8"), ("z", "<f8"), ("nx", "<f4"), ("ny", "<f4"), ("nz", "<f4"),
                      ("red", "u1"), ("green", "u1"), ("blue", "u1"), ("radius", "<f4"), ("point_count", "<i4"),
                      ("confidence", "<f4")])


def region_to_dict(region: Region) -> dict[str, Any]:
    """JSON-ready dict of one region (unknown keys read earlier included)."""
    out = {k: getattr(region, k) for k in _REGION_KEYS if k != "confidence"}
    out["confidence"] = {f.name: getattr(region.confidence, f.name) for f in fields(ConfidenceStats)}
    for key in ("centre_m", "normal", "eigenvalues_m2", "merged_ids"):
        out[key] = list(out[key])
    return {**region.extra, **out}


def region_from_dict(data: dict[str, Any]) -> Region:
    """Inverse of ``region_to_dict`` (call on schema-valid data)."""
    values = {k: data[k] for k in _REGION_KEYS if k in data}
    values["confidence"] = ConfidenceStats(**{f.name: float(data["confidence"][f.name])
                                              for f in fields(ConfidenceStats)})
    for key in ("centre_m", "normal", "eigenvalues_m2"):
        values[key] = tuple(float(v) for v in data[key])
    values["merged_ids"] = tuple(data.get("merged_ids", ()))
    return Region(**values, extra={k: v for k, v in data.items() if k not in _REGION_KEYS})


def to_dict(regions: RegionSet, **extra: Any) -> dict[str, Any]:
    """The whole ``ofs.regions/1`` document."""
    return {**extra, "schema": SCHEMA, "regions": [region_to_dict(r) for r in regions.regions]}


def from_dict(data: Any) -> RegionSet:
    """Validate against the schema and parse; any problem is one ``QualityError`` line."""
    import jsonschema

    if not isinstance(data, dict) or data.get("schema") != SCHEMA:
        found = data.get("schema") if isinstance(data, dict) else type(data).__name__
        raise QualityError(f"not an {SCHEMA} regions file (schema: {found!r})")
    try:
        jsonschema.validate(data, _schema())
    except jsonschema.ValidationError as exc:
        where = "/".join(str(p) for p in exc.absolute_path) or "top level"
        raise QualityError(f"malformed {SCHEMA} file at {where}: {exc.message}") from None
    regions = tuple(region_from_dict(r) for r in data["regions"])
    ids = [r.id for r in regions]
    if len(set(ids)) != len(ids):
        dup = next(i for i in ids if ids.count(i) > 1)
        raise QualityError(f"malformed {SCHEMA} file: region id {dup!r} appears twice")
    return RegionSet(regions)


@lru_cache(maxsize=1)
def _schema() -> dict[str, Any]:
    return json.loads(SCHEMA_PATH.read_text(encoding="utf-8"))


def save_regions(regions: RegionSet, path: str | Path, **extra: Any) -> None:
    """Write ``regions.json`` atomically (temp file + rename; refuses NaN)."""
    atomic_write_text(Path(path), strict_json_dumps(to_dict(regions, **extra), indent=1) + "\n")


def load_regions(path: str | Path) -> RegionSet:
    """Read and validate a regions file."""
    return from_dict(read_json(Path(path), QualityError, "regions file"))


def write_centres_ply(path: str | Path, regions: RegionSet, colours: np.ndarray | None = None) -> None:
    """Binary PLY of the region centres, written atomically; ``colours`` (N, 3) uint8, grey when omitted."""
    n = len(regions)
    data = np.zeros(n, PLY_DTYPE)
    centres, normals = regions.centres(), regions.normals()
    for k, name in enumerate("xyz"):
        data[name] = centres[:, k]
        data["n" + name] = normals[:, k]
    rgb = np.full((n, 3), 160, np.uint8) if colours is None else np.asarray(colours, np.uint8).reshape(n, 3)
    for k, name in enumerate(("red", "green", "blue")):
        data[name] = rgb[:, k]
    data["radius"] = regions.radii()
    data["point_count"] = [r.point_count for r in regions.regions]
    data["confidence"] = [r.confidence.mean for r in regions.regions]
    atomic_write_bytes(Path(path), ply_bytes(data, f"{SCHEMA} centres, local ENU metres"))
