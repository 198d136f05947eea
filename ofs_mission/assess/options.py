"""Settings and result of one assessment (the data that crosses the CLI / service boundary)."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ofs_mission.errors import OfsError
from ofs_mission.reacq.config import ReacqLimits
from ofs_mission.recon.geometry.options import GeometryOptions

OUTPUT_FILES = ("targets.json", "mission.json", "mission.geojson", "reacq_report.json", "reacq.png",
                "points.ply", "markers.geojson", "assess.png", "assess.json")
MIN_IMAGES = 3  # fewer arrived frames cannot be triangulated


class AssessmentError(OfsError, ValueError):
    """An assessment that cannot run: too few arrived frames, no model, nothing to reacquire."""


@dataclass(frozen=True, kw_only=True)
class AssessOptions:
    """The operator's limits and the stages' settings (defaults: those of ``ofs reacquire``)."""

    limits: ReacqLimits = field(default_factory=ReacqLimits)
    camera: str | None = None  # None: the survey mission's camera
    model_path: Path | None = None  # None: the bundled Quality Predictor
    geometry: GeometryOptions = field(default_factory=GeometryOptions)
    occlusion: bool = True
    normal_neighbours: int = 16  # open3d normal estimation on the sparse points


@dataclass
class AssessResult:
    """What one assessment produced: counts, per-stage seconds and the paths of its files."""

    out_dir: Path
    doc: dict[str, Any]
    paths: dict[str, Path]
