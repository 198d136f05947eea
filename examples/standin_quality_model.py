"""A stand-in Quality Predictor for `make demo` when the checkout ships no bundled model.

Trained (40 steps, seeded) on synthetic features whose target falls with a region's mean point
confidence, so it has this version's feature columns and `ofs assess` accepts it. Its predictions are
not meaningful; the bundled model (`ofs_mission/quality/models/quality.pt`) is what the field uses.
usage: python examples/standin_quality_model.py OUT.pt
"""

import sys
from pathlib import Path

import numpy as np

from ofs_mission.quality.model import PredictorConfig
from ofs_mission.quality.model_io import current_columns
from ofs_mission.quality.training import TrainConfig, TrainingSet, save_checkpoint, train_predictor


def main(path: Path) -> None:
    cols = current_columns()
    rng = np.random.default_rng(0)
    n, v = 256, 6
    desc = rng.normal(size=(n, len(cols["region"]))).astype(np.float32)
    conf = rng.uniform(0, 1, n)
    desc[:, cols["region"].index("conf_mean")] = conf
    data = TrainingSet(descriptors=desc, geometry=rng.normal(size=(n, v, len(cols["geometry"]))).astype(np.float32),
                       image=rng.normal(size=(n, v, len(cols["image"]))).astype(np.float32),
                       valid=np.ones((n, v), bool), target=(1.0 - conf).astype(np.float32),
                       view_target=np.full((n, v), np.nan, np.float32))
    config = PredictorConfig(region_dim=len(cols["region"]), geometry_dim=len(cols["geometry"]),
                             image_dim=len(cols["image"]), d_model=16, heads=2, ff_dim=32, fusion_dim=32)
    model, scaler, _ = train_predictor(data, config, TrainConfig(steps=40, batch_size=32, seed=0))
    path.parent.mkdir(parents=True, exist_ok=True)
    save_checkpoint(path, model, scaler, card={"name": "demo-stand-in (synthetic features)", "max_views": 8},
                    columns=cols)


if __name__ == "__main__":
    main(Path(sys.argv[1]))
