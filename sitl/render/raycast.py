"""CPU ray-cast renderer on open3d's ``RaycastingScene``: textures, sun + sky light, cast shadows, glints.

Primary rays find the surface, its UVs and material; albedo comes from a mip-mapped texture lookup
(level from the pixel's footprint on the surface); diffuse light is sun (shadow-tested with a second
ray batch) plus sky and ground bounce; specular materials (glass, water) mix in a Fresnel-weighted
one-bounce reflection (a secondary ray batch: the mirrored buildings, trees or sky) and a sun glint,
so they look different from every viewpoint. Output is linear
radiance; the sensor model (``ofs_mission.sitl.capture.sensor``) turns it into an 8-bit image.
"""

from __future__ import annotations

import math
import os
import sys
import types
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from ofs_mission.sitl.render import noise
from ofs_mission.sitl.render.camera import CameraPose, PinholeCamera
from ofs_mission.sitl.scene.materials import MATERIAL_COUNT, MATERIALS
from ofs_mission.sitl.scene.mesh import TriMesh

_SCENES = [0]  # ray-casting scenes built by this process (see ``scenes_created``)
SKY_ZENITH = np.array([0.18, 0.32, 0.75], np.float32)
SKY_HORIZON = np.array([0.62, 0.72, 0.90], np.float32)


@dataclass(frozen=True, kw_only=True)
class Lighting:
    """Sun direction and the relative strength of sun and sky light."""

    sun_azimuth_deg: float = 150.0
    sun_elevation_deg: float = 45.0
    sun_irradiance: float = 2.2
    sky_irradiance: float = 0.6
    shadows: bool = True
    reflections: bool = True  # glass and water mirror the scene (one bounce), not only the sky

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

    def __init__(self, mesh: TriMesh, textures: np.ndarray, threads: int = 0, backend: str = "auto") -> None:
        o3d = import_open3d()  # heavy optional import, only where rendering happens
        self._o3d = o3d
        self.threads = threads or len(os.sched_getaffinity(0))
        self.backend = _pick_backend(backend)
        self.mesh = mesh
        self._scene = o3d.t.geometry.RaycastingScene(nthreads=threads)
        _SCENES[0] += 1
        self._scene.add_triangles(
            o3d.core.Tensor(mesh.vertices.astype(np.float32)), o3d.core.Tensor(mesh.triangles.astype(np.uint32))
        )
        self._normals = mesh.normals().astype(np.float32)
        self._material = mesh.material
        self._flat, self._offsets, self._sizes = _mip_pyramid(textures)
        tile_m = np.ones(MATERIAL_COUNT, np.float32)
        spec = np.zeros(MATERIAL_COUNT, np.float32)
        for m in MATERIALS:
            tile_m[m.id], spec[m.id] = m.texture_m, m.specular
        self._specular = spec
        self._noise_table, self._octaves = noise.material_table(), noise.octave_table()
        # One gather per pixel (one 64-byte row) fetches everything shading needs about its triangle.
        uv = mesh.uvs.astype(np.float32)
        mat = mesh.material.astype(np.int64)
        self._attr = np.ascontiguousarray(np.column_stack([
            self._normals, uv[:, 0], uv[:, 1] - uv[:, 0], uv[:, 2] - uv[:, 0],
            (textures.shape[1] / tile_m)[mat], spec[mat], mat.astype(np.float32), tile_m[mat], mesh.tints(),
        ]).astype(np.float32))

    def render(self, camera: PinholeCamera, pose: CameraPose, lighting: Lighting,
               rays_camera: np.ndarray | None = None, truth: bool = True) -> Frame:
        """Render one pinhole view; ``rays_camera`` caches ``camera.unit_rays_camera()`` (float32)."""
        rc = camera.unit_rays_camera() if rays_camera is None else rays_camera
        rc = np.ascontiguousarray(rc, np.float32)
        rays = self.primary_rays(rc, pose)
        radiance, t, tri, sunlit = self.shade(rays, camera.pixel_angle_rad, lighting)
        h, w = camera.height_px, camera.width_px
        if not truth:
            empty = np.empty((0, 0), np.float32)
            return Frame(radiance=radiance.reshape(h, w, 3), depth_m=empty, triangle=tri.reshape(h, w),
                         material=np.empty((0, 0), np.uint8), normal=empty, sunlit=sunlit.reshape(h, w))
        depth, normal, material = self._truth_maps(t, tri, rc)
        return Frame(radiance=radiance.reshape(h, w, 3), depth_m=depth.reshape(h, w), triangle=tri.reshape(h, w),
                     material=material.reshape(h, w), normal=normal.reshape(h, w, 3), sunlit=sunlit.reshape(h, w))

    def primary_rays(self, rc: np.ndarray, pose: CameraPose) -> np.ndarray:
        """(N, 6) world rays of float32 camera-frame directions ``rc``; element-wise, never a BLAS matmul
        (OpenBLAS's idle threads spin after one and steal a core from the ray casting)."""
        rays = np.empty((rc.shape[0], 6), np.float32)
        r_cw = np.ascontiguousarray(pose.rotation_cw, np.float32)
        origin = np.asarray(pose.position_m, np.float32)
        if self.backend == "numba":
            from ofs_mission.sitl.render import kernels

            kernels.primary_rays(rc, r_cw, origin, rays)
            return rays
        rays[:, :3] = origin
        for j in range(3):
            rays[:, 3 + j] = rc[:, 0] * r_cw[j, 0] + rc[:, 1] * r_cw[j, 1] + rc[:, 2] * r_cw[j, 2]
        return rays

    def _truth_maps(self, t: np.ndarray, tri: np.ndarray, rc: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Z-depth (inf on a miss), outward normal (0) and material id (0) of every pixel."""
        if self.backend == "numba":
            from ofs_mission.sitl.render import kernels

            depth, normal = np.empty(len(tri), np.float32), np.empty((len(tri), 3), np.float32)
            material = np.empty(len(tri), np.uint8)
            kernels.truth_maps(t, tri, rc, self._normals, self._material, depth, normal, material)
            return depth, normal, material
        hit = tri >= 0
        depth = np.where(hit, t * rc[:, 2], np.inf).astype(np.float32)
        normal = np.zeros((len(tri), 3), np.float32)
        normal[hit] = self._normals[tri[hit]]
        material = np.zeros(len(tri), np.uint8)
        material[hit] = self._material[tri[hit]]
        return depth, normal, material

    def cast(self, rays: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """First hits of (N, 6) rays: distance t (inf on miss), triangle id (−1 on miss), barycentric (u, v)."""
        tensor = self._o3d.core.Tensor.from_numpy(np.ascontiguousarray(rays, np.float32))  # no copy
        ans = self._scene.cast_rays(tensor, nthreads=self.threads)
        # a miss has t = inf and open3d's invalid id 0xFFFFFFFF, which reads −1 as int32
        return ans["t_hit"].numpy(), ans["primitive_ids"].numpy().view(np.int32), ans["primitive_uvs"].numpy()

    def occluded(self, rays: np.ndarray) -> np.ndarray:
        """Whether anything lies along each of (N, 6) rays (shadow test)."""
        tensor = self._o3d.core.Tensor.from_numpy(np.ascontiguousarray(rays, np.float32))
        return self._scene.test_occlusions(tensor, nthreads=self.threads).numpy().view(bool)

    def shade(self, rays: np.ndarray, pixel_angle_rad: float | np.ndarray, lighting: Lighting,
              detail: bool = True) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Radiance (N, 3), distance t, triangle id and sun visibility for (N, 6) rays (unit directions).

        ``detail`` False leaves out the aperiodic modulation (mirrored rays)."""
        if self.backend == "numba":
            return self._shade_numba(rays, pixel_angle_rad, lighting, detail)
        return self._shade_numpy(rays, pixel_angle_rad, lighting, detail)

    def _shade_numba(self, rays: np.ndarray, pixel_angle_rad: float | np.ndarray, lighting: Lighting,
                     detail: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        from ofs_mission.sitl.render import kernels, noise_kernels

        rays = np.ascontiguousarray(rays, np.float32)
        t, tri, bary = self.cast(rays)
        n = len(tri)
        normals, shadow = np.empty((n, 3), np.float32), np.empty((n, 6), np.float32)
        cos_v, cos_s, spec_mask = np.empty(n, np.float32), np.empty(n, np.float32), np.empty(n, np.bool_)
        sun = lighting.sun_direction.astype(np.float32)
        kernels.prepare(t, tri, rays, self._attr, sun, normals, cos_v, cos_s, shadow, spec_mask)
        # pixels that miss or face away from the sun carry parked rays: one batch, no gather/scatter
        occluded = self.occluded(shadow) if lighting.shadows else np.zeros(n, np.bool_)
        angle = np.atleast_1d(np.asarray(pixel_angle_rad, np.float32))
        reflection = np.zeros((1, 3), np.float32)
        spec = np.flatnonzero(spec_mask) if lighting.reflections else np.empty(0, np.int64)
        if spec.size:
            reflection = np.empty((n, 3), np.float32)  # only specular pixels are read
            mirrored = self._mirrored(kernels.mirror_rays(spec, t, rays, normals),
                                      angle[spec] if angle.size > 1 else angle[0], lighting)
            kernels.scatter_rows(spec, mirrored, reflection)
        out, vis = np.empty((n, 3), np.float32), np.empty(n, np.bool_)
        sums = np.empty((n, 2) if detail else (1, 2))
        if detail:
            noise_kernels.octave_sums(t, tri, bary, self._attr, cos_v, angle, self._noise_table, self._octaves, sums)
        kernels.finish(t, tri, bary, rays, self._attr, normals, cos_v, cos_s, occluded, self._flat, self._offsets,
                       self._sizes, angle, sun, np.float32(lighting.sun_irradiance),
                       np.float32(lighting.sky_irradiance), reflection, bool(spec.size), self._noise_table, sums,
                       detail, out, vis)
        return out, t, tri, vis

    def _mirrored(self, rays: np.ndarray, angle: float | np.ndarray, lighting: Lighting) -> np.ndarray:
        """Radiance along (M, 6) mirrored rays (their pixel footprint doubles; no shadows, no further mirrors,
        no fine detail)."""
        secondary = replace(lighting, shadows=False, reflections=False)
        return self.shade(rays, 2.0 * np.asarray(angle, np.float32), secondary, detail=False)[0]

    def _shade_numpy(self, rays: np.ndarray, pixel_angle_rad: float | np.ndarray, lighting: Lighting,
                     detail: bool = True) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Plain numpy reference of the shading (the numba kernels must agree with it)."""
        t, tri, bary = self.cast(rays)
        hit_mask = tri >= 0
        everything = bool(hit_mask.all())
        hit = slice(None) if everything else np.flatnonzero(hit_mask)
        out = np.empty((len(tri), 3), np.float32)
        if not everything:
            miss = np.flatnonzero(~hit_mask)
            out[miss] = sky_radiance(rays[miss, 3:])
        sunlit = np.zeros(len(tri), bool)
        if not hit_mask.any():
            return out, t, tri, sunlit
        th, d = t[hit], rays[hit, 3:]
        attr = np.take(self._attr, tri[hit], axis=0)
        n = attr[:, 0:3]
        cos_v = np.einsum("ij,ij->i", n, d)
        n *= np.where(cos_v > 0, np.float32(-1), np.float32(1))[:, None]
        np.abs(cos_v, out=cos_v)
        mat = attr[:, 11].astype(np.int32)
        angle = pixel_angle_rad[hit] if isinstance(pixel_angle_rad, np.ndarray) else pixel_angle_rad
        footprint = th * np.float32(angle) / np.maximum(cos_v, np.float32(0.25))
        albedo = self._albedo(attr, bary[hit], mat, footprint, detail)
        s = lighting.sun_direction.astype(np.float32)
        cos_s = np.maximum(_dot3(n, s), np.float32(0))
        vis = cos_s > 0
        if lighting.shadows and vis.any():
            shadow = np.empty((len(th), 6), np.float32)
            np.multiply(d, th[:, None], out=shadow[:, :3])
            shadow[:, :3] += rays[hit, :3]
            shadow[:, :3] += np.float32(0.02) * n
            shadow[:, 3:] = s
            vis[vis] = ~self.occluded(shadow[vis])
        sunlit[hit] = vis
        sky_w = np.float32(0.6) + np.float32(0.4) * n[:, 2]
        light = (np.float32(lighting.sun_irradiance) * cos_s * vis
                 + np.float32(lighting.sky_irradiance - 0.08) * sky_w + np.float32(0.08))
        albedo *= light[:, None]
        points = rays[hit, :3] + th[:, None] * d + np.float32(0.02) * n
        out[hit] = self._specular_mix(albedo, n, d, cos_v, attr[:, 10], vis, s, lighting, points, angle)
        return out, t, tri, sunlit

    def _specular_mix(self, diffuse: np.ndarray, n: np.ndarray, d: np.ndarray, cos_v: np.ndarray,
                      f0_all: np.ndarray, vis: np.ndarray, s: np.ndarray, lighting: Lighting,
                      points: np.ndarray, angle: float | np.ndarray) -> np.ndarray:
        spec = np.flatnonzero(f0_all > 0)
        if spec.size == 0:
            return diffuse
        f0, ns, ds = f0_all[spec], n[spec], d[spec]
        fresnel = f0 + (1.0 - f0) * (1.0 - cos_v[spec]) ** 5
        r = ds - 2.0 * np.einsum("ij,ij->i", ds, ns)[:, None] * ns
        if lighting.reflections:
            a = angle[spec] if isinstance(angle, np.ndarray) else angle
            reflected = self._mirrored(np.ascontiguousarray(np.hstack([points[spec], r]), np.float32), a, lighting)
        else:
            reflected = np.where(r[:, 2:3] > 0, sky_radiance(r), np.float32(0.06))
        glint = lighting.sun_irradiance * 40.0 * np.exp(-((1.0 - np.clip(_dot3(r, s), -1, 1)) / 2e-3)) * vis[spec]
        mixed = (1.0 - fresnel[:, None]) * diffuse[spec] + fresnel[:, None] * (reflected * 1.2 + glint[:, None])
        diffuse[spec] = mixed
        return diffuse

    def _albedo(self, attr: np.ndarray, bary: np.ndarray, mat: np.ndarray, footprint_m: np.ndarray,
                detail: bool = True) -> np.ndarray:
        """Trilinear mip-mapped structure lookup at the hits' interpolated UVs × aperiodic modulation × tint."""
        tc = attr[:, 3:5] + bary[:, 0:1] * attr[:, 5:7] + bary[:, 1:2] * attr[:, 7:9]
        factor = attr[:, 13:16].copy()
        if detail:
            factor *= noise.modulation(tc[:, 0], tc[:, 1], attr[:, 12], footprint_m, mat, self._noise_table,
                                       self._octaves)
        tc -= np.floor(tc)
        levels = len(self._sizes) - 1
        lod = np.log2(np.maximum(footprint_m * attr[:, 9], np.float32(1.0)))
        np.minimum(lod, np.float32(levels), out=lod)
        l0 = lod.astype(np.int32)
        frac = (lod - l0)[:, None]
        l1 = np.minimum(l0 + 1, levels)
        a = self._texel(mat, tc, l0)
        a += frac * (self._texel(mat, tc, l1) - a)
        return a * factor

    def _texel(self, mat: np.ndarray, tc: np.ndarray, level: np.ndarray) -> np.ndarray:
        size = self._sizes[level]
        ix = np.minimum((tc[:, 0] * size).astype(np.int32), size - 1)
        iy = np.minimum((tc[:, 1] * size).astype(np.int32), size - 1)
        return np.take(self._flat, self._offsets[level] + (mat * size + iy) * size + ix, axis=0)


_PLOTLY_VIEWER = "open3d.visualization.draw_plotly"


def import_open3d() -> Any:
    """``import open3d`` without its plotly/dash viewer, which ray casting never uses.

    ``open3d.visualization`` imports ``draw_plotly`` and with it dash and plotly: half of open3d's
    import (~0.4 of ~0.75 CPU-s), paid by every capture run and every spawned render worker. A
    stand-in module whose three functions say why they are missing takes its place (only when this
    process has not imported open3d already)."""
    if "open3d" not in sys.modules and _PLOTLY_VIEWER not in sys.modules:
        viewer = types.ModuleType(_PLOTLY_VIEWER, "Stand-in: ofs imports open3d without the plotly viewer.")

        def missing(*_args: Any, **_kwargs: Any) -> None:
            raise RuntimeError("open3d's plotly viewer is not loaded in this process "
                               "(ofs_mission.sitl.render.raycast.import_open3d left it out)")

        viewer.get_plotly_fig = viewer.draw_plotly = viewer.draw_plotly_server = missing  # type: ignore[attr-defined]
        sys.modules[_PLOTLY_VIEWER] = viewer
    import open3d

    return open3d


def scenes_created() -> int:
    """How many ray-casting scenes this process has built (their thread pools make ``fork`` unsafe)."""
    return _SCENES[0]


def _dot3(v: np.ndarray, s: np.ndarray) -> np.ndarray:
    """(N, 3) · (3,) element-wise (a BLAS gemv would leave spinning threads behind)."""
    return v[:, 0] * s[0] + v[:, 1] * s[1] + v[:, 2] * s[2]


def _pick_backend(name: str) -> str:
    """``numba`` when importable (or asked for), else the numpy reference."""
    if name not in ("auto", "numba", "numpy"):
        raise ValueError(f"unknown shading backend {name!r}")
    if name == "numpy":
        return name
    try:
        import ofs_mission.sitl.render.kernels  # noqa: F401  (sets numba's threading layer first)
    except ImportError:
        if name == "numba":
            raise
        return "numpy"
    return "numba"


def _mip_pyramid(textures: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Flattened box-filtered mip levels of all tiles: texels (K, 3), level offsets, level sizes."""
    levels = [textures.astype(np.float32)]
    while levels[-1].shape[1] > 1:
        t = levels[-1]
        m, n = t.shape[0], t.shape[1] // 2
        levels.append(t.reshape(m, n, 2, n, 2, 3).mean(axis=(2, 4)))
    sizes = np.array([lv.shape[1] for lv in levels], np.int32)
    offsets = np.cumsum([0] + [lv.shape[0] * lv.shape[1] ** 2 for lv in levels[:-1]]).astype(np.int32)
    flat = np.concatenate([lv.reshape(-1, 3) for lv in levels])
    return flat, offsets, sizes
