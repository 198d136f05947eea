"""Training samples of one completed run directory: Base samples from the splat's error maps, and Sparse
samples from withheld views (random, by direction, by strip) retriangulated with the solved poses.

A run directory holds ``captures/`` (``ofs sim capture``; ``truth/`` is never read), ``geometry/``
(``ofs recon geometry``) and ``splat/`` (``ofs recon splat``). Sparse: each variant keeps a subset of
views, ``recon.geometry.triangulate_known`` rebuilds the points from those alone, regions are rebuilt and
matched to the Base regions, and g_sparse = g_base + Δg_max·(1 − exp(−r_drop/τ)) (``labels``).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ofs_mission.quality import withhold
from ofs_mission.quality.baselines import cue_table
from ofs_mission.quality.dataset import StoredSparse, packed_view_labels, save_scene
from ofs_mission.quality.errors import QualityError
from ofs_mission.quality.labels import sparse_labels
from ofs_mission.quality.run_inputs import GeometryInputs, error_loader, error_map_paths, load_geometry
from ofs_mission.quality.scene_build import BuiltScene, PointCloud, build_scene

Progress = Callable[[str, int, int], None]


@dataclass(frozen=True, kw_only=True)
class SparseOptions:
    """How views are withheld for the Sparse samples."""

    random_fraction: float = 0.3
    direction_half_width_deg: float = 60.0
    strip_fraction: float = 0.3
    min_points: int = 20  # a reduced geometry with fewer points gives no samples


@dataclass
class RunSamples:
    """One run's Base samples (with labels), its Sparse samples and the baselines' per-region cues."""

    name: str
    base: BuiltScene
    sparse: StoredSparse | None
    cues: dict[str, np.ndarray]
    info: dict[str, Any] = field(default_factory=dict)

    def save(self, path: str | Path) -> None:
        """Write as one ``ofs.quality-samples/1`` npz (``dataset.save_scene``)."""
        save_scene(path, self.name, self.base.samples, sparse=self.sparse, cues=self.cues, info=self.info)


def run_parts(run_dir: Path) -> tuple[Path, Path, Path]:
    """captures/, geometry/ and splat/ of a run directory, or one ``QualityError`` naming what is missing."""
    parts = tuple(run_dir / n for n in ("captures", "geometry", "splat"))
    missing = [p.name for p in parts if not p.is_dir()]
    if missing:
        raise QualityError(f"{run_dir}: not a run directory (missing {', '.join(missing)}/)")
    return parts  # type: ignore[return-value]


def build_run_samples(run_dir: Path, *, sparse: bool = True, seed: int = 0,
                      options: SparseOptions | None = None, progress: Progress | None = None) -> RunSamples:
    """Base (and, with ``sparse``, Sparse) samples of ``run_dir``; ``seed`` picks the withheld views."""
    run_dir = Path(run_dir)
    options = options or SparseOptions()
    captures, geometry, splat = run_parts(run_dir)
    geo = load_geometry(geometry, captures)
    errors = error_loader(error_map_paths(splat, geo.views), geo.views)
    base = build_scene(PointCloud.of(geo), geo.views, captures, error_map=errors, progress=progress)
    table = cue_table(base.regions, base.samples.association, base.samples.geometry, base.cues)
    info: dict[str, Any] = {"run": str(run_dir.resolve()), "seed": seed, "views": len(geo.views),
                            "timings_s": {k: round(v, 3) for k, v in base.timings.items()}}
    stored = None
    if sparse:
        stored, info["sparse"] = sparse_samples(geo, base, geometry, captures, errors, seed, options, progress)
    return RunSamples(name=run_dir.name, base=base, sparse=stored, cues=asdict(table), info=info)


def variants(geo: GeometryInputs, seed: int, options: SparseOptions) -> list[tuple[str, np.ndarray]]:
    """(name, kept view indices) of the three withholding schemes, seeded."""
    rng = np.random.default_rng(seed)
    n = len(geo.views)
    out = [("random", withhold.keep_random(n, options.random_fraction, seed))]
    out.append(("direction", withhold.keep_by_direction(geo.views, float(rng.uniform(0, 360)),
                                                         options.direction_half_width_deg)))
    legs = sorted({leg for leg in geo.legs if leg >= 0})
    if len(legs) >= 2:
        k = max(1, int(round(options.strip_fraction * len(legs))))
        out.append(("strip", withhold.keep_by_strip(geo.legs, rng.choice(legs, size=k, replace=False))))
    return [(name, keep) for name, keep in out if 2 <= len(keep) < n]


def sparse_samples(geo: GeometryInputs, base: BuiltScene, geometry_dir: Path, captures: Path,
                   errors: Callable[[int], np.ndarray], seed: int, options: SparseOptions,
                   progress: Progress | None) -> tuple[StoredSparse | None, list[dict[str, Any]]]:
    """Sparse samples of every withholding variant, concatenated (None when no variant gave any)."""
    from ofs_mission.recon.geometry.triangulate_known import triangulate_known_poses

    assert base.samples.labels is not None
    parts, report = [], []
    max_distance = float(np.median(base.regions.radii())) if len(base.regions) else 1.0
    for k, (name, keep) in enumerate(variants(geo, seed, options)):
        table = triangulate_known_poses(geometry_dir, captures, [geo.views[j].name for j in keep])
        entry = {"variant": name, "kept_views": int(len(keep)), "withheld_views": int(len(geo.views) - len(keep)),
                 "points": int(len(table.ids))}
        report.append(entry)
        if len(table.ids) < options.min_points:
            continue
        cloud = PointCloud(table.xyz, table.confidence, table.track_length.astype(float),
                           table.reprojection_error_px, table.triangulation_angle_deg)
        kept_views = [geo.views[j] for j in keep]
        reduced = build_scene(cloud, kept_views, captures, error_map=lambda i, keep=keep: errors(int(keep[i])),
                              progress=progress)
        labels = sparse_labels(base.regions.centres(), base.samples.association,
                               base.samples.labels.region_log10_mse, reduced.regions.centres(), keep, max_distance)
        s = reduced.samples
        entry.update(regions=len(reduced.regions), matched=int((labels.base_index >= 0).sum()))
        parts.append(StoredSparse(descriptors=s.descriptors, geometry=s.packed.geometry, image=s.packed.image,
                                  valid=s.packed.valid, target_log10_mse=labels.g_sparse.astype(np.float32),
                                  view_log10_mse=packed_view_labels(s), r_drop=labels.r_drop.astype(np.float32),
                                  variant=np.full(len(reduced.regions), k, np.int32),
                                  base_index=labels.base_index.astype(np.int32)))
    if not parts:
        return None, report
    return StoredSparse(*(np.concatenate([getattr(p, f) for p in parts]) for f in StoredSparse.__dataclass_fields__)
                        ), report
