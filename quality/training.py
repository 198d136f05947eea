"""Seeded, deterministic CPU training of the Quality Predictor, with input standardisation and checkpoints.

Inputs are standardised with statistics of the training set (valid views only) that travel in the
checkpoint with the model config and the target normalisation, so prediction sees the same scales.
"""

from __future__ import annotations

import io
import pickle
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch

from ofs_mission.fileio import atomic_write_bytes
from ofs_mission.quality.errors import QualityError
from ofs_mission.quality.labels import TargetNormaliser
from ofs_mission.quality.loss import LossConfig, quality_loss
from ofs_mission.quality.model import PredictorConfig, QualityPredictor

CHECKPOINT_SCHEMA = "ofs.quality-model/1"


@dataclass(frozen=True)
class TrainingSet:
    """Region samples: descriptors (N, R), views (N, V, G) and (N, V, I), mask (N, V), targets in [0, 1]."""

    descriptors: np.ndarray
    geometry: np.ndarray
    image: np.ndarray
    valid: np.ndarray
    target: np.ndarray  # (N,)
    view_target: np.ndarray  # (N, V), NaN where unknown
    weight: np.ndarray | None = None


@dataclass(frozen=True)
class Standardiser:
    """Per-column mean/std of the three inputs (views: valid slots only); std floors at 1e-6."""

    stats: dict[str, tuple[tuple[float, ...], tuple[float, ...]]]

    @classmethod
    def fit(cls, data: TrainingSet) -> Standardiser:
        """Statistics of a training set."""
        v = data.valid.astype(bool)
        cols = {"descriptors": data.descriptors, "geometry": data.geometry[v], "image": data.image[v]}
        return cls({k: (tuple(map(float, a.mean(0))), tuple(map(float, np.maximum(a.std(0), 1e-6))))
                    for k, a in cols.items()})

    def apply(self, name: str, x: np.ndarray) -> torch.Tensor:
        """Standardised float32 tensor of one input."""
        mean, std = (np.asarray(s, np.float32) for s in self.stats[name])
        return torch.from_numpy(((np.asarray(x, np.float32) - mean) / std).astype(np.float32))


@dataclass(frozen=True, kw_only=True)
class TrainConfig:
    """Optimisation settings."""

    steps: int = 1200
    batch_size: int = 64
    lr: float = 1e-3
    weight_decay: float = 1e-4
    seed: int = 0
    loss: LossConfig = field(default_factory=LossConfig)


def train_predictor(data: TrainingSet, model_config: PredictorConfig, config: TrainConfig | None = None,
                    progress: Callable[[int, dict[str, float]], None] | None = None,
                    ) -> tuple[QualityPredictor, Standardiser, list[dict[str, float]]]:
    """Train from a fixed seed (same inputs → same weights on CPU); returns model, input scaler, loss history.

    Each step draws its own random batch (``fit.fit_model`` runs epochs over the same start and step)."""
    config = config or TrainConfig()
    if len(data.target) == 0 or not data.valid.any(1).all():
        raise QualityError("training needs regions that each have at least one valid view")
    model, scaler, opt, gen, tensors = start_training(data, model_config, config.lr, config.weight_decay, config.seed)
    history = []
    for step in range(config.steps):
        idx = torch.randperm(len(data.target), generator=gen)[:config.batch_size]
        terms = train_step(model, opt, tensors, idx, config.loss)
        history.append({k: float(v.detach()) for k, v in terms.items()})
        if progress is not None:
            progress(step, history[-1])
    return model.eval(), scaler, history


def start_training(data: TrainingSet, model_config: PredictorConfig, lr: float, weight_decay: float, seed: int
                   ) -> tuple[QualityPredictor, Standardiser, torch.optim.Optimizer, torch.Generator,
                              list[torch.Tensor | None]]:
    """A seeded start: fresh model, input scaler, AdamW, the batch-order generator and the standardised tensors."""
    torch.manual_seed(seed)
    scaler = Standardiser.fit(data)
    model = QualityPredictor(model_config)
    opt = torch.optim.AdamW(model.parameters(), lr=lr, weight_decay=weight_decay)
    gen = torch.Generator().manual_seed(seed)
    return model, scaler, opt, gen, _tensors(data, scaler)


def train_step(model: QualityPredictor, opt: torch.optim.Optimizer, tensors: list[torch.Tensor | None],
               idx: torch.Tensor, loss: LossConfig | None = None) -> dict[str, torch.Tensor]:
    """One optimiser step on the samples ``idx``; returns the loss terms."""
    region, geo, img, valid, target, view_target, weight = (t[idx] if t is not None else None for t in tensors)
    opt.zero_grad()
    terms = quality_loss(model(region, geo, img, valid), target, view_target, valid, loss, weight)
    terms["total"].backward()
    opt.step()
    return terms


def _tensors(data: TrainingSet, scaler: Standardiser) -> list[torch.Tensor | None]:
    return [scaler.apply("descriptors", data.descriptors), scaler.apply("geometry", data.geometry),
            scaler.apply("image", data.image), torch.from_numpy(data.valid.astype(bool)),
            torch.from_numpy(data.target.astype(np.float32)), torch.from_numpy(data.view_target.astype(np.float32)),
            None if data.weight is None else torch.from_numpy(data.weight.astype(np.float32))]


def save_checkpoint(path: str | Path, model: QualityPredictor, scaler: Standardiser,
                    normaliser: TargetNormaliser | None = None, card: dict[str, Any] | None = None,
                    columns: dict[str, list[str]] | None = None, half: bool = False) -> None:
    """Write model weights, config, input scaler, target normalisation, feature column names and a model
    card, atomically; ``half`` stores floating weights as float16 (a shipped model stays small)."""
    state = {k: v.half() if half and v.is_floating_point() else v for k, v in model.state_dict().items()}
    payload = {"schema": CHECKPOINT_SCHEMA, "config": asdict(model.config), "state": state,
               "scaler": scaler.stats, "normaliser": normaliser.to_dict() if normaliser else None, "card": card or {},
               "columns": columns}
    buf = io.BytesIO()
    torch.save(payload, buf)
    atomic_write_bytes(Path(path), buf.getvalue())


def load_checkpoint(path: str | Path) -> tuple[QualityPredictor, Standardiser, TargetNormaliser | None, dict]:
    """Inverse of ``save_checkpoint`` (weights only: nothing in the file is executed)."""
    return from_payload(read_checkpoint(path))


def read_checkpoint(path: str | Path) -> dict[str, Any]:
    """The raw checkpoint dict (schema-checked); ``columns`` is None in files written without it."""
    try:
        payload = torch.load(Path(path), map_location="cpu", weights_only=True)
    except (OSError, RuntimeError, ValueError, EOFError, pickle.UnpicklingError) as exc:
        raise QualityError(f"{path}: not a quality model checkpoint ({exc})") from None
    if not isinstance(payload, dict) or payload.get("schema") != CHECKPOINT_SCHEMA:
        raise QualityError(f"{path}: not an {CHECKPOINT_SCHEMA} checkpoint")
    payload.setdefault("columns", None)
    return payload


def from_payload(payload: dict[str, Any]) -> tuple[QualityPredictor, Standardiser, TargetNormaliser | None, dict]:
    """Model (float32, eval mode), input scaler, target normalisation and card of a checkpoint dict."""
    model = QualityPredictor(PredictorConfig(**payload["config"]))
    model.load_state_dict({k: v.float() if v.is_floating_point() else v for k, v in payload["state"].items()})
    scaler = Standardiser({k: (tuple(v[0]), tuple(v[1])) for k, v in payload["scaler"].items()})
    norm = TargetNormaliser.from_dict(payload["normaliser"]) if payload["normaliser"] else None
    return model.eval(), scaler, norm, payload["card"]
