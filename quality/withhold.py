"""Which views to withhold for Sparse samples: at random, by viewing direction, or by flight strip.

Each returns the sorted indices of the views to *keep*; the rest are withheld, the geometry is rerun on
the kept views, and ``labels.drop_fraction`` gives each region's r_drop.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from ofs_mission.quality.errors import QualityError
from ofs_mission.quality.views import View


def keep_random(n_views: int, fraction: float, seed: int) -> np.ndarray:
    """Withhold round(``fraction`` × n) views drawn uniformly (seeded)."""
    _check(fraction)
    drop = np.random.default_rng(seed).choice(n_views, size=int(round(fraction * n_views)), replace=False)
    return np.setdiff1d(np.arange(n_views), drop)


def keep_by_direction(views: Sequence[View], centre_deg: float, half_width_deg: float) -> np.ndarray:
    """Withhold every view whose optical axis points within ``half_width_deg`` of azimuth ``centre_deg``
    (clockwise from north); near-nadir views (axis within 10° of straight down) are always kept."""
    axis = np.array([v.forward for v in views]).reshape(-1, 3)
    azimuth = np.degrees(np.arctan2(axis[:, 0], axis[:, 1]))
    off = np.abs((azimuth - centre_deg + 180.0) % 360.0 - 180.0)
    nadir = axis[:, 2] < -np.cos(np.radians(10.0))
    return np.flatnonzero(nadir | (off > half_width_deg))


def keep_by_strip(legs: Sequence[int], withheld: Sequence[int]) -> np.ndarray:
    """Withhold whole flight strips (the capture records' ``leg``)."""
    return np.flatnonzero(~np.isin(np.asarray(legs), np.asarray(withheld)))


def _check(fraction: float) -> None:
    if not 0.0 <= fraction < 1.0:
        raise QualityError(f"withheld fraction must be in [0, 1), got {fraction}")
