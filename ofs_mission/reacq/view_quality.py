"""Candidate-view quality and stereo support (step 5's building blocks), vectorised over views × samples.

View quality q = field-of-view coverage × confidence-weighted incidence × distance × visibility.
Stereo support of a view pair at a sample = √(q_a q_b) × R(angle), with R the 8°–60° angular response.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache
from typing import Protocol

import numpy as np

FOV_MARGIN = 0.15  # quality ramps from 0 at the image border to 1 this fraction (of the half-size) inside


class Occluder(Protocol):
    """Approximate visibility: True where the segment origin → target is free."""

    def visible(self, origins: np.ndarray, targets: np.ndarray) -> np.ndarray: ...


@dataclass(frozen=True)
class Views:
    """Camera centres and ENU axes of V views, with the tangent of each half field of view."""

    pos: np.ndarray  # (V, 3)
    fwd: np.ndarray  # (V, 3)
    right: np.ndarray  # (V, 3)
    up: np.ndarray  # (V, 3)
    tan_half_w: np.ndarray  # (V,)
    tan_half_h: np.ndarray  # (V,)

    @classmethod
    def from_poses(cls, pos: np.ndarray, heading_deg: np.ndarray, pitch_deg: np.ndarray,
                   tan_half_w: np.ndarray | float, tan_half_h: np.ndarray | float) -> Views:
        """Views from positions and heading/pitch (``camera_axes`` conventions)."""
        pos = np.asarray(pos, dtype=float).reshape(-1, 3)
        h = np.radians(np.broadcast_to(np.asarray(heading_deg, dtype=float), (len(pos),)))
        p = np.radians(np.broadcast_to(np.asarray(pitch_deg, dtype=float), (len(pos),)))
        fwd = np.column_stack([np.sin(h) * np.cos(p), np.cos(h) * np.cos(p), np.sin(p)])  # = camera_axes
        right = np.column_stack([np.cos(h), -np.sin(h), np.zeros(len(h))])
        return cls(pos, fwd, right, np.cross(right, fwd),
                   np.broadcast_to(np.asarray(tan_half_w, dtype=float), (len(pos),)).copy(),
                   np.broadcast_to(np.asarray(tan_half_h, dtype=float), (len(pos),)).copy())

    def __len__(self) -> int:
        return len(self.pos)

    def subset(self, idx: np.ndarray) -> Views:
        """The views at indices ``idx``."""
        return Views(self.pos[idx], self.fwd[idx], self.right[idx], self.up[idx], self.tan_half_w[idx],
                     self.tan_half_h[idx])


def fov_score(views: Views, pts: np.ndarray) -> np.ndarray:
    """(V, P): 1 well inside the image, ramping to 0 at its border; 0 behind the camera.

    Camera-frame coordinates come from three (P, 3) × (3, V) products, not a (V, P, 3) difference array.
    """
    pts_t = np.ascontiguousarray(pts.T)

    def axis(a: np.ndarray) -> np.ndarray:
        out = a @ pts_t  # (V, P)
        out -= np.einsum("vc,vc->v", views.pos, a)[:, None]
        return out

    z = axis(views.fwd)
    safe = np.where(z > 1e-6, z, 1.0)
    x = np.abs(axis(views.right)) / (safe * views.tan_half_w[:, None])
    y = np.abs(axis(views.up)) / (safe * views.tan_half_h[:, None])
    return np.where(z > 1e-6, np.clip((1.0 - np.maximum(x, y)) / FOV_MARGIN, 0.0, 1.0), 0.0)


def incidence_score(dirs: np.ndarray, normals: np.ndarray, confidence: np.ndarray) -> np.ndarray:
    """(V, P): ``1 − c (1 − max(cos θ, 0))``, θ between the normal and the direction to the camera.

    A confident normal (c = 1) gives cos θ and 0 for back faces; an unreliable one (c → 0) is ignored.
    """
    cos = np.einsum("vpc,pc->vp", dirs, normals)
    return 1.0 - confidence[None, :] * (1.0 - np.maximum(cos, 0.0))


def distance_score(dist: np.ndarray, ref_m: float, max_m: float) -> np.ndarray:
    """Resolution relative to the planned standoff: ``min(1, ref / d)``; 0 beyond ``max_m``."""
    return np.where(dist <= max_m, np.minimum(1.0, ref_m / np.maximum(dist, 1e-6)), 0.0)


def view_quality(views: Views, pts: np.ndarray, normals: np.ndarray, confidence: np.ndarray, ref_m: float,
                 max_m: float, occluder: Occluder | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(q (V, P), unit directions sample → camera (V, P, 3)); occlusion rays only where q > 0."""
    q = view_quality_q(views, pts, normals, confidence, ref_m, max_m, occluder)
    return q, directions(views, pts)


def directions(views: Views, pts: np.ndarray) -> np.ndarray:
    """(V, P, 3) unit directions sample → camera."""
    vec = views.pos[:, None, :] - pts[None, :, :]
    return vec / np.maximum(np.linalg.norm(vec, axis=2), 1e-9)[..., None]


CELL_M = 32.0  # culling cells of visible_pairs
DENSE_PAIRS = 200_000  # up to this many view–sample pairs, visible_pairs tests them all


def visible_pairs(views: Views, pts: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(view idx, sample idx, fov score) of every pair with ``fov_score`` > 0, without the dense (V, P) table.

    Samples are binned in ``CELL_M`` cells; a cell is tested only when its bounding sphere meets the
    view's frustum (signed distances to the four side planes and the image plane), so a view costs
    what it sees, not what the scene holds.
    """
    empty = np.zeros(0, int)
    if len(views) == 0 or len(pts) == 0:
        return empty, empty, np.zeros(0)
    if len(views) * len(pts) <= DENSE_PAIRS:  # small tables: the dense test is cheaper than binning
        dense = fov_score(views, pts)
        vi, pi = np.nonzero(dense)
        return vi, pi, dense[vi, pi]
    keys, inv = np.unique(np.floor(pts / CELL_M).astype(np.int64), axis=0, return_inverse=True)
    inv = inv.ravel()
    rad = CELL_M * math.sqrt(3.0) / 2.0
    c = (keys + 0.5) * CELL_M  # (C, 3) cell centres
    rel = c[None, :, :] - views.pos[:, None, :]  # (V, C, 3)
    z = np.einsum("vcd,vd->vc", rel, views.fwd)
    x = np.abs(np.einsum("vcd,vd->vc", rel, views.right))
    y = np.abs(np.einsum("vcd,vd->vc", rel, views.up))
    tw, th = views.tan_half_w[:, None], views.tan_half_h[:, None]
    ok = (z > -rad) & ((x - tw * z) <= rad * np.sqrt(1 + tw * tw)) & ((y - th * z) <= rad * np.sqrt(1 + th * th))
    vv, cc = np.nonzero(ok)
    order = np.argsort(inv, kind="stable")
    count = np.bincount(inv, minlength=len(keys))
    start = np.concatenate([[0], np.cumsum(count)[:-1]])
    n = count[cc]
    vi = np.repeat(vv, n)
    pi = order[np.repeat(start[cc] - np.concatenate([[0], np.cumsum(n)[:-1]]), n) + np.arange(int(n.sum()))]
    d = pts[pi] - views.pos[vi]
    zz = np.einsum("nc,nc->n", d, views.fwd[vi])
    safe = np.where(zz > 1e-6, zz, 1.0)
    xx = np.abs(np.einsum("nc,nc->n", d, views.right[vi])) / (safe * views.tan_half_w[vi])
    yy = np.abs(np.einsum("nc,nc->n", d, views.up[vi])) / (safe * views.tan_half_h[vi])
    fov = np.where(zz > 1e-6, np.clip((1.0 - np.maximum(xx, yy)) / FOV_MARGIN, 0.0, 1.0), 0.0)
    keep = fov > 0
    return vi[keep], pi[keep], fov[keep]


def view_quality_q(views: Views, pts: np.ndarray, normals: np.ndarray, confidence: np.ndarray, ref_m: float,
                   max_m: float, occluder: Occluder | None = None) -> np.ndarray:
    """(V, P) view quality; incidence, distance and occlusion are evaluated only inside the images."""
    vi, pi, fov = visible_pairs(views, pts)
    q = np.zeros((len(views), len(pts)))
    if len(vi) == 0:
        return q
    vec = views.pos[vi] - pts[pi]
    dist = np.linalg.norm(vec, axis=1)
    cos = np.einsum("nc,nc->n", vec, normals[pi]) / np.maximum(dist, 1e-9)
    inc = 1.0 - confidence[pi] * (1.0 - np.maximum(cos, 0.0))
    val = fov * inc * distance_score(dist, ref_m, max_m)
    if occluder is not None:
        hit = np.flatnonzero(val > 0)
        if len(hit):
            val[hit[~occluder.visible(views.pos[vi[hit]], pts[pi[hit]])]] = 0.0
    q[vi, pi] = val
    return q


def angular_response(angle: np.ndarray | float, lo_deg: float = 8.0, hi_deg: float = 60.0) -> np.ndarray:
    """Stereo angular response: 0 outside [lo, hi], a sine bump peaking at 1 midway (34° by default)."""
    a = np.asarray(angle, dtype=float)
    inside = (a >= lo_deg) & (a <= hi_deg)
    return np.where(inside, np.sin(np.pi * np.clip((a - lo_deg) / (hi_deg - lo_deg), 0.0, 1.0)), 0.0)


def gaussian_kernel(angle: np.ndarray | float, sigma_deg: float = 35.0) -> np.ndarray:
    """Angular Gaussian kernel exp(−α² / 2σ²) for 'nearby-direction' support (σ = 35°)."""
    a = np.asarray(angle, dtype=float)
    return np.exp(-(a * a) / (2.0 * sigma_deg * sigma_deg))


def pair_support(q_a: np.ndarray, u_a: np.ndarray, q_b: np.ndarray, u_b: np.ndarray,
                 lo_deg: float = 8.0, hi_deg: float = 60.0) -> np.ndarray:
    """Stereo support √(q_a q_b) · R(angle(u_a, u_b)) with broadcasting over leading axes."""
    cos = np.clip(np.sum(u_a * u_b, axis=-1), -1.0, 1.0)
    resp = angular_response(np.degrees(np.arccos(cos)), lo_deg, hi_deg)
    return np.sqrt(np.maximum(q_a * q_b, 0.0)) * resp


TABLE_SIZE = 32769  # cos-indexed lookup tables: ≤ 0.03° steps at 8°, exact zero outside the response


@lru_cache(maxsize=16)
def _cos_table(kind: str, a: float, b: float) -> np.ndarray:
    angle = np.degrees(np.arccos(np.linspace(-1.0, 1.0, TABLE_SIZE)))
    values = angular_response(angle, a, b) if kind == "response" else gaussian_kernel(angle, a)
    return np.append(values, values[-1]).astype(np.float32)  # one pad entry for cos a rounding above 1


def _lookup(table: np.ndarray, cos: np.ndarray) -> np.ndarray:
    """Table value at the nearest tabulated cosine (unit vectors: |cos| ≤ 1 + float32 rounding)."""
    idx = (cos + np.float32(1.0)) * np.float32((TABLE_SIZE - 1) / 2.0) + np.float32(0.5)
    return table[idx.astype(np.int32)]


def response_of_cos(cos: np.ndarray, lo_deg: float = 8.0, hi_deg: float = 60.0) -> np.ndarray:
    """``angular_response`` of the angle whose cosine is given (table lookup, for the hot loops)."""
    return _lookup(_cos_table("response", lo_deg, hi_deg), cos)


def kernel_of_cos(cos: np.ndarray, sigma_deg: float = 35.0) -> np.ndarray:
    """``gaussian_kernel`` of the angle whose cosine is given (table lookup)."""
    return _lookup(_cos_table("kernel", sigma_deg, 0.0), cos)


def pair_support_cos(q_prod: np.ndarray, cos: np.ndarray, lo_deg: float = 8.0, hi_deg: float = 60.0) -> np.ndarray:
    """Stereo support from a quality product and the cosine of the pair angle (no 3-vector temporaries)."""
    return np.sqrt(np.maximum(q_prod, 0.0)) * response_of_cos(cos, lo_deg, hi_deg)


def camera_tan_halves(sensor_w_mm: float, sensor_h_mm: float, focal_mm: float) -> tuple[float, float]:
    """tan of the half horizontal and vertical field of view of a pinhole camera."""
    return sensor_w_mm / (2.0 * focal_mm), sensor_h_mm / (2.0 * focal_mm)


def unit(v: np.ndarray) -> np.ndarray:
    """Normalise along the last axis."""
    return v / np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), 1e-12)

