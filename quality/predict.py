"""``predict_quality``: a geometry run + its captures → predicted regional error ê_r and the files that
hand it on — ``regions.json`` (``ofs.regions/1`` with ``predicted_error`` per region), ``regions.ply``
(centres coloured by ê_r), ``targets.json`` (``ofs.targets/1``, what ``ofs reacquire`` reads) and
``quality.png`` (map). OUT is written through a staging folder: all four files appear, or none.

Regions no view observes get ê_r = 1 (nothing is known about them, so they are the first to revisit).
``precision="auto"`` (default) runs the model's large matrix products in bfloat16 where the CPU has native
bfloat16 (2–3× faster, held-out Recall@20 unchanged), else float32; ``"fp32"`` forces float32. The one used
is ``PredictResult.precision`` and the ``quality.precision`` of both JSON files.
Without ``model_path`` the bundled model ``ofs_mission/quality/models/quality.pt`` is used; when the
package ships none, prediction refuses rather than inventing scores.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from ofs_mission.fileio import atomic_write_bytes, staged_directory
from ofs_mission.quality import outputs
from ofs_mission.quality.errors import QualityError
from ofs_mission.quality.model_io import LoadedModel, load_model, predict_regions
from ofs_mission.quality.regions import RegionSet
from ofs_mission.quality.run_inputs import load_geometry
from ofs_mission.quality.scene_build import PointCloud, build_scene

OUTPUT_NAMES = {"regions_json": "regions.json", "regions_ply": "regions.ply", "targets": "targets.json",
                "map_png": "quality.png"}


@dataclass
class PredictResult:
    """What one prediction produced: region count, output paths, seconds per stage and ê_r per region."""

    regions: int
    observed: int
    paths: dict[str, Path]
    timings: dict[str, float]
    errors: np.ndarray  # (N,) in [0, 1], in region order
    model: dict[str, Any] = field(default_factory=dict)
    precision: str = "fp32"  # the model arithmetic used: "bf16" or "fp32"
    targets: dict[str, Any] = field(default_factory=dict, repr=False)  # the targets.json document, as written


def bundled_model_path() -> Path:
    """The model file shipped in the package; ``QualityError`` when the package holds none."""
    path = Path(str(resources.files("ofs_mission.quality") / "models" / "quality.pt"))
    if not path.is_file():
        raise QualityError("no bundled quality model; pass --model PATH")
    return path


def predict_quality(geometry_dir: Path, captures_dir: Path, out_dir: Path, *, model_path: Path | None = None,
                    n_targets: int = 24, progress: Callable[[str, int, int], None] | None = None,
                    precision: str = "auto") -> PredictResult:
    """Predict ê_r for every region of ``geometry_dir`` and write the four output files into ``out_dir``."""
    from ofs_mission.quality.inference import PRECISIONS, resolve_precision

    if n_targets < 1:
        raise QualityError(f"n_targets must be at least 1, got {n_targets}")
    if precision not in PRECISIONS:
        raise QualityError(f"precision must be one of {', '.join(PRECISIONS)}, got {precision!r}")
    used = resolve_precision(precision)
    tick = progress or (lambda stage, done, total: None)
    t0 = time.perf_counter()
    model = load_model(Path(model_path) if model_path is not None else bundled_model_path())
    geo = load_geometry(geometry_dir, captures_dir)
    timings = {"load": time.perf_counter() - t0}
    built = build_scene(PointCloud.of(geo), geo.views, captures_dir, max_views=model.max_views, progress=tick)
    timings.update(built.timings)
    t = time.perf_counter()
    tick("model", 0, 1)
    errors = predict_regions(model, built.samples, precision=used)
    timings["model"] = time.perf_counter() - t
    tick("model", 1, 1)
    t = time.perf_counter()
    tick("write", 0, 1)
    paths, targets = write_outputs(Path(out_dir), built.regions, errors, built.samples.association.view_counts(),
                                   geo.origin, n_targets, model, precision=used)
    timings["write"] = time.perf_counter() - t
    tick("write", 1, 1)
    timings["total"] = time.perf_counter() - t0
    return PredictResult(regions=len(built.regions), observed=int((built.samples.packed.valid.any(1)).sum()),
                         paths=paths, timings=timings, errors=errors, model=model.card, precision=used,
                         targets=targets)


def write_outputs(out_dir: Path, regions: RegionSet, errors: np.ndarray, view_counts: np.ndarray,
                  origin: dict[str, float], n_targets: int, model: LoadedModel, precision: str = "fp32"
                  ) -> tuple[dict[str, Path], dict[str, Any]]:
    """The four files, staged and published together (``targets.json`` last); (paths, the targets document)."""
    order = np.argsort(-errors, kind="stable")
    rank = np.empty(len(errors), int)
    rank[order] = np.arange(len(errors))
    info = {"model": model.card.get("name", model.path.name), "n_targets": int(n_targets), "precision": precision}
    with staged_directory(out_dir, last=(OUTPUT_NAMES["targets"],)) as stage, outputs.no_gc():
        doc = outputs.regions_document(regions, errors, view_counts, rank, quality=info)
        atomic_write_bytes(stage / OUTPUT_NAMES["regions_json"], outputs.json_bytes(doc))
        del doc
        outputs.write_error_ply(stage / OUTPUT_NAMES["regions_ply"], regions, errors)
        outputs.write_error_map(stage / OUTPUT_NAMES["map_png"], regions, errors,
                                title=f"predicted regional error ({len(errors)} regions)")
        doc = outputs.targets_document(regions, errors, origin)
        doc["quality"] = info
        atomic_write_bytes(stage / OUTPUT_NAMES["targets"], outputs.json_bytes(doc))
    return {k: out_dir / v for k, v in OUTPUT_NAMES.items()}, doc
