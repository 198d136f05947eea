"""Triangle-mesh assembly for the synthetic world: boxes, ground rectangles and trees with UVs.

Triangles do not share vertices (each carries its own UVs in texture-repeat units, one material id
and an albedo tint). Winding is counter-clockwise seen from outside, so the geometric normal points
outwards. With a seeded generator the builder gives every facade, roof and tree its own UV offset
(so the renderer's aperiodic noise differs between faces) and tint (per building, per facade, per
ground patch); ground of one material stays continuous across rectangles.
Faces completely hidden inside another box of the same building are dropped; partly hidden faces
stay (they are never visible) and surface samples inside solids are removed point by point.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ofs_mission.sitl.scene.materials import MATERIALS

_TEXTURE_M = {m.id: m.texture_m for m in MATERIALS}
OFFSET_M = 2048.0  # per-face noise offsets are drawn from [0, OFFSET_M) metres


@dataclass(frozen=True)
class Box:
    """Axis-aligned solid: x0 < x1, y0 < y1, z0 < z1 (metres, local frame)."""

    x0: float
    y0: float
    x1: float
    y1: float
    z0: float
    z1: float

    def contains(self, points: np.ndarray, margin_m: float = 0.0) -> np.ndarray:
        """Which of (N, 3) points lie inside the box grown by ``margin_m`` (closed)."""
        p = np.asarray(points)
        return ((p[:, 0] >= self.x0 - margin_m) & (p[:, 0] <= self.x1 + margin_m)
                & (p[:, 1] >= self.y0 - margin_m) & (p[:, 1] <= self.y1 + margin_m)
                & (p[:, 2] >= self.z0 - margin_m) & (p[:, 2] <= self.z1 + margin_m))

    def to_list(self) -> list[float]:
        """[x0, y0, x1, y1, z0, z1] (the scene.json form)."""
        return [self.x0, self.y0, self.x1, self.y1, self.z0, self.z1]


@dataclass(frozen=True)
class TriMesh:
    """Flat triangle soup: vertices (3T, 3), triangles (T, 3), per-corner UVs (T, 3, 2), material (T,), tint."""

    vertices: np.ndarray
    triangles: np.ndarray
    uvs: np.ndarray
    material: np.ndarray
    tint: np.ndarray | None = None  # (T, 3) float32 albedo factors; None = 1

    def tints(self) -> np.ndarray:
        """(T, 3) float32 albedo factors (ones when the mesh has none)."""
        if self.tint is None:
            return np.ones((self.triangle_count, 3), np.float32)
        return np.asarray(self.tint, np.float32)

    @property
    def triangle_count(self) -> int:
        """Number of triangles."""
        return int(self.triangles.shape[0])

    def corners(self) -> np.ndarray:
        """(T, 3, 3) corner positions."""
        return self.vertices[self.triangles]

    def normals(self) -> np.ndarray:
        """(T, 3) unit outward normals."""
        c = self.corners()
        n = np.cross(c[:, 1] - c[:, 0], c[:, 2] - c[:, 0])
        return n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-12)

    def areas(self) -> np.ndarray:
        """(T,) triangle areas in m²."""
        c = self.corners()
        return 0.5 * np.linalg.norm(np.cross(c[:, 1] - c[:, 0], c[:, 2] - c[:, 0]), axis=1)


class MeshBuilder:
    """Accumulates quads and triangles; ``build()`` returns the ``TriMesh``.

    ``rng`` (seeded) turns on per-face UV offsets and tints; without it UVs are plain metres / tile
    size and tints are 1 (hand-built test meshes)."""

    def __init__(self, rng: np.random.Generator | None = None) -> None:
        self._corners: list[np.ndarray] = []
        self._uvs: list[np.ndarray] = []
        self._mats: list[int] = []
        self._tints: list[tuple[float, float, float]] = []
        self._rng = rng
        count = max(_TEXTURE_M) + 1
        self._ground_offset = rng.uniform(0.0, OFFSET_M, (count, 2)) if rng is not None else np.zeros((count, 2))

    def jitter(self, spread: float, base: tuple[float, float, float] = (1.0, 1.0, 1.0)) -> tuple[float, float, float]:
        """``base`` × a random brightness (± ``spread``) and a smaller hue change (1 without an rng)."""
        if self._rng is None:
            return base
        b = 1.0 + spread * float(self._rng.uniform(-1.0, 1.0))
        h = 0.35 * spread * self._rng.uniform(-1.0, 1.0, 3)
        return (base[0] * b * (1 + h[0]), base[1] * b * (1 + h[1]), base[2] * b * (1 + h[2]))

    def _offset(self) -> float:
        return float(self._rng.uniform(0.0, OFFSET_M)) if self._rng is not None else 0.0

    def triangle(self, corners: np.ndarray, uvs: np.ndarray, material: int,
                 tint: tuple[float, float, float] = (1.0, 1.0, 1.0)) -> None:
        """One triangle: (3, 3) corners, (3, 2) UVs, a material id, an albedo tint."""
        self._corners.append(np.asarray(corners, np.float64))
        self._uvs.append(np.asarray(uvs, np.float32))
        self._mats.append(material)
        self._tints.append(tint)

    def quad(self, corners: np.ndarray, uvs: np.ndarray, material: int,
             tint: tuple[float, float, float] = (1.0, 1.0, 1.0)) -> None:
        """Counter-clockwise quad (seen from the side its normal points to), split into two triangles."""
        self.triangle(corners[[0, 1, 2]], uvs[[0, 1, 2]], material, tint)
        self.triangle(corners[[0, 2, 3]], uvs[[0, 2, 3]], material, tint)

    def ground_rect(self, x0: float, y0: float, x1: float, y1: float, material: int, z: float = 0.0) -> None:
        """Horizontal rectangle facing up, UVs in (world metres + the material's offset) / tile size."""
        c = np.array([[x0, y0, z], [x1, y0, z], [x1, y1, z], [x0, y1, z]])
        self.quad(c, (c[:, :2] + self._ground_offset[material]) / _TEXTURE_M[material], material, self.jitter(0.06))

    def box(self, box: Box, wall: int, roof: int, hidden_by: tuple[Box, ...] = (),
            tint: tuple[float, float, float] = (1.0, 1.0, 1.0)) -> None:
        """Four walls, a roof, and a bottom face when the box floats (overhang); hidden faces skipped.

        ``tint`` is the building's; each facade and the roof vary around it."""
        x0, y0, x1, y1, z0, z1 = box.to_list()
        walls = [((x0, y0), (x1, y0)), ((x1, y0), (x1, y1)), ((x1, y1), (x0, y1)), ((x0, y1), (x0, y0))]
        t = _TEXTURE_M[wall]
        for (ax, ay), (bx, by) in walls:
            c = np.array([[ax, ay, z0], [bx, by, z0], [bx, by, z1], [ax, ay, z1]])
            length = float(np.hypot(bx - ax, by - ay))
            origin = ax + ay + self._offset()  # each facade its own stretch of the aperiodic noise
            uv = np.array([[origin, z0], [origin + length, z0], [origin + length, z1], [origin, z1]]) / t
            self._face(c, uv, wall, hidden_by, self.jitter(0.05, tint))
        top = np.array([[x0, y0, z1], [x1, y0, z1], [x1, y1, z1], [x0, y1, z1]])
        shift = np.array([self._offset(), self._offset()])
        self._face(top, (top[:, :2] + shift) / _TEXTURE_M[roof], roof, hidden_by, self.jitter(0.05, tint))
        if z0 > 0.05:
            bottom = top[::-1].copy()
            bottom[:, 2] = z0
            self._face(bottom, (bottom[:, :2] + shift) / _TEXTURE_M[wall], wall, hidden_by, tint)

    def tree(self, x: float, y: float, height_m: float, crown_radius_m: float, rng: np.random.Generator,
             foliage: int, bark: int) -> None:
        """A trunk box and a jittered low-poly ellipsoid crown."""
        trunk_top = max(1.5, height_m - 1.8 * crown_radius_m)
        r = 0.2 + 0.03 * crown_radius_m
        self.box(Box(x - r, y - r, x + r, y + r, 0.0, trunk_top + 0.5 * crown_radius_m), bark, bark,
                 tint=self.jitter(0.1))
        cz = height_m - crown_radius_m
        n_lon, n_lat = 8, 5
        lon = np.linspace(0, 2 * np.pi, n_lon + 1)
        lat = np.linspace(-np.pi / 2, np.pi / 2, n_lat + 1)
        jitter = 1.0 + 0.18 * rng.uniform(-1, 1, (n_lat + 1, n_lon + 1))
        jitter[:, -1] = jitter[:, 0]
        jitter[0, :], jitter[-1, :] = jitter[0, 0], jitter[-1, 0]
        shade, ou = self.jitter(0.15), self._offset()
        rad = crown_radius_m * jitter
        px = x + rad * np.cos(lat)[:, None] * np.cos(lon)[None, :]
        py = y + rad * np.cos(lat)[:, None] * np.sin(lon)[None, :]
        pz = cz + 0.9 * rad * np.sin(lat)[:, None]
        grid = np.stack([px, py, pz], axis=-1)
        t = _TEXTURE_M[foliage]
        for i in range(n_lat):
            for j in range(n_lon):
                c = grid[[i, i, i + 1, i + 1], [j, j + 1, j + 1, j]]
                s = ou + crown_radius_m * np.array([lon[j], lon[j + 1], lon[j + 1], lon[j]])
                uv = np.column_stack([s, c[:, 2]]) / t
                if i == 0:
                    self.triangle(c[[0, 2, 3]], uv[[0, 2, 3]], foliage, shade)
                elif i == n_lat - 1:
                    self.triangle(c[[0, 1, 2]], uv[[0, 1, 2]], foliage, shade)
                else:
                    self.quad(c, uv, foliage, shade)

    def build(self) -> TriMesh:
        """The accumulated soup as arrays."""
        if not self._corners:
            raise ValueError("empty mesh")
        corners = np.stack(self._corners)
        n = corners.shape[0]
        return TriMesh(
            vertices=corners.reshape(-1, 3),
            triangles=np.arange(3 * n, dtype=np.int32).reshape(n, 3),
            uvs=np.stack(self._uvs),
            material=np.asarray(self._mats, np.uint8),
            tint=np.asarray(self._tints, np.float32),
        )

    def _face(self, corners: np.ndarray, uvs: np.ndarray, material: int, hidden_by: tuple[Box, ...],
              tint: tuple[float, float, float] = (1.0, 1.0, 1.0)) -> None:
        if hidden_by:
            n = np.cross(corners[1] - corners[0], corners[2] - corners[0])
            n /= np.linalg.norm(n)
            probe = np.vstack([corners, corners.mean(axis=0)]) + 0.01 * n
            if any(b.contains(probe).all() for b in hidden_by):
                return
        self.quad(corners, uvs, material, tint)


def inside_any(points: np.ndarray, boxes: list[Box], margin_m: float = 0.0) -> np.ndarray:
    """Which of (N, 3) points lie inside any of ``boxes`` (strictly, shrunk by ``margin_m``)."""
    out = np.zeros(len(points), bool)
    for b in boxes:
        out |= b.contains(points, -margin_m)
    return out
