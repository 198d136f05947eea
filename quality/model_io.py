"""A trained model file as prediction uses it: weights, input scaler, target normalisation, the feature
column names it was trained on (a file trained on other columns is refused), and fast batched inference.

Inference groups regions by their number of valid views, so no batch holds a padding slot (the
transformer's cost is per view slot), and runs the batches through ``inference.FlatPredictor`` (the same
weights and operations as ``QualityPredictor`` in eval mode, written as large flat matrix products) under
``torch.inference_mode`` on a fixed number of worker threads (default 2), one intra-op thread each.
``precision="auto"`` (the default) runs the large products in bfloat16 where the CPU has native bfloat16
(AMX / AVX512-BF16), else float32; ``"fp32"`` forces float32 (``inference.resolve_precision``).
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
    if columns != current_columns():  # a model trained with encoder columns is refused too: prediction has none
        raise QualityError(f"{path}: trained on other feature columns than this version computes; retrain it")
    model, scaler, norm, card = from_payload(payload)
    return LoadedModel(path=Path(path), model=model, scaler=scaler, normaliser=norm, card=card, columns=columns,
                       max_views=int(card.get("max_views", DEFAULT_MAX_VIEWS)))


def predict_regions(model: LoadedModel, samples: SceneSamples, threads: int = 2, batch_slots: int = 4096,
                    precision: str = "auto") -> np.ndarray:
    """ê_r in [0, 1] for every region of ``samples`` (``UNOBSERVED_ERROR`` for regions without a valid view)."""
    return np.clip(raw_regions(model, samples, threads, batch_slots, precision), 0.0, 1.0)


def raw_regions(model: LoadedModel, samples: SceneSamples, threads: int = 2, batch_slots: int = 4096,
                precision: str = "auto") -> np.ndarray:
    """``predict_regions`` unclipped. Reads each batch's observation rows straight from the feature rows through
    ``packed.rows`` (valid slots first), so the padded (N, V, F) arrays are never built; same numbers as
    ``raw_scores`` on them."""
    p = samples.packed

    def fetch(part: np.ndarray, width: int) -> tuple[np.ndarray, np.ndarray]:
        rows = p.rows[part, :width]
        return p.geometry_rows[rows], p.image_rows[rows]

    return _scores(model, samples.descriptors, p.valid.sum(1), fetch, threads, batch_slots, precision)


def score_arrays(model: LoadedModel, descriptors: np.ndarray, geometry: np.ndarray, image: np.ndarray,
                 valid: np.ndarray, threads: int = 2, batch_slots: int = 4096, precision: str = "auto"
                 ) -> np.ndarray:
    """ê_r in [0, 1] of packed arrays (``raw_scores``, clipped); ``UNOBSERVED_ERROR`` for regions without a view."""
    return np.clip(raw_scores(model, descriptors, geometry, image, valid, threads, batch_slots, precision), 0.0, 1.0)


def raw_scores(model: LoadedModel, descriptors: np.ndarray, geometry: np.ndarray, image: np.ndarray,
               valid: np.ndarray, threads: int = 2, batch_slots: int = 4096, precision: str = "auto") -> np.ndarray:
    """The model's output per region, unclipped, bucketed by view count (``UNOBSERVED_ERROR`` without a view).

    Regions with the same number of valid views share batches of about ``batch_slots`` view slots, so no
    slot is padding; ``threads`` workers (one intra-op thread each, no fork-join between the small
    operations) take the batches. ``precision``: ``"auto"``, ``"bf16"`` or ``"fp32"`` (``FlatPredictor``;
    bf16 moves raw outputs by ≲ 1e-3, float32 by ≲ 1e-6 against the module)."""
    valid = np.asarray(valid, bool)
    counts = valid.sum(1)
    slots = _valid_first(valid, counts)  # (N, V) slot order with each region's valid slots first

    def fetch(part: np.ndarray, width: int) -> tuple[np.ndarray, np.ndarray]:
        if slots is None:
            return geometry[part, :width], image[part, :width]
        cols = slots[part, :width]
        return geometry[part[:, None], cols], image[part[:, None], cols]

    return _scores(model, descriptors, counts, fetch, threads, batch_slots, precision)


def _scores(model: LoadedModel, descriptors: np.ndarray, counts: np.ndarray, fetch: Any, threads: int,
            batch_slots: int, precision: str) -> np.ndarray:
    """Raw ê_r per region; ``fetch(part, width)`` gives the (B, width, G) and (B, width, I) views of a batch."""
    import torch

    from ofs_mission.quality.inference import PRECISIONS, FlatPredictor

    if precision not in PRECISIONS:
        raise QualityError(f"precision must be one of {', '.join(PRECISIONS)}, got {precision!r}")
    out = np.full(len(counts), UNOBSERVED_ERROR, np.float64)
    flat = FlatPredictor(model.model, precision)
    jobs = [part for width in np.unique(counts[counts > 0])
            for part in _batches(np.flatnonzero(counts == width), int(width), batch_slots)]

    def run(part: np.ndarray) -> None:
        g, i = fetch(part, int(counts[part[0]]))
        s = model.scaler
        with torch.inference_mode():
            res = flat(s.apply("descriptors", descriptors[part]), s.apply("geometry", g), s.apply("image", i))
        out[part] = res.numpy()

    jobs.sort(key=lambda part: -len(part) * int(counts[part[0]]))  # most slots first: workers finish together
    _run_parallel(run, jobs, max(1, threads))
    return out


def _valid_first(valid: np.ndarray, counts: np.ndarray) -> np.ndarray | None:
    """None when every region's valid slots already come first (as ``pack_views`` fills them), else the order."""
    if valid.size == 0 or np.array_equal(valid, np.arange(valid.shape[1])[None, :] < counts[:, None]):
        return None
    return np.argsort(~valid, axis=1, kind="stable")


def _batches(idx: np.ndarray, width: int, batch_slots: int) -> list[np.ndarray]:
    """``idx`` split into near-equal batches of at most ``batch_slots // width`` regions."""
    n = max(1, -(-len(idx) * width // max(batch_slots, 1)))
    return [part for part in np.array_split(idx, n) if len(part)]


def _run_parallel(fn: Any, jobs: list[np.ndarray], threads: int) -> None:
    """Run ``fn`` on every job with ``threads`` worker threads of one torch intra-op thread each."""
    import torch

    if threads == 1 or len(jobs) < 2:
        before = torch.get_num_threads()
        torch.set_num_threads(1)
        try:
            for job in jobs:
                fn(job)
        finally:
            torch.set_num_threads(before)
        return
    from concurrent.futures import ThreadPoolExecutor

    before = torch.get_num_threads()
    try:
        with ThreadPoolExecutor(threads, initializer=torch.set_num_threads, initargs=(1,)) as pool:
            for f in [pool.submit(fn, job) for job in jobs]:
                f.result()
    finally:
        torch.set_num_threads(before)  # the workers' setting is also the default of new threads
