"""What a real drone adds on top of a perfect render: exposure, white balance, noise, blur, GPS error.

Auto-exposure sets each image's gain from its own mean luminance and then misses by a random
fraction of a stop, and white balance drifts per image, so photometric correction is needed exactly
as on real data. Sensor noise is Poisson–Gaussian (shot noise from a full-well count, read noise).
Reported positions carry a first-order Gauss–Markov GNSS error (stationary spread ``sigma``,
correlation time ``correlation_s``; 0 gives white noise), barometric height and attitude noise.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from functools import lru_cache

import numpy as np

from ofs_mission.sitl.scene.io import to_srgb8

LUMA = np.array([0.2126, 0.7152, 0.0722], np.float32)


@dataclass(frozen=True, kw_only=True)
class SensorModel:
    """Image formation after the lens: exposure, colour, noise, blur, JPEG."""

    target_luminance: float = 0.20
    exposure_jitter_ev: float = 0.25
    white_balance_jitter: float = 0.04
    full_well_e: float = 2500.0
    read_noise: float = 0.003
    vignetting: float = 0.25
    shutter_s: float = 1.0 / 800.0
    motion_blur: bool = False
    jpeg_quality: int = 92

    def to_dict(self) -> dict:
        """JSON form (recorded in truth/poses.json)."""
        return asdict(self)


@dataclass(frozen=True, kw_only=True)
class PoseNoise:
    """Measurement noise of what the drone reports (1-sigma)."""

    horizontal_sigma_m: float = 1.5
    vertical_sigma_m: float = 3.0
    baro_sigma_m: float = 0.3
    heading_sigma_deg: float = 1.0
    gimbal_sigma_deg: float = 0.3
    correlation_s: float = 20.0

    def to_dict(self) -> dict:
        """JSON form (recorded in truth/poses.json)."""
        return asdict(self)


class GnssError:
    """First-order Gauss–Markov east/north/up position error with stationary spread per axis."""

    def __init__(self, noise: PoseNoise, rng: np.random.Generator) -> None:
        self.noise = noise
        self.rng = rng
        self.sigma = np.array([noise.horizontal_sigma_m, noise.horizontal_sigma_m, noise.vertical_sigma_m])
        self.state = self.sigma * rng.standard_normal(3)
        self.time_s: float | None = None

    def sample(self, time_s: float) -> np.ndarray:
        """The (east, north, up) error at ``time_s`` (call in time order)."""
        if self.time_s is not None:
            dt = max(0.0, time_s - self.time_s)
            tau = self.noise.correlation_s
            a = math.exp(-dt / tau) if tau > 0 else 0.0
            self.state = a * self.state + math.sqrt(1.0 - a * a) * self.sigma * self.rng.standard_normal(3)
        self.time_s = time_s
        return self.state.copy()


def develop(radiance: np.ndarray, rng: np.random.Generator, sensor: SensorModel,
            blur_px: tuple[float, float] = (0.0, 0.0), backend: str = "auto") -> tuple[np.ndarray, dict]:
    """Linear radiance (H, W, 3) → 8-bit sRGB image and what was applied (gain, white balance, blur)."""
    x = radiance
    blur_len = math.hypot(*blur_px)
    if sensor.motion_blur and blur_len >= 0.5:
        x = motion_blur(x, blur_px)
    h, w = x.shape[:2]
    vignette = _vignette(h, w, sensor.vignetting)
    luminance = _metered_luminance(x, vignette)
    ev_error = float(rng.normal(0.0, sensor.exposure_jitter_ev))
    gain = sensor.target_luminance / max(luminance, 1e-6) * 2.0**ev_error
    wb = np.array([1.0 + rng.normal(0.0, sensor.white_balance_jitter), 1.0,
                   1.0 + rng.normal(0.0, sensor.white_balance_jitter)], np.float32)
    bank = _noise_bank(_bank_size(h * w * 3))
    start = int(rng.integers(0, bank.size - h * w * 3 + 1))
    noise = bank[start:start + h * w * 3]
    gain_rgb = (np.float32(gain) * wb).astype(np.float32)
    if _use_numba(backend):
        from ofs_mission.sitl.render.kernels import develop_pixels

        image = np.empty((h, w, 3), np.uint8)
        develop_pixels(np.ascontiguousarray(x, np.float32), vignette, gain_rgb, np.float32(sensor.full_well_e),
                       np.float32(sensor.read_noise), noise, _SRGB_LUT, image)
    else:
        y = np.clip(x * vignette[..., None] * gain_rgb, 0.0, 1.0)
        y = y + np.sqrt(y / sensor.full_well_e + sensor.read_noise**2) * noise.reshape(h, w, 3)
        image = _SRGB_LUT[np.clip((y * (LUT_SIZE - 1) + 0.5).astype(np.int32), 0, LUT_SIZE - 1)]
    info = {"gain": gain, "ev_error": ev_error, "white_balance_rgb": [float(v) for v in wb],
            "motion_blur_px": blur_len if sensor.motion_blur else 0.0}
    return image, info


def _metered_luminance(x: np.ndarray, vignette: np.ndarray) -> float:
    """Mean vignetted luminance: element-wise, never a BLAS product (its idle threads spin and steal a core)."""
    lum = x[..., 0] * LUMA[0]
    lum += x[..., 1] * LUMA[1]
    lum += x[..., 2] * LUMA[2]
    lum *= vignette
    return float(np.mean(lum))


def _use_numba(backend: str) -> bool:
    if backend == "numpy":
        return False
    try:
        import ofs_mission.sitl.render.kernels  # noqa: F401  (sets numba's threading layer first)
    except ImportError:
        if backend == "numba":
            raise
        return False
    return True


def _bank_size(needed: int) -> int:
    return max(1 << 22, 1 << int(math.ceil(math.log2(2 * needed))))


@lru_cache(maxsize=2)
def _noise_bank(size: int) -> np.ndarray:
    """Standard-normal samples drawn once; each image reads a random window (cheap, reproducible)."""
    return np.random.default_rng(0x5E5).standard_normal(size, dtype=np.float32)


def motion_blur(image: np.ndarray, blur_px: tuple[float, float]) -> np.ndarray:
    """Box blur along the (dx, dy) pixel vector (average of evenly spaced integer shifts)."""
    length = math.hypot(*blur_px)
    taps = int(math.ceil(length)) + 1
    acc = np.zeros_like(image)
    for s in np.linspace(-0.5, 0.5, taps):
        dx, dy = int(round(s * blur_px[0])), int(round(s * blur_px[1]))
        acc += np.roll(image, (dy, dx), axis=(0, 1))
    return acc / taps


def image_motion_px(rotation_wc: np.ndarray, velocity_m_s: np.ndarray, shutter_s: float, fx_px: float,
                    depth_m: float) -> tuple[float, float]:
    """Pixel smear (dx, dy) at the image centre for camera velocity over the shutter time."""
    v_cam = rotation_wc @ np.asarray(velocity_m_s, np.float64)
    scale = fx_px * shutter_s / max(depth_m, 1e-3)
    return (-v_cam[0] * scale, -v_cam[1] * scale)


@lru_cache(maxsize=8)
def _vignette(h: int, w: int, strength: float) -> np.ndarray:
    v, u = np.mgrid[0:h, 0:w].astype(np.float32)
    r2 = ((u + 0.5 - w / 2) / (w / 2)) ** 2 + ((v + 0.5 - h / 2) / (h / 2)) ** 2
    return (1.0 - strength * r2 / 2.0).astype(np.float32)


LUT_SIZE = 4096


_SRGB_LUT = to_srgb8(np.linspace(0.0, 1.0, LUT_SIZE))
