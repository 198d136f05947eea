"""Step 3: candidate strips per capture task, as families of parallel rows.

A family is one view direction of one task: short parallel rows (scattered targets) or a local grid
(an "area" task). Directions are the five-direction set (nadir + N/E/S/W obliques), the directions
facing the targets' surface normals (and ±40° around them), and the widest gap left by the existing
observations. Photo and row spacings come from the camera footprint projected at the targets' height
and the requested overlaps.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from ofs_mission.errors import GeometryError
from ofs_mission.geo.camera import Camera
from ofs_mission.geo.footprint import compute_footprint
from ofs_mission.reacq.config import ReacqConfig, ReacqLimits
from ofs_mission.reacq.grouping import CaptureTask, direction_bins, principal_directions
from ofs_mission.survey import CAPTURE_SPEED_MARGIN, choose_speed

COMPASS = {0.0: "N", 90.0: "E", 180.0: "S", 270.0: "W"}
SAME_DIRECTION_DEG = 20.0


@dataclass(frozen=True)
class Row:
    """One candidate strip: straight, constant altitude, heading, pitch and speed."""

    family: int
    row: int  # position in the family (rows are parallel and ordered across track)
    photos_xy: np.ndarray  # (k, 2) capture positions in flight order (start → end)
    alt_m: float  # above home
    heading_deg: float  # camera heading (for nadir: the track azimuth start → end)
    pitch_deg: float
    look_az_deg: float
    speed_m_s: float
    spacing_m: float
    direction: str
    speed_reason: str = "max_speed"  # which limit set the speed (see survey.choose_speed)

    @property
    def start_xy(self) -> np.ndarray:
        return self.photos_xy[0]

    @property
    def end_xy(self) -> np.ndarray:
        return self.photos_xy[-1]

    def ends_3d(self, rev: bool = False) -> tuple[np.ndarray, np.ndarray]:
        """(first, last) points (x, y, alt) in flown order; ``rev``: flown end → start."""
        a, b = np.array([*self.start_xy, self.alt_m]), np.array([*self.end_xy, self.alt_m])
        return (b, a) if rev else (a, b)

    @property
    def n_images(self) -> int:
        return len(self.photos_xy)

    @cached_property
    def ends6(self) -> np.ndarray:
        """(start x, y, alt, end x, y, alt), computed once (the tour bookkeeping reads it often)."""
        return np.array([*self.start_xy, self.alt_m, *self.end_xy, self.alt_m])


@dataclass(frozen=True)
class Family:
    """Parallel rows of one direction over one task; packages are contiguous row ranges of it."""

    index: int
    task: int
    kind: str  # "strips" | "grid"
    direction: str
    source: str  # "strips" (scattered) | "grid" (area) | "extra" (cfg.extra_families only)
    rows: tuple[Row, ...]


def direction_label(look_az_deg: float, pitch_deg: float) -> str:
    """"nadir", a compass letter for the four cardinal obliques, else ``az<deg>``."""
    if pitch_deg <= -89.999:
        return "nadir"
    return COMPASS.get(round(look_az_deg % 360.0, 6), f"az{look_az_deg % 360.0:.1f}")


def task_directions(task: CaptureTask, normals: np.ndarray, existing_az: np.ndarray,
                    cfg: ReacqConfig, five_only: bool = False) -> list[tuple[float, float, str]]:
    """(look azimuth, pitch, source) of a task's candidate families, as the paper sets them.

    An area task (contiguous targets) gets a local grid in the five scan directions (nadir + four
    obliques); scattered targets get short parallel strips in the scan directions that are principal
    for at least one of their targets (surface orientation guides the strips). ``five_only`` gives
    every task the five directions (the five-direction baseline). Only with ``cfg.extra_families``:
    strips facing each facade normal and ±40°, and one looking into the existing views' widest gap.
    """
    dx, dy = task.bbox_max[:2] - task.bbox_min[:2]
    five = [(90.0 if dx >= dy else 0.0, -90.0)] + [(az, cfg.oblique_pitch_deg) for az in (0.0, 90.0, 180.0, 270.0)]
    if five_only or task.kind == "area":
        dirs = [(a, p, "grid" if task.kind == "area" else "strips") for a, p in five]
    else:
        need = np.flatnonzero(principal_directions(normals, cfg.oblique_pitch_deg, cfg.principal_max_deg).any(axis=0))
        dirs = [(*five[k], "strips") for k in need.tolist()]
    if cfg.extra_families and not five_only:
        bins = direction_bins(normals)
        for b in np.unique(bins[bins > 0]):
            n = normals[bins == b, :2].mean(axis=0)
            facing = math.degrees(math.atan2(n[0], n[1])) % 360.0
            dirs += [((facing + 180.0 + d) % 360.0, cfg.facade_pitch_deg, "extra") for d in (0.0, -40.0, 40.0)]
        gap = widest_gap_deg(existing_az)
        if gap is not None:
            dirs.append(((gap + 180.0) % 360.0, cfg.facade_pitch_deg, "extra"))
    return _dedupe(dirs)


def widest_gap_deg(azimuths: np.ndarray) -> float | None:
    """Centre of the widest empty arc among azimuths (target → camera); None when there are none."""
    if len(azimuths) == 0:
        return None
    a = np.sort(np.asarray(azimuths, dtype=float) % 360.0)
    gaps = np.diff(np.concatenate([a, [a[0] + 360.0]]))
    k = int(np.argmax(gaps))
    return float((a[k] + gaps[k] / 2.0) % 360.0)


def _dedupe(dirs: list[tuple[float, float, str]]) -> list[tuple[float, float, str]]:
    out: list[tuple[float, float, str]] = []
    for az, pitch, src in dirs:
        if any(p == pitch and abs((az - a + 180.0) % 360.0 - 180.0) < SAME_DIRECTION_DEG for a, p, _ in out):
            continue
        out.append((az, pitch, src))
    return out


def family_rows(task: CaptureTask, pos: np.ndarray, look_az: float, pitch: float, camera: Camera,
                cfg: ReacqConfig, limits: ReacqLimits, interval_mode: bool,
                min_images: int = 3) -> list[dict] | None:
    """Rows (as dicts) covering ``pos`` (the task's targets) from one direction; None when unflyable."""
    nadir = pitch <= -89.999
    if not nadir:  # keep the horizon out of the image
        pitch = min(pitch, -(camera.vfov_deg / 2.0 + 1.5))
    u = pos[:, 2]
    # the paper's geometry, not clamped: the feasibility check rejects a strip outside the height limits
    h = float((u.max() if nadir else u.mean()) + cfg.standoff_m * math.sin(math.radians(-pitch)))
    rel = h - float(u.mean())
    if h - float(u.max()) < 3.0 or rel <= 0:
        return None
    try:
        fp = compute_footprint(camera, rel, pitch, look_az)
    except GeometryError:
        return None
    a = math.radians(look_az)
    along = np.array([math.sin(a), math.cos(a)]) if nadir else np.array([math.cos(a), -math.sin(a)])
    across = np.array([along[1], -along[0]])
    off = 0.0 if nadir else rel / math.tan(math.radians(-pitch))
    aim = pos[:, :2] - off * np.array([math.sin(a), math.cos(a)])
    chord_r = fp.chord_m(math.degrees(math.atan2(along[0], along[1])))
    chord_w = fp.chord_m(math.degrees(math.atan2(across[0], across[1])))
    s_ph, s_row = (1.0 - cfg.front_overlap) * chord_r, (1.0 - cfg.side_overlap) * chord_w
    if s_ph < 0.05 or s_row < 0.05:
        return None
    sr, sw = aim @ along, aim @ across
    span = (sr.max() - sr.min()) + 0.8 * chord_r
    n_ph = max(min_images, int(math.ceil(span / s_ph)) + 1)
    offsets = _row_offsets(sw, s_row, task.kind, cfg)
    # as the survey: distance triggers get the speed margin, timed shots (by the clock) need none
    speed, reason = choose_speed(camera, s_ph, cfg.speed_m_s, 0.0 if interval_mode else CAPTURE_SPEED_MARGIN)
    if interval_mode:  # DJI timed shots take whole seconds
        rounded = s_ph / math.ceil(s_ph / speed - 1e-9)
        speed, reason = (rounded, "whole_second_interval") if rounded < speed - 1e-9 else (speed, reason)
    t = (np.arange(n_ph) - (n_ph - 1) / 2.0) * s_ph + (sr.max() + sr.min()) / 2.0
    heading = math.degrees(math.atan2(along[0], along[1])) % 360.0 if nadir else look_az
    return [{"photos_xy": t[:, None] * along + w * across, "alt_m": h, "heading_deg": heading,
             "pitch_deg": pitch, "speed_m_s": speed, "speed_reason": reason, "spacing_m": s_ph} for w in offsets]


def _row_offsets(sw: np.ndarray, s_row: float, kind: str, cfg: ReacqConfig) -> np.ndarray:
    mid = (sw.max() + sw.min()) / 2.0
    if kind != "area":
        r = cfg.scattered_rows
        return mid + (np.arange(r) - (r - 1) / 2.0) * s_row
    width = float(sw.max() - sw.min())
    r = min(cfg.max_grid_rows, int(math.ceil(width / s_row)) + 1)
    step = s_row if r < cfg.max_grid_rows else width / max(r - 1, 1)
    return mid + (np.arange(r) - (r - 1) / 2.0) * max(step, s_row)


def generate_candidates(tasks: list[CaptureTask], pos: np.ndarray, normals: np.ndarray, camera: Camera,
                        cfg: ReacqConfig, limits: ReacqLimits, interval_mode: bool,
                        existing_az: list[np.ndarray] | None = None, five_only: bool = False) -> list[Family]:
    """All candidate families of all tasks (``five_only``: just the five-direction local scan)."""
    families: list[Family] = []
    for task in tasks:
        gaps = existing_az[task.index] if existing_az is not None else np.zeros(0)
        for look_az, pitch, source in task_directions(task, normals[task.targets], gaps, cfg, five_only):
            rows = family_rows(task, pos[task.targets], look_az, pitch, camera, cfg, limits, interval_mode,
                               cfg.min_new_positions)
            if not rows:
                continue
            label = direction_label(look_az, pitch)
            fam = len(families)
            families.append(Family(
                index=fam, task=task.index, kind="grid" if task.kind == "area" else "strips", direction=label,
                source=source,
                rows=tuple(Row(family=fam, row=j, look_az_deg=look_az, direction=label, **r)
                           for j, r in enumerate(rows)),
            ))
    return families
