"""The default backend: COLMAP (pycolmap, CPU) with known poses first.

Per chunk: copy the features database, match the chunk's footprint pairs with geometric
verification (pairs the pipeline already matched are skipped), triangulate with the prior poses,
then rounds of pose-prior bundle adjustment and retriangulation until the cameras stop moving, then
point filtering. The chunk model stays in the priors' ENU frame.
"""

from __future__ import annotations

import shutil
import time
from pathlib import Path

import pycolmap

from ofs_mission.recon.geometry import colmap_ops as ops
from ofs_mission.recon.geometry.backend import ChunkJob, ChunkResult


class _Clock:
    """Wall and process-CPU seconds of consecutive steps."""

    def __init__(self, wall: dict[str, float], cpu: dict[str, float]) -> None:
        self.wall, self.cpu = wall, cpu
        self.t, self.c = time.perf_counter(), time.process_time()

    def lap(self, name: str) -> None:
        """Book the time since the last lap under ``name``."""
        t, c = time.perf_counter(), time.process_time()
        self.wall[name], self.cpu[name] = t - self.t, c - self.c
        self.t, self.c = t, c


class ColmapBackend:
    """SIFT + spatial matching + triangulation with priors + pose-prior BA (pycolmap)."""

    name = "colmap"

    def versions(self) -> dict[str, str]:
        """pycolmap and COLMAP versions."""
        return {"pycolmap": pycolmap.__version__, "colmap": str(pycolmap.COLMAP_version)}

    def solve(self, job: ChunkJob) -> ChunkResult:
        """Reconstruct one chunk into ``job.work_dir`` (``database.db`` + ``model/``)."""
        ops.quiet()
        work = Path(job.work_dir)
        work.mkdir(parents=True, exist_ok=True)
        db = work / "database.db"
        timings: dict[str, float] = {}
        cpu: dict[str, float] = {}
        clock = _Clock(timings, cpu)
        shutil.copyfile(job.features_db, db)
        ops.match_pairs(db, job.pairs, work / "pairs.txt", job.options)
        clock.lap("match")
        rec = ops.model_from_priors(db, job.priors)
        rec = ops.triangulate(rec, db, Path(job.image_dir), work / "scratch", job.options, own_images=True,
                              refinements=job.options.tri_refinements)
        clock.lap("triangulate")
        rec, moves = ops.refine(rec, db, Path(job.image_dir), work / "scratch", job.priors, job.options,
                                job.options.ba_rounds, own_images=True)
        clock.lap("bundle_adjust")
        removed = ops.filter_points(rec, job.options, job.priors)
        model = work / "model"
        model.mkdir(exist_ok=True)
        rec.write_binary(str(model))
        shutil.rmtree(work / "scratch", ignore_errors=True)
        return ChunkResult(chunk_id=job.chunk_id, model_dir=str(model), database=str(db), timings_s=timings,
                           stats={"pairs": len(job.pairs), "points": rec.num_points3D(),
                                  "filtered_observations": removed,
                                  "ba_rounds": len(moves), "cpu_s": {k: round(v, 3) for k, v in cpu.items()},
                                  "ba_median_move_m": [round(m, 4) if m != float("inf") else None for m in moves]})
