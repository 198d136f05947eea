"""Scene-level evaluation: Recall@20 and Spearman ρ of any set of scores, and cumulative feature ablation.

Ablation follows the paper's input-sensitivity figure: with the model fixed, a feature group's
region-specific information is removed by replacing its columns with their training mean (zero after
standardisation), cumulatively in the given order.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence

import numpy as np

from ofs_mission.quality.metrics import recall_at, spearman

ABLATION_ORDER = ("image", "backbone confidence", "relative camera geometry")


def ranking_table(true_error: np.ndarray, scores: Mapping[str, np.ndarray],
                  fraction: float = 0.2) -> dict[str, dict[str, float]]:
    """{method: {"recall": …, "spearman": …}} on one scene (higher score = predicted worse)."""
    return {name: {"recall": recall_at(true_error, s, fraction), "spearman": spearman(true_error, s)}
            for name, s in scores.items()}


def mean_table(tables: Sequence[Mapping[str, Mapping[str, float]]]) -> dict[str, dict[str, float]]:
    """Average of per-scene tables (methods present in every scene)."""
    names = set.intersection(*(set(t) for t in tables)) if tables else set()
    return {n: {m: float(np.mean([t[n][m] for t in tables])) for m in ("recall", "spearman")} for n in sorted(names)}


def cumulative_ablation(score: Callable[[np.ndarray, np.ndarray, np.ndarray], np.ndarray],
                        descriptors: np.ndarray, geometry: np.ndarray, image: np.ndarray, true_error: np.ndarray,
                        groups: Sequence[tuple[str, str, Sequence[int]]], fraction: float = 0.2
                        ) -> list[tuple[str, float]]:
    """[("full", R@k), ("w/o <group>", R@k), …]: ``groups`` are (name, input, column indices), removed in order.

    Inputs are standardised (a removed column becomes 0, its training mean); ``input`` is one of
    "descriptors", "geometry" or "image".
    """
    arrays = {"descriptors": descriptors.copy(), "geometry": geometry.copy(), "image": image.copy()}
    rows = [("full", recall_at(true_error, score(arrays["descriptors"], arrays["geometry"], arrays["image"]),
                               fraction))]
    for name, which, cols in groups:
        arrays[which][..., list(cols)] = 0.0
        rows.append((f"w/o {name}", recall_at(true_error, score(arrays["descriptors"], arrays["geometry"],
                                                                arrays["image"]), fraction)))
    return rows
