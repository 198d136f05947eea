"""Closed-loop evaluation, numbers: what each method changed, averaged over scenes, as markdown tables.

Inputs are plain arrays (per truth view PSNR, per region true log10-MSE before and after, region indices
targeted), so every formula here is checked against hand-computed cases in the tests.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

WORST_FRACTION = 0.2
COLUMNS = (  # (key, header, format)
    ("images", "images", "{:.0f}"),
    ("path_m", "path m", "{:.0f}"),
    ("flight_time_s", "flight s", "{:.0f}"),
    ("registered", "registered", "{:.0f}"),
    ("additional_psnr_before", "add. views PSNR before", "{:.2f}"),
    ("additional_psnr_after", "after", "{:.2f}"),
    ("weak_psnr_before", "weak-view PSNR before", "{:.2f}"),
    ("weak_psnr_after", "after", "{:.2f}"),
    ("weak_psnr_gain", "Δ weak dB", "{:+.2f}"),
    ("truth_psnr_gain", "Δ all truth dB", "{:+.2f}"),
    ("targeted_error_change", "Δ log10 err targeted", "{:+.3f}"),
    ("all_error_change", "Δ log10 err all", "{:+.3f}"),
    ("targets_in_worst20", "targets in worst 20 %", "{:.0f}"),
    ("targets_observed", "targets seen by truth views", "{:.0f}"),
    ("targeted_median_initial_psnr", "median initial PSNR targeted", "{:.2f}"),
)


def nanmean(values: Sequence[float] | np.ndarray) -> float:
    """Mean of the finite values (NaN when there is none)."""
    v = np.asarray(values, float)
    v = v[np.isfinite(v)]
    return float(v.mean()) if len(v) else float("nan")


def worst_mask(true_error: np.ndarray, fraction: float = WORST_FRACTION) -> np.ndarray:
    """The observed regions whose true error is in the worst ``fraction`` (ceil(fraction × observed))."""
    e = np.asarray(true_error, float)
    obs = np.flatnonzero(np.isfinite(e))
    out = np.zeros(len(e), bool)
    k = int(math.ceil(fraction * len(obs)))
    if k:
        out[obs[np.argsort(-e[obs], kind="stable")[:k]]] = True
    return out


def region_psnr(log10_mse: np.ndarray) -> np.ndarray:
    """PSNR [dB] of [0, 1] images from a log10 mean squared error."""
    return -10.0 * np.asarray(log10_mse, float)


def method_metrics(*, truth_before: np.ndarray, truth_after: np.ndarray, weak: Sequence[int],
                   error_before: np.ndarray, error_after: np.ndarray, targeted: Sequence[int],
                   additional_before: Sequence[float], additional_after: Sequence[float]) -> dict[str, float]:
    """One method's changes: PSNR at its additional views and on the weak truth views, true error changes
    of its targeted regions and of all regions, its targets in the true worst 20 % and their initial PSNR."""
    tb, ta = np.asarray(truth_before, float), np.asarray(truth_after, float)
    eb, ea = np.asarray(error_before, float), np.asarray(error_after, float)
    weak_i = np.asarray(weak, int)
    tgt = np.asarray(sorted(set(int(t) for t in targeted)), int)
    seen = np.isfinite(eb) & np.isfinite(ea)
    tgt_seen = tgt[seen[tgt]] if len(tgt) else tgt
    worst = worst_mask(eb)
    return {
        "additional_psnr_before": nanmean(additional_before), "additional_psnr_after": nanmean(additional_after),
        "weak_psnr_before": nanmean(tb[weak_i]), "weak_psnr_after": nanmean(ta[weak_i]),
        "weak_psnr_gain": nanmean(ta[weak_i] - tb[weak_i]), "truth_psnr_gain": nanmean(ta - tb),
        "targeted_error_change": nanmean((ea - eb)[tgt_seen]) if len(tgt_seen) else float("nan"),
        "all_error_change": nanmean((ea - eb)[seen]),
        "targets_in_worst20": float(worst[tgt].sum()) if len(tgt) else 0.0,
        "targets_observed": float(len(tgt_seen)),
        "targeted_median_initial_psnr": float(np.median(region_psnr(eb[tgt_seen]))) if len(tgt_seen) else float("nan"),
    }


def averaged(scenes: Sequence[Mapping[str, Any]]) -> dict[str, dict[str, float]]:
    """Per method, the mean of every numeric metric over the scenes where that method ran."""
    out: dict[str, dict[str, list[float]]] = {}
    for sc in scenes:
        for m, row in sc.get("methods", {}).items():
            if not row.get("available", True):
                continue
            acc = out.setdefault(m, {})
            for k, v in row.items():
                if isinstance(v, int | float) and not isinstance(v, bool):
                    acc.setdefault(k, []).append(float(v))
    return {m: {k: nanmean(v) for k, v in acc.items()} | {"scenes": float(len(next(iter(acc.values()), [])))}
            for m, acc in out.items()}


def fmt(value: Any, pattern: str) -> str:
    """A table cell ("–" for a missing or non-finite number)."""
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "–"
    return pattern.format(value)


def markdown_table(methods: Mapping[str, Mapping[str, Any]], title: str = "") -> list[str]:
    """Lines of a markdown table, one row per method; an unavailable method shows its reason."""
    head = "| method | " + " | ".join(h for _, h, _ in COLUMNS) + " |"
    lines = ([f"**{title}**", ""] if title else []) + [head, "|" + "---|" * (len(COLUMNS) + 1)]
    for name, row in methods.items():
        if not row.get("available", True):
            lines.append(f"| {name} | not available ({row.get('reason', 'unknown')}) |" + " |" * (len(COLUMNS) - 1))
            continue
        lines.append(f"| {name} | " + " | ".join(fmt(row.get(k), f) for k, _, f in COLUMNS) + " |")
    return lines


def images_for_gain(gain: float, scans: Sequence[tuple[float, float]]) -> float | None:
    """Images a scan needs for ``gain``: linear between the (images, gain) points around it, sorted by images
    (None when no measured scan reaches it; the smallest scan's count when even that one does)."""
    pts = sorted((float(n), float(g)) for n, g in scans if math.isfinite(g))
    if not pts or not math.isfinite(gain):
        return None
    if pts[0][1] >= gain:
        return pts[0][0]
    for (n0, g0), (n1, g1) in zip(pts, pts[1:], strict=False):
        if g0 < gain <= g1:
            return n0 + (gain - g0) / (g1 - g0) * (n1 - n0)
    return None

