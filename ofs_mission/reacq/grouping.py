"""Steps 1–2: merge duplicate regions across chunks, select the targets, group them into capture tasks."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from ofs_mission.reacq.targets import Region, region_arrays

DIRECTIONS = ("nadir", "N", "E", "S", "W")  # the five scan directions (camera look directions)


def merge_duplicates(regions: list[Region] | tuple[Region, ...], radius_m: float = 3.0,
                     normal_deg: float = 60.0) -> tuple[list[Region], np.ndarray]:
    """Drop regions of *other chunks* that duplicate a higher-error one; return (kept, merged count per kept).

    Two regions are duplicates when their centres are closer than ``max(radius_m, larger radius)`` and
    their normals differ by at most ``normal_deg``. Regions are visited by decreasing error, so every
    kept representative is the one with the largest predicted error of its duplicate cluster.
    """
    if not regions:
        return [], np.zeros(0, dtype=int)
    a = region_arrays(regions)
    pos, nrm, rad, err = a["pos"], a["normal"], a["radius"], a["error"]
    chunks = np.array([str(r.chunk) for r in regions])
    reach = max(radius_m, float(rad.max()))
    pairs = cKDTree(pos).query_pairs(reach, output_type="ndarray")
    if len(pairs):
        i, j = pairs[:, 0], pairs[:, 1]
        d = np.linalg.norm(pos[i] - pos[j], axis=1)
        ok = (d <= np.maximum(radius_m, np.maximum(rad[i], rad[j]))) & (chunks[i] != chunks[j])
        ok &= np.einsum("ij,ij->i", nrm[i], nrm[j]) >= math.cos(math.radians(normal_deg))
        pairs = pairs[ok]
    neighbours: list[list[int]] = [[] for _ in regions]
    for i, j in pairs:
        neighbours[i].append(int(j))
        neighbours[j].append(int(i))
    order = np.lexsort((np.arange(len(regions)), -err))
    alive = np.ones(len(regions), dtype=bool)
    merged = np.zeros(len(regions), dtype=int)
    for i in order:
        if not alive[i]:
            continue
        for j in neighbours[i]:
            if alive[j] and (err[j] < err[i] or (err[j] == err[i] and j > i)):
                alive[j] = False
                merged[i] += 1
    keep = [int(i) for i in order if alive[i]]
    return [regions[i] for i in keep], merged[keep]


def select_targets(regions: list[Region], n: int) -> list[Region]:
    """The ``n`` regions with the largest predicted error (ties: input order)."""
    err = np.array([r.error for r in regions], dtype=float)
    order = np.lexsort((np.arange(len(regions)), -err))[:n]
    return [regions[i] for i in order]


def direction_forwards(oblique_pitch_deg: float) -> np.ndarray:
    """(5, 3) camera forward vectors of the five scan directions (nadir, then looking N/E/S/W)."""
    p = math.radians(oblique_pitch_deg)
    out = [[0.0, 0.0, -1.0]]
    for az in (0.0, 90.0, 180.0, 270.0):
        a = math.radians(az)
        out.append([math.sin(a) * math.cos(p), math.cos(a) * math.cos(p), math.sin(p)])
    return np.array(out)


def principal_directions(normals: np.ndarray, oblique_pitch_deg: float = -45.0,
                         max_deg: float = 60.0) -> np.ndarray:
    """(n, 5) bool: the scan directions whose view ray lies within ``max_deg`` of each target's normal.

    A roof needs nadir and the four obliques (45° off vertical at −45° pitch), a facade facing south
    needs the camera looking north, a facade facing south-west the cameras looking north and east. A
    target with no direction that close gets the nearest one, so every target has at least one.
    """
    cos = np.asarray(normals, float) @ -direction_forwards(oblique_pitch_deg).T  # (n, 5)
    out = cos >= math.cos(math.radians(max_deg)) - 1e-6
    nearest = np.argmax(cos, axis=1)
    out[np.arange(len(out)), nearest] = True
    return out


def direction_index(look_az_deg: float, pitch_deg: float) -> int:
    """Scan direction (index into ``DIRECTIONS``) a strip belongs to: nadir, else the nearest compass oblique."""
    if pitch_deg <= -89.999:
        return 0
    return 1 + int(round((look_az_deg % 360.0) / 90.0)) % 4


def direction_bins(normals: np.ndarray) -> np.ndarray:
    """Principal viewing direction of each normal: 0 = up (roof/ground, within 45° of vertical), 1–4 = N/E/S/W."""
    up = normals[:, 2] >= math.cos(math.radians(45.0))
    az = np.degrees(np.arctan2(normals[:, 0], normals[:, 1])) % 360.0
    facing = 1 + (np.round(az / 90.0).astype(int) % 4)
    return np.where(up, 0, facing)


@dataclass(frozen=True)
class CaptureTask:
    """Targets captured together: indices into the target list, and how to fly them."""

    index: int
    targets: np.ndarray  # indices into the target arrays
    kind: str  # "scattered" (short parallel strips) | "area" (local grid, nadir + four obliques)
    bbox_min: np.ndarray  # (3,)
    bbox_max: np.ndarray  # (3,)

    @property
    def extent_m(self) -> float:
        """Largest horizontal side of the task's bounding box."""
        return float(np.max(self.bbox_max[:2] - self.bbox_min[:2]))


def group_targets(pos: np.ndarray, link_m: float = 20.0, max_extent_m: float = 120.0,
                  area_extent_m: float = 40.0, area_min_targets: int = 4) -> list[CaptureTask]:
    """Single-linkage groups of targets closer than ``link_m``; groups wider than ``max_extent_m`` are cut."""
    n = len(pos)
    if n == 0:
        return []
    pairs = cKDTree(pos).query_pairs(link_m, output_type="ndarray") if link_m > 0 else np.zeros((0, 2), int)
    graph = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(n, n))
    _, labels = connected_components(graph, directed=False)
    tasks: list[CaptureTask] = []
    for label in np.unique(labels):
        members = np.flatnonzero(labels == label)
        for part in _cut(pos, members, max_extent_m):
            lo, hi = pos[part].min(axis=0), pos[part].max(axis=0)
            wide = float(np.max(hi[:2] - lo[:2])) >= area_extent_m and len(part) >= area_min_targets
            tasks.append(CaptureTask(len(tasks), part, "area" if wide else "scattered", lo, hi))
    return tasks


def _cut(pos: np.ndarray, members: np.ndarray, max_extent_m: float) -> list[np.ndarray]:
    xy = pos[members, :2]
    if float(np.max(xy.max(axis=0) - xy.min(axis=0))) <= max_extent_m:
        return [members]
    cells = np.floor((xy - xy.min(axis=0)) / max_extent_m).astype(int)
    _, inverse = np.unique(cells, axis=0, return_inverse=True)
    return [members[inverse.ravel() == k] for k in range(int(inverse.max()) + 1)]
