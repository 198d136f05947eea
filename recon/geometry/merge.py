"""Chunks → one model: Sim(3)-align each chunk, take every image's pose from the chunk whose core owns
it, gather every chunk's verified matches into one database, retriangulate and filter once."""

from __future__ import annotations

import shutil
from collections.abc import Sequence
from pathlib import Path

import pycolmap

from ofs_mission.recon.geometry import colmap_ops as ops
from ofs_mission.recon.geometry.align import Sim3, chain_order, correspondences, estimate_sim3
from ofs_mission.recon.geometry.backend import ChunkResult
from ofs_mission.recon.geometry.chunks import Chunk
from ofs_mission.recon.geometry.options import GeometryOptions
from ofs_mission.recon.geometry.priors import PosePriorENU


def align_chunks(chunks: Sequence[Chunk], models: Sequence[pycolmap.Reconstruction],
                 seed: int = 0) -> list[Sim3]:
    """Each chunk's Sim(3) into the common frame (the largest chunk's); models are transformed in place."""
    shared = {(a.id, b.id): len(set(a.images) & set(b.images)) for a in chunks for b in chunks if a.id < b.id}
    shared = {k: v for k, v in shared.items() if v > 0}
    sims: list[Sim3] = [Sim3.identity()] * len(chunks)
    for cid, parent in chain_order(shared, [len(c.images) for c in chunks]):
        if parent is None:
            continue
        src, tgt = correspondences(models[cid], models[parent])
        sim = estimate_sim3(src, tgt, seed=seed)
        if sim is None:
            continue
        models[cid].transform(sim.to_pycolmap())
        sims[cid] = sim
    return sims


def merged_poses(chunks: Sequence[Chunk], models: Sequence[pycolmap.Reconstruction],
                 names: Sequence[str]) -> dict[str, pycolmap.Rigid3d]:
    """Every image's aligned pose, from the chunk whose core holds it (else any chunk that has it)."""
    poses: dict[str, pycolmap.Rigid3d] = {}
    for prefer_core in (True, False):
        for chunk, model in zip(chunks, models, strict=True):
            own = {names[i] for i in (chunk.core if prefer_core else chunk.images)}
            for image_id in model.reg_image_ids():
                image = model.image(image_id)
                if image.name in own and image.name not in poses:
                    poses[image.name] = image.cam_from_world()
    return poses


def merge_databases(features_db: Path, results: Sequence[ChunkResult], out_db: Path) -> int:
    """Copy the features database to ``out_db`` and add every chunk's verified two-view geometry once."""
    shutil.copyfile(features_db, out_db)
    db = pycolmap.Database.open(out_db)
    added = 0
    try:
        matched = db.num_matched_image_pairs()
        for result in results:
            if not result.database:
                continue
            src = pycolmap.Database.open(result.database)
            try:
                if src.num_matched_image_pairs() <= matched:  # a copy of the features database, nothing new
                    continue
                pair_ids, geoms = src.read_two_view_geometries()
                matches = dict(zip(*src.read_all_matches(), strict=True))
            finally:
                src.close()
            for pair_id, geom in zip(pair_ids, geoms, strict=True):
                i, j = pycolmap.pair_id_to_image_pair(pair_id)
                if db.exists_two_view_geometry(i, j):
                    continue
                if pair_id in matches:
                    db.write_matches(i, j, matches[pair_id])
                db.write_two_view_geometry(i, j, geom)
                added += 1
    finally:
        db.close()
    return added


def merge_chunks(chunks: Sequence[Chunk], results: Sequence[ChunkResult], priors: Sequence[PosePriorENU],
                 features_db: Path, image_dir: Path, work: Path, out_db: Path,
                 options: GeometryOptions) -> tuple[pycolmap.Reconstruction, list[Sim3]]:
    """The merged, retriangulated and filtered model and each chunk's Sim(3)."""
    models = [pycolmap.Reconstruction(r.model_dir) for r in results]
    if len(chunks) == 1:
        shutil.copyfile(results[0].database, out_db)
        return models[0], [Sim3.identity()]
    sims = align_chunks(chunks, models, options.seed)
    poses = merged_poses(chunks, models, [p.name for p in priors])
    merge_databases(features_db, results, out_db)
    rec = ops.model_from_priors(out_db, priors, poses)
    passes = 1 if options.merge_ba_rounds else options.tri_refinements  # a BA round follows: one pass is enough
    rec = ops.triangulate(rec, out_db, image_dir, work / "merge_scratch", options, refinements=passes)
    # joint refinement across the chunk seams, which also spreads the datum over every image's prior
    rec, _ = ops.refine(rec, out_db, image_dir, work / "merge_scratch", priors, options, options.merge_ba_rounds)
    ops.filter_points(rec, options, priors)
    return rec, sims
