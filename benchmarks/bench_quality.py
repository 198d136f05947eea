"""Quality-prediction speed on a synthetic survey: seconds per stage of ``predict_quality``'s pipeline.

Targets (issue 14): predicting 100 k regions ≤ 10 s on 2 cores — here "predicting" is what follows the
feature extraction: packing (region descriptors + the slot → observation-row index), the model forward
(``model_io.raw_regions``, as ``predict_quality``) and writing the four output files; the whole pipeline
(regions, association, features too) is reported beside it — and the feature extraction (association,
image and geometry branches) for 300 views at 640×480 ≤ 60 s. The
scene is a jittered ground cloud over a square sized for the wanted region count, seen by a seeded nadir
+ four-oblique grid of views (fx 1200 px at 80 m: about ten views per region, like the reference block's
median of 11), with textured random images held in memory. The model has the shipped size
(``PredictorConfig`` defaults, about 1.19 M parameters; weights seeded, untrained: speed does not depend
on them). Every stage reports wall and CPU seconds; the machine is shared, so the CPU column (process CPU
time, all threads) is the comparable number, and the idle two-core estimate of "predicting" is packing +
model / 2 + write (the model runs on two workers, the rest on one). The model stage runs at
``--precision`` (default ``auto``: bfloat16 where the CPU has it, as ``ofs quality predict``); the other
precision is timed beside it, with the largest difference of the raw outputs. "(padded view arrays)" times
the (N, 32, F) arrays that packing built before and prediction no longer needs. ``--reference`` also times
the ``nn.Module`` forward (same buckets, two OpenMP threads) against the float32 flat forward.
Last run (2026-12-15, load average 4–5, ``--reference``, AMX CPU): 105,740 regions, 300 views, median 10
views per region, 1.03 M slots: regions 12.5, association 3.4, image features 10.7, geometry features 8.2,
packing 0.6 (+ 5.8 for the padded arrays it no longer builds), model bf16 8.9 (8.6 µs per slot; fp32 21.1,
20.6 µs, 2.4×; max |Δ raw| 4.5e-4; ≤ 8 views 7.0; nn.Module 66.5, 3.2× the fp32 flat forward, max |Δ| 7e-7),
write 2.1 CPU-s; predicting 11.6 CPU-s, idle two-core estimate 7.2 s (≤ 10 s met; fp32 ≈ 13.3 s, not met;
the run before: 14.6 s); whole pipeline 46.5 CPU-s. Feature extraction 22.3 CPU-s (target ≤ 60 s met).
Idle machine (load average 1.5, defaults): predicting 6.44 s wall, 9.8 CPU-s (model bf16 3.97 s wall, 7.2 µs CPU
per slot; fp32 9.06 s); whole pipeline 34.6 s wall.

    .venv/bin/python benchmarks/bench_quality.py [--regions 100000] [--views 300] [--quick] [--reference]
        [--precision auto|bf16|fp32]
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


def reference_scores(loaded: Any, samples: Any, batch_slots: int = 16384) -> np.ndarray:
    """Raw ê_r by the code path before the speed work: ``QualityPredictor.forward`` (``nn.TransformerEncoderLayer``)
    per view-count bucket, padded arrays sliced per batch, two OpenMP threads."""
    import torch

    p, counts = samples.packed, samples.packed.valid.sum(1)
    out = np.full(len(counts), 1.0)
    before = torch.get_num_threads()
    torch.set_num_threads(2)
    s = loaded.scaler
    try:
        with torch.inference_mode():
            for width in np.unique(counts[counts > 0]):
                idx = np.flatnonzero(counts == width)
                step = max(1, batch_slots // int(width))
                for lo in range(0, len(idx), step):
                    part = idx[lo:lo + step]
                    res = loaded.model(s.apply("descriptors", samples.descriptors[part]),
                                       s.apply("geometry", p.geometry[part, :width]),
                                       s.apply("image", p.image[part, :width]), torch.from_numpy(p.valid[part, :width]))
                    out[part] = res.region.numpy()
    finally:
        torch.set_num_threads(before)
    return out


def run(n_regions: int, n_views: int, seed: int, reference: bool, precision: str = "auto") -> None:
    import torch

    from ofs_mission.quality.inference import resolve_precision
    from ofs_mission.quality.model import PredictorConfig, QualityPredictor
    from ofs_mission.quality.model_io import current_columns, load_model, raw_regions, raw_scores, score_arrays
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
        p, d = built.samples.packed, built.samples.descriptors
        raw = raw_regions(loaded, built.samples, precision=precision)  # as predict_quality: rows, no padded arrays
        errors = np.clip(raw, 0.0, 1.0)
        clock.lap("model")
        write_outputs(Path(tmp) / "out", built.regions, errors, built.samples.association.view_counts(),
                      {"lat_deg": 47.0, "lon_deg": 8.0, "alt_m": 400.0}, 24, loaded, resolve_precision(precision))
        clock.lap("write")
        other = "fp32" if resolve_precision(precision) == "bf16" else "bf16"
        raw_other = raw_regions(loaded, built.samples, precision=other)
        clock.lap(f"(model, {other})")
        p.geometry, p.image  # noqa: B018  the padded (N, 32, F) arrays, which packing built before
        clock.lap("(padded view arrays)")
        score_arrays(loaded, d, p.geometry[:, :8], p.image[:, :8], p.valid[:, :8], precision=precision)
        clock.lap("(model, ≤ 8 views)")
        diff = None
        if reference:
            diff = float(np.abs(reference_scores(loaded, built.samples) - raw_scores(
                loaded, d, p.geometry, p.image, p.valid, precision="fp32")).max())
            clock.lap("(model, nn.Module ref.)")
    counts = built.samples.association.view_counts()
    slots = int(p.valid.sum())
    print(f"{len(built.regions)} regions, {len(views)} views 640x480, {len(built.samples.association)} observations, "
          f"median {np.median(counts):.0f} views/region, {slots} model view slots; 2 model workers, model "
          f"{resolve_precision(precision)} (--precision {precision})")
    print(f"{'stage':<26}{'wall s':>9}{'CPU s':>9}{'CPU/2 s':>9}")
    for stage, wall, cpu in clock.rows:
        print(f"{stage:<26}{wall:>9.2f}{cpu:>9.2f}{cpu / 2:>9.2f}")
    row = {r[0]: r for r in clock.rows}
    feats = [row[k] for k in ("association", "image features", "geometry features")]
    print(f"{'feature extraction':<26}{sum(r[1] for r in feats):>9.2f}{sum(r[2] for r in feats):>9.2f}")
    predicting = [row[k] for k in ("packing", "model", "write")]
    # two idle cores: the model stage runs on both (CPU / 2), packing and writing on one (CPU)
    idle = row["packing"][2] + row["model"][2] / 2 + row["write"][2]
    print(f"{'predicting (target ≤ 10 s)':<26}{sum(r[1] for r in predicting):>9.2f}"
          f"{sum(r[2] for r in predicting):>9.2f}   idle 2-core estimate {idle:.2f} s "
          "(packing + model / 2 + write)")
    total = [row[k] for k in ("load model", "(build_scene total)", "model", "write")]
    print(f"{'whole pipeline':<26}{sum(r[1] for r in total):>9.2f}{sum(r[2] for r in total):>9.2f}"
          f"{sum(r[2] for r in total) / 2:>9.2f}")
    obs = counts > 0
    print(f"model: {row['model'][2] / slots * 1e6:.1f} µs CPU per view slot; {other}: "
          f"{row[f'(model, {other})'][2] / slots * 1e6:.1f} µs; max |Δ raw ê| between them "
          f"{np.abs(raw_other - raw)[obs].max():.1e}")
    if diff is not None:
        ref = row["(model, nn.Module ref.)"][2]
        fp32 = row["model" if resolve_precision(precision) == "fp32" else "(model, fp32)"][2]
        print(f"nn.Module reference: {ref:.2f} CPU s ({ref / fp32:.2f}× the fp32 flat forward), "
              f"max |Δ raw ê| against it {diff:.2e} (raw outputs span {np.ptp(raw[counts > 0]):.2f})")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--regions", type=int, default=100_000)
    ap.add_argument("--views", type=int, default=300)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--quick", action="store_true", help="10 k regions, 60 views")
    ap.add_argument("--reference", action="store_true", help="also time the nn.Module forward (the code before)")
    ap.add_argument("--precision", choices=("auto", "bf16", "fp32"), default="auto",
                    help="the model stage's arithmetic (auto: bf16 where the CPU has it); the other is timed beside")
    args = ap.parse_args()
    if args.quick:
        args.regions, args.views = 10_000, 60
    run(args.regions, args.views, args.seed, args.reference, args.precision)


if __name__ == "__main__":
    main()
