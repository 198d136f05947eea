"""The assessment's files: points by predicted error (PLY), target markers (GeoJSON), the mission exports."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from scipy.spatial import cKDTree

from ofs_mission.geo.frame import LocalFrame
from ofs_mission.mission import Mission
from ofs_mission.ply import ply_bytes
from ofs_mission.reacq.targets import TargetSet

PLY_DTYPE = np.dtype([("x", "<f8"), ("y", "<f8"), ("z", "<f8"), ("red", "u1"), ("green", "u1"), ("blue", "u1"),
                      ("predicted_error", "<f4")])
EXPORT_FORMATS = ("dji-json", "kmz", "plan")  # the phone's JSON, DJI Fly's KMZ per sortie, QGroundControl


def point_errors(points: np.ndarray, predicted: TargetSet) -> np.ndarray:
    """Each point's predicted error: that of the nearest region centre (every predicted region, not only targets)."""
    arr = predicted.arrays()
    _, idx = cKDTree(arr["pos"]).query(np.asarray(points, float), k=1)
    return arr["error"][np.asarray(idx)]


def error_ply_bytes(points: np.ndarray, error: np.ndarray) -> bytes:
    """Binary little-endian PLY: x y z, colour on the quality map's colour scale, and ``predicted_error``."""
    from ofs_mission.quality.outputs import error_colours

    data = np.zeros(len(points), PLY_DTYPE)
    for k, name in enumerate("xyz"):
        data[name] = points[:, k]
    rgb = error_colours(error)
    for k, name in enumerate(("red", "green", "blue")):
        data[name] = rgb[:, k]
    data["predicted_error"] = error
    return ply_bytes(data, "ofs assess: local ENU metres of the targets' origin")


def markers_geojson(targets: TargetSet, frame: LocalFrame | None = None) -> dict[str, Any]:
    """One Point feature per target (lon, lat, height above the origin) with its predicted error and rank."""
    frame = frame or targets.origin.frame()
    arr = targets.arrays()
    lonlat = frame.to_wgs84_array(arr["pos"][:, :2]) if len(arr["pos"]) else np.zeros((0, 2))
    features = []
    for k, (r, (lon, lat)) in enumerate(zip(targets.regions, lonlat, strict=True)):
        features.append({"type": "Feature",
                         "geometry": {"type": "Point", "coordinates": [round(float(lon), 9), round(float(lat), 9),
                                                                       round(float(r.enu_m[2]), 3)]},
                         "properties": {"kind": "target", "id": str(r.id), "rank": r.extra.get("rank", k + 1),
                                        "predicted_error": round(float(r.error), 4),
                                        "radius_m": round(float(r.radius_m), 3),
                                        "height_m": round(float(r.enu_m[2]), 3),
                                        "normal": [round(float(v), 4) for v in arr["normal"][k]],
                                        "confidence": None if r.confidence is None else round(float(r.confidence), 4)}})
    return {"type": "FeatureCollection", "features": features}


def export_payloads(mission: Mission) -> list[tuple[str, bytes]]:
    """(name under ``export/``, bytes) of the mission in the phone's JSON, per-sortie KMZ and QGC ``.plan``."""
    from ofs_mission.adapters.export import export_files

    return [(f"export/{name}", data) for fmt in EXPORT_FORMATS for name, data in export_files(mission, fmt)]


def write_payloads(folder: Path, payloads: dict[str, bytes] | list[tuple[str, bytes]]) -> dict[str, Path]:
    """Write each ``(relative name, bytes)`` into ``folder`` (a staging folder), fsynced."""
    from ofs_mission.fileio import write_file_synced

    items = payloads.items() if isinstance(payloads, dict) else payloads
    paths = {}
    for name, data in items:
        path = folder / name
        path.parent.mkdir(parents=True, exist_ok=True)
        write_file_synced(path, data)
        paths[name] = path
    return paths
