"""``ofs quality eval``: Recall@20 and Spearman ρ of a model and every baseline, per scene and averaged, on
the same regions (Base regions with a measured error and at least one view), and the cumulative feature
ablation with fixed weights (image → backbone confidence → relative camera geometry, paper Fig. on input
sensitivity). A removed column is set to its training mean, i.e. 0 after standardisation.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from ofs_mission.quality.baselines import BASELINES, RegionCueTable, random_scores
from ofs_mission.quality.batching import REGION_COLUMNS
from ofs_mission.quality.dataset import StoredScene
from ofs_mission.quality.errors import QualityError
from ofs_mission.quality.evaluation import ABLATION_ORDER, mean_table, ranking_table
from ofs_mission.quality.features_geometry import GEOMETRY_COLUMNS
from ofs_mission.quality.features_image import IMAGE_COLUMNS
from ofs_mission.quality.metrics import recall_at, spearman
from ofs_mission.quality.model_io import LoadedModel, score_arrays

OURS = "ours"
CONFIDENCE_COLUMNS = {"geometry": ("conf_mean", "conf_min", "conf_std", "log10_points", "track_length_mean",
                                   "reprojection_error_mean_px", "triangulation_angle_mean_deg"),
                      "descriptors": ("log10_points", "conf_mean", "conf_min", "conf_std")}
CAMERA_COLUMNS = {"geometry": ("dir_t1", "dir_t2", "dir_n", "axis_t1", "axis_t2", "axis_n", "log10_distance_m",
                               "incidence_deg", "off_axis_deg", "gsd_m", "gsd_slant_m", "log10_footprint_px",
                               "angular_spread_deg", "direction_offset_deg"),
                  "descriptors": ("incidence_mean_deg", "gsd_min_m", "angular_spread_deg")}
_NAMES = {"geometry": GEOMETRY_COLUMNS, "descriptors": REGION_COLUMNS, "image": IMAGE_COLUMNS}


def ablation_groups() -> list[tuple[str, dict[str, list[int]]]]:
    """(name, {input: column indices}) in ``ABLATION_ORDER``."""
    groups = {"image": {"image": list(range(len(IMAGE_COLUMNS)))},
              "backbone confidence": {k: [_NAMES[k].index(c) for c in cols] for k, cols in CONFIDENCE_COLUMNS.items()},
              "relative camera geometry": {k: [_NAMES[k].index(c) for c in cols] for k, cols in CAMERA_COLUMNS.items()}}
    return [(name, groups[name]) for name in ABLATION_ORDER]


def scored_mask(scene: StoredScene) -> np.ndarray:
    """Regions that take part: a finite measured error and at least one valid view."""
    return np.isfinite(scene.region_log10_mse) & scene.valid.any(1)


def evaluate_scene(model: LoadedModel, scene: StoredScene, seed: int = 0, fraction: float = 0.2,
                   precision: str = "auto") -> tuple[dict[str, dict[str, float]], list[dict[str, Any]]]:
    """Ranking table of ours and every baseline, and the cumulative ablation rows, on one scene (ours scored
    at ``precision``, as ``model_io.score_arrays``)."""
    mask = scored_mask(scene)
    if mask.sum() < 2:
        raise QualityError(f"scene {scene.name}: fewer than 2 regions with a measured error and a view")
    if scene.cues is None:
        raise QualityError(f"scene {scene.name}: no baseline cues stored; rebuild it with `ofs quality dataset`")
    true = scene.region_log10_mse[mask].astype(float)
    arrays = {"descriptors": scene.descriptors[mask], "geometry": scene.geometry[mask], "image": scene.image[mask]}
    valid = scene.valid[mask]
    scores = {OURS: score_arrays(model, arrays["descriptors"], arrays["geometry"], arrays["image"], valid,
                                 precision=precision)}
    cues = RegionCueTable(**{k: np.asarray(v, float)[mask] for k, v in scene.cues.items()})
    scores.update({name: fn(cues) for name, fn in BASELINES.items()})
    scores["random"] = random_scores(int(mask.sum()), seed)
    rows = [{"removed": "none", "recall": recall_at(true, scores[OURS], fraction),
             "spearman": spearman(true, scores[OURS])}]
    for name, group in ablation_groups():
        for which, cols in group.items():
            mean = np.asarray(model.scaler.stats[which][0], np.float32)
            arrays[which] = arrays[which].copy()
            arrays[which][..., cols] = mean[cols]
        s = score_arrays(model, arrays["descriptors"], arrays["geometry"], arrays["image"], valid, precision=precision)
        rows.append({"removed": f"+ {name}", "recall": recall_at(true, s, fraction), "spearman": spearman(true, s)})
    return ranking_table(true, scores, fraction), rows


def evaluate(model: LoadedModel, scenes: Sequence[StoredScene], seed: int = 0, precision: str = "auto"
             ) -> dict[str, Any]:
    """Per-scene and mean tables and the ablation (per scene and mean), as one JSON-ready document."""
    per_scene, ablations = {}, {}
    for scene in scenes:
        per_scene[scene.name], ablations[scene.name] = evaluate_scene(model, scene, seed, precision=precision)
    steps = [r["removed"] for r in next(iter(ablations.values()))]
    mean_rows = [{"removed": step, **{m: float(np.mean([ablations[s][k][m] for s in ablations]))
                                      for m in ("recall", "spearman")}} for k, step in enumerate(steps)]
    from ofs_mission.quality.inference import resolve_precision

    return {"schema": "ofs.quality-eval/1", "model": model.card.get("name", model.path.name),
            "precision": resolve_precision(precision),
            "regions": {s.name: int(scored_mask(s).sum()) for s in scenes},
            "scenes": per_scene, "mean": mean_table(list(per_scene.values())),
            "ablation": {"order": list(ABLATION_ORDER), "mean": mean_rows, "scenes": ablations}}


def format_table(doc: dict[str, Any]) -> str:
    """Plain-text tables: Recall@20 / Spearman per method (columns: scenes, mean), then the ablation."""
    scenes = list(doc["scenes"])
    methods = [OURS, *[m for m in doc["mean"] if m != OURS]]
    head = f"{'method':<16}" + "".join(f"{s[:18]:>20}" for s in [*scenes, "mean"])
    lines = ["Recall@20 / Spearman ρ", head]
    for m in methods:
        cells = [doc["scenes"][s][m] for s in scenes] + [doc["mean"][m]]
        lines.append(f"{m:<16}" + "".join(f"{100 * c['recall']:>12.1f} / {c['spearman']:>5.2f}" for c in cells))
    lines += ["", "cumulative ablation (mean)", f"{'removed':<30}{'Recall@20':>10}{'Spearman':>10}"]
    lines += [f"{r['removed']:<30}{100 * r['recall']:>10.1f}{r['spearman']:>10.2f}" for r in doc["ablation"]["mean"]]
    return "\n".join(lines)
