"""Operator limits and algorithm settings of the reacquisition planner (the paper's numbers are defaults)."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any

from ofs_mission.errors import ReacquisitionError


@dataclass(frozen=True, kw_only=True)
class ReacqLimits:
    """What the operator allows: the feasible set F(H) of the package selection."""

    max_images: int = 150
    max_path_m: float = 2500.0
    max_time_s: float = 1500.0
    min_height_m: float = 15.0
    max_height_m: float = 120.0
    n_targets: int = 24

    def __post_init__(self) -> None:
        _check(isinstance(self.max_images, int) and self.max_images > 0, "max images must be a positive integer")
        _check(isinstance(self.n_targets, int) and self.n_targets > 0, "number of targets must be a positive integer")
        for name in ("max_path_m", "max_time_s", "max_height_m"):
            v = getattr(self, name)
            _check(math.isfinite(v) and v > 0, f"{name} must be a positive number, got {v}")
        _check(0 < self.min_height_m < self.max_height_m,
               f"need 0 < min height < max height, got {self.min_height_m} and {self.max_height_m}")

    def to_dict(self) -> dict[str, Any]:
        """Plain dict for the report."""
        return asdict(self)


@dataclass(frozen=True, kw_only=True)
class ReacqConfig:
    """Algorithm settings; the defaults are the paper's values where it gives one."""

    merge_radius_m: float = 3.0  # duplicates: centres closer than max(this, larger radius)
    merge_normal_deg: float = 60.0  # ... and normals within this angle
    group_radius_m: float = 20.0  # targets closer than this join one capture task (single linkage)
    max_task_extent_m: float = 120.0  # larger components are cut into cells of this size
    area_task_extent_m: float = 40.0  # a task wider than this with ≥ area_task_min_targets is an "area"
    area_task_min_targets: int = 4
    standoff_m: float = 30.0  # camera–target distance for the candidate strips
    oblique_pitch_deg: float = -45.0  # the four oblique grid directions
    facade_pitch_deg: float = -30.0  # strips facing a facade's normal
    front_overlap: float = 0.8
    side_overlap: float = 0.7
    scattered_rows: int = 3  # parallel rows per direction for scattered targets
    max_grid_rows: int = 6
    min_new_positions: int = 3  # a strip must see a sample from at least this many new positions
    stereo_min_deg: float = 8.0
    stereo_max_deg: float = 60.0
    kernel_sigma_deg: float = 35.0
    coverage_fraction: float = 0.8  # covered when the selected score reaches 80 % of the best candidate
    group_weight_fraction: float = 0.95  # each region–direction group covers 95 % of its error weight
    samples_per_target: int = 3  # the centre plus surface samples inside the region's radius
    max_existing_views: int = 24  # strongest initial-survey views kept per sample
    max_history_views: int = 96  # views kept per sample in H once strips are accepted (strongest first)
    min_view_quality: float = 0.05  # a view below this does not count as seeing a sample
    max_range_m: float = 250.0  # views farther than this do not count
    speed_m_s: float | None = None
    reserve: float = 0.25
    occlusion: str = "splat"  # "splat" (ray casting against sample discs) or "none"
    principal_max_deg: float = 60.0  # a scan direction is principal for a target when its ray is this near the normal
    candidate_reach_m: float = 80.0  # a candidate photo is scored against every sample within this distance
    # Off by default (not in the paper): add strips facing each facade normal (and ±40°) and one looking
    # into the widest azimuth gap of the existing views. The evaluation switches it on and off.
    extra_families: bool = False

    def __post_init__(self) -> None:
        _check(0 < self.stereo_min_deg < self.stereo_max_deg < 180, "need 0 < stereo min < stereo max < 180°")
        _check(0 < self.coverage_fraction <= 1 and 0 < self.group_weight_fraction <= 1,
               "coverage fractions must be in (0, 1]")
        _check(0 <= self.front_overlap < 0.98 and 0 <= self.side_overlap < 0.98, "overlaps must be in [0, 0.98)")
        _check(-90 <= self.oblique_pitch_deg < 0 and -90 <= self.facade_pitch_deg < 0, "pitches must be in [-90, 0)")
        _check(self.min_new_positions >= 2, "a strip needs at least two positions for a stereo pair")
        _check(self.scattered_rows >= 1 and self.max_grid_rows >= 1, "row counts must be ≥ 1")
        _check(self.samples_per_target >= 1 and self.max_existing_views >= 1, "sample and view counts must be ≥ 1")
        _check(self.standoff_m > 0 and self.group_radius_m >= 0, "standoff must be > 0 and group radius ≥ 0")
        _check(self.occlusion in ("splat", "none"), f"unknown occlusion model {self.occlusion!r}")
        _check(0 < self.principal_max_deg < 90 and self.candidate_reach_m > 0,
               "principal angle must be in (0, 90)° and candidate reach > 0")

    def to_dict(self) -> dict[str, Any]:
        """Plain dict for the report."""
        return asdict(self)


def _check(ok: bool, message: str) -> None:
    if not ok:
        raise ReacquisitionError(message)
