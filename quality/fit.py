"""Training from a samples dataset (what ``ofs quality train`` runs): Base and Sparse samples of every
scene, one target normalisation fitted on both, seeded epochs over shuffled batches, a resumable
checkpoint after every epoch, and the final model written with float16 weights, its input scaler,
target normalisation, feature column names and a model card.
"""

from __future__ import annotations

import io
import math
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ofs_mission.fileio import atomic_write_bytes
from ofs_mission.quality.dataset import StoredScene
from ofs_mission.quality.errors import QualityError
from ofs_mission.quality.labels import TargetNormaliser
from ofs_mission.quality.model_io import current_columns

RESUME_SCHEMA = "ofs.quality-train-state/1"


@dataclass(frozen=True, kw_only=True)
class FitConfig:
    """Epochs and optimisation settings of ``ofs quality train``."""

    epochs: int = 30
    batch_size: int = 64
    lr: float = 1e-3
    weight_decay: float = 1e-4
    seed: int = 0
    sparse_weight: float = 0.5  # regression weight of a Sparse sample (Base samples weigh 1)
    max_views: int | None = None  # keep each region's first K slots (largest footprints); None: as packed
    threads: int = 2  # fixed, so a rerun on another machine adds up the same way

    def __post_init__(self) -> None:
        if self.epochs < 1 or self.batch_size < 2 or not self.lr > 0 or self.threads < 1:
            raise QualityError("need epochs ≥ 1, batch size ≥ 2, lr > 0 and threads ≥ 1")
        if self.max_views is not None and self.max_views < 1:
            raise QualityError(f"max_views must be at least 1, got {self.max_views}")


def training_arrays(scenes: Sequence[StoredScene], sparse_weight: float = 0.5, max_views: int | None = None
                    ) -> tuple[Any, TargetNormaliser, dict[str, int]]:
    """A ``training.TrainingSet`` of every labelled region (Base) and matched reduced-view region (Sparse)."""
    from ofs_mission.quality.training import TrainingSet

    parts: list[tuple[np.ndarray, ...]] = []
    counts = {"base": 0, "sparse": 0}
    for s in scenes:
        ok = np.isfinite(s.region_log10_mse) & s.valid.any(1)
        parts.append((s.descriptors[ok], s.geometry[ok], s.image[ok], s.valid[ok], s.region_log10_mse[ok],
                      s.view_log10_mse[ok], np.ones(int(ok.sum()))))
        counts["base"] += int(ok.sum())
        if s.sparse is not None and sparse_weight > 0:
            p = s.sparse
            ok = np.isfinite(p.target_log10_mse) & p.valid.any(1)
            parts.append((p.descriptors[ok], p.geometry[ok], p.image[ok], p.valid[ok], p.target_log10_mse[ok],
                          p.view_log10_mse[ok], np.full(int(ok.sum()), sparse_weight)))
            counts["sparse"] += int(ok.sum())
    if counts["base"] + counts["sparse"] < 2:
        raise QualityError("the dataset holds fewer than 2 labelled regions with a view; nothing to train on")
    widths = {p[1].shape[1] for p in parts}
    if len(widths) != 1:
        raise QualityError(f"scenes were packed with different view counts {sorted(widths)}; rebuild the dataset")
    desc, geo, img, valid, raw, view_raw, weight = (np.concatenate([p[k] for p in parts]) for k in range(7))
    if max_views is not None:  # slots are packed largest footprint first: the first K are pack_views(…, K)
        k = max_views
        geo, img, valid, view_raw = geo[:, :k], img[:, :k], valid[:, :k], view_raw[:, :k]
    norm = TargetNormaliser.fit(raw)
    view_t = np.where(np.isfinite(view_raw), norm(np.nan_to_num(view_raw)), np.nan)
    data = TrainingSet(desc.astype(np.float32), geo.astype(np.float32), img.astype(np.float32), valid.astype(bool),
                       norm(raw).astype(np.float32), view_t.astype(np.float32), weight.astype(np.float32))
    return data, norm, counts


def fit_model(scenes: Sequence[StoredScene], out_path: Path, config: FitConfig | None = None, *,
              resume_path: Path | None = None, model_kwargs: dict[str, Any] | None = None,
              progress: Callable[[int, int, dict[str, float]], None] | None = None,
              card: dict[str, Any] | None = None) -> dict[str, Any]:
    """Train on ``scenes`` and write the model to ``out_path``; returns the model card (with the history)."""
    import torch

    from ofs_mission.quality.model import PredictorConfig, parameter_count
    from ofs_mission.quality.training import save_checkpoint, start_training, train_step

    config = config or FitConfig()
    data, norm, counts = training_arrays(scenes, config.sparse_weight, config.max_views)
    threads_before = torch.get_num_threads()
    torch.set_num_threads(config.threads)
    try:
        model_config = PredictorConfig(region_dim=data.descriptors.shape[1], geometry_dim=data.geometry.shape[2],
                                       image_dim=data.image.shape[2], **(model_kwargs or {}))
        model, scaler, opt, gen, tensors = start_training(data, model_config, config.lr, config.weight_decay,
                                                          config.seed)
        n = len(data.target)
        per_epoch = math.ceil(n / config.batch_size)
        key = f"{n}:{float(data.target.sum()):.6f}:{float(data.descriptors.sum()):.3f}"  # same data → resumable
        start, history = _resume(resume_path, config, model, opt, gen, key)
        for epoch in range(start, config.epochs):
            model.train()
            order = torch.randperm(n, generator=gen)
            total: dict[str, float] = {}
            for b in range(per_epoch):
                idx = order[b * config.batch_size:(b + 1) * config.batch_size]
                if len(idx) < 2:
                    continue
                terms = train_step(model, opt, tensors, idx)
                for k, v in terms.items():
                    total[k] = total.get(k, 0.0) + float(v.detach()) / per_epoch
            history.append({"epoch": epoch + 1, **{k: round(v, 6) for k, v in total.items()}})
            if resume_path is not None:
                _save_resume(resume_path, config, model, opt, gen, epoch + 1, history, key)
            if progress is not None:
                progress(epoch + 1, config.epochs, total)
        model.eval()
        card = {**(card or {}), "parameters": parameter_count(model), "samples": counts, "fit": asdict(config),
                "max_views": int(data.valid.shape[1]), "history": history,
                "scenes": [s.name for s in scenes]}
        save_checkpoint(out_path, model, scaler, norm, card, columns=current_columns(data.image.shape[2]), half=True)
    finally:
        torch.set_num_threads(threads_before)
    return card


def _save_resume(path: Path, config: FitConfig, model: Any, opt: Any, gen: Any, epoch: int,
                 history: list[dict[str, float]], key: str) -> None:
    import torch

    buf = io.BytesIO()
    torch.save({"schema": RESUME_SCHEMA, "fit": asdict(config), "epoch": epoch, "model": model.state_dict(),
                "opt": opt.state_dict(), "gen": gen.get_state(), "history": history, "data": key}, buf)
    atomic_write_bytes(path, buf.getvalue())


def _resume(path: Path | None, config: FitConfig, model: Any, opt: Any, gen: Any, key: str
            ) -> tuple[int, list[dict[str, float]]]:
    """Epoch to start from and the history so far (0, [] without a matching checkpoint)."""
    import torch

    if path is None or not path.is_file():
        return 0, []
    try:
        state = torch.load(path, map_location="cpu", weights_only=True)
    except Exception:  # noqa: BLE001 — an unreadable checkpoint is simply not resumed from
        return 0, []
    same = {k: v for k, v in asdict(config).items() if k != "epochs"} == \
        {k: v for k, v in state.get("fit", {}).items() if k != "epochs"}
    if state.get("schema") != RESUME_SCHEMA or not same or state.get("data") != key \
            or state["epoch"] > config.epochs:
        return 0, []
    model.load_state_dict(state["model"])
    opt.load_state_dict(state["opt"])
    gen.set_state(state["gen"])
    return int(state["epoch"]), list(state["history"])
