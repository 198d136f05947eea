"""Supervision for the Quality Predictor: Base labels from GS error maps, Sparse labels, normalisation.

Base: the splatting stage writes one exposure-corrected squared-error map per captured view
(``errors/<stem>.npz``, key ``sq_error``, (H, W) float16). Each observation's view error is the mean
over its patch box; a region's error pools all its patches' pixels, and both are reported as log10-MSE.
Sparse: g_sparse = g_base + Δg_max·(1 − exp(−r_drop/τ)) with the paper's Δg_max = 0.22, τ = 0.06.
Targets are then mapped to [0, 1] by one monotone map fitted on training data (order is preserved).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from scipy.spatial import cKDTree

from ofs_mission.quality.association import Association
from ofs_mission.quality.errors import QualityError

DELTA_G_MAX = 0.22
TAU = 0.06
MSE_FLOOR = 1e-8  # log10 of a perfect patch stays finite (−8)


def load_error_map(path: str | Path) -> np.ndarray:
    """(H, W) float32 squared-error map of one view, as ``recon.splat.export.error_npz`` writes it."""
    try:
        with np.load(Path(path)) as data:
            err = np.asarray(data["sq_error"], np.float32)
    except (OSError, KeyError, ValueError) as exc:
        raise QualityError(f"{path}: not a squared-error map ({exc})") from None
    if err.ndim != 2:
        raise QualityError(f"{path}: sq_error must be (H, W), got shape {err.shape}")
    return err


@dataclass(frozen=True)
class BaseLabels:
    """Region log10-MSE (NaN where unobserved) and per-observation-row view log10-MSE and pixel counts."""

    region_log10_mse: np.ndarray  # (N,)
    view_log10_mse: np.ndarray  # (M,)
    view_pixels: np.ndarray  # (M,)


def base_labels(assoc: Association, error_map: Callable[[int], np.ndarray]) -> BaseLabels:
    """Aggregate each view's error map over the patch boxes of ``assoc`` (each map is read once)."""
    sums = np.zeros(len(assoc))
    pixels = np.zeros(len(assoc))
    for j in np.unique(assoc.view):
        err = error_map(int(j)).astype(np.float64)
        for row in np.flatnonzero(assoc.view == j):
            u0, v0, u1, v1 = assoc.box[row]
            patch = err[v0:v1, u0:u1]
            sums[row], pixels[row] = float(patch.sum()), patch.size
    view_mse = np.where(pixels > 0, sums / np.maximum(pixels, 1), np.nan)
    reg_sum = np.bincount(assoc.region, sums, minlength=assoc.n_regions)
    reg_px = np.bincount(assoc.region, pixels, minlength=assoc.n_regions)
    with np.errstate(invalid="ignore", divide="ignore"):
        region = np.where(reg_px > 0, np.log10(np.maximum(reg_sum / np.maximum(reg_px, 1), MSE_FLOOR)), np.nan)
        view = np.log10(np.maximum(view_mse, MSE_FLOOR))
    return BaseLabels(region, view, pixels)


def sparse_target(g_base: Any, r_drop: Any, delta_g_max: float = DELTA_G_MAX, tau: float = TAU) -> np.ndarray:
    """g_sparse = g_base + Δg_max·(1 − exp(−r_drop/τ)); ``r_drop`` is the withheld share of supporting views."""
    r = np.asarray(r_drop, float)
    if np.any((r < 0) | (r > 1)):
        raise QualityError("r_drop must lie in [0, 1]")
    return np.asarray(g_base, float) + delta_g_max * (1.0 - np.exp(-r / tau))


def drop_fraction(base_views: Sequence[set[str]], kept: set[str]) -> np.ndarray:
    """Per region: the share of its supporting views (names) not in ``kept``; 0 for unsupported regions."""
    return np.array([len(v - kept) / len(v) if v else 0.0 for v in base_views])


def match_regions(sparse_centres: np.ndarray, base_centres: np.ndarray, max_distance_m: float) -> np.ndarray:
    """Index of the nearest Base region for each reduced-view region, −1 when none is within ``max_distance_m``."""
    if len(base_centres) == 0:
        return np.full(len(sparse_centres), -1)
    dist, idx = cKDTree(base_centres).query(np.asarray(sparse_centres, float).reshape(-1, 3))
    return np.where(dist <= max_distance_m, idx, -1)


@dataclass(frozen=True)
class TargetNormaliser:
    """Monotone piecewise-linear map to [0, 1] through training quantiles (shared by Base and Sparse)."""

    knots: tuple[float, ...]  # non-decreasing values at evenly spaced quantile levels 0 … 1

    @classmethod
    def fit(cls, values: Any, n_knots: int = 101) -> TargetNormaliser:
        """Knots at ``n_knots`` evenly spaced quantiles of the finite training values."""
        v = np.asarray(values, float)
        v = v[np.isfinite(v)]
        if len(v) < 2 or v.min() == v.max():
            raise QualityError("need at least two distinct finite training targets to fit the normalisation")
        return cls(tuple(float(x) for x in np.quantile(v, np.linspace(0, 1, n_knots))))

    def __call__(self, values: Any) -> np.ndarray:
        """Map values to [0, 1]; below/above the training range → 0/1; repeated knots are collapsed."""
        k, levels = np.unique(np.asarray(self.knots), return_index=True)
        y = np.linspace(0, 1, len(self.knots))
        # for a repeated knot take the middle of its quantile levels, so the map stays a function
        last = np.r_[levels[1:] - 1, len(self.knots) - 1]
        return np.interp(np.asarray(values, float), k, (y[levels] + y[last]) / 2)

    def to_dict(self) -> dict[str, Any]:
        """JSON form (ships with a model)."""
        return {"kind": "quantile-piecewise-linear", "knots": list(self.knots)}

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> TargetNormaliser:
        """Inverse of ``to_dict``."""
        if data.get("kind") != "quantile-piecewise-linear" or len(data.get("knots", ())) < 2:
            raise QualityError("not a quantile-piecewise-linear target normalisation")
        return cls(tuple(float(x) for x in data["knots"]))


@dataclass(frozen=True)
class SparseLabels:
    """Per reduced-view region: matched Base region (−1: none), r_drop and g_sparse (NaN when unmatched)."""

    base_index: np.ndarray
    r_drop: np.ndarray
    g_sparse: np.ndarray


def sparse_labels(base_centres: np.ndarray, base_assoc: Association, g_base: np.ndarray, sparse_centres: np.ndarray,
                  kept_views: Sequence[int], max_distance_m: float) -> SparseLabels:
    """Match reduced-view regions to Base regions and apply the Sparse formula with each Base region's r_drop."""
    match = match_regions(sparse_centres, base_centres, max_distance_m)
    kept = {int(v) for v in kept_views}
    support = [set(base_assoc.views_of(i).tolist()) for i in range(base_assoc.n_regions)]
    r_all = np.array([len(s - kept) / len(s) if s else 0.0 for s in support])
    ok = match >= 0
    r = np.where(ok, r_all[np.maximum(match, 0)], np.nan)
    g = np.full(len(match), np.nan)
    g[ok] = sparse_target(np.asarray(g_base, float)[match[ok]], r[ok])
    return SparseLabels(match, r, g)
