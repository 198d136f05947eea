"""EWA projection of 3D Gaussians to screen conics (numba), forward and hand-written backward.

Conventions follow 3DGS / gsplat: quaternions (w, x, y, z), log-scales, camera ``x_c = R x + t``
(OpenCV axes), pinhole ``u = fx x/z + cx``, the Jacobian evaluated at a frustum-clamped x/z, y/z,
a 0.3 px² low-pass added to the screen covariance, conic = its inverse stored as (a, b, c) with
``power = -0.5 (a dx² + c dy²) - b dx dy``. All arithmetic is float64.
"""

from __future__ import annotations

import math
import os

import numpy as np

os.environ.setdefault("NUMBA_THREADING_LAYER", "workqueue")

from numba import njit, prange  # noqa: E402

EPS2D = 0.3
NEAR_M = 0.01
CHUNKS = 64  # parallel work items of the per-Gaussian loops


@njit(cache=True, inline="always")
def _rotation(q: np.ndarray, i: int, r: np.ndarray) -> float:
    """Unit rotation of quaternion ``q[i]`` into ``r`` (3, 3); returns the quaternion's norm."""
    w, x, y, z = q[i, 0], q[i, 1], q[i, 2], q[i, 3]
    n = math.sqrt(w * w + x * x + y * y + z * z)
    w, x, y, z = w / n, x / n, y / n, z / n
    r[0, 0] = 1 - 2 * (y * y + z * z)
    r[0, 1] = 2 * (x * y - w * z)
    r[0, 2] = 2 * (x * z + w * y)
    r[1, 0] = 2 * (x * y + w * z)
    r[1, 1] = 1 - 2 * (x * x + z * z)
    r[1, 2] = 2 * (y * z - w * x)
    r[2, 0] = 2 * (x * z - w * y)
    r[2, 1] = 2 * (y * z + w * x)
    r[2, 2] = 1 - 2 * (x * x + y * y)
    return n


@njit(cache=True, inline="always")
def _frame(means: np.ndarray, i: int, rot: np.ndarray, trans: np.ndarray, t: np.ndarray) -> None:
    for k in range(3):
        t[k] = rot[k, 0] * means[i, 0] + rot[k, 1] * means[i, 1] + rot[k, 2] * means[i, 2] + trans[k]


@njit(cache=True, inline="always")
def _jacobian(t: np.ndarray, intr: np.ndarray, lim: np.ndarray, jac: np.ndarray) -> tuple:
    """2×3 perspective Jacobian at the clamped x/z, y/z; returns (tx_c, ty_c, clamped_x, clamped_y)."""
    fx, fy = intr[0], intr[1]
    tz = t[2]
    rx = min(max(t[0] / tz, -lim[0]), lim[1])
    ry = min(max(t[1] / tz, -lim[2]), lim[3])
    cxl = rx != t[0] / tz
    cyl = ry != t[1] / tz
    tx, ty = rx * tz, ry * tz
    jac[0, 0] = fx / tz
    jac[0, 1] = 0.0
    jac[0, 2] = -fx * tx / (tz * tz)
    jac[1, 0] = 0.0
    jac[1, 1] = fy / tz
    jac[1, 2] = -fy * ty / (tz * tz)
    return tx, ty, cxl, cyl


@njit(cache=True, inline="always")
def _cov_world(rm: np.ndarray, s: np.ndarray, m: np.ndarray, sigma: np.ndarray) -> None:
    for a in range(3):
        for b in range(3):
            m[a, b] = rm[a, b] * s[b]
    for a in range(3):
        for b in range(3):
            sigma[a, b] = m[a, 0] * m[b, 0] + m[a, 1] * m[b, 1] + m[a, 2] * m[b, 2]


@njit(cache=True, parallel=True)
def project_forward(means: np.ndarray, log_scales: np.ndarray, quats: np.ndarray, rot: np.ndarray,
                    trans: np.ndarray, intr: np.ndarray, lim: np.ndarray, mean2d: np.ndarray,
                    conic: np.ndarray, cov2d: np.ndarray, depth: np.ndarray, valid: np.ndarray) -> None:
    """Per Gaussian: screen mean, conic (a, b, c), screen covariance (xx, xy, yy), depth, valid (z > near)."""
    n = means.shape[0]
    for chunk in prange(CHUNKS):  # scratch arrays once per chunk, not once per Gaussian
        s = np.empty(3)
        t = np.empty(3)
        rm = np.empty((3, 3))
        m = np.empty((3, 3))
        sigma = np.empty((3, 3))
        jac = np.empty((2, 3))
        tm = np.empty((2, 3))
        for i in range(chunk * n // CHUNKS, (chunk + 1) * n // CHUNKS):
            _frame(means, i, rot, trans, t)
            depth[i] = t[2]
            if t[2] <= NEAR_M:
                valid[i] = False
                continue
            for k in range(3):
                s[k] = math.exp(log_scales[i, k])
            _rotation(quats, i, rm)
            _cov_world(rm, s, m, sigma)
            _jacobian(t, intr, lim, jac)
            for a in range(2):  # T = J W
                for b in range(3):
                    tm[a, b] = jac[a, 0] * rot[0, b] + jac[a, 1] * rot[1, b] + jac[a, 2] * rot[2, b]
            cxx = cxy = cyy = 0.0
            for a in range(3):
                for b in range(3):
                    cxx += tm[0, a] * sigma[a, b] * tm[0, b]
                    cxy += tm[0, a] * sigma[a, b] * tm[1, b]
                    cyy += tm[1, a] * sigma[a, b] * tm[1, b]
            cxx += EPS2D
            cyy += EPS2D
            det = cxx * cyy - cxy * cxy
            if det <= 1e-12:
                valid[i] = False
                continue
            valid[i] = True
            cov2d[i, 0], cov2d[i, 1], cov2d[i, 2] = cxx, cxy, cyy
            conic[i, 0], conic[i, 1], conic[i, 2] = cyy / det, -cxy / det, cxx / det
            mean2d[i, 0] = intr[0] * t[0] / t[2] + intr[2]
            mean2d[i, 1] = intr[1] * t[1] / t[2] + intr[3]


@njit(cache=True, parallel=True)
def project_backward(means: np.ndarray, log_scales: np.ndarray, quats: np.ndarray, rot: np.ndarray,
                     trans: np.ndarray, intr: np.ndarray, lim: np.ndarray, conic: np.ndarray, valid: np.ndarray,
                     g_mean2d: np.ndarray, g_conic: np.ndarray, g_means: np.ndarray, g_log_scales: np.ndarray,
                     g_quats: np.ndarray) -> None:
    """Chain rule of ``project_forward``: screen-mean and conic gradients → mean, log-scale, quaternion ones."""
    n = means.shape[0]
    fx, fy = intr[0], intr[1]
    for chunk in prange(CHUNKS):  # scratch arrays once per chunk, not once per Gaussian
        s = np.empty(3)
        t = np.empty(3)
        rm = np.empty((3, 3))
        m = np.empty((3, 3))
        sigma = np.empty((3, 3))
        jac = np.empty((2, 3))
        tm = np.empty((2, 3))
        g2 = np.empty((2, 2))
        g_sigma = np.empty((3, 3))
        g_t = np.empty((2, 3))
        g_j = np.empty((2, 3))
        g_tc = np.empty(3)
        g_r = np.empty((3, 3))
        for i in range(chunk * n // CHUNKS, (chunk + 1) * n // CHUNKS):
            for k in range(3):
                g_means[i, k] = 0.0
                g_log_scales[i, k] = 0.0
            for k in range(4):
                g_quats[i, k] = 0.0
            if not valid[i] or (g_mean2d[i, 0] == 0.0 and g_mean2d[i, 1] == 0.0 and g_conic[i, 0] == 0.0
                                and g_conic[i, 1] == 0.0 and g_conic[i, 2] == 0.0):
                continue  # off screen or no pixel: the gradients are exactly zero
            _frame(means, i, rot, trans, t)
            for k in range(3):
                s[k] = math.exp(log_scales[i, k])
            qn = _rotation(quats, i, rm)
            _cov_world(rm, s, m, sigma)
            txc, tyc, clx, cly = _jacobian(t, intr, lim, jac)
            for a in range(2):
                for b in range(3):
                    tm[a, b] = jac[a, 0] * rot[0, b] + jac[a, 1] * rot[1, b] + jac[a, 2] * rot[2, b]
            # conic = inv(cov2d): G_cov2d = -C G C with G = [[ga, gb/2], [gb/2, gc]]
            a_, b_, c_ = conic[i, 0], conic[i, 1], conic[i, 2]
            ga, gb, gc = g_conic[i, 0], 0.5 * g_conic[i, 1], g_conic[i, 2]
            ca0 = a_ * ga + b_ * gb
            ca1 = a_ * gb + b_ * gc
            cb0 = b_ * ga + c_ * gb
            cb1 = b_ * gb + c_ * gc
            g2[0, 0] = -(ca0 * a_ + ca1 * b_)
            g2[0, 1] = -(ca0 * b_ + ca1 * c_)
            g2[1, 0] = g2[0, 1]
            g2[1, 1] = -(cb0 * b_ + cb1 * c_)
            # cov2d = T Σ Tᵀ: G_Σ = Tᵀ G2 T, G_T = 2 G2 T Σ
            for p in range(3):
                for q in range(3):
                    acc = 0.0
                    for u in range(2):
                        for v in range(2):
                            acc += tm[u, p] * g2[u, v] * tm[v, q]
                    g_sigma[p, q] = acc
            for u in range(2):
                for q in range(3):
                    acc = 0.0
                    for v in range(2):
                        for p in range(3):
                            acc += g2[u, v] * tm[v, p] * sigma[p, q]
                    g_t[u, q] = 2.0 * acc
            # T = J W: G_J = G_T Wᵀ
            for u in range(2):
                for k in range(3):
                    g_j[u, k] = g_t[u, 0] * rot[k, 0] + g_t[u, 1] * rot[k, 1] + g_t[u, 2] * rot[k, 2]
            tz = t[2]
            tz2 = tz * tz
            tz3 = tz2 * tz
            g_tc[:] = 0.0
            g_tc[2] += -fx / tz2 * g_j[0, 0] - fy / tz2 * g_j[1, 1] + 2 * fx * txc / tz3 * g_j[0, 2] \
                + 2 * fy * tyc / tz3 * g_j[1, 2]
            g_txc = -fx / tz2 * g_j[0, 2]
            g_tyc = -fy / tz2 * g_j[1, 2]
            if clx:
                g_tc[2] += g_txc * txc / tz
            else:
                g_tc[0] += g_txc
            if cly:
                g_tc[2] += g_tyc * tyc / tz
            else:
                g_tc[1] += g_tyc
            # screen mean
            gu, gv = g_mean2d[i, 0], g_mean2d[i, 1]
            g_tc[0] += gu * fx / tz
            g_tc[1] += gv * fy / tz
            g_tc[2] += -gu * fx * t[0] / tz2 - gv * fy * t[1] / tz2
            for k in range(3):
                g_means[i, k] = rot[0, k] * g_tc[0] + rot[1, k] * g_tc[1] + rot[2, k] * g_tc[2]
            # Σ = M Mᵀ, M = R S
            for p in range(3):
                for q in range(3):
                    gm = 2.0 * (g_sigma[p, 0] * m[0, q] + g_sigma[p, 1] * m[1, q] + g_sigma[p, 2] * m[2, q])
                    g_r[p, q] = gm * s[q]
                    g_log_scales[i, q] += gm * rm[p, q] * s[q]
            w, x, y, z = quats[i, 0] / qn, quats[i, 1] / qn, quats[i, 2] / qn, quats[i, 3] / qn
            dw = 2 * (-z * g_r[0, 1] + y * g_r[0, 2] + z * g_r[1, 0] - x * g_r[1, 2] - y * g_r[2, 0] + x * g_r[2, 1])
            dx = 2 * (y * g_r[0, 1] + z * g_r[0, 2] + y * g_r[1, 0] - 2 * x * g_r[1, 1] - w * g_r[1, 2]
                      + z * g_r[2, 0] + w * g_r[2, 1] - 2 * x * g_r[2, 2])
            dy = 2 * (-2 * y * g_r[0, 0] + x * g_r[0, 1] + w * g_r[0, 2] + x * g_r[1, 0] + z * g_r[1, 2]
                      - w * g_r[2, 0] + z * g_r[2, 1] - 2 * y * g_r[2, 2])
            dz = 2 * (-2 * z * g_r[0, 0] - w * g_r[0, 1] + x * g_r[0, 2] + w * g_r[1, 0] - 2 * z * g_r[1, 1]
                      + y * g_r[1, 2] + x * g_r[2, 0] + y * g_r[2, 1])
            dot = w * dw + x * dx + y * dy + z * dz
            g_quats[i, 0] = (dw - w * dot) / qn
            g_quats[i, 1] = (dx - x * dot) / qn
            g_quats[i, 2] = (dy - y * dot) / qn
            g_quats[i, 3] = (dz - z * dot) / qn


def frustum_limits(intr: np.ndarray, width: int, height: int) -> np.ndarray:
    """gsplat's clamp of x/z and y/z for the Jacobian: (neg_x, pos_x, neg_y, pos_y)."""
    fx, fy, cx, cy = intr
    tx, ty = 0.5 * width / fx, 0.5 * height / fy
    return np.array([cx / fx + 0.3 * tx, (width - cx) / fx + 0.3 * tx, cy / fy + 0.3 * ty,
                     (height - cy) / fy + 0.3 * ty])
