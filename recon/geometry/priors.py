"""Capture metadata → camera pose priors in the survey's local ENU frame (x east, y north, z up).

Position: GNSS lat/lon in the manifest origin's transverse-Mercator frame, height from the barometric
``alt_rel_m``. Orientation: gimbal yaw and pitch (roll 0) through ``geo.footprint.camera_axes``, the
same convention the planner and the renderer use. Camera axes follow OpenCV/COLMAP (x right, y down,
z forward), so ``R_wc`` maps world to camera: x_cam = R_wc (X − C).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ofs_mission.captures import CaptureManifest, CaptureRecord
from ofs_mission.geo.footprint import camera_axes
from ofs_mission.geo.frame import LocalFrame


class PinholeArrays:
    """Array views of a pinhole camera's fields (``centre_m``, ``rotation_wc``, intrinsics), shared by pose types."""

    centre_m: tuple[float, float, float]
    rotation_wc: tuple[tuple[float, ...], ...]
    fx_px: float
    fy_px: float
    cx_px: float
    cy_px: float

    @property
    def centre(self) -> np.ndarray:
        """Camera centre as an array."""
        return np.asarray(self.centre_m, float)

    @property
    def r_wc(self) -> np.ndarray:
        """World→camera rotation as an array."""
        return np.asarray(self.rotation_wc, float)

    @property
    def forward(self) -> np.ndarray:
        """Optical axis in ENU."""
        return self.r_wc[2]

    def matrix(self) -> np.ndarray:
        """Intrinsic matrix K."""
        return np.array([[self.fx_px, 0.0, self.cx_px], [0.0, self.fy_px, self.cy_px], [0.0, 0.0, 1.0]])


@dataclass(frozen=True, kw_only=True)
class PosePriorENU(PinholeArrays):
    """One image's prior: name, centre [m], world→camera rotation, intrinsics [px], 1-σ position [m]."""

    name: str
    centre_m: tuple[float, float, float]
    rotation_wc: tuple[tuple[float, ...], ...]  # 3×3, row-major
    width_px: int
    height_px: int
    fx_px: float
    fy_px: float
    cx_px: float
    cy_px: float
    sigma_xy_m: float
    sigma_z_m: float

    def position_covariance(self) -> np.ndarray:
        """3×3 diagonal covariance of the prior centre."""
        return np.diag([self.sigma_xy_m**2, self.sigma_xy_m**2, self.sigma_z_m**2])


def rotation_from_gimbal(yaw_deg: float, pitch_deg: float) -> np.ndarray:
    """World→camera rotation (OpenCV axes) of a camera with roll 0 at gimbal yaw/pitch."""
    forward, right, up = camera_axes(yaw_deg, pitch_deg)
    return np.vstack([right, -up, forward])


def prior_from_record(rec: CaptureRecord, frame: LocalFrame, sigma_xy_m: float, sigma_z_m: float) -> PosePriorENU:
    """The ENU pose prior of one capture record."""
    centre = rec.position_local(frame)
    r = rotation_from_gimbal(rec.gimbal_yaw_deg, rec.gimbal_pitch_deg)
    return PosePriorENU(
        name=rec.file_name, centre_m=(float(centre[0]), float(centre[1]), float(centre[2])),
        rotation_wc=tuple(tuple(float(v) for v in row) for row in r),
        width_px=rec.width_px, height_px=rec.height_px, fx_px=rec.fx_px, fy_px=rec.fy_px,
        cx_px=rec.cx_px, cy_px=rec.cy_px, sigma_xy_m=sigma_xy_m, sigma_z_m=sigma_z_m)


def priors_from_manifest(manifest: CaptureManifest, sigma_xy_m: float = 1.5,
                         sigma_z_m: float = 0.5) -> list[PosePriorENU]:
    """Pose priors of every record, in manifest order, in the manifest origin's frame."""
    frame = manifest.frame()
    return [prior_from_record(r, frame, sigma_xy_m, sigma_z_m) for r in manifest.records]
