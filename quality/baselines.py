"""Baseline regional error scores on the same regions (higher = predicted worse), as in the paper's Table.

- confidence-only: 1 − aggregated geometric confidence (mean point confidence of the region).
- coverage (MACARONS-like): few views and little angular diversity are bad.
- SfM support (On-the-fly-like): short tracks, large reprojection error, coarse GSD, low redundancy are bad.
- SwiftMap-like: 1 − (0.4 confidence + 0.3 density + 0.2 normal consistency + 0.1 view diversity), each
  term min–max normalised over the scene's regions.
- random: seeded uniform scores.
Rank averages are used to combine cues with different units (each cue → rank in [0, 1], ties averaged).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.stats import rankdata

from ofs_mission.quality.association import Association
from ofs_mission.quality.features_geometry import GEOMETRY_COLUMNS, RegionCues
from ofs_mission.quality.regions import RegionSet

SWIFTMAP_WEIGHTS = (0.4, 0.3, 0.2, 0.1)  # confidence, density, normal consistency, view diversity


@dataclass(frozen=True)
class RegionCueTable:
    """Per-region cues the baselines read (N,) each; view diversity is 1 − resultant length of view directions."""

    confidence: np.ndarray
    density: np.ndarray  # points per m² of the region's disc
    normal_consistency: np.ndarray  # in [0, 1]
    view_count: np.ndarray
    view_diversity: np.ndarray  # in [0, 1]
    track_length: np.ndarray
    reprojection_error_px: np.ndarray
    gsd_m: np.ndarray  # finest GSD over the region's views


def unit_rank(values: np.ndarray) -> np.ndarray:
    """Average ranks scaled to [0, 1] (0 for the smallest); all-equal values → 0.5."""
    v = np.asarray(values, float)
    if len(v) < 2 or np.ptp(v) == 0:
        return np.full(len(v), 0.5)
    return (rankdata(v) - 1) / (len(v) - 1)


def minmax(values: np.ndarray) -> np.ndarray:
    """Linear map of the values to [0, 1]; all-equal values → 0.5."""
    v = np.asarray(values, float)
    span = np.ptp(v) if len(v) else 0.0
    return np.full(len(v), 0.5) if span == 0 else (v - v.min()) / span


def confidence_only(c: RegionCueTable) -> np.ndarray:
    """1 − mean confidence."""
    return 1.0 - np.asarray(c.confidence, float)


def coverage(c: RegionCueTable) -> np.ndarray:
    """MACARONS-like: 1 − mean of the unit ranks of view count and angular diversity."""
    return 1.0 - (unit_rank(c.view_count) + unit_rank(c.view_diversity)) / 2


def sfm_support(c: RegionCueTable) -> np.ndarray:
    """On-the-fly-like: mean unit rank of (short track, large error, coarse GSD, few views)."""
    return (unit_rank(-c.track_length) + unit_rank(c.reprojection_error_px) + unit_rank(c.gsd_m)
            + unit_rank(-c.view_count)) / 4


def swiftmap(c: RegionCueTable) -> np.ndarray:
    """SwiftMap-like: 1 − (0.4 conf + 0.3 density + 0.2 normal consistency + 0.1 view diversity), min–max terms."""
    w = SWIFTMAP_WEIGHTS
    quality = (w[0] * minmax(c.confidence) + w[1] * minmax(c.density) + w[2] * minmax(c.normal_consistency)
               + w[3] * minmax(c.view_diversity))
    return 1.0 - quality


def random_scores(n: int, seed: int = 0) -> np.ndarray:
    """Uniform random scores (the chance baseline)."""
    return np.random.default_rng(seed).random(n)


BASELINES = {"confidence-only": confidence_only, "coverage": coverage, "sfm-support": sfm_support,
             "swiftmap": swiftmap}


def view_diversity(region: np.ndarray, directions: np.ndarray, n: int) -> np.ndarray:
    """Per region: 1 − |mean of its unit view directions| (0 for one view or none, → 1 for opposed views)."""
    total = np.zeros((n, 3))
    np.add.at(total, region, directions)
    counts = np.bincount(region, minlength=n)
    mean_len = np.linalg.norm(total, axis=1) / np.maximum(counts, 1)
    return np.where(counts > 0, 1.0 - mean_len, 0.0)


def cue_table(regions: RegionSet, assoc: Association, geometry: np.ndarray, cues: RegionCues) -> RegionCueTable:
    """The baselines' cues from regions, their association, geometry features and per-point cues."""
    n = len(regions)
    direction = geometry[:, [GEOMETRY_COLUMNS.index(c) for c in ("dir_t1", "dir_t2", "dir_n")]].astype(float)
    gsd = np.full(n, np.inf)
    np.minimum.at(gsd, assoc.region, geometry[:, GEOMETRY_COLUMNS.index("gsd_m")].astype(float))
    radius = regions.radii()
    points = np.array([r.point_count for r in regions.regions], float)
    return RegionCueTable(
        confidence=np.array([r.confidence.mean for r in regions.regions], float),
        density=points / (np.pi * radius ** 2), normal_consistency=np.asarray(cues.normal_agreement, float),
        view_count=assoc.view_counts().astype(float), view_diversity=view_diversity(assoc.region, direction, n),
        track_length=np.asarray(cues.track_length_mean, float),
        reprojection_error_px=np.asarray(cues.reprojection_error_mean_px, float), gsd_m=gsd)
