"""View-dependent colour from SH up to degree 3 (numba): forward and hand-written backward, directions included.

``rgb = max(Σ_k c_k B_k(d) + 0.5, 0)`` with ``d = (mean − centre) / |mean − centre|`` and the 3DGS
constants of ``sh.py``; the backward returns the coefficient gradients and the gradient reaching the
means through ``d``. float64 arithmetic, float32 or float64 arrays.
"""

from __future__ import annotations

import math
import os

import numpy as np

os.environ.setdefault("NUMBA_THREADING_LAYER", "workqueue")

from numba import njit, prange  # noqa: E402

from ofs_mission.recon.splat.sh import C0, C1, C2, C3  # noqa: E402

B20, B21, B22, B23, B24 = C2
B30, B31, B32, B33, B34, B35, B36 = C3
CHUNKS = 64  # parallel work items of colour_forward


@njit(cache=True, inline="always")
def _bases(x: float, y: float, z: float, degree: int, out: np.ndarray) -> None:
    xx, yy, zz = x * x, y * y, z * z  # unconditional: numba's parfor lowering mishandles names set in a branch
    out[0] = C0
    if degree >= 1:
        out[1], out[2], out[3] = -C1 * y, C1 * z, -C1 * x
    if degree >= 2:
        out[4], out[5] = B20 * x * y, B21 * y * z
        out[6], out[7], out[8] = B22 * (2 * zz - xx - yy), B23 * x * z, B24 * (xx - yy)
    if degree >= 3:
        out[9], out[10] = B30 * y * (3 * xx - yy), B31 * x * y * z
        out[11], out[12] = B32 * y * (4 * zz - xx - yy), B33 * z * (2 * zz - 3 * xx - 3 * yy)
        out[13], out[14], out[15] = B34 * x * (4 * zz - xx - yy), B35 * z * (xx - yy), B36 * x * (xx - 3 * yy)


@njit(cache=True, inline="always")
def _dbases(x: float, y: float, z: float, degree: int, dx: np.ndarray, dy: np.ndarray, dz: np.ndarray) -> None:
    """∂B_k/∂x, ∂y, ∂z at the unit direction (x, y, z), components taken as independent."""
    xx, yy, zz = x * x, y * y, z * z
    dx[:] = 0.0
    dy[:] = 0.0
    dz[:] = 0.0
    if degree >= 1:
        dy[1], dz[2], dx[3] = -C1, C1, -C1
    if degree >= 2:
        dx[4], dy[4] = B20 * y, B20 * x
        dy[5], dz[5] = B21 * z, B21 * y
        dx[6], dy[6], dz[6] = -2 * B22 * x, -2 * B22 * y, 4 * B22 * z
        dx[7], dz[7] = B23 * z, B23 * x
        dx[8], dy[8] = 2 * B24 * x, -2 * B24 * y
    if degree >= 3:
        dx[9], dy[9] = 6 * B30 * x * y, B30 * (3 * xx - 3 * yy)
        dx[10], dy[10], dz[10] = B31 * y * z, B31 * x * z, B31 * x * y
        dx[11], dy[11], dz[11] = -2 * B32 * x * y, B32 * (4 * zz - xx - 3 * yy), 8 * B32 * y * z
        dx[12], dy[12], dz[12] = -6 * B33 * x * z, -6 * B33 * y * z, B33 * (6 * zz - 3 * xx - 3 * yy)
        dx[13], dy[13], dz[13] = B34 * (4 * zz - 3 * xx - yy), -2 * B34 * x * y, 8 * B34 * x * z
        dx[14], dy[14], dz[14] = 2 * B35 * x * z, -2 * B35 * y * z, B35 * (xx - yy)
        dx[15], dy[15] = B36 * (3 * xx - 3 * yy), -6 * B36 * x * y


@njit(cache=True, inline="always")
def _unit(means: np.ndarray, i: int, centre: np.ndarray) -> tuple:
    vx, vy, vz = means[i, 0] - centre[0], means[i, 1] - centre[1], means[i, 2] - centre[2]
    n = max(math.sqrt(vx * vx + vy * vy + vz * vz), 1e-12)
    return vx / n, vy / n, vz / n, n


@njit(cache=True, inline="always")
def _higher(rest: np.ndarray, codes: np.ndarray, decoder: np.ndarray, compact: bool, i: int, k: int,
            out: np.ndarray) -> None:
    """Gaussian i's higher-order coefficients 1 … k − 1 into out (15, 3): stored, or its code decoded."""
    for j in range(k - 1):
        for ch in range(3):
            if compact:
                s = 0.0
                for d in range(codes.shape[1]):
                    s += decoder[j * 3 + ch, d] * codes[i, d]
                out[j, ch] = s
            else:
                out[j, ch] = rest[i, j, ch]


@njit(cache=True, parallel=True)
def colour_forward(dc: np.ndarray, rest: np.ndarray, codes: np.ndarray, decoder: np.ndarray, compact: bool,
                   means: np.ndarray, centre: np.ndarray, degree: int, rgb: np.ndarray) -> None:
    """rgb (N, 3) from the DC (N, 3) and either ``rest`` (N, 15, 3) or ``codes`` (N, D) through ``decoder`` (45, D)."""
    k = (degree + 1) ** 2
    n = means.shape[0]
    for chunk in prange(CHUNKS):  # scratch arrays once per chunk, not once per Gaussian
        b = np.empty(16)
        hi = np.empty((15, 3))
        for i in range(chunk * n // CHUNKS, (chunk + 1) * n // CHUNKS):
            x, y, z, _ = _unit(means, i, centre)
            _bases(x, y, z, degree, b)
            _higher(rest, codes, decoder, compact, i, k, hi)
            for ch in range(3):
                s = 0.5 + b[0] * dc[i, ch]
                for j in range(1, k):
                    s += b[j] * hi[j - 1, ch]
                rgb[i, ch] = max(s, 0.0)


@njit(cache=True, inline="always")
def _zero_grads(g_dc: np.ndarray, g_rest: np.ndarray, g_codes: np.ndarray, g_means: np.ndarray, compact: bool,
                i: int) -> None:
    for ch in range(3):
        g_dc[i, ch] = 0.0
        g_means[i, ch] = 0.0
    if compact:
        for d in range(g_codes.shape[1]):
            g_codes[i, d] = 0.0
    else:
        for j in range(15):
            for ch in range(3):
                g_rest[i, j, ch] = 0.0


@njit(cache=True, parallel=True)
def colour_backward(dc: np.ndarray, rest: np.ndarray, codes: np.ndarray, decoder: np.ndarray, compact: bool,
                    means: np.ndarray, centre: np.ndarray, degree: int, rgb: np.ndarray, g_rgb: np.ndarray,
                    g_dc: np.ndarray, g_rest: np.ndarray, g_codes: np.ndarray, g_decoder: np.ndarray,
                    g_means: np.ndarray, workers: int) -> None:
    """Gradients of ⟨g_rgb, rgb⟩ for the DC, the rest or the codes and the decoder, and the means (direction)."""
    n = means.shape[0]
    k = (degree + 1) ** 2
    dec = np.zeros((workers, decoder.shape[0], decoder.shape[1]))
    chunk = (n + workers - 1) // workers
    for wk in prange(workers):
        b, dx, dy, dz = np.empty(16), np.empty(16), np.empty(16), np.empty(16)
        hi = np.empty((15, 3))
        g_hi = np.zeros((15, 3))
        for i in range(wk * chunk, min(n, (wk + 1) * chunk)):
            if g_rgb[i, 0] == 0.0 and g_rgb[i, 1] == 0.0 and g_rgb[i, 2] == 0.0:
                _zero_grads(g_dc, g_rest, g_codes, g_means, compact, i)  # off screen: exactly zero
                continue
            x, y, z, nrm = _unit(means, i, centre)
            _bases(x, y, z, degree, b)
            _dbases(x, y, z, degree, dx, dy, dz)
            _higher(rest, codes, decoder, compact, i, k, hi)
            gx = gy = gz = 0.0
            for ch in range(3):
                g = g_rgb[i, ch] if rgb[i, ch] > 0.0 else 0.0
                g_dc[i, ch] = b[0] * g
                for j in range(1, k):
                    g_hi[j - 1, ch] = b[j] * g
                    c = hi[j - 1, ch]
                    gx += dx[j] * c * g
                    gy += dy[j] * c * g
                    gz += dz[j] * c * g
            dot = x * gx + y * gy + z * gz
            g_means[i, 0] = (gx - x * dot) / nrm
            g_means[i, 1] = (gy - y * dot) / nrm
            g_means[i, 2] = (gz - z * dot) / nrm
            if compact:
                for d in range(codes.shape[1]):
                    s = 0.0
                    for j in range(k - 1):
                        for ch in range(3):
                            s += decoder[j * 3 + ch, d] * g_hi[j, ch]
                    g_codes[i, d] = s
                for j in range(k - 1):
                    for ch in range(3):
                        for d in range(codes.shape[1]):
                            dec[wk, j * 3 + ch, d] += g_hi[j, ch] * codes[i, d]
            else:
                for j in range(15):
                    for ch in range(3):
                        g_rest[i, j, ch] = g_hi[j, ch] if j < k - 1 else 0.0
    for r in range(decoder.shape[0]):
        for d in range(decoder.shape[1]):
            s = 0.0
            for wk in range(workers):
                s += dec[wk, r, d]
            g_decoder[r, d] = s
