"""Placeholder captures at a mission's planned photo positions: small noise JPEGs plus ``captures.json``.

Not a renderer (``ofs sim capture`` renders scenes); this is the cheapest honest input for exercising
the upload path and the coverage job, with exact poses so a thinned set has known gaps.
"""

from __future__ import annotations

import io
from collections.abc import Callable
from pathlib import Path

import numpy as np
from PIL import Image

from ofs_mission.captures import CaptureCamera, CaptureManifest, CaptureOrigin, CaptureRecord, save_captures
from ofs_mission.fileio import atomic_write_bytes
from ofs_mission.mission import Leg, Mission

KeepFunction = Callable[[Leg, int], bool]
START_TIME_S = 1_800_000_000.0


def placeholder_manifest(mission: Mission, *, sortie: int | None = None, size_px: tuple[int, int] = (64, 48),
                         keep: KeepFunction | None = None) -> CaptureManifest:
    """Records for every planned photo (of one sortie, or all) that ``keep(leg, n)`` accepts."""
    width, height = size_px
    fx = mission.camera.focal_length_mm * width / mission.camera.sensor_width_mm
    intrinsics = {"width_px": width, "height_px": height, "fx_px": fx, "fy_px": fx,
                  "cx_px": width / 2, "cy_px": height / 2}
    records, clock = [], START_TIME_S
    for s in mission.sorties:
        if sortie is not None and s.index != sortie:
            continue
        for leg in mission.sortie_legs(s.index):
            interval = leg.capture.interval_s if leg.capture.interval_s > 0 else 2.0
            for n, (lat, lon) in enumerate(leg.photos):
                clock += interval
                if keep is not None and not keep(leg, n):
                    continue
                cid = f"s{s.index}-l{leg.index:03d}-p{n:03d}"
                w = leg.waypoints[0]
                records.append(CaptureRecord(
                    id=cid, file_name=f"{cid}.jpg", timestamp_s=round(clock, 3), sortie=s.index, leg=leg.index,
                    lat_deg=lat, lon_deg=lon, alt_m=mission.home.alt_amsl_m + w.alt_rel_m, alt_rel_m=w.alt_rel_m,
                    heading_deg=w.heading_deg, gimbal_pitch_deg=leg.gimbal_pitch_deg, gimbal_yaw_deg=w.heading_deg,
                    camera_model=mission.camera.name, photo_index=n, **intrinsics))
            clock += 20.0  # the turn to the next strip
    return CaptureManifest(
        origin=CaptureOrigin(lat_deg=mission.home.lat_deg, lon_deg=mission.home.lon_deg,
                             alt_amsl_m=mission.home.alt_amsl_m),
        camera=CaptureCamera(model=mission.camera.name, **intrinsics),
        records=tuple(records), mission=mission.name)


def write_placeholder_captures(mission: Mission, out_dir: Path, *, sortie: int | None = None,
                               size_px: tuple[int, int] = (64, 48), keep: KeepFunction | None = None,
                               seed: int = 0) -> CaptureManifest:
    """Write one distinct noise JPEG per record and ``captures.json`` into ``out_dir``."""
    manifest = placeholder_manifest(mission, sortie=sortie, size_px=size_px, keep=keep)
    rng = np.random.default_rng(seed)
    out_dir = Path(out_dir)
    for rec in manifest.records:
        atomic_write_bytes(out_dir / rec.file_name, noise_jpeg(rng, size_px))
    save_captures(manifest, out_dir / "captures.json")
    return manifest


def noise_jpeg(rng: np.random.Generator, size_px: tuple[int, int], quality: int = 85) -> bytes:
    """A random-noise JPEG (random content makes every frame's hash distinct)."""
    width, height = size_px
    base = rng.integers(0, 256, size=(max(1, height // 8), max(1, width // 8), 3), dtype=np.uint8)
    image = Image.fromarray(base).resize((width, height), Image.Resampling.BILINEAR)
    noise = rng.integers(0, 24, size=(height, width, 3), dtype=np.uint8)
    pixels = np.clip(np.asarray(image, dtype=np.int16) + noise, 0, 255).astype(np.uint8)
    buf = io.BytesIO()
    Image.fromarray(pixels).save(buf, format="JPEG", quality=quality)
    return buf.getvalue()


def thin_every(nth: int) -> KeepFunction:
    """Keep only one photo in ``nth`` (a capture with holes between photos)."""
    return lambda leg, n: n % nth == 0


def drop_legs(leg_indices: set[int]) -> KeepFunction:
    """Drop whole strips (a capture with missing strips)."""
    return lambda leg, n: leg.index not in leg_indices

