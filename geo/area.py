"""Load and validate the survey area from GeoJSON; holes are no-fly holes.

Every check raises ``InvalidAreaError`` with one line that tells the operator what to fix and where,
because a wrong polygon is the commonest way to fly the wrong block.
"""

from __future__ import annotations

import json
import math
import re
from dataclasses import dataclass
from functools import cached_property
from itertools import chain
from pathlib import Path
from typing import Any

import numpy as np
import shapely
from shapely.geometry import MultiPolygon, Polygon, shape
from shapely.validation import explain_validity

from ofs_mission.errors import InvalidAreaError
from ofs_mission.fileio import read_json
from ofs_mission.geo.frame import LocalFrame

DEFAULT_MAX_AREA_KM2 = 5.0
OUTLIER_DISTANCE_KM = 50.0
PLANNING_TOLERANCE_M = 0.01  # strips are laid over the area simplified this far (spacings are metres)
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

    @cached_property
    def planning_polygon(self) -> Polygon | MultiPolygon:
        """The local polygon simplified to 1 cm, so planning cost follows the shape, not its vertex count.

        Douglas-Peucker keeps every vertex that stands out by more than the tolerance, so an ordinary
        polygon comes back unchanged and a densified one plans the same strips as its original. The
        plain algorithm is 50× faster than the topology-preserving one, which is the fallback when
        the plain result is not a valid polygon.
        """
        simple = shapely.simplify(self.polygon_local, PLANNING_TOLERANCE_M, preserve_topology=False)
        if simple.is_empty or not simple.is_valid or simple.geom_type != self.polygon_local.geom_type:
            simple = shapely.simplify(self.polygon_local, PLANNING_TOLERANCE_M, preserve_topology=True)
        return self.polygon_local if simple.is_empty else simple

    @property
    def holes_local(self) -> list[Polygon]:
        """No-fly holes (interior rings) as polygons in the local frame."""
        return [Polygon(ring) for poly in _polygons(self.polygon_local) for ring in poly.interiors]

    def to_geojson(self) -> dict[str, Any]:
        """GeoJSON geometry with JSON-native lists, so it round-trips through a file unchanged.

        Rings go through numpy's ``tolist`` (a 200k-vertex area in milliseconds, not a second).
        """
        def rings(poly: Polygon) -> list:
            return [np.asarray(r.coords).tolist() for r in (poly.exterior, *poly.interiors)]

        g = self.geometry_wgs84
        if isinstance(g, MultiPolygon):
            return {"type": "MultiPolygon", "coordinates": [rings(p) for p in g.geoms]}
        return {"type": "Polygon", "coordinates": rings(g)}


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
    _check_positions(kind, coords)
    try:
        geometry = _from_arrays(kind, coords) or shape(data)
    except (ValueError, TypeError, IndexError, AttributeError, KeyError) as exc:  # e.g. coordinates as an object
        raise InvalidAreaError(f"malformed {kind} coordinates ({type(exc).__name__}: {exc})") from None
    if geometry.is_empty:
        raise InvalidAreaError(f"empty geometry: the {kind} has no area")
    return geometry


def _from_arrays(kind: str, coords: Any) -> Polygon | MultiPolygon | None:
    """The geometry built from numpy arrays (a 200k-vertex ring in milliseconds); None to let ``shape`` try."""
    try:
        parts = coords if kind == "MultiPolygon" else [coords]
        polygons = [[np.asarray(r, dtype=float) for r in rings] for rings in parts]
        if not all(r.ndim == 2 and r.shape[1] in (2, 3) and len(r) >= 4 for rings in polygons for r in rings):
            return None
        polys = [Polygon(rings[0], rings[1:]) for rings in polygons if rings]
    except (ValueError, TypeError):
        return None
    return MultiPolygon(polys) if kind == "MultiPolygon" else polys[0]


def _check_positions(kind: str, coords: Any) -> None:
    """Every position is numbers (no strings, no booleans) and every ring is closed.

    shapely would quietly close a ring, so a truncated file would plan a different polygon; and
    Python reads ``true`` as 1 and numpy reads ``"8.54"`` as a number. Shapes other than nested
    arrays are left to the GeoJSON parser's own error. (Tuples stand for arrays: Python callers.)
    """
    seq = (list, tuple)
    polygons = coords if kind == "MultiPolygon" else [coords]
    for p, rings in enumerate(polygons):
        if not isinstance(rings, seq):
            return
        for r, ring in enumerate(rings):
            if not isinstance(ring, seq):
                return
            where = f"{'polygon ' + str(p) + ', ' if kind == 'MultiPolygon' else ''}ring {r}"
            fast = set(map(type, ring)) <= set(seq) and set(map(type, chain.from_iterable(ring))) <= {int, float}
            for k, pos in enumerate(() if fast else ring):
                if not isinstance(pos, seq) or not all(type(v) in (int, float) for v in pos):
                    if isinstance(pos, seq) and pos and all(isinstance(v, seq) for v in pos):
                        return  # nested one level too deep: the parser names it
                    raise InvalidAreaError(f"{where}, position {k} is {_short(pos)}: a position must be an array "
                                           "of numbers [lon, lat] (not strings or booleans)")
            if len(ring) >= 2 and list(ring[0][:2]) != list(ring[-1][:2]):
                raise InvalidAreaError(f"{where} is not closed: it starts at {_short(ring[0])} and ends at "
                                       f"{_short(ring[-1])} (a truncated file?); GeoJSON repeats the first "
                                       "position at the end")


def _short(value: Any) -> str:
    """``value`` as JSON text, cut to 60 characters."""
    text = json.dumps(value, default=str)
    return text if len(text) <= 60 else text[:57] + "..."


def _check_crs(data: dict) -> None:
    crs = data.get("crs")
    if not crs:
        return
    props = crs.get("properties") if isinstance(crs, dict) else None
    if isinstance(crs, dict) and props is not None and not isinstance(props, dict):
        raise InvalidAreaError(f"the GeoJSON 'crs.properties' is {props!r:.60}; it must be an object such as "
                               '{"name": "urn:ogc:def:crs:OGC:1.3:CRS84"}')
    name = str(props.get("name", "")) if isinstance(props, dict) else str(crs)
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
    """A vertex tens of km from the rest (a typo, or a 0,0 'null island') is an error, not a huge area.

    Two look-alikes get their own message: an area across the antimeridian (longitudes near +180
    and −180 at once) and an area that is country-sized as a whole (not one stray vertex).
    """
    lon_span = float(pts[:, 0].max() - pts[:, 0].min())
    if lon_span > 180.0:
        raise InvalidAreaError("the area crosses the antimeridian (longitudes on both sides of ±180°): "
                               "split it into one polygon east and one west of 180°")
    median = np.median(pts, axis=0)
    dlat_km = (pts[:, 1] - median[1]) * 111.32
    dlon_km = (pts[:, 0] - median[0]) * 111.32 * math.cos(math.radians(float(median[1])))
    dist_km = np.hypot(dlat_km, dlon_km)
    worst = int(np.argmax(dist_km))
    if dist_km[worst] > OUTLIER_DISTANCE_KM:
        rest = np.delete(np.column_stack([dlon_km, dlat_km]), np.flatnonzero(np.all(pts == pts[worst], axis=1)), axis=0)
        span_km = float(np.hypot(*np.ptp(rest, axis=0))) if len(rest) else 0.0
        if span_km > OUTLIER_DISTANCE_KM:
            raise InvalidAreaError(f"the area spans about {span_km:,.0f} km: country-sized, not a survey block "
                                   "(a survey area is a few km across); draw the block to fly")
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
