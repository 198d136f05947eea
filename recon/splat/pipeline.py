"""``run_splat``: the whole ``ofs recon splat`` stage — load, train (resumable), evaluate, write outputs.

OUT gets ``scene.ply``, ``splat.json`` (``ofs.splat/1``), ``heldout.png`` (capture | render | error per
held-out view), ``errors/<stem>.npz`` per view and ``checkpoint.pt`` (a rerun resumes from it). Inputs are
validated before anything is written; every file is written atomically.
"""

from __future__ import annotations

import json
import resource
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from ofs_mission.fileio import atomic_write_bytes, atomic_write_text
from ofs_mission.recon.splat.data import SplatInput, load_input
from ofs_mission.recon.splat.export import evaluate, ply_bytes, side_by_side_png, write_error_maps
from ofs_mission.recon.splat.train import TrainConfig, TrainResult, train_splat

SCHEMA = "ofs.splat/1"


def run_splat(geometry_dir: Path, captures_dir: Path | list[Path], out_dir: Path, config: TrainConfig,
              resolution: tuple[int, int] | None = None, holdout_every: int = 8,
              progress: Callable[[int, float, int], None] | None = None) -> dict[str, Any]:
    """Train a splat scene on GEOMETRY_DIR + CAPTURES_DIR into OUT; returns the ``splat.json`` document."""
    t0 = time.perf_counter()
    data = load_input(geometry_dir, captures_dir, resolution, holdout_every)
    load_s = time.perf_counter() - t0
    out_dir.mkdir(parents=True, exist_ok=True)
    result = train_splat(data, config, out_dir, progress)
    t1 = time.perf_counter()
    evals = evaluate(result.model, list(data.views), config.backend, config.sh_degree)
    eval_s = time.perf_counter() - t1
    t2 = time.perf_counter()
    ply = ply_bytes(result.model)
    atomic_write_bytes(out_dir / "scene.ply", ply)
    write_error_maps(out_dir, evals)
    shown = [i for i, v in enumerate(data.views) if v.held_out] or list(range(min(3, len(data.views))))
    atomic_write_bytes(out_dir / "heldout.png", side_by_side_png([data.views[i] for i in shown],
                                                                  [evals[i] for i in shown]))
    doc = _document(data, config, result, evals, {"load": load_s, **result.seconds, "evaluate": eval_s,
                                                   "export": time.perf_counter() - t2}, len(ply))
    atomic_write_text(out_dir / "splat.json", json.dumps(doc, indent=1) + "\n")
    return doc


def _mean(values: list[float]) -> float | None:
    return round(float(np.mean(values)), 3) if values else None


def _document(data: SplatInput, config: TrainConfig, result: TrainResult, evals: list, seconds: dict[str, float],
              ply_size: int) -> dict[str, Any]:
    cam = data.views[0].camera
    held = [e for e in evals if e.held_out]
    train = [e for e in evals if not e.held_out]
    return {
        "schema": SCHEMA, "source": data.source, "backend": config.backend, "color": config.color,
        "iterations": result.iterations, "resumed_from": result.resumed_from,
        "resolution": [cam.width_px, cam.height_px], "exposure_compensation": config.exposure,
        "gaussians": result.model.count, "peak_gaussians": result.peak_gaussians,
        "initial_points": int(len(data.points)),
        "parameters_per_gaussian": result.model.parameters_per_gaussian(),
        "memory": {"state_bytes": result.state_bytes,
                   "peak_rss_bytes": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024},
        "scene_ply_bytes": ply_size,
        "seconds": {k: round(v, 3) for k, v in seconds.items()},
        "summary": {"heldout_psnr_raw_db": _mean([e.psnr_raw_db for e in held]),
                    "heldout_psnr_corrected_db": _mean([e.psnr_corrected_db for e in held]),
                    "train_psnr_raw_db": _mean([e.psnr_raw_db for e in train]),
                    "train_psnr_corrected_db": _mean([e.psnr_corrected_db for e in train])},
        "views": [{"name": e.name, "held_out": e.held_out, "psnr_raw_db": round(e.psnr_raw_db, 3),
                   "psnr_corrected_db": round(e.psnr_corrected_db, 3),
                   "error_map": f"errors/{Path(e.name).stem}.npz"} for e in evals],
        "files": {"scene": "scene.ply", "heldout": "heldout.png", "checkpoint": "checkpoint.pt"},
    }
