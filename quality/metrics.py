"""Ranking metrics of predicted regional error against measured error (paper Sec. Q1).

Recall@20: of the true highest-error 20 % of regions, the share found in the predicted top 20 %. When
a tied group crosses the cutoff (in either ranking), members are drawn at random; the reported value
is the expected recall. With independent tie-breaking, E|P ∩ T| = Σ_i Pr(i ∈ P)·Pr(i ∈ T), and
Pr(i ∈ top-k) is 1 above the crossing group, m/g inside it (m free slots, g members), 0 below.
Unscored regions (NaN predictions) count as predicted failures: tied at the top, as the paper does.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from scipy.stats import spearmanr

from ofs_mission.quality.errors import QualityError


def top_count(n: int, fraction: float) -> int:
    """Size of the top set: ``fraction`` × n rounded half up, at least 1."""
    return max(1, min(n, math.floor(fraction * n + 0.5)))


def inclusion_probability(scores: Any, k: int) -> np.ndarray:
    """Pr(region i is in the top k) when ties are broken uniformly at random (higher score = higher rank)."""
    s = np.asarray(scores, float)
    kth = np.sort(s)[::-1][k - 1]
    above, tied = s > kth, s == kth
    p = above.astype(float)
    p[tied] = (k - above.sum()) / tied.sum()
    return p


def recall_at(true_error: Any, predicted: Any, fraction: float = 0.2) -> float:
    """Tie-aware expected Recall@fraction; NaN predictions rank above every scored region."""
    t, p = _prepared(true_error, predicted)
    k = top_count(len(t), fraction)
    return float(inclusion_probability(t, k) @ inclusion_probability(p, k) / k)


def spearman(true_error: Any, predicted: Any) -> float:
    """Spearman ρ (average ranks for ties; NaN predictions tied at the top)."""
    t, p = _prepared(true_error, predicted)
    if np.ptp(t) == 0 or np.ptp(p) == 0:
        return 0.0
    return float(spearmanr(t, p).statistic)


def _prepared(true_error: Any, predicted: Any) -> tuple[np.ndarray, np.ndarray]:
    t, p = np.asarray(true_error, float), np.asarray(predicted, float).copy()
    if t.shape != p.shape or t.ndim != 1 or len(t) == 0:
        raise QualityError(f"need two equal-length non-empty 1-D arrays, got {t.shape} and {p.shape}")
    if not np.isfinite(t).all():
        raise QualityError("true errors must be finite")
    unscored = ~np.isfinite(p)
    if unscored.any():
        top = p[~unscored].max() + 1.0 if (~unscored).any() else 0.0
        p[unscored] = top
    return t, p
