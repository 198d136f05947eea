"""CPU ray-cast renderer on open3d's ``RaycastingScene``: textures, sun + sky light, cast shadows, glints.

Primary rays find the surface, its UVs and material; albedo comes from a mip-mapped texture lookup
(level from the pixel's footprint on the surface); diffuse light is sun (shadow-tested with a second
ray batch) plus sky and ground bounce; specular materials (glass, water) mix in a Fresnel-weighted
reflection of the sky and a sun glint, so they look different from every viewpoint. Output is linear
radiance; the sensor model (``ofs_mission.sitl.capture.sensor``) turns it into an 8-bit image.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ofs_mission.sitl.render.camera import CameraPose, PinholeCamera
from ofs_mission.sitl.scene.materials import MATERIAL_COUNT, MATERIALS
from ofs_mission.sitl.scene.mesh import TriMesh

SKY_ZENITH = np.array([0.18, 0.32, 0.75], np.float32)
SKY_HORIZON = np.array([0.62, 0.72, 0.90], np.float32)


@dataclass(frozen=True, kw_only=True)
class Lighting:
    """Sun direction and the relative strength of sun and sky light."""

    sun_azimuth_deg: float = 150.0
    sun_elevation_deg: float = 45.0
    sun_irradiance: float = 3.0
    sky_irradiance: float = 0.55
    shadows: bool = True

    @property
    def sun_direction(self) -> np.ndarray:
        """Unit vector towards the sun (ENU)."""
        a, e = math.radians(self.sun_azimuth_deg), math.radians(self.sun_elevation_deg)
        return np.array([math.sin(a) * math.cos(e), math.cos(a) * math.cos(e), math.sin(e)])


@dataclass(frozen=True)
class Frame:
    """One rendered view: radiance and per-pixel truth (−1 / 0 / inf where the ray hit nothing)."""

    radiance: np.ndarray  # (H, W, 3) float32 linear
    depth_m: np.ndarray  # (H, W) float32 z-depth along the optical axis
    triangle: np.ndarray  # (H, W) int32
    material: np.ndarray  # (H, W) uint8
    normal: np.ndarray  # (H, W, 3) float32 outward unit normal
    sunlit: np.ndarray  # (H, W) bool: the sun reaches the surface


def sky_radiance(directions: np.ndarray) -> np.ndarray:
    """Radiance of the sky along (N, 3) unit directions (brighter towards the horizon)."""
    e = np.clip(directions[:, 2:3], 0.0, 1.0).astype(np.float32)
    return SKY_HORIZON + (SKY_ZENITH - SKY_HORIZON) * np.sqrt(e)


class Renderer:
    """Holds the ray-casting scene and mip-mapped textures of one mesh; renders any number of views."""

    def __init__(self, mesh: TriMesh, textures: np.ndarray, threads: int = 0) -> None:
        import open3d as o3d  # heavy optional import, only where rendering happens

        self._o3d = o3d
        self.threads = threads
        self.mesh = mesh
        self._scene = o3d.t.geometry.RaycastingScene(nthreads=threads)
        self._scene.add_triangles(
            o3d.core.Tensor(mesh.vertices.astype(np.float32)), o3d.core.Tensor(mesh.triangles.astype(np.uint32))
        )
        self._normals = mesh.normals().astype(np.float32)
        self._uvs = mesh.uvs.astype(np.float32)
        self._material = mesh.material
        self._flat, self._offsets, self._sizes = _mip_pyramid(textures)
        tile_m = np.ones(MATERIAL_COUNT, np.float32)
        spec = np.zeros(MATERIAL_COUNT, np.float32)
        for m in MATERIALS:
            tile_m[m.id], spec[m.id] = m.texture_m, m.specular
        self._texels_per_m = textures.shape[1] / tile_m
        self._specular = spec

    def render(self, camera: PinholeCamera, pose: CameraPose, lighting: Lighting,
               rays_camera: np.ndarray | None = None) -> Frame:
        """Render one pinhole view; ``rays_camera`` caches ``camera.unit_rays_camera()``."""
        rc = camera.unit_rays_camera() if rays_camera is None else rays_camera
        dirs = (rc @ pose.rotation_cw.T).astype(np.float32)
        origin = np.broadcast_to(np.asarray(pose.position_m, np.float32), dirs.shape)
        radiance, t, tri, sunlit = self.shade(origin, dirs, camera.pixel_angle_rad, lighting)
        h, w = camera.height_px, camera.width_px
        hit = tri >= 0
        depth = np.where(hit, t * rc[:, 2], np.inf).astype(np.float32)
        normal = np.zeros((len(tri), 3), np.float32)
        normal[hit] = self._normals[tri[hit]]
        material = np.zeros(len(tri), np.uint8)
        material[hit] = self._material[tri[hit]]
        return Frame(radiance=radiance.reshape(h, w, 3), depth_m=depth.reshape(h, w), triangle=tri.reshape(h, w),
                     material=material.reshape(h, w), normal=normal.reshape(h, w, 3), sunlit=sunlit.reshape(h, w))

    def cast(self, origins: np.ndarray, dirs: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """First hits: distance t (inf on miss), triangle id (−1 on miss), barycentric (u, v)."""
        rays = self._o3d.core.Tensor(np.ascontiguousarray(np.hstack([origins, dirs]), np.float32))
        ans = self._scene.cast_rays(rays, nthreads=self.threads)
        t = ans["t_hit"].numpy()
        tri = ans["primitive_ids"].numpy().astype(np.int64)
        tri[~np.isfinite(t)] = -1
        return t, tri.astype(np.int32), ans["primitive_uvs"].numpy()

    def occluded(self, origins: np.ndarray, dirs: np.ndarray) -> np.ndarray:
        """Whether anything lies along each ray (shadow test)."""
        rays = self._o3d.core.Tensor(np.ascontiguousarray(np.hstack([origins, dirs]), np.float32))
        return self._scene.test_occlusions(rays, nthreads=self.threads).numpy().astype(bool)

    def shade(self, origins: np.ndarray, dirs: np.ndarray, pixel_angle_rad: float | np.ndarray,
              lighting: Lighting) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Radiance (N, 3), distance t, triangle id and sun visibility for arbitrary rays."""
        t, tri, bary = self.cast(origins, dirs)
        out = sky_radiance(dirs)
        hit = np.flatnonzero(tri >= 0)
        sunlit = np.zeros(len(tri), bool)
        if hit.size == 0:
            return out, t, tri, sunlit
        th, idx, d = t[hit], tri[hit], dirs[hit]
        n = self._normals[idx]
        cos_v = np.einsum("ij,ij->i", n, d)
        n = np.where((cos_v > 0)[:, None], -n, n)
        cos_v = np.abs(cos_v)
        mat = self._material[idx]
        angle = pixel_angle_rad[hit] if isinstance(pixel_angle_rad, np.ndarray) else pixel_angle_rad
        albedo = self._albedo(idx, bary[hit], mat, th * angle / np.maximum(cos_v, 0.25))
        s = lighting.sun_direction.astype(np.float32)
        cos_s = np.clip(n @ s, 0.0, None)
        vis = cos_s > 0
        if lighting.shadows and vis.any():
            lit = np.flatnonzero(vis)
            points = origins[hit][lit] + th[lit, None] * d[lit] + 0.02 * n[lit]
            vis[lit] = ~self.occluded(points, np.broadcast_to(s, points.shape))
        sunlit[hit] = vis
        sky_w = 0.6 + 0.4 * n[:, 2:3]
        diffuse = albedo * (lighting.sun_irradiance * (cos_s * vis)[:, None]
                            + lighting.sky_irradiance * sky_w + 0.08 * (1.0 - sky_w))
        out[hit] = self._specular_mix(diffuse, n, d, cos_v, mat, vis, s, lighting)
        return out, t, tri, sunlit

    def _specular_mix(self, diffuse: np.ndarray, n: np.ndarray, d: np.ndarray, cos_v: np.ndarray,
                      mat: np.ndarray, vis: np.ndarray, s: np.ndarray, lighting: Lighting) -> np.ndarray:
        f0 = self._specular[mat]
        spec = np.flatnonzero(f0 > 0)
        if spec.size == 0:
            return diffuse
        fresnel = f0[spec] + (1.0 - f0[spec]) * (1.0 - cos_v[spec]) ** 5
        r = d[spec] - 2.0 * np.einsum("ij,ij->i", d[spec], n[spec])[:, None] * n[spec]
        reflected = np.where(r[:, 2:3] > 0, sky_radiance(r), 0.06)
        glint = lighting.sun_irradiance * 40.0 * np.exp(-((1.0 - np.clip(r @ s, -1, 1)) / 2e-3)) * vis[spec]
        out = diffuse.copy()
        out[spec] = (1.0 - fresnel[:, None]) * diffuse[spec] + fresnel[:, None] * (reflected * 1.2 + glint[:, None])
        return out

    def _albedo(self, tri: np.ndarray, bary: np.ndarray, mat: np.ndarray, footprint_m: np.ndarray) -> np.ndarray:
        """Trilinear mip-mapped texture lookup at the hits' interpolated UVs."""
        uv = self._uvs[tri]
        b0 = 1.0 - bary[:, 0] - bary[:, 1]
        tc = b0[:, None] * uv[:, 0] + bary[:, 0:1] * uv[:, 1] + bary[:, 1:2] * uv[:, 2]
        tc = tc - np.floor(tc)
        levels = len(self._sizes) - 1
        lod = np.clip(np.log2(np.maximum(footprint_m * self._texels_per_m[mat], 1.0)), 0.0, levels)
        l0 = np.minimum(np.floor(lod).astype(np.int64), levels)
        l1 = np.minimum(l0 + 1, levels)
        frac = (lod - l0)[:, None].astype(np.float32)
        return (1.0 - frac) * self._texel(mat, tc, l0) + frac * self._texel(mat, tc, l1)

    def _texel(self, mat: np.ndarray, tc: np.ndarray, level: np.ndarray) -> np.ndarray:
        size = self._sizes[level]
        ix = np.minimum((tc[:, 0] * size).astype(np.int64), size - 1)
        iy = np.minimum((tc[:, 1] * size).astype(np.int64), size - 1)
        return self._flat[self._offsets[level] + (mat.astype(np.int64) * size + iy) * size + ix]


def _mip_pyramid(textures: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Flattened box-filtered mip levels of all tiles: texels (K, 3), level offsets, level sizes."""
    levels = [textures.astype(np.float32)]
    while levels[-1].shape[1] > 1:
        t = levels[-1]
        m, n = t.shape[0], t.shape[1] // 2
        levels.append(t.reshape(m, n, 2, n, 2, 3).mean(axis=(2, 4)))
    sizes = np.array([lv.shape[1] for lv in levels], np.int64)
    offsets = np.cumsum([0] + [lv.shape[0] * lv.shape[1] ** 2 for lv in levels[:-1]]).astype(np.int64)
    flat = np.concatenate([lv.reshape(-1, 3) for lv in levels])
    return flat, offsets, sizes
