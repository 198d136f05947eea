"""The aperiodic albedo modulation of ``noise.py`` as a numba kernel: same hash, same octaves, same fades.

``octave_sums`` works on blocks of pixels: it lists every (pixel, octave) lattice evaluation the
footprint leaves alive (octaves finer than ~2 pixels fade out and are never evaluated), evaluates
the list in one branch-free loop that LLVM turns into SIMD code, and sums each pixel's octaves in
their order; ``kernels.finish`` then applies the exponent, cell tones and hue drift (``factors``)
where it already has the pixel's surface point. ``noise.modulation`` is the numpy reference (a test
compares whole renders of the two).
"""

from __future__ import annotations

import math
import os

import numpy as np

os.environ.setdefault("NUMBA_THREADING_LAYER", "workqueue")  # open3d brings an old TBB (as in kernels.py)

from numba import njit, prange  # noqa: E402

_CELL_SEED, _HUE_SEED, _HUE_M, _VALUE_STD = 1009, 2017, 9.0, 0.428  # as in noise.py (a test checks)
_A, _B, _C, _M = 374761393, 668265263, 1442695041, 0xFFFFFFFF  # the hash of noise.lattice
BLOCK = 4096  # pixels per block: the evaluation list of a block stays in L2


@njit(cache=True, inline="always")
def _finalise(h: int) -> float:
    h &= _M
    h = ((h ^ (h >> 13)) * 1274126177) & _M
    h = h ^ (h >> 16)
    return h * (2.0 / 4294967295.0) - 1.0


@njit(cache=True, inline="always")
def _lattice(ix: int, iy: int, seed: int) -> float:
    return _finalise(ix * _A + iy * _B + seed * _C)


@njit(cache=True, inline="always")
def _value(x: float, y: float, seed: int) -> float:
    fx, fy = np.floor(x), np.floor(y)
    base = np.int64(fx) * _A + np.int64(fy) * _B + seed * _C  # the four corners share the linear part of the hash
    tx, ty = x - fx, y - fy
    sx, sy = tx * tx * (3.0 - 2.0 * tx), ty * ty * (3.0 - 2.0 * ty)
    a, b = _finalise(base), _finalise(base + _A)
    c, d = _finalise(base + _B), _finalise(base + _A + _B)
    top = a + sx * (b - a)
    return top + sy * (c + sx * (d - c) - top)


@njit(cache=True, inline="always")
def _fade(wavelength_over_fp: float, knee: float) -> float:
    return min(max((wavelength_over_fp - knee) * 0.5, 0.0), 1.0)


@njit(cache=True, inline="always")
def _cells_and_hue(f: float, u: float, v: float, tile_m: float, inv_fp: float, mat: int,
                   table: np.ndarray, hue_value: float) -> tuple[float, float, float]:
    cell_amp = table[mat, 6]
    if cell_amp > 0:
        cu, cv = table[mat, 4], table[mat, 5]
        fade = _fade(min(tile_m / cu, tile_m / cv) * inv_fp, 1.0)
        f *= 1.0 + cell_amp * fade * _lattice(int(np.floor(u * cu)), int(np.floor(v * cv)), mat + _CELL_SEED)
    hue = table[mat, 3]
    if hue > 0:
        h = hue * hue_value / _VALUE_STD
        return f * (1.0 + h), f, f * (1.0 - h)
    return f, f, f


@njit(cache=True, inline="always")
def hit_surface(i: int, k: int, t: np.ndarray, bary: np.ndarray, attr: np.ndarray, cos_v: np.ndarray,
                angle: np.ndarray) -> tuple[float, float, float]:
    """Unwrapped tile coordinates (u, v) and footprint [m] of pixel ``i`` on triangle ``k`` (as ``finish``)."""
    a = angle[i] if angle.shape[0] > 1 else angle[0]
    footprint = t[i] * a / max(cos_v[i], 0.25)
    uf = attr[k, 3] + bary[i, 0] * attr[k, 5] + bary[i, 1] * attr[k, 7]
    vf = attr[k, 4] + bary[i, 0] * attr[k, 6] + bary[i, 1] * attr[k, 8]
    return uf, vf, footprint


@njit(cache=True, inline="always")
def factors(u: float, v: float, tile_m: float, footprint: float, mat: int, table: np.ndarray, octave_sum: float,
            hue_value: float) -> tuple[float, float, float]:
    """``noise.modulation``'s (r, g, b) from the octave sum and hue noise ``octave_sums`` found for the pixel."""
    return _cells_and_hue(math.exp(table[mat, 0] * octave_sum), u, v, tile_m,
                          1.0 / max(footprint, 1e-6), mat, table, hue_value)


@njit(cache=True, parallel=True, fastmath=True, error_model="numpy")
def octave_sums(t: np.ndarray, tri: np.ndarray, bary: np.ndarray, attr: np.ndarray, cos_v: np.ndarray,
                angle: np.ndarray, table: np.ndarray, octaves: np.ndarray, out: np.ndarray) -> None:
    """(N, 2): the faded octave sum and the hue noise of every hit (``factors`` turns them into albedo factors)."""
    n, noct = t.shape[0], octaves.shape[0]
    for b in prange((n + BLOCK - 1) // BLOCK):
        lo = b * BLOCK
        hi = min(lo + BLOCK, n)
        cap = (hi - lo) * (noct + 1)
        x, y, weight, value = np.empty(cap), np.empty(cap), np.empty(cap), np.empty(cap)
        seed, pixel = np.empty(cap, np.int64), np.empty(cap, np.int64)
        m = 0
        for i in range(lo, hi):
            out[i, 0], out[i, 1] = 0.0, 0.0
            k = tri[i]
            if k < 0:
                continue
            uf, vf, footprint = hit_surface(i, k, t, bary, attr, cos_v, angle)
            mat = int(attr[k, 11])
            tile_m = attr[k, 12]
            um, vm = uf * tile_m, vf * tile_m
            inv_fp = 1.0 / max(footprint, 1e-6)
            fine, gain, inv_fine = table[mat, 1], table[mat, 2], table[mat, 7]
            w = 1.0
            if table[mat, 0] > 0:
                for o in range(noct):
                    fade = _fade(fine * octaves[o, 0] * inv_fp, 2.0)
                    if fade > 0:
                        c, s, off, inv = octaves[o, 1], octaves[o, 2], octaves[o, 3], inv_fine * octaves[o, 4]
                        x[m], y[m] = (c * um - s * vm) * inv + off, (s * um + c * vm) * inv + off
                        weight[m], seed[m], pixel[m] = w * fade, mat * 16 + o, i
                        m += 1
                    w *= gain
            if table[mat, 3] > 0:
                x[m], y[m] = um * (1.0 / _HUE_M), vm * (1.0 / _HUE_M)
                weight[m], seed[m], pixel[m] = -1.0, _HUE_SEED, i
                m += 1
        for j in range(m):  # branch-free: vectorised
            value[j] = _value(x[j], y[j], seed[j])
        for j in range(m):  # a pixel's octaves were listed in order: summed as noise.modulation sums them
            if weight[j] < 0:
                out[pixel[j], 1] = value[j]
            else:
                out[pixel[j], 0] += weight[j] * value[j]
