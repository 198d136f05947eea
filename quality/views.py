"""Pinhole views in the survey's local ENU frame, with the project's camera conventions.

Orientation comes from gimbal yaw/pitch (roll 0) through ``geo.footprint.camera_axes``, as the
planner, the renderer and ``recon.geometry.priors`` do. Camera axes follow OpenCV/COLMAP (x right,
y down, z forward): x_cam = R_wc (X − C); pixel (u, v) has its centre at (u + 0.5, v + 0.5).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from ofs_mission.captures import CaptureRecord
from ofs_mission.geo.frame import LocalFrame
from ofs_mission.recon.geometry.priors import PinholeArrays, rotation_from_gimbal


@dataclass(frozen=True, kw_only=True)
class View(PinholeArrays):
    """One image: name, centre [m], world→camera rotation (row-major 3×3) and intrinsics [px]."""

    name: str
    centre_m: tuple[float, float, float]
    rotation_wc: tuple[tuple[float, float, float], ...]
    width_px: int
    height_px: int
    fx_px: float
    fy_px: float
    cx_px: float
    cy_px: float

    @classmethod
    def from_angles(cls, name: str, centre_m: Any, yaw_deg: float, pitch_deg: float, *, width_px: int,
                    height_px: int, fx_px: float, fy_px: float | None = None, cx_px: float | None = None,
                    cy_px: float | None = None) -> View:
        """A view at ``centre_m`` looking along gimbal yaw/pitch (roll 0)."""
        r = rotation_from_gimbal(yaw_deg, pitch_deg)
        return cls(name=name, centre_m=tuple(float(v) for v in centre_m),  # type: ignore[arg-type]
                   rotation_wc=tuple(tuple(float(v) for v in row) for row in r),  # type: ignore[misc]
                   width_px=int(width_px), height_px=int(height_px), fx_px=float(fx_px),
                   fy_px=float(fy_px if fy_px is not None else fx_px),
                   cx_px=float(cx_px if cx_px is not None else width_px / 2.0),
                   cy_px=float(cy_px if cy_px is not None else height_px / 2.0))

    @classmethod
    def from_record(cls, rec: CaptureRecord, frame: LocalFrame) -> View:
        """The reported pose of one capture record (GNSS + barometric height, gimbal angles)."""
        return cls.from_angles(rec.file_name, rec.position_local(frame), rec.gimbal_yaw_deg, rec.gimbal_pitch_deg,
                               width_px=rec.width_px, height_px=rec.height_px, fx_px=rec.fx_px, fy_px=rec.fy_px,
                               cx_px=rec.cx_px, cy_px=rec.cy_px)

    @classmethod
    def from_pose(cls, pose: Any) -> View:
        """From any object with ``name``, ``centre_m``, ``rotation_wc`` and intrinsics (e.g. a geometry pose prior)."""
        return cls(name=pose.name, centre_m=tuple(pose.centre_m), rotation_wc=tuple(map(tuple, pose.rotation_wc)),
                   width_px=pose.width_px, height_px=pose.height_px, fx_px=pose.fx_px, fy_px=pose.fy_px,
                   cx_px=pose.cx_px, cy_px=pose.cy_px)

    def project(self, points_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(N, 3) world points → (N, 2) pixel coordinates and (N,) depths along the optical axis."""
        cam = (np.asarray(points_m, float).reshape(-1, 3) - self.centre) @ self.r_wc.T
        z = cam[:, 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            uv = np.column_stack([self.fx_px * cam[:, 0] / z + self.cx_px, self.fy_px * cam[:, 1] / z + self.cy_px])
        return uv, z

    def pixel_rays(self) -> np.ndarray:
        """(H, W, 3) world ray directions through the pixel centres, scaled so their camera z is 1."""
        v, u = np.mgrid[0:self.height_px, 0:self.width_px].astype(float) + 0.5
        d = np.stack([(u - self.cx_px) / self.fx_px, (v - self.cy_px) / self.fy_px, np.ones_like(u)], -1)
        return d @ self.r_wc  # rows of R_wc are the camera axes in world: d_world = R_wc^T d_cam
