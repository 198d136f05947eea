"""Target-local stereo support measures used by the report and the evaluation.

* best-pair support: the strongest view pair at a sample (what a single stereo pair gives);
* directional support: the mean, over canonical viewing directions of the sample's hemisphere (the
  normal and eight directions 45° from it, those pointing below the horizon dropped), of the best pair
  support whose bisector lies near that direction (35° Gaussian). A five-direction scan scores high here;
  a single strip does not.
"""

from __future__ import annotations

import math

import numpy as np

from ofs_mission.reacq.view_quality import gaussian_kernel, pair_support, unit


def canonical_directions(normal: np.ndarray) -> np.ndarray:
    """(K, 3) unit directions around a normal: the normal and a 45° ring; none below −5° elevation."""
    n = unit(np.asarray(normal, dtype=float))
    helper = np.array([0.0, 0.0, 1.0]) if abs(n[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    t1 = unit(np.cross(n, helper))
    t2 = np.cross(n, t1)
    phi = np.radians(np.arange(0, 360, 45))
    ring = math.cos(math.pi / 4) * n + math.sin(math.pi / 4) * (np.cos(phi)[:, None] * t1 + np.sin(phi)[:, None] * t2)
    dirs = np.vstack([n, ring])
    return dirs[dirs[:, 2] >= -0.09]


def directional_support(hq: np.ndarray, hu: np.ndarray, normals: np.ndarray, lo_deg: float = 8.0,
                        hi_deg: float = 60.0, sigma_deg: float = 35.0) -> np.ndarray:
    """(m,) directional support of each sample from its views (hq: (m, N), hu: (m, N, 3))."""
    m, n = hq.shape
    out = np.zeros(m)
    if n < 2:
        return out
    for p in range(m):
        seen = hq[p] > 0
        if seen.sum() < 2:
            continue
        q, u = hq[p, seen], hu[p, seen]
        s = pair_support(q[:, None], u[:, None, :], q[None, :], u[None, :, :], lo_deg, hi_deg)
        iu = np.triu_indices(len(q), 1)
        s = s[iu]
        if not np.any(s > 0):
            continue
        bis = unit(u[iu[0]] + u[iu[1]])
        c = canonical_directions(normals[p])
        ang = np.degrees(np.arccos(np.clip(bis @ c.T, -1.0, 1.0)))  # (pairs, K)
        out[p] = float((s[:, None] * gaussian_kernel(ang, sigma_deg)).max(axis=0).mean())
    return out


def best_pair_support(hq: np.ndarray, hu: np.ndarray, lo_deg: float = 8.0, hi_deg: float = 60.0) -> np.ndarray:
    """(m,) strongest pair support of each sample."""
    m, n = hq.shape
    if n < 2:
        return np.zeros(m)
    out = np.zeros(m)
    for p in range(m):
        seen = hq[p] > 0
        q, u = hq[p, seen], hu[p, seen]
        if len(q) >= 2:
            out[p] = float(pair_support(q[:, None], u[:, None, :], q[None, :], u[None, :, :], lo_deg, hi_deg).max())
    return out


def view_direction_coverage(hq: np.ndarray, hu: np.ndarray, normals: np.ndarray, min_quality: float = 0.2,
                            within_deg: float = 30.0) -> np.ndarray:
    """(m,) share of a sample's canonical directions with a view of quality ≥ ``min_quality`` within ``within_deg``.

    Independent of the stereo pair model: it only asks which viewing directions are observed at all.
    """
    out = np.zeros(len(hq))
    cos_lim = math.cos(math.radians(within_deg))
    for p in range(len(hq)):
        good = hq[p] >= min_quality
        c = canonical_directions(normals[p])
        if good.any():
            out[p] = float(((hu[p, good] @ c.T) >= cos_lim).any(axis=0).mean())
    return out
