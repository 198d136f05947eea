"""One rasteriser interface, several backends: ``cpu`` (numba tiles), ``cuda`` (gsplat), ``dense`` (torch reference).

``render(camera, gaussians, backend=...)`` takes world-space Gaussians (means, quaternions, log-scales,
opacities in [0, 1], per-Gaussian RGB already evaluated from SH) and returns the image, its alpha, the
screen means (call ``retain_grad`` on them for densification) and counts; the trainer does not know
which backend ran.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ofs_mission.errors import OfsError

BACKENDS: dict[str, str] = {  # name → module under ofs_mission.recon.splat with a ``render_gaussians``
    "cpu": "backend_cpu",
    "cuda": "backend_cuda",
    "dense": "reference",
}


class SplatError(OfsError, ValueError):
    """Splatting inputs or settings that cannot work (no points, wrong captures, no CUDA, bad size)."""


@dataclass(frozen=True, kw_only=True)
class Camera:
    """A pinhole view: intrinsics in pixels and the OpenCV world→camera transform ``x_c = R x + t``."""

    width_px: int
    height_px: int
    fx_px: float
    fy_px: float
    cx_px: float
    cy_px: float
    rotation: np.ndarray  # (3, 3)
    translation: np.ndarray  # (3,)
    name: str = ""

    @classmethod
    def from_matrices(cls, K: Any, world_to_camera: Any, width_px: int, height_px: int, name: str = "") -> Camera:
        """From a 3×3 K and a 3×4 or 4×4 world→camera matrix."""
        k = np.asarray(K, float)
        m = np.asarray(world_to_camera, float)
        return cls(width_px=int(width_px), height_px=int(height_px), fx_px=k[0, 0], fy_px=k[1, 1],
                   cx_px=k[0, 2], cy_px=k[1, 2], rotation=m[:3, :3].copy(), translation=m[:3, 3].copy(), name=name)

    def scaled(self, width_px: int, height_px: int) -> Camera:
        """The same view at another image size (intrinsics scaled per axis)."""
        sx, sy = width_px / self.width_px, height_px / self.height_px
        return Camera(width_px=width_px, height_px=height_px, fx_px=self.fx_px * sx, fy_px=self.fy_px * sy,
                      cx_px=self.cx_px * sx, cy_px=self.cy_px * sy, rotation=self.rotation,
                      translation=self.translation, name=self.name)

    @property
    def intrinsics(self) -> np.ndarray:
        """(fx, fy, cx, cy)."""
        return np.array([self.fx_px, self.fy_px, self.cx_px, self.cy_px])

    @property
    def centre(self) -> np.ndarray:
        """Camera centre in world coordinates, ``-Rᵀ t``."""
        return -self.rotation.T @ self.translation

    def K(self) -> np.ndarray:
        """3×3 intrinsic matrix."""
        return np.array([[self.fx_px, 0, self.cx_px], [0, self.fy_px, self.cy_px], [0, 0, 1.0]])

    def viewmat(self) -> np.ndarray:
        """4×4 world→camera matrix."""
        m = np.eye(4)
        m[:3, :3], m[:3, 3] = self.rotation, self.translation
        return m


@dataclass
class RenderResult:
    """What a backend returns; ``contribution`` (Σ alpha·T per Gaussian) is filled by the backward pass."""

    image: Any  # torch (H, W, 3)
    alpha: Any  # torch (H, W)
    means2d: Any  # torch (N, 2), screen positions in pixels
    visible: Any  # torch bool (N,)
    overlaps: int = 0  # Gaussian-tile pairs
    covered_px: int = 0  # pixels with alpha > 0
    stats: dict[str, Any] = field(default_factory=dict)


def available(name: str) -> bool:
    """Whether backend ``name`` can run here (``cuda`` needs gsplat and a CUDA device)."""
    if name == "cuda":
        try:
            import torch

            if not torch.cuda.is_available():
                return False
            importlib.import_module("gsplat")
        except ImportError:
            return False
        return True
    return name in BACKENDS


def resolve_device(device: str) -> str:
    """``auto`` → ``cuda`` when available, else ``cpu``; ``cuda`` without CUDA is a SplatError."""
    if device not in ("auto", "cpu", "cuda"):
        raise SplatError(f"--device must be auto, cpu or cuda, got {device!r}")
    if device == "auto":
        return "cuda" if available("cuda") else "cpu"
    if device == "cuda" and not available("cuda"):
        raise SplatError("--device cuda: no CUDA device with gsplat here (pip install '.[cuda]' on a GPU machine)")
    return device


def render(camera: Camera, means: Any, quats: Any, log_scales: Any, opacities: Any, colors: Any,
           background: Any = None, backend: str = "cpu") -> RenderResult:
    """Render Gaussians into ``camera`` with ``backend`` (``cpu``, ``cuda`` or ``dense``); differentiable."""
    if backend not in BACKENDS:
        raise SplatError(f"unknown rasteriser backend {backend!r} (known: {', '.join(sorted(BACKENDS))})")
    import torch

    module = importlib.import_module(f"ofs_mission.recon.splat.{BACKENDS[backend]}")
    if background is None:
        background = torch.zeros(3, dtype=means.dtype, device=means.device)
    return module.render_gaussians(camera, means, quats, log_scales, opacities, colors, background)
