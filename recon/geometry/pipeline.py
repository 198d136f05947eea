"""``run_geometry``: captures → pose priors → footprint pairs and chunks → SIFT and matching of every pair
once → chunk jobs → Sim(3) merge → confidence → OUT (``sparse/0``, ``points.ply``, ``geometry.json``,
``database.db``, ``geometry.png``)."""

from __future__ import annotations

import shutil
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ofs_mission.recon.geometry import colmap_ops as ops
from ofs_mission.recon.geometry.backend import ChunkJob, ChunkResult, get_backend, solve_chunk
from ofs_mission.recon.geometry.chunks import Chunk, split_chunks
from ofs_mission.recon.geometry.executor import run_jobs
from ofs_mission.recon.geometry.inputs import load_inputs
from ofs_mission.recon.geometry.options import GeometryOptions
from ofs_mission.recon.geometry.outputs import check_output, staged_output
from ofs_mission.recon.geometry.pairs import footprint_pairs, footprints
from ofs_mission.recon.geometry.priors import PosePriorENU, priors_from_manifest
from ofs_mission.recon.geometry.report import write_outputs

Progress = Callable[[str, int, int], None]  # (stage, done, total)


@dataclass
class GeometryRun:
    """What one run produced (the CLI prints it; geometry.json holds the same)."""

    out_dir: Path
    doc: dict = field(default_factory=dict)


def plan_chunks(priors: list[PosePriorENU], options: GeometryOptions) -> tuple[list[Chunk], list[tuple[int, int]]]:
    """Footprint pairs over all images and the overlapping chunks (each keeps only its internal pairs)."""
    polys = footprints(priors)
    pairs = footprint_pairs(priors, options.pair_neighbours, options.min_pair_score, polys=polys)
    centres = np.array([[p.centroid.x, p.centroid.y] for p in polys])
    widths = [np.sqrt(p.area) for p in polys]
    margin = options.chunk_margin_m if options.chunk_margin_m is not None else 0.5 * float(np.median(widths))
    return split_chunks(centres, options.chunk_images, margin, options.chunk_overlap), pairs


def chunk_jobs(chunks: list[Chunk], pairs: list[tuple[int, int]], priors: list[PosePriorENU], image_dir: Path,
               features_db: Path, work: Path, options: GeometryOptions, backend: str,
               checkpoint: str | None) -> list[ChunkJob]:
    """One job per chunk with the pairs whose both images it holds."""
    jobs = []
    for chunk in chunks:
        members = set(chunk.images)
        jobs.append(ChunkJob(
            chunk_id=chunk.id, image_dir=str(image_dir), work_dir=str(work / f"chunk_{chunk.id:03d}"),
            features_db=str(features_db), priors=tuple(priors[i] for i in chunk.images),
            pairs=tuple((priors[a].name, priors[b].name) for a, b in pairs if a in members and b in members),
            options=options, backend=backend, checkpoint=checkpoint))
    return jobs


def run_geometry(captures_dir: str | Path, out_dir: str | Path, options: GeometryOptions = GeometryOptions(),
                 backend: str = "colmap", ray_address: str | None = None, checkpoint: str | None = None,
                 progress: Progress | None = None, force: bool = False) -> GeometryRun:
    """Reconstruct sparse geometry of a capture directory into ``out_dir`` (atomically)."""
    tick = progress or (lambda stage, done, total: None)
    check_output(out_dir, force)
    inputs = load_inputs(captures_dir)
    geometry_backend = get_backend(backend)
    if backend == "pi3x":
        from ofs_mission.recon.geometry.pi3x_backend import check_checkpoint

        check_checkpoint(checkpoint)
    priors = priors_from_manifest(inputs.manifest, options.gnss_sigma_m, options.height_sigma_m)
    timings: dict[str, float] = {}
    cpu: dict[str, float] = {}  # CPU-s of this process per stage (Ray chunk jobs: in their workers)
    with staged_output(out_dir) as stage:
        work = stage / "work"
        work.mkdir()
        with _stage("pairs", "pairs + chunks", tick, timings, cpu):
            chunks, pairs = plan_chunks(priors, options)
        features_db = work / "features.db"
        with _stage("features", "features (SIFT)", tick, timings, cpu):
            if backend == "colmap":
                ops.quiet()
                ops.extract_features(features_db, inputs.image_dir, priors, options)
        if backend == "colmap":  # every pair once: chunks that share images then skip what is matched
            with _stage("matching", "matching", tick, timings, cpu):
                ops.match_pairs(features_db, [(priors[a].name, priors[b].name) for a, b in pairs],
                                work / "pairs.txt", options)
        jobs = chunk_jobs(chunks, pairs, priors, inputs.image_dir, features_db, work, options, backend, checkpoint)
        t, c = time.perf_counter(), time.process_time()
        done = [0]

        def chunk_done(_: ChunkResult) -> None:
            done[0] += 1
            tick("chunks", done[0], len(jobs))

        tick("chunks", 0, len(jobs))
        results = run_jobs(solve_chunk, jobs, ray_address, cpus_per_job=ops.threads(options), on_done=chunk_done)
        timings["chunks"], cpu["chunks"] = time.perf_counter() - t, time.process_time() - c
        with _stage("merge", "merge", tick, timings, cpu):
            rec, sims, confidence = _merge(backend, chunks, results, priors, features_db, inputs.image_dir, work,
                                           stage, options)
        tick("write", 0, 1)
        doc = write_outputs(stage, rec, inputs, priors, chunks, results, sims, pairs, options,
                            geometry_backend, timings, time.perf_counter(), confidence, cpu)
        tick("write", 1, 1)
        shutil.rmtree(work)
    return GeometryRun(out_dir=Path(out_dir), doc=doc)


@contextmanager
def _stage(key: str, label: str, tick: Progress, wall: dict[str, float], cpu: dict[str, float]) -> Iterator[None]:
    """Progress ticks around a stage; its wall and process CPU seconds go into ``wall`` / ``cpu``."""
    tick(label, 0, 1)
    t, c = time.perf_counter(), time.process_time()
    yield
    wall[key], cpu[key] = time.perf_counter() - t, time.process_time() - c
    tick(label, 1, 1)


def _merge(backend: str, chunks: list[Chunk], results: list[ChunkResult], priors: list[PosePriorENU],
           features_db: Path, image_dir: Path, work: Path, stage: Path, options: GeometryOptions):  # type: ignore[no-untyped-def]
    if backend == "pi3x":
        from ofs_mission.recon.geometry.pi3x_backend import merge_pi3x

        return merge_pi3x(chunks, results, priors, options)
    from ofs_mission.recon.geometry.merge import merge_chunks

    rec, sims = merge_chunks(chunks, results, priors, features_db, image_dir, work, stage / "database.db", options)
    return rec, sims, None
