"""A trained model file as prediction uses it: weights, input scaler, target normalisation, the feature
column names it was trained on (a file trained on other columns is refused), and fast batched inference.

Inference groups regions by their number of valid views and runs each group padded only to its own
width, under ``torch.inference_mode`` with a fixed number of threads (default 2): the transformer's cost
is per view slot, so padding every region to ``max_views`` would multiply it by the mean padding.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ofs_mission.quality.batching import REGION_COLUMNS
from ofs_mission.quality.errors import QualityError
from ofs_mission.quality.features_geometry import GEOMETRY_COLUMNS
from ofs_mission.quality.features_image import IMAGE_COLUMNS
from ofs_mission.quality.samples import SceneSamples

DEFAULT_MAX_VIEWS = 32
UNOBSERVED_ERROR = 1.0


def current_columns(image_width: int = len(IMAGE_COLUMNS)) -> dict[str, list[str]]:
    """Column names of this version's features (image columns past ``IMAGE_COLUMNS`` are encoder embeddings)."""
    extra = [f"encoder_{k}" for k in range(image_width - len(IMAGE_COLUMNS))]
    return {"region": list(REGION_COLUMNS), "geometry": list(GEOMETRY_COLUMNS), "image": [*IMAGE_COLUMNS, *extra]}


@dataclass(frozen=True)
class LoadedModel:
    """A model file, ready to score regions."""

    path: Path
    model: Any  # QualityPredictor (torch, imported lazily)
    scaler: Any  # training.Standardiser
    normaliser: Any  # labels.TargetNormaliser | None
    card: dict[str, Any]
    columns: dict[str, list[str]]
    max_views: int


def load_model(path: Path) -> LoadedModel:
    """Read a model file; a missing file, another format or other feature columns is one ``QualityError``."""
    from ofs_mission.quality.training import from_payload, read_checkpoint

    if not Path(path).is_file():
        raise QualityError(f"--model {path}: no such file")
    payload = read_checkpoint(path)
    columns = payload.get("columns")
    if columns is None:
        raise QualityError(f"{path}: the model file lists no feature columns; retrain it with `ofs quality train`")
    if columns != current_columns(len(columns.get("image", []))) or len(columns["image"]) != len(IMAGE_COLUMNS):
        raise QualityError(f"{path}: trained on other feature columns than this version computes; retrain it")
    model, scaler, norm, card = from_payload(payload)
    return LoadedModel(path=Path(path), model=model, scaler=scaler, normaliser=norm, card=card, columns=columns,
                       max_views=int(card.get("max_views", DEFAULT_MAX_VIEWS)))


def predict_regions(model: LoadedModel, samples: SceneSamples, threads: int = 2, batch_slots: int = 16384,
                    precision: str = "fp32") -> np.ndarray:
    """ê_r in [0, 1] for every region of ``samples`` (``UNOBSERVED_ERROR`` for regions without a valid view)."""
    p = samples.packed
    return score_arrays(model, samples.descriptors, p.geometry, p.image, p.valid, threads, batch_slots, precision)


def score_arrays(model: LoadedModel, descriptors: np.ndarray, geometry: np.ndarray, image: np.ndarray,
                 valid: np.ndarray, threads: int = 2, batch_slots: int = 16384, precision: str = "fp32"
                 ) -> np.ndarray:
    """ê_r of packed arrays, bucketed by view count; regions without a valid view get ``UNOBSERVED_ERROR``.

    ``precision="bf16"`` runs the matrix products under bfloat16 autocast (about 2× faster on CPUs with
    native bf16, outputs within ~1e-3; not the default, so results do not depend on the CPU)."""
    import contextlib

    import torch

    if precision not in ("fp32", "bf16"):
        raise QualityError(f"precision must be fp32 or bf16, got {precision!r}")
    cast = torch.autocast("cpu", dtype=torch.bfloat16) if precision == "bf16" else contextlib.nullcontext()

    counts = valid.sum(1)
    out = np.full(len(counts), UNOBSERVED_ERROR, np.float64)
    before = torch.get_num_threads()
    torch.set_num_threads(max(1, threads))
    try:
        with torch.inference_mode(), cast:
            for width in np.unique(counts[counts > 0]):
                idx = np.flatnonzero(counts == width)
                # a region's valid slots come first (pack_views fills from slot 0), so [:width] holds them all
                step = max(1, batch_slots // int(width))
                for lo in range(0, len(idx), step):
                    part = idx[lo:lo + step]
                    out[part] = _forward(model, descriptors[part], geometry[part, :width], image[part, :width],
                                         valid[part, :width])
    finally:
        torch.set_num_threads(before)
    return np.clip(out, 0.0, 1.0)


def _forward(m: LoadedModel, descriptors: np.ndarray, geometry: np.ndarray, image: np.ndarray,
             valid: np.ndarray) -> np.ndarray:
    import torch

    s = m.scaler
    res = m.model(s.apply("descriptors", descriptors), s.apply("geometry", geometry), s.apply("image", image),
                  torch.from_numpy(np.ascontiguousarray(valid, bool)))
    return res.region.float().numpy().astype(np.float64)
