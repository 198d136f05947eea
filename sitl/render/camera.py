"""Pinhole camera model shared by the renderer, the truth writer and the tests.

Orientation comes from ``ofs_mission.geo.footprint.camera_axes`` so rendered images agree with the
planner's footprints. Image axes follow OpenCV: x right, y down, z forward; pixel (u, v) has its
centre at (u + 0.5, v + 0.5). ``R_cw`` maps camera to world (columns: right, down, forward).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from ofs_mission.captures import CaptureCamera
from ofs_mission.geo.camera import Camera
from ofs_mission.geo.footprint import camera_axes


@dataclass(frozen=True, kw_only=True)
class PinholeCamera:
    """Intrinsics of the rendered images (pixels)."""

    width_px: int
    height_px: int
    fx_px: float
    fy_px: float
    cx_px: float
    cy_px: float

    @classmethod
    def from_profile(cls, camera: Camera, scale: float = 1.0, width_px: int | None = None) -> PinholeCamera:
        """The profile's intrinsics for images downscaled by ``scale`` (or to ``width_px``)."""
        width = int(width_px) if width_px else max(8, int(round(camera.image_width_px * scale)))
        s = width / camera.image_width_px
        height = max(6, int(round(camera.image_height_px * s)))
        f = camera.focal_length_px * s
        return cls(width_px=width, height_px=height, fx_px=f, fy_px=f, cx_px=width / 2.0, cy_px=height / 2.0)

    def to_capture_camera(self, model: str) -> CaptureCamera:
        """The manifest's ``camera`` entry (``ofs.captures/1``) for images rendered with these intrinsics."""
        return CaptureCamera(model=model, **asdict(self))

    @property
    def matrix(self) -> np.ndarray:
        """3×3 intrinsic matrix K."""
        return np.array([[self.fx_px, 0.0, self.cx_px], [0.0, self.fy_px, self.cy_px], [0.0, 0.0, 1.0]])

    @property
    def pixel_angle_rad(self) -> float:
        """Angle subtended by one pixel at the image centre."""
        return 1.0 / self.fx_px

    def unit_rays_camera(self) -> np.ndarray:
        """(H*W, 3) unit ray directions in camera coordinates, row-major from the top-left pixel."""
        v, u = np.mgrid[0:self.height_px, 0:self.width_px].astype(np.float64) + 0.5
        d = np.stack([(u - self.cx_px) / self.fx_px, (v - self.cy_px) / self.fy_px, np.ones_like(u)], axis=-1)
        d = d.reshape(-1, 3)
        return (d / np.linalg.norm(d, axis=1, keepdims=True)).astype(np.float32)


@dataclass(frozen=True, kw_only=True)
class CameraPose:
    """Exact camera position (local ENU metres) and gimbal orientation (roll 0)."""

    position_m: tuple[float, float, float]
    heading_deg: float
    pitch_deg: float

    @property
    def rotation_cw(self) -> np.ndarray:
        """Camera→world rotation (columns: image right, image down, optical axis)."""
        forward, right, up = camera_axes(self.heading_deg, self.pitch_deg)
        return np.column_stack([right, -up, forward])

    @property
    def rotation_wc(self) -> np.ndarray:
        """World→camera rotation (OpenCV), i.e. ``R`` of x_cam = R (X − C)."""
        return self.rotation_cw.T

    def project(self, camera: PinholeCamera, points_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(N, 3) world points → (N, 2) pixel coordinates and (N,) depths along the optical axis."""
        cam = (np.asarray(points_m, np.float64) - np.asarray(self.position_m)) @ self.rotation_cw
        z = cam[:, 2]
        uv = np.column_stack([camera.fx_px * cam[:, 0] / z + camera.cx_px, camera.fy_px * cam[:, 1] / z + camera.cy_px])
        return uv, z

    def world_to_camera(self) -> np.ndarray:
        """4×4 world→camera matrix [R | −R C] (OpenCV)."""
        r = self.rotation_wc
        m = np.eye(4)
        m[:3, :3] = r
        m[:3, 3] = -r @ np.asarray(self.position_m)
        return m
