"""Load and validate the survey area from GeoJSON; holes are no-fly holes.

Every check raises ``InvalidAreaError`` with one line that tells the operator what to fix and where,
because a wrong polygon is the commonest way to fly the wrong block.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import shapely
from shapely.geometry import MultiPolygon, Polygon, mapping, shape
from shapely.validation import explain_validity

from ofs_mission.errors import InvalidAreaError
from ofs_mission.fileio import read_json
from ofs_mission.geo.frame import LocalFrame

DEFAULT_MAX_AREA_KM2 = 5.0
OUTLIER_DISTANCE_KM = 50.0
_WGS84_CRS_NAMES = re.compile(r"(CRS84|EPSG:{1,2}4326|EPSG::?4326|WGS ?84)$", re.IGNORECASE)


@dataclass(frozen=True)
class SurveyArea:
    """The validated area in WGS84 and in its local metric frame (x east, y north, metres)."""

    geometry_wgs84: Polygon | MultiPolygon
    polygon_local: Polygon | MultiPolygon
    frame: LocalFrame

    @property
    def area_m2(self) -> float:
        return float(self.polygon_local.area)

    @property
    def holes_local(self) -> list[Polygon]:
        """No-fly holes (interior rings) as polygons in the local frame."""
        return [Polygon(ring) for poly in _polygons(self.polygon_local) for ring in poly.interiors]

    def to_geojson(self) -> dict[str, Any]:
        """GeoJSON geometry with JSON-native lists, so it round-trips through a file unchanged."""
        return json_lists(dict(mapping(self.geometry_wgs84)))


def load_area(source: str | Path | dict, max_area_km2: float = DEFAULT_MAX_AREA_KM2) -> SurveyArea:
    """Read a GeoJSON file path or already-parsed dict and return the validated survey area."""
    data = _read_geojson(source) if not isinstance(source, dict) else source
    geometry = _geometry_from_geojson(data)
    _check_coordinates(geometry)
    _check_validity(geometry)
    centre = geometry.centroid
    frame = LocalFrame(origin_lat_deg=round(centre.y, 9), origin_lon_deg=round(centre.x, 9))
    local = shapely.transform(geometry, frame.to_local_array)
    area_km2 = local.area / 1e6
    if area_km2 > max_area_km2:
        raise InvalidAreaError(
            f"area is {area_km2:.2f} km², larger than the {max_area_km2:g} km² limit "
            "(split it, or raise the limit with --max-area-km2)"
        )
    if local.area < 1.0:
        raise InvalidAreaError(f"area is only {local.area:.2f} m² — is this the right polygon?")
    return SurveyArea(geometry_wgs84=geometry, polygon_local=local, frame=frame)


def _read_geojson(path: str | Path) -> dict:
    return read_json(Path(path), InvalidAreaError, "file")


def _geometry_from_geojson(data: Any) -> Polygon | MultiPolygon:
    if not isinstance(data, dict) or "type" not in data:
        raise InvalidAreaError("not a GeoJSON object (no 'type' member)")
    _check_crs(data)
    kind = data["type"]
    if kind == "FeatureCollection":
        parts = [_geometry_from_geojson(f) for f in data.get("features") or []]
        if not parts:
            raise InvalidAreaError("empty geometry: the FeatureCollection has no features")
        polys = [p for part in parts for p in _polygons(part)]
        return polys[0] if len(polys) == 1 else MultiPolygon(polys)
    if kind == "Feature":
        if not data.get("geometry"):
            raise InvalidAreaError("empty geometry: the Feature has no geometry")
        return _geometry_from_geojson(data["geometry"])
    if kind not in ("Polygon", "MultiPolygon"):
        raise InvalidAreaError(f"unsupported geometry type {kind!r}: the survey area must be a (Multi)Polygon")
    coords = data.get("coordinates")
    if not coords or not any(coords):
        raise InvalidAreaError(f"empty geometry: the {kind} has no coordinates")
    try:
        geometry = shape(data)
    except (ValueError, TypeError, IndexError, AttributeError) as exc:
        raise InvalidAreaError(f"malformed {kind} coordinates ({exc})") from None
    if geometry.is_empty:
        raise InvalidAreaError(f"empty geometry: the {kind} has no area")
    return geometry


def _check_crs(data: dict) -> None:
    crs = data.get("crs")
    if not crs:
        return
    name = str((crs.get("properties") or {}).get("name", "")) if isinstance(crs, dict) else str(crs)
    if not _WGS84_CRS_NAMES.search(name):
        raise InvalidAreaError(
            f"the GeoJSON 'crs' is {name or crs!r}; only WGS84 lon/lat (EPSG:4326 / CRS84) is accepted — "
            "reproject the file first"
        )


def _check_coordinates(geometry: Polygon | MultiPolygon) -> None:
    pts = np.asarray(shapely.get_coordinates(geometry))
    if not np.all(np.isfinite(pts)):
        raise InvalidAreaError("coordinates contain NaN or infinity")
    bad_lat = np.flatnonzero(np.abs(pts[:, 1]) > 90.0)
    if bad_lat.size:
        lon, lat = pts[bad_lat[0]]
        raise InvalidAreaError(
            f"latitude {lat:g} at vertex {bad_lat[0]} is beyond ±90°: coordinates look swapped "
            "(GeoJSON wants lon, lat)"
        )
    if np.any(np.abs(pts[:, 0]) > 180.0):
        raise InvalidAreaError("longitude beyond ±180°: coordinates are not WGS84 degrees")
    _check_outliers(pts)


def _check_outliers(pts: np.ndarray) -> None:
    """A vertex tens of km from the rest (a typo, or a 0,0 'null island') is an error, not a huge area."""
    median = np.median(pts, axis=0)
    dlat_km = (pts[:, 1] - median[1]) * 111.32
    dlon_km = (pts[:, 0] - median[0]) * 111.32 * math.cos(math.radians(float(median[1])))
    dist_km = np.hypot(dlat_km, dlon_km)
    worst = int(np.argmax(dist_km))
    if dist_km[worst] > OUTLIER_DISTANCE_KM:
        lon, lat = pts[worst]
        raise InvalidAreaError(
            f"vertex {worst} ({lon:.6f}, {lat:.6f}) is {dist_km[worst]:.0f} km from the rest of the area: "
            "swapped or mistyped coordinates?"
        )


def _check_validity(geometry: Polygon | MultiPolygon) -> None:
    if geometry.is_valid:
        return
    reason = explain_validity(geometry)
    match = re.match(r"([^\[]+)\[([-\d.eE]+) ([-\d.eE]+)\]", reason)
    if match:
        what, lon, lat = match.group(1).strip().lower(), float(match.group(2)), float(match.group(3))
        raise InvalidAreaError(f"invalid polygon: {what} at lon {lon:.6f}, lat {lat:.6f}")
    raise InvalidAreaError(f"invalid polygon: {reason}")


def json_lists(obj: Any) -> Any:
    """Tuples → lists throughout (shapely's ``mapping`` gives tuples; JSON gives lists), so dicts compare equal."""
    if isinstance(obj, dict):
        return {k: json_lists(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [json_lists(v) for v in obj]
    return obj


def _polygons(geometry: Polygon | MultiPolygon) -> list[Polygon]:
    return list(geometry.geoms) if isinstance(geometry, MultiPolygon) else [geometry]
