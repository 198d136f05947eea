"""Seeded training is deterministic, learns a toy signal, and checkpoints round-trip."""

from pathlib import Path

import numpy as np
import pytest
import torch

from ofs_mission.quality.errors import QualityError
from ofs_mission.quality.labels import TargetNormaliser
from ofs_mission.quality.model import PredictorConfig
from ofs_mission.quality.model_io import LoadedModel, raw_scores
from ofs_mission.quality.training import TrainConfig, TrainingSet, load_checkpoint, save_checkpoint, train_predictor

CFG = PredictorConfig(region_dim=4, geometry_dim=3, image_dim=2, d_model=16, ff_dim=32, fusion_dim=16)


@pytest.fixture(autouse=True)
def one_torch_thread():
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


def predict(model, scaler, descriptors, geometry, image, valid):
    """Raw ê_r through the prediction path (``FlatPredictor``, float32)."""
    loaded = LoadedModel(path=Path("toy.pt"), model=model, scaler=scaler, normaliser=None, card={}, columns={},
                         max_views=valid.shape[1])
    return raw_scores(loaded, descriptors, geometry, image, valid, precision="fp32")


def toy(n=32, v=4, seed=0):
    rng = np.random.default_rng(seed)
    valid = np.arange(v)[None, :] < rng.integers(1, v + 1, n)[:, None]
    geo = rng.normal(size=(n, v, 3)) * 10 + 50  # unscaled on purpose: the standardiser must cope
    desc = rng.normal(size=(n, 4))
    target = 1 / (1 + np.exp(-(desc[:, 0] + (geo[:, 0, 0] - 50) / 10)))
    return TrainingSet(desc, geo, rng.normal(size=(n, v, 2)), valid, target, np.tile(target[:, None], (1, v)))


def test_training_is_deterministic_and_learns():
    data = toy()
    config = TrainConfig(steps=50, batch_size=16, lr=1e-2, seed=3)
    m1, s1, h1 = train_predictor(data, CFG, config)
    m2, _, h2 = train_predictor(data, CFG, config)
    assert h1 == h2
    for a, b in zip(m1.state_dict().values(), m2.state_dict().values(), strict=True):
        assert torch.equal(a, b)
    assert np.mean([h["reg"] for h in h1[-10:]]) < 0.2 * np.mean([h["reg"] for h in h1[:10]])
    pred = predict(m1, s1, data.descriptors, data.geometry, data.image, data.valid)
    assert pred.shape == (32,) and np.abs(pred - data.target).mean() < 0.1


def test_checkpoint_round_trip(tmp_path):
    data = toy()
    model, scaler, _ = train_predictor(data, CFG, TrainConfig(steps=3, batch_size=8))
    norm = TargetNormaliser.fit(np.arange(10.0))
    save_checkpoint(tmp_path / "model.pt", model, scaler, norm, {"scenes": ["toy"]})
    model2, scaler2, norm2, card = load_checkpoint(tmp_path / "model.pt")
    assert norm2 == norm and card == {"scenes": ["toy"]} and scaler2.stats.keys() == scaler.stats.keys()
    args = (data.descriptors, data.geometry, data.image, data.valid)
    np.testing.assert_array_equal(predict(model, scaler, *args), predict(model2, scaler2, *args))
    (tmp_path / "bad.pt").write_bytes(b"not a checkpoint")
    with pytest.raises(QualityError, match="not a quality model checkpoint"):
        load_checkpoint(tmp_path / "bad.pt")
