"""Closed-loop evaluation, target choice: the same regions scored by every method, written as ``ofs.targets/1``.

Regions come from the initial geometry's filtered points (``quality.regions.build_regions``, normals turned
towards the nearest camera), seen by the registered views with a z-buffer of the points as the depth
test. The baselines are ``quality.baselines``' scores on these regions; "ours" is the Quality Predictor
(``ofs_mission.quality.predict.predict_quality``), which writes its own ``targets.json``. Scores are
min–max mapped to [0, 1] (order kept) and every region goes into the file; the planner picks the
``n_targets`` worst itself (after merging duplicates), exactly as ``ofs reacquire`` would.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

SCORE_METHODS = ("confidence-only", "sfm-support", "coverage", "random")


@dataclass(frozen=True)
class SceneRegions:
    """The evaluation's regions on the initial geometry, the survey views that see them, and their cues."""

    regions: Any  # quality.regions.RegionSet
    views: list  # quality.views.View of the registered images (model frame)
    association: Any  # quality.association.Association
    cues: Any  # quality.baselines.RegionCueTable


def scene_regions(geometry_dir: Path, captures_dir: Path) -> SceneRegions:
    """Regions, association and baseline cues of an ``ofs recon geometry`` output directory: the
    ``quality.scene_build`` that ``predict_quality`` runs, so the regions are exactly the predictor's."""
    from ofs_mission.quality.baselines import cue_table
    from ofs_mission.quality.run_inputs import load_geometry
    from ofs_mission.quality.scene_build import PointCloud, build_scene

    geo = load_geometry(geometry_dir, captures_dir)
    built = build_scene(PointCloud.of(geo), geo.views, captures_dir)
    s = built.samples
    return SceneRegions(s.regions, list(built.views), s.association,
                        cue_table(s.regions, s.association, s.geometry, built.cues))


def baseline_scores(sr: SceneRegions, seed: int) -> dict[str, np.ndarray]:
    """Higher = predicted worse, per region, for every score baseline."""
    from ofs_mission.quality.baselines import confidence_only, coverage, random_scores, sfm_support

    return {"confidence-only": confidence_only(sr.cues), "sfm-support": sfm_support(sr.cues),
            "coverage": coverage(sr.cues), "random": random_scores(len(sr.regions), seed)}


def unit_scores(scores: np.ndarray) -> np.ndarray:
    """Min–max to [0, 1], order kept (all equal → 0.5); non-finite scores count as the best (0)."""
    s = np.asarray(scores, float)
    s = np.where(np.isfinite(s), s, np.nan)
    if not np.isfinite(s).any():
        return np.full(len(s), 0.5)
    lo, hi = np.nanmin(s), np.nanmax(s)
    out = np.full(len(s), 0.5) if hi == lo else (s - lo) / (hi - lo)
    return np.where(np.isfinite(out), out, 0.0)


def frame_origin(geometry_dir: Path) -> dict[str, float]:
    """The geometry frame's origin as ``ofs.targets/1`` wants it (lat, lon, ground altitude)."""
    import json

    f = json.loads((Path(geometry_dir) / "geometry.json").read_text())["frame"]
    return {"lat_deg": f["origin_lat_deg"], "lon_deg": f["origin_lon_deg"], "alt_m": f.get("origin_alt_amsl_m", 0.0)}


def write_method_targets(path: Path, sr: SceneRegions, scores: np.ndarray, origin: dict[str, float]) -> None:
    """``targets.json`` with every region and its [0, 1] score as the error."""
    from ofs_mission.quality.outputs import write_targets

    path.parent.mkdir(parents=True, exist_ok=True)
    write_targets(path, sr.regions, unit_scores(scores), origin)


def predict_ours(geometry_dir: Path, captures_dir: Path, out_dir: Path, n_targets: int,
                 model_path: Path | None = None) -> tuple[Path | None, str]:
    """Run the Quality Predictor; (targets.json, "") or (None, why it is not available)."""
    from ofs_mission.quality.predict import predict_quality

    try:
        result = predict_quality(geometry_dir, captures_dir, out_dir, model_path=model_path, n_targets=n_targets)
    except Exception as exc:  # noqa: BLE001  (any failure of the predictor is reported, the baselines still run)
        return None, f"predict_quality failed: {type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''}"
    path = Path(result.paths.get("targets") or Path(out_dir) / "targets.json")
    return (path, "") if path.exists() else (None, f"predict_quality wrote no targets.json in {out_dir}")
