"""The synthetic scene as a value: seeded layout → textured triangle mesh + metadata + hash.

``generate_scene`` is a pure function of its arguments; ``scene_hash`` over the mesh and textures
lets tests prove that the same seed gives the same world. ``surface_samples`` draws area-uniform
points with outward normals on every visible surface inside the scene square (points inside solids,
e.g. ground under a building, are removed): the reacquisition planner's notion of "the surface".
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass
from functools import cached_property
from typing import Any

import numpy as np
from shapely.geometry import box as shapely_box
from shapely.ops import unary_union

from ofs_mission.errors import SceneError
from ofs_mission.geo.frame import LocalFrame
from ofs_mission.sitl.scene.layout import PRESETS, Layout, generate_layout
from ofs_mission.sitl.scene.materials import MATERIALS, make_textures, material_id
from ofs_mission.sitl.scene.mesh import Box, MeshBuilder, TriMesh, inside_any

SCENE_SCHEMA = "ofs.scene/1"
DEFAULT_ANCHOR = (47.3769, 8.5417, 408.0)  # Zürich, lat, lon, ground AMSL


@dataclass(frozen=True)
class Scene:
    """Mesh, textures and the ``scene.json`` metadata of one synthetic world."""

    mesh: TriMesh
    textures: np.ndarray
    meta: dict[str, Any]

    @cached_property
    def frame(self) -> LocalFrame:
        """The scene's local frame (built once: pyproj transformers are costly to create)."""
        a = self.meta["anchor"]
        return LocalFrame(origin_lat_deg=a["lat_deg"], origin_lon_deg=a["lon_deg"])

    @property
    def ground_alt_amsl_m(self) -> float:
        """Altitude of the ground (z = 0) above mean sea level."""
        return float(self.meta["anchor"]["alt_amsl_m"])

    @property
    def extent_m(self) -> tuple[float, float, float, float]:
        """The scene square (x0, y0, x1, y1) in local metres, without the margin."""
        sx, sy = self.meta["size_m"]
        return (-sx / 2, -sy / 2, sx / 2, sy / 2)

    def solids(self) -> list[Box]:
        """Every building box (for inside tests)."""
        return [Box(*b) for bld in self.meta["buildings"] for b in bld["boxes"]]

    def area_geojson(self) -> dict[str, Any]:
        """The scene square as a GeoJSON Feature in WGS84, ready for ``ofs plan``."""
        x0, y0, x1, y1 = self.extent_m
        ring = np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1], [x0, y0]])
        lonlat = self.frame.to_wgs84_array(ring)
        coords = [[round(float(lon), 9), round(float(lat), 9)] for lon, lat in lonlat]
        return {"type": "Feature", "properties": {"name": f"ofs-sim-{self.meta['preset']}-{self.meta['seed']}"},
                "geometry": {"type": "Polygon", "coordinates": [coords]}}


def generate_scene(seed: int, size_m: tuple[float, float] = (200.0, 200.0), preset: str = "block",
                   anchor: tuple[float, float, float] = DEFAULT_ANCHOR, max_height_m: float = 100.0) -> Scene:
    """Build the world for ``seed``: same arguments, same scene (bit for bit)."""
    if preset not in PRESETS:
        raise SceneError(f"unknown preset {preset!r}; choose one of {', '.join(PRESETS)}")
    if not (40.0 <= min(size_m) and max(size_m) <= 2000.0):
        raise SceneError(f"scene size must be between 40 and 2000 m per side, got {size_m[0]:g}x{size_m[1]:g}")
    if not 3.0 <= max_height_m <= 300.0:
        raise SceneError(f"--max-height must be 3 … 300 m, got {max_height_m:g}")
    layout = generate_layout(seed, (float(size_m[0]), float(size_m[1])), preset, max_height_m)
    mesh = build_mesh(layout, seed)
    textures = make_textures(seed)
    meta = _meta(layout, seed, preset, anchor, max_height_m)
    meta["triangle_count"] = mesh.triangle_count
    meta["hash"] = scene_hash(mesh, textures)
    return Scene(mesh=mesh, textures=textures, meta=meta)


def build_mesh(layout: Layout, seed: int) -> TriMesh:
    """Ground rectangles, road markings, buildings (hidden faces culled) and trees as one mesh."""
    mb = MeshBuilder(np.random.default_rng(np.random.SeedSequence([seed, 0x0FF5])))
    for (x0, y0, x1, y1), name in layout.ground:
        mb.ground_rect(x0, y0, x1, y1, material_id(name))
    for x0, y0, x1, y1 in layout.markings:
        mb.ground_rect(x0, y0, x1, y1, material_id("marking"), z=0.02)
    for bld in layout.buildings:
        wall, roof = material_id(bld.facade), material_id(bld.roof)
        tint = mb.jitter(0.15)  # one building: one paint / brick batch, its facades vary around it
        for i, b in enumerate(bld.boxes):
            others = tuple(o for j, o in enumerate(bld.boxes) if j != i)
            mb.box(b, wall, roof, hidden_by=others, tint=tint)
    rng = np.random.default_rng(np.random.SeedSequence([seed, 0x73EE]))
    for t in layout.trees:
        mb.tree(t.x, t.y, t.height_m, t.crown_radius_m, rng, material_id("foliage"), material_id("bark"))
    return mb.build()


def scene_hash(mesh: TriMesh, textures: np.ndarray) -> str:
    """SHA-256 over geometry, UVs, material ids, tints and textures."""
    h = hashlib.sha256()
    for arr in (mesh.vertices.astype(np.float32), mesh.triangles.astype(np.int32), mesh.uvs.astype(np.float32),
                mesh.material.astype(np.uint8), mesh.tints(), textures.astype(np.float32)):
        h.update(np.ascontiguousarray(arr).tobytes())
    return h.hexdigest()


def surface_samples(scene: Scene, spacing_m: float = 1.0, seed: int = 0) -> dict[str, np.ndarray]:
    """Area-uniform visible-surface points in the scene square: points, normals, material, triangle."""
    mesh = scene.mesh
    corners = mesh.corners()
    centroid = corners.mean(axis=1)
    x0, y0, x1, y1 = scene.extent_m
    keep = (centroid[:, 0] > x0 - 2) & (centroid[:, 0] < x1 + 2) & (centroid[:, 1] > y0 - 2) & (centroid[:, 1] < y1 + 2)
    areas = np.where(keep, mesh.areas(), 0.0)
    rng = np.random.default_rng(np.random.SeedSequence([seed, 0x5A11]))
    count = int(areas.sum() / spacing_m**2)
    tri = rng.choice(len(areas), size=count, p=areas / areas.sum())
    r1, r2 = np.sqrt(rng.uniform(size=count)), rng.uniform(size=count)
    c = corners[tri]
    pts = (1 - r1)[:, None] * c[:, 0] + (r1 * (1 - r2))[:, None] * c[:, 1] + (r1 * r2)[:, None] * c[:, 2]
    normals = mesh.normals()[tri]
    inside = (pts[:, 0] < x0) | (pts[:, 0] > x1) | (pts[:, 1] < y0) | (pts[:, 1] > y1)
    inside |= inside_any(pts + 0.05 * normals, scene.solids(), margin_m=0.02)
    ok = ~inside
    return {"points": pts[ok], "normals": normals[ok], "material": mesh.material[tri[ok]],
            "triangle": tri[ok].astype(np.int32)}


def _meta(layout: Layout, seed: int, preset: str, anchor: tuple[float, float, float],
          max_height_m: float) -> dict[str, Any]:
    frame = LocalFrame(origin_lat_deg=anchor[0], origin_lon_deg=anchor[1])
    buildings = []
    for i, bld in enumerate(layout.buildings):
        foot = unary_union([shapely_box(b.x0, b.y0, b.x1, b.y1) for b in bld.boxes]).simplify(0.01)
        outline = foot if foot.geom_type == "Polygon" else foot.envelope
        ring = np.asarray(outline.exterior.coords)
        lonlat = frame.to_wgs84_array(ring)
        buildings.append({
            "id": i, "kind": bld.kind, "facade": bld.facade, "roof": bld.roof, "height_m": round(bld.height_m, 3),
            "boxes": [[round(v, 4) for v in b.to_list()] for b in bld.boxes],
            "footprint_local": [[round(float(x), 3), round(float(y), 3)] for x, y in ring],
            "footprint_wgs84": [[round(float(lon), 9), round(float(lat), 9)] for lon, lat in lonlat],
        })
    return {
        "schema": SCENE_SCHEMA, "seed": seed, "preset": preset, "size_m": list(layout.size_m),
        "margin_m": layout.margin_m, "max_height_m": max_height_m,
        "tallest_m": round(max((b.height_m for b in layout.buildings), default=0.0), 3),
        "anchor": {"lat_deg": anchor[0], "lon_deg": anchor[1], "alt_amsl_m": anchor[2]},
        "frame": "x east, y north, z up (metres) from the anchor; ground at z = 0 = anchor altitude",
        "materials": [m.to_dict() for m in MATERIALS],
        "buildings": buildings,
        "trees": [{"x_m": round(t.x, 3), "y_m": round(t.y, 3), "height_m": round(t.height_m, 3),
                   "crown_radius_m": round(t.crown_radius_m, 3)} for t in layout.trees],
        "water": [[round(v, 3) for v in r] for r, name in layout.ground if name == "water"],
    }
