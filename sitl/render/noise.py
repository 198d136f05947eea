"""Aperiodic albedo modulation: hashed value noise over rotated octaves, per-cell tones, a slow hue drift.

This is the numpy reference and the parameter tables; ``noise_kernels.octave_sums`` and ``factors``
evaluate the same maths per pixel (tests compare the two). A surface point is given by its metric
texture coordinates (UV × tile size, per-face offsets already baked into the mesh UVs). The lattice values come from
an integer hash, so there is no tile: the hash input repeats only after ~2^16 lattice cells (over
2 km even for the finest octave of any material); each octave is rotated by the
golden angle and shifted, so lattice axes do not line up either. Octaves finer than ~2 pixels of
the hit's footprint fade out (no aliasing, the image averages what it cannot resolve), and so do
cell tones whose cells are smaller than a pixel.
"""

from __future__ import annotations

import math

import numpy as np

from ofs_mission.sitl.scene.materials import MATERIAL_COUNT, MATERIALS

OCTAVES = 5
LACUNARITY = 3.0
HUE_WAVELENGTH_M = 9.0
VALUE_STD = 0.428  # standard deviation of one value-noise octave (uniform lattice values, smoothstep); tested
_GOLDEN = math.pi * (3.0 - math.sqrt(5.0))
CELL_SEED, HUE_SEED = 1009, 2017


def octave_table() -> np.ndarray:
    """(OCTAVES, 5) float32: wavelength / finest wavelength, cos and sin of the octave's rotation, offset, inverse."""
    k = np.arange(OCTAVES)
    return np.column_stack([LACUNARITY**k, np.cos(_GOLDEN * k), np.sin(_GOLDEN * k),
                            17.17 * k + 0.5, LACUNARITY**-k]).astype(np.float32)


def material_table() -> np.ndarray:
    """(MATERIAL_COUNT, 8) float32 per material: octave amplitude, finest wavelength, gain, hue, cells u/v,
    cell amplitude, 1 / finest wavelength."""
    table = np.zeros((MATERIAL_COUNT, 8), np.float32)
    for m in MATERIALS:
        norm = VALUE_STD * math.sqrt(sum(m.noise_gain ** (2 * k) for k in range(OCTAVES)))
        table[m.id] = (m.noise_amp / norm, m.noise_fine_m, m.noise_gain, m.hue_amp, m.cells[0], m.cells[1],
                       m.cell_amp, 1.0 / m.noise_fine_m)
    return table


def lattice(ix: np.ndarray, iy: np.ndarray, seed: np.ndarray | int) -> np.ndarray:
    """Hash of integer lattice points to [-1, 1] (int64 arithmetic, same bits as the numba kernel)."""
    h = (ix * 374761393 + iy * 668265263 + np.asarray(seed, np.int64) * 1442695041) & 0xFFFFFFFF
    h = ((h ^ (h >> 13)) * 1274126177) & 0xFFFFFFFF
    h = h ^ (h >> 16)
    return h.astype(np.float64) * (2.0 / 4294967295.0) - 1.0


def value_noise(x: np.ndarray, y: np.ndarray, seed: np.ndarray | int) -> np.ndarray:
    """Smoothstep-interpolated lattice noise at (x, y) in lattice units."""
    fx, fy = np.floor(x), np.floor(y)
    ix, iy = fx.astype(np.int64), fy.astype(np.int64)
    tx, ty = x - fx, y - fy
    sx, sy = tx * tx * (3.0 - 2.0 * tx), ty * ty * (3.0 - 2.0 * ty)
    a, b = lattice(ix, iy, seed), lattice(ix + 1, iy, seed)
    c, d = lattice(ix, iy + 1, seed), lattice(ix + 1, iy + 1, seed)
    top = a + sx * (b - a)
    return top + sy * (c + sx * (d - c) - top)


def modulation(u: np.ndarray, v: np.ndarray, tile_m: np.ndarray, footprint_m: np.ndarray, material: np.ndarray,
               table: np.ndarray, octaves: np.ndarray) -> np.ndarray:
    """(N, 3) albedo factors at tile coordinates (u, v) (not wrapped) of materials ``material``."""
    p = table[material].astype(np.float64)
    um, vm = u.astype(np.float64) * tile_m, v.astype(np.float64) * tile_m
    fp = np.maximum(footprint_m.astype(np.float64), 1e-6)
    g = np.zeros(len(u))
    w = np.ones(len(u))
    for k in range(OCTAVES):
        lam = p[:, 1] * octaves[k, 0]
        fade = np.clip((lam / fp - 2.0) * 0.5, 0.0, 1.0)
        c, s, off = float(octaves[k, 1]), float(octaves[k, 2]), float(octaves[k, 3])
        x, y = (c * um - s * vm) / lam + off, (s * um + c * vm) / lam + off
        live = fade > 0
        if live.any():
            g[live] += (w * fade)[live] * value_noise(x[live], y[live], material[live] * 16 + k)
        w *= p[:, 2]
    out = np.repeat(np.exp(p[:, 0] * g)[:, None], 3, axis=1)
    cells = p[:, 6] > 0
    if cells.any():
        cu, cv = p[cells, 4], p[cells, 5]
        size = np.minimum(tile_m[cells] / cu, tile_m[cells] / cv)
        fade = np.clip((size / fp[cells] - 1.0) * 0.5, 0.0, 1.0)
        ix, iy = np.floor(u[cells] * cu).astype(np.int64), np.floor(v[cells] * cv).astype(np.int64)
        out[cells] *= (1.0 + p[cells, 6] * fade * lattice(ix, iy, material[cells] + CELL_SEED))[:, None]
    hue = p[:, 3] > 0
    if hue.any():
        h = p[hue, 3] * value_noise(um[hue] / HUE_WAVELENGTH_M, vm[hue] / HUE_WAVELENGTH_M, HUE_SEED) / VALUE_STD
        out[hue, 0] *= 1.0 + h
        out[hue, 2] *= 1.0 - h
    return out.astype(np.float32)
