"""Quality-prediction speed on a synthetic survey: seconds per stage of ``predict_quality``'s pipeline.

Targets (issue 14): predicting 100 k regions ≤ 10 s on 2 cores; the feature extraction (association,
image and geometry branches) for 300 views at 640×480 ≤ 60 s. The scene is a jittered ground cloud
over a square sized for the wanted region count, seen by a seeded nadir + four-oblique grid of views
(fx 1200 px at 80 m: about ten views per region, like the reference block's median of 11), with
textured random images held in memory. The model has the shipped size (``PredictorConfig`` defaults,
about 1.19 M parameters; weights seeded, untrained: speed does not depend on them). Every stage reports
wall and CPU seconds; the machine is shared, so the CPU column (process CPU time, all threads) and
``CPU / 2`` (what two idle cores would take if a stage used both) are the comparable numbers.
Last run (2026-12-15, load average 8–16): 105,740 regions, 300 views, median 10 views per region, 1.03 M
slots: regions 10.0, association 4.1, image features 13.9, geometry features 3.7, packing 2.9, model 50.5
(bf16 autocast 34.4, ≤ 8 views 35.1), write 9.5 CPU-s; total 94.6 CPU-s. Feature extraction 21.7 CPU-s
(target ≤ 60 s met); 100 k regions ≤ 10 s not met — the paper-size model alone needs ≈ 25 s on 2 cores.

    .venv/bin/python benchmarks/bench_quality.py [--regions 100000] [--views 300] [--quick]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np


def synthetic_cloud(n_regions: int, seed: int) -> tuple[np.ndarray, float]:
    """A jittered 0.25 m ground grid whose greedy regions (default options) number about ``n_regions``
    (measured: about 16.5 points per region, radius 2 × the 8th-neighbour distance ≈ 0.7 m)."""
    rng = np.random.default_rng(seed)
    spacing = 0.25
    side = np.sqrt(n_regions * 16.5) * spacing
    g = np.arange(0, side, spacing)
    x, y = np.meshgrid(g, g)
    pts = np.column_stack([x.ravel(), y.ravel(), np.zeros(x.size)])
    pts += rng.normal(scale=0.02, size=pts.shape)
    return pts, side


FX_PX = 1200.0  # 30° horizontal field of view: ~10 views per region with 300 views over 100 k regions


def synthetic_views(n_views: int, side: float, seed: int) -> list[Any]:
    """A grid of nadir and 45° oblique views (N, E, S, W) at 80 m over the square."""
    from ofs_mission.quality.views import View

    rng = np.random.default_rng(seed)
    per_dir = n_views // 5
    k = int(np.ceil(np.sqrt(per_dir)))
    views: list[Any] = []
    for d, (yaw, pitch) in enumerate([(0, -90), (0, -45), (90, -45), (180, -45), (270, -45)]):
        back = 0.0 if pitch == -90 else 80.0  # obliques stand off so they look at the square
        off = np.array([np.sin(np.radians(yaw)), np.cos(np.radians(yaw))]) * -back
        for i in range(per_dir if d else n_views - 4 * per_dir):
            cx, cy = (np.array([i % k, i // k]) + 0.5) / k * side + off + rng.normal(scale=1.0, size=2)
            views.append(View.from_angles(f"v{len(views):04d}.jpg", (cx, cy, 80.0), yaw, pitch, width_px=640,
                                          height_px=480, fx_px=FX_PX))
    return views


def textured_images(n: int, seed: int) -> list[np.ndarray]:
    """Smooth random colour fields with fine noise (a few distinct images, reused cyclically)."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(min(n, 8)):
        base = rng.integers(0, 256, (30, 40, 3)).astype(float)
        img = np.kron(base, np.ones((16, 16, 1))) + rng.normal(scale=12, size=(480, 640, 3))
        out.append(np.clip(img, 0, 255).astype(np.uint8))
    return out


class Clock:
    """Wall and process-CPU seconds per stage."""

    def __init__(self) -> None:
        self.rows: list[tuple[str, float, float]] = []
        self._wall, self._cpu = time.perf_counter(), time.process_time()

    def lap(self, stage: str) -> None:
        wall, cpu = time.perf_counter(), time.process_time()
        self.rows.append((stage, wall - self._wall, cpu - self._cpu))
        self._wall, self._cpu = wall, cpu


def run(n_regions: int, n_views: int, seed: int) -> None:
    import torch

    from ofs_mission.quality.model import PredictorConfig, QualityPredictor
    from ofs_mission.quality.model_io import current_columns, load_model, predict_regions, score_arrays
    from ofs_mission.quality.predict import write_outputs
    from ofs_mission.quality.scene_build import PointCloud, build_scene
    from ofs_mission.quality.training import Standardiser, save_checkpoint

    pts, side = synthetic_cloud(n_regions, seed)
    views = synthetic_views(n_views, side, seed)
    images = textured_images(n_views, seed)
    n = len(pts)
    cloud = PointCloud(pts, np.random.default_rng(seed).uniform(0.3, 1, n), np.full(n, 3.0), np.full(n, 0.5),
                       np.full(n, 20.0))
    cols = current_columns()
    torch.manual_seed(seed)
    model = QualityPredictor(PredictorConfig(region_dim=len(cols["region"]), geometry_dim=len(cols["geometry"]),
                                             image_dim=len(cols["image"])))
    stats = {k: ((0.0,) * len(cols[c]), (1.0,) * len(cols[c]))
             for k, c in (("descriptors", "region"), ("geometry", "geometry"), ("image", "image"))}
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "model.pt"
        save_checkpoint(path, model, Standardiser(stats), card={"name": "bench"}, columns=cols, half=True)
        clock = Clock()
        loaded = load_model(path)
        clock.lap("load model")
        built = build_scene(cloud, views, lambda j: images[j % len(images)])
        clock.rows += [(k, v, built.cpu_timings[k]) for k, v in built.timings.items()]
        clock.lap("(build_scene total)")
        errors = predict_regions(loaded, built.samples)
        clock.lap("model")
        predict_regions(loaded, built.samples, precision="bf16")
        clock.lap("(model, bf16 autocast)")
        p = built.samples.packed
        score_arrays(loaded, built.samples.descriptors, p.geometry[:, :8], p.image[:, :8], p.valid[:, :8])
        clock.lap("(model, ≤ 8 views)")
        write_outputs(Path(tmp) / "out", built.regions, errors, built.samples.association.view_counts(),
                      {"lat_deg": 47.0, "lon_deg": 8.0, "alt_m": 400.0}, 24, loaded)
        clock.lap("write")
    counts = built.samples.association.view_counts()
    slots = int(built.samples.packed.valid.sum())
    print(f"{len(built.regions)} regions, {len(views)} views 640x480, {len(built.samples.association)} observations, "
          f"median {np.median(counts):.0f} views/region, {slots} model view slots; torch threads 2")
    print(f"{'stage':<24}{'wall s':>9}{'CPU s':>9}{'CPU/2 s':>9}")
    for stage, wall, cpu in clock.rows:
        print(f"{stage:<24}{wall:>9.2f}{cpu:>9.2f}{cpu / 2:>9.2f}")
    feats = [r for r in clock.rows if r[0] in ("association", "image features", "geometry features")]
    total = [r for r in clock.rows if r[0] in ("load model", "(build_scene total)", "model", "write")]
    total_bf16 = [r for r in clock.rows if r[0] in ("load model", "(build_scene total)", "(model, bf16 autocast)",
                                                      "write")]
    print(f"{'feature extraction':<24}{sum(r[1] for r in feats):>9.2f}")
    print(f"{'predict total':<24}{sum(r[1] for r in total):>9.2f}{sum(r[2] for r in total):>9.2f}"
          f"{sum(r[2] for r in total) / 2:>9.2f}")
    print(f"{'predict total (bf16)':<24}{sum(r[1] for r in total_bf16):>9.2f}{sum(r[2] for r in total_bf16):>9.2f}"
          f"{sum(r[2] for r in total_bf16) / 2:>9.2f}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--regions", type=int, default=100_000)
    ap.add_argument("--views", type=int, default=300)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--quick", action="store_true", help="10 k regions, 60 views")
    args = ap.parse_args()
    if args.quick:
        args.regions, args.views = 10_000, 60
    run(args.regions, args.views, args.seed)


if __name__ == "__main__":
    main()
