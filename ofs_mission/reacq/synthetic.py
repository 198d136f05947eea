"""A small synthetic world for tests, the benchmark and the evaluation: ground plane + boxes.

Gives surface samples with exact normals, the box triangle mesh (for exact occlusion), an
``ofs.captures/1`` manifest of a planned survey's photos, and ``ofs.targets/1`` regions.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ofs_mission.captures import CaptureCamera, CaptureManifest, CaptureOrigin, CaptureRecord
from ofs_mission.geo.camera import Camera
from ofs_mission.mission import Home, Mission
from ofs_mission.reacq.surface import SurfaceSamples
from ofs_mission.reacq.targets import Region, TargetOrigin, TargetSet, vec3
from ofs_mission.settings import PlanSettings


@dataclass(frozen=True)
class Box:
    """An axis-aligned building: footprint [x0, x1] × [y0, y1], height h (metres above the ground)."""

    x0: float
    y0: float
    x1: float
    y1: float
    h: float


def box_world_samples(boxes: list[Box], half_size_m: float, spacing_m: float = 2.0) -> SurfaceSamples:
    """Samples on the ground (outside the boxes), on every wall and on every roof."""
    g = np.arange(-half_size_m, half_size_m + 1e-9, spacing_m)
    gx, gy = np.meshgrid(g, g)
    ground = np.column_stack([gx.ravel(), gy.ravel(), np.zeros(gx.size)])
    inside = np.zeros(len(ground), dtype=bool)
    for b in boxes:
        inside |= (ground[:, 0] > b.x0) & (ground[:, 0] < b.x1) & (ground[:, 1] > b.y0) & (ground[:, 1] < b.y1)
    pts, nrm = [ground[~inside]], [np.tile([0.0, 0.0, 1.0], ((~inside).sum(), 1))]
    for b in boxes:
        for p, n in _box_surfaces(b, spacing_m):
            pts.append(p)
            nrm.append(np.tile(n, (len(p), 1)))
    return SurfaceSamples(np.vstack(pts), np.vstack(nrm).astype(float))


def _box_surfaces(b: Box, s: float) -> list[tuple[np.ndarray, list[float]]]:
    def grid(a0: float, a1: float, c0: float, c1: float) -> tuple[np.ndarray, np.ndarray]:
        u = np.arange(a0 + s / 2, a1, s)
        v = np.arange(c0 + s / 2, c1, s)
        uu, vv = np.meshgrid(u, v)
        return uu.ravel(), vv.ravel()

    out = []
    x, z = grid(b.x0, b.x1, 0.0, b.h)
    out.append((np.column_stack([x, np.full_like(x, b.y0), z]), [0.0, -1.0, 0.0]))
    out.append((np.column_stack([x, np.full_like(x, b.y1), z]), [0.0, 1.0, 0.0]))
    y, z = grid(b.y0, b.y1, 0.0, b.h)
    out.append((np.column_stack([np.full_like(y, b.x0), y, z]), [-1.0, 0.0, 0.0]))
    out.append((np.column_stack([np.full_like(y, b.x1), y, z]), [1.0, 0.0, 0.0]))
    x, y = grid(b.x0, b.x1, b.y0, b.y1)
    out.append((np.column_stack([x, y, np.full_like(x, b.h)]), [0.0, 0.0, 1.0]))
    return out


def box_mesh(boxes: list[Box]) -> tuple[np.ndarray, np.ndarray]:
    """Vertices (8 per box) and triangles (12 per box) of closed boxes, for exact ray casting."""
    verts, tris = [], []
    faces = [(0, 1, 2, 3), (4, 7, 6, 5), (0, 4, 5, 1), (1, 5, 6, 2), (2, 6, 7, 3), (3, 7, 4, 0)]
    for k, b in enumerate(boxes):
        v = np.array([[b.x0, b.y0, 0], [b.x1, b.y0, 0], [b.x1, b.y1, 0], [b.x0, b.y1, 0],
                      [b.x0, b.y0, b.h], [b.x1, b.y0, b.h], [b.x1, b.y1, b.h], [b.x0, b.y1, b.h]], dtype=float)
        verts.append(v)
        for a, bb, c, d in faces:
            tris += [[8 * k + a, 8 * k + bb, 8 * k + c], [8 * k + a, 8 * k + c, 8 * k + d]]
    return np.vstack(verts), np.array(tris, dtype=np.int64)


def captures_from_mission(mission: Mission, camera: Camera, origin: TargetOrigin) -> CaptureManifest:
    """The manifest a perfect flight of ``mission`` would upload (one record per planned photo)."""
    fx = camera.focal_length_px
    cam = CaptureCamera(model=camera.name, width_px=camera.image_width_px, height_px=camera.image_height_px,
                        fx_px=fx, fy_px=fx, cx_px=camera.image_width_px / 2, cy_px=camera.image_height_px / 2)
    records, t = [], 1.8e9
    sortie_of = {i: s.index for s in mission.sorties for i in s.leg_indices}
    for leg in mission.legs:
        alt = leg.waypoints[0].alt_rel_m
        heading = leg.waypoints[0].heading_deg
        for k, (lat, lon) in enumerate(leg.photos):
            t += 2.0
            records.append(CaptureRecord(
                id=f"L{leg.index:03d}_{k:03d}", file_name=f"L{leg.index:03d}_{k:03d}.jpg", timestamp_s=t,
                sortie=sortie_of.get(leg.index, 0), leg=leg.index, lat_deg=lat, lon_deg=lon,
                alt_m=origin.alt_m + alt, alt_rel_m=alt, heading_deg=heading,
                gimbal_pitch_deg=leg.gimbal_pitch_deg, gimbal_yaw_deg=heading, camera_model=camera.name,
                width_px=cam.width_px, height_px=cam.height_px, fx_px=fx, fy_px=fx, cx_px=cam.cx_px,
                cy_px=cam.cy_px, photo_index=k))
    return CaptureManifest(origin=CaptureOrigin(lat_deg=origin.lat_deg, lon_deg=origin.lon_deg,
                                                alt_amsl_m=origin.alt_m),
                           camera=cam, records=tuple(records), mission=mission.name)


def targets_from_samples(samples: SurfaceSamples, idx: np.ndarray, error: np.ndarray, origin: TargetOrigin,
                         radius_m: float = 2.0, chunk: int | str = 0) -> TargetSet:
    """Regions at the chosen sample indices with the given errors."""
    regions = tuple(
        Region(id=f"r{int(i)}", chunk=chunk, enu_m=vec3(samples.points[i]),
               normal=vec3(samples.normals[i]), radius_m=radius_m, error=float(e))
        for i, e in zip(idx, error, strict=True)
    )
    return TargetSet(origin=origin, regions=regions)


DEMO_BOXES = (Box(-30, -20, -10, 10, 25), Box(20, -15, 40, 15, 15), Box(-5, 30, 15, 45, 20))
DEMO_ORIGIN = TargetOrigin(lat_deg=47.37, lon_deg=8.54, alt_m=400.0)


def survey_captures(origin: TargetOrigin, half_size_m: float, camera: Camera,
                    settings: PlanSettings) -> CaptureManifest:
    """Plan ``settings`` over the square ±``half_size_m`` around the origin and return its perfect captures."""
    from ofs_mission.geo.area import load_area
    from ofs_mission.survey import plan_survey

    h = half_size_m
    ring = np.array([[-h, -h], [h, -h], [h, h], [-h, h], [-h, -h]], dtype=float)
    lonlat = origin.frame().to_wgs84_array(ring)
    area = load_area({"type": "Polygon", "coordinates": [lonlat.tolist()]})
    home = Home(lat_deg=origin.lat_deg, lon_deg=origin.lon_deg, alt_amsl_m=origin.alt_m)
    return captures_from_mission(plan_survey(area, camera, settings, home), camera, origin)


def facade_targets(samples: SurfaceSamples, n: int, origin: TargetOrigin, seed: int = 0,
                   min_height_m: float = 2.0) -> TargetSet:
    """``n`` random wall samples (above ``min_height_m``) as regions with errors in [0.3, 1]."""
    rng = np.random.default_rng(seed)
    walls = np.flatnonzero((np.abs(samples.normals[:, 2]) < 0.1) & (samples.points[:, 2] > min_height_m))
    idx = rng.choice(walls, size=min(n, len(walls)), replace=False)
    return targets_from_samples(samples, idx, rng.uniform(0.3, 1.0, len(idx)), origin)
