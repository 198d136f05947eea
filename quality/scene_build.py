"""One scene's samples from a geometry run, stage by stage with timings: regions, per-region cues,
association (z-buffer of the reconstructed points), both feature branches, packing, and Base labels
when error maps are given. ``predict`` and ``dataset_build`` both start here.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ofs_mission.quality.association import AssociationOptions
from ofs_mission.quality.features_geometry import RegionCues
from ofs_mission.quality.regions import RegionOptions, RegionSet, build_regions
from ofs_mission.quality.run_inputs import GeometryInputs, image_loader, point_depth
from ofs_mission.quality.samples import SceneSamples, scene_samples
from ofs_mission.quality.views import View

Progress = Callable[[str, int, int], None]  # (stage, done, total)
STAGES = ("regions", "association", "image features", "geometry features", "packing", "labels")


@dataclass(frozen=True)
class PointCloud:
    """Points with the per-point cues regions and features read (a geometry run's, or a rerun's)."""

    points: np.ndarray
    confidence: np.ndarray
    track_length: np.ndarray
    reprojection_error_px: np.ndarray
    triangulation_angle_deg: np.ndarray

    @classmethod
    def of(cls, geo: GeometryInputs) -> PointCloud:
        """The cloud of a geometry run."""
        return cls(geo.points, geo.confidence, geo.track_length, geo.reprojection_error_px,
                   geo.triangulation_angle_deg)


@dataclass
class BuiltScene:
    """Samples of one scene, its per-region cues, and seconds per stage."""

    samples: SceneSamples
    cues: RegionCues
    views: tuple[View, ...]
    timings: dict[str, float] = field(default_factory=dict)  # wall seconds per stage
    cpu_timings: dict[str, float] = field(default_factory=dict)  # process CPU seconds per stage (all threads)

    @property
    def regions(self) -> RegionSet:
        """The scene's regions."""
        return self.samples.regions


def build_scene(cloud: PointCloud, views: Sequence[View], images: str | Path | Callable[[int], np.ndarray], *,
                error_map: Callable[[int], np.ndarray] | None = None, max_views: int = 32,
                region_options: RegionOptions | None = None, association_options: AssociationOptions | None = None,
                progress: Progress | None = None) -> BuiltScene:
    """Regions of ``cloud`` seen by ``views`` (images: a captures folder, or ``load(j)`` → (H, W, 3) uint8),
    features, packing and optional labels."""
    tick = progress or (lambda stage, done, total: None)
    views = tuple(views)
    timings: dict[str, float] = {}
    cpu: dict[str, float] = {}
    clock = [time.perf_counter(), time.process_time()]

    def done(stage: str) -> None:
        now, now_cpu = time.perf_counter(), time.process_time()
        timings[stage] = timings.get(stage, 0.0) + now - clock[0]
        cpu[stage] = cpu.get(stage, 0.0) + now_cpu - clock[1]
        clock[:] = [now, now_cpu]
        tick(stage, 1, 1)

    tick("regions", 0, 1)
    centres = np.array([v.centre for v in views]).reshape(-1, 3)
    regions = build_regions(cloud.points, cloud.confidence, viewpoints=centres, options=region_options)
    cues = RegionCues.from_points(regions.members or (), cloud.track_length, cloud.reprojection_error_px,
                                  cloud.triangulation_angle_deg)
    done("regions")
    load = images if callable(images) else image_loader(images, views)
    samples = scene_samples(regions, views, point_depth(cloud.points), load, cues=cues, error_map=error_map,
                            max_views=max_views, options=association_options, stage_done=done)
    return BuiltScene(samples=samples, cues=cues, views=views, timings=timings, cpu_timings=cpu)
