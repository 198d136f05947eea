"""Fused per-pixel shading kernels (numba, parallel): the fast path of ``Renderer.shade``.

They compute what the numpy reference in ``raycast.py`` computes (tests compare the two):
``primary_rays`` builds the camera rays, ``prepare`` turns first hits into camera-facing normals,
shadow rays (parked far away where no shadow test is needed, so the whole batch goes to open3d
without a gather) and the specular mask, ``mirror_rays`` builds the one-bounce rays of glass and
water, ``finish`` does the mip-mapped texture lookup times the aperiodic modulation of ``noise.py``
(octave sums from ``noise_kernels.octave_sums``) and the tint, sun/sky/bounce lighting, the Fresnel mix with
the mirrored radiance (or the sky) and a sun glint, and the sky colour for misses; ``truth_maps``
fills depth, normals and material ids. One pass over the pixels instead of ~60 numpy temporaries,
and no BLAS call (OpenBLAS's idle threads spin and would steal the second core from open3d).
``develop_pixels`` and ``encode_normals`` are serial and GIL-free: they run on the capture writer thread.
"""

from __future__ import annotations

import math
import os

import numpy as np

os.environ.setdefault("NUMBA_THREADING_LAYER", "workqueue")  # open3d brings an old TBB

from numba import njit, prange, set_num_threads  # noqa: E402

from ofs_mission.sitl.render.noise_kernels import factors, hit_surface  # noqa: E402


def set_threads(count: int) -> None:
    """Threads the kernels may use (1 inside each render worker process)."""
    set_num_threads(count)


_ZEN = (0.18, 0.32, 0.75)
_HOR = (0.62, 0.72, 0.90)


@njit(cache=True, inline="always")
def _sky(dz: float, c: int) -> float:
    e = math.sqrt(min(max(dz, 0.0), 1.0))
    hor = _HOR[c]
    return hor + (_ZEN[c] - hor) * e


PARKED_M = 1.0e6  # shadow rays of pixels facing away from the sun start this far out along it: they hit nothing


@njit(cache=True, inline="always")
def _park(shadow: np.ndarray, i: int, sun: np.ndarray) -> None:
    for j in range(3):
        shadow[i, j] = PARKED_M * sun[j]
        shadow[i, 3 + j] = sun[j]


@njit(cache=True, parallel=True)
def primary_rays(rc: np.ndarray, r_cw: np.ndarray, origin: np.ndarray, out: np.ndarray) -> None:
    """(N, 6) world rays from camera-frame unit directions: ``out[:, 3:] = rc @ r_cw.T`` (no BLAS threads)."""
    for i in prange(rc.shape[0]):
        for j in range(3):
            out[i, j] = origin[j]
            out[i, 3 + j] = rc[i, 0] * r_cw[j, 0] + rc[i, 1] * r_cw[j, 1] + rc[i, 2] * r_cw[j, 2]


@njit(cache=True, parallel=True, fastmath=True, error_model="numpy")
def prepare(t: np.ndarray, tri: np.ndarray, rays: np.ndarray, attr: np.ndarray, sun: np.ndarray,
            normals: np.ndarray, cos_v: np.ndarray, cos_s: np.ndarray, shadow: np.ndarray,
            specular: np.ndarray) -> None:
    """Camera-facing normals, |cos| to the viewer and the sun, shadow rays and the specular mask of every hit.

    Pixels that miss or face away from the sun get a parked shadow ray (far out, pointing away), so
    the whole batch goes to the occlusion test without a gather and those rays cost nothing there.
    """
    for i in prange(t.shape[0]):
        k = tri[i]
        if k < 0:
            cos_s[i] = 0.0
            cos_v[i] = 1.0
            specular[i] = False
            _park(shadow, i, sun)
            continue
        nx, ny, nz = attr[k, 0], attr[k, 1], attr[k, 2]
        c = nx * rays[i, 3] + ny * rays[i, 4] + nz * rays[i, 5]
        if c > 0:
            nx, ny, nz = -nx, -ny, -nz
        normals[i, 0], normals[i, 1], normals[i, 2] = nx, ny, nz
        cos_v[i] = abs(c)
        cos_s[i] = max(nx * sun[0] + ny * sun[1] + nz * sun[2], 0.0)
        specular[i] = attr[k, 10] > 0
        if cos_s[i] > 0:
            for j in range(3):
                shadow[i, j] = rays[i, j] + t[i] * rays[i, 3 + j] + 0.02 * normals[i, j]
                shadow[i, 3 + j] = sun[j]
        else:
            _park(shadow, i, sun)


@njit(cache=True, parallel=True, fastmath=True, error_model="numpy")
def mirror_rays(index: np.ndarray, t: np.ndarray, rays: np.ndarray, normals: np.ndarray) -> np.ndarray:
    """(M, 6) one-bounce rays of the pixels in ``index``: from just off the surface, mirrored about the normal."""
    out = np.empty((index.shape[0], 6), np.float32)
    for m in prange(index.shape[0]):
        i = index[m]
        dn = rays[i, 3] * normals[i, 0] + rays[i, 4] * normals[i, 1] + rays[i, 5] * normals[i, 2]
        for j in range(3):
            out[m, j] = rays[i, j] + t[i] * rays[i, 3 + j] + 0.02 * normals[i, j]
            out[m, 3 + j] = rays[i, 3 + j] - 2.0 * dn * normals[i, j]
    return out


@njit(cache=True, parallel=True)
def scatter_rows(index: np.ndarray, values: np.ndarray, out: np.ndarray) -> None:
    """``out[index] = values`` for (M, 3) rows, in parallel."""
    for m in prange(index.shape[0]):
        for j in range(values.shape[1]):
            out[index[m], j] = values[m, j]


@njit(cache=True, parallel=True)
def truth_maps(t: np.ndarray, tri: np.ndarray, rc: np.ndarray, tri_normals: np.ndarray, tri_material: np.ndarray,
               depth: np.ndarray, normal: np.ndarray, material: np.ndarray) -> None:
    """Per-pixel z-depth (inf on a miss), outward normal (0 on a miss) and material id (0 on a miss)."""
    for i in prange(t.shape[0]):
        k = tri[i]
        if k < 0:
            depth[i] = np.inf
            material[i] = 0
            for j in range(3):
                normal[i, j] = 0.0
            continue
        depth[i] = t[i] * rc[i, 2]
        material[i] = tri_material[k]
        for j in range(3):
            normal[i, j] = tri_normals[k, j]


@njit(cache=True, parallel=True, fastmath=True, error_model="numpy")
def finish(t: np.ndarray, tri: np.ndarray, bary: np.ndarray, rays: np.ndarray, attr: np.ndarray,
           normals: np.ndarray, cos_v: np.ndarray, cos_s: np.ndarray, occluded: np.ndarray, flat: np.ndarray,
           offsets: np.ndarray, sizes: np.ndarray, angle: np.ndarray, sun: np.ndarray, sun_irr: float,
           sky_irr: float, reflection: np.ndarray, use_reflection: bool, table: np.ndarray, sums: np.ndarray,
           detail: bool, out: np.ndarray, vis: np.ndarray) -> None:
    """Radiance of every pixel (sky for misses) and whether the sun reaches it (``vis``).

    ``sums`` holds ``noise_kernels.octave_sums`` of the pixels; ``detail`` False leaves the modulation
    out (mirrored rays: reflections are blurred anyway)."""
    levels = sizes.shape[0] - 1
    for i in prange(t.shape[0]):
        k = tri[i]
        if k < 0:
            vis[i] = False
            for c in range(3):
                out[i, c] = _sky(rays[i, 5], c)
            continue
        sunlit = cos_s[i] > 0 and not occluded[i]
        vis[i] = sunlit
        uf, vf, footprint = hit_surface(i, k, t, bary, attr, cos_v, angle)  # as octave_sums found them
        u = uf - np.floor(uf)  # np.floor of a float32 is an instruction, math.floor a C call
        v = vf - np.floor(vf)
        lod = min(math.log2(max(footprint * attr[k, 9], 1.0)), float(levels))
        l0 = int(lod)
        frac = lod - l0
        l1 = min(l0 + 1, levels)
        mat = int(attr[k, 11])
        s0, s1 = sizes[l0], sizes[l1]
        i0 = offsets[l0] + (mat * s0 + min(int(v * s0), s0 - 1)) * s0 + min(int(u * s0), s0 - 1)
        i1 = offsets[l1] + (mat * s1 + min(int(v * s1), s1 - 1)) * s1 + min(int(u * s1), s1 - 1)
        m0, m1, m2 = factors(uf, vf, attr[k, 12], footprint, mat, table, sums[i, 0], sums[i, 1]) if detail \
            else (1.0, 1.0, 1.0)
        lit = 1.0 if sunlit else 0.0
        sky_w = 0.6 + 0.4 * normals[i, 2]
        light = sun_irr * cos_s[i] * lit + (sky_irr - 0.08) * sky_w + 0.08
        f0 = attr[k, 10]
        fresnel, rz, glint = 0.0, 0.0, 0.0
        if f0 > 0:
            cv = 1.0 - cos_v[i]
            fresnel = f0 + (1.0 - f0) * cv * cv * cv * cv * cv
            dn = rays[i, 3] * normals[i, 0] + rays[i, 4] * normals[i, 1] + rays[i, 5] * normals[i, 2]
            rx = rays[i, 3] - 2.0 * dn * normals[i, 0]
            ry = rays[i, 4] - 2.0 * dn * normals[i, 1]
            rz = rays[i, 5] - 2.0 * dn * normals[i, 2]
            rs = min(max(rx * sun[0] + ry * sun[1] + rz * sun[2], -1.0), 1.0)
            glint = sun_irr * 40.0 * math.exp(-((1.0 - rs) / 2e-3)) * lit
        for c in range(3):
            a0 = flat[i0, c]
            mod = m0 if c == 0 else (m1 if c == 1 else m2)
            diffuse = (a0 + frac * (flat[i1, c] - a0)) * (mod * attr[k, 13 + c]) * light
            if f0 > 0:
                if use_reflection:
                    reflected = reflection[i, c]
                else:
                    reflected = _sky(rz, c) if rz > 0 else 0.06
                diffuse = (1.0 - fresnel) * diffuse + fresnel * (reflected * 1.2 + glint)
            out[i, c] = diffuse


@njit(cache=True, nogil=True, fastmath=True, error_model="numpy")
def develop_pixels(x: np.ndarray, vignette: np.ndarray, gain_rgb: np.ndarray, full_well: float, read_noise: float,
                   noise: np.ndarray, lut: np.ndarray, out: np.ndarray) -> None:
    """Vignetting, exposure × white balance, Poisson–Gaussian noise and the sRGB LUT in one pass.

    Serial and GIL-free: the capture writer thread develops frame k while the renderer casts frame
    k + 1 (numba's workqueue layer must not run parallel kernels from two threads at once).
    """
    h, w = x.shape[0], x.shape[1]
    top = lut.shape[0] - 1
    for r in range(h):
        for c in range(w):
            vig = vignette[r, c]
            for k in range(3):
                s = min(max(x[r, c, k] * vig * gain_rgb[k], 0.0), 1.0)
                s += math.sqrt(s / full_well + read_noise * read_noise) * noise[(r * w + c) * 3 + k]
                idx = int(s * top + 0.5)
                out[r, c, k] = lut[min(max(idx, 0), top)]


@njit(cache=True, nogil=True)
def encode_normals(normal: np.ndarray) -> np.ndarray:
    """Unit normals (..., 3) float32 → int8 × 127, rounded half to even like ``np.round``."""
    flat = normal.reshape(-1)
    out = np.empty(flat.shape[0], np.int8)
    for i in range(flat.shape[0]):
        out[i] = np.int8(np.rint(flat[i] * np.float32(127.0)))
    return out.reshape(normal.shape)
