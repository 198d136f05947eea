"""Candidate-view quality and stereo support (step 5's building blocks), vectorised over views × samples.

View quality q = field-of-view coverage × confidence-weighted incidence × distance × visibility.
Stereo support of a view pair at a sample = √(q_a q_b) × R(angle), with R the 8°–60° angular response.
"""

from __future__ import annotations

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
    """(V, P): 1 well inside the image, ramping to 0 at its border; 0 behind the camera."""
    d = pts[None, :, :] - views.pos[:, None, :]
    z = np.einsum("vpc,vc->vp", d, views.fwd)
    safe = np.where(z > 1e-6, z, 1.0)
    x = np.abs(np.einsum("vpc,vc->vp", d, views.right)) / (safe * views.tan_half_w[:, None])
    y = np.abs(np.einsum("vpc,vc->vp", d, views.up)) / (safe * views.tan_half_h[:, None])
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
    vec = views.pos[:, None, :] - pts[None, :, :]
    dist = np.linalg.norm(vec, axis=2)
    dirs = vec / np.maximum(dist, 1e-9)[..., None]
    q = fov_score(views, pts) * incidence_score(dirs, normals, confidence) * distance_score(dist, ref_m, max_m)
    if occluder is not None:
        vi, pi = np.nonzero(q > 0)
        if len(vi):
            free = occluder.visible(views.pos[vi], pts[pi])
            q[vi[~free], pi[~free]] = 0.0
    return q, dirs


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

