"""``points.ply``: binary little-endian PLY of the filtered points with their confidence cues.

Properties: x y z (float64, local ENU metres), red green blue, track_length, reprojection_error (px),
triangulation_angle (degrees) and confidence in [0, 1]; open3d, CloudCompare and plyfile read it.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ofs_mission.fileio import atomic_write_bytes
from ofs_mission.ply import ply_bytes
from ofs_mission.recon.geometry.confidence import PointTable

DTYPE = np.dtype([("x", "<f8"), ("y", "<f8"), ("z", "<f8"), ("red", "u1"), ("green", "u1"), ("blue", "u1"),
                  ("track_length", "<i4"), ("reprojection_error", "<f4"), ("triangulation_angle", "<f4"),
                  ("confidence", "<f4")])


def write_points_ply(path: Path, table: PointTable) -> None:
    """Write the table atomically."""
    data = np.zeros(len(table.ids), DTYPE)
    for k, name in enumerate("xyz"):
        data[name] = table.xyz[:, k]
    for k, name in enumerate(("red", "green", "blue")):
        data[name] = table.rgb[:, k]
    data["track_length"] = table.track_length
    data["reprojection_error"] = table.reprojection_error_px
    data["triangulation_angle"] = table.triangulation_angle_deg
    data["confidence"] = table.confidence
    atomic_write_bytes(path, ply_bytes(data, "ofs recon geometry: local ENU metres"))


def read_points_ply(path: Path) -> np.ndarray:
    """Read a file written by ``write_points_ply`` back into a structured array."""
    raw = Path(path).read_bytes()
    end = raw.index(b"end_header\n") + len(b"end_header\n")
    return np.frombuffer(raw[end:], DTYPE)
