"""The ``GeometryBackend`` interface: one chunk of images with pose priors in, a sparse model out.

A chunk job is plain, picklable data (paths, names, priors, options), so the same job runs in this
process or on a Ray worker that sees the same file system. The result is a COLMAP model directory in
the priors' ENU frame (up to the small Sim(3) the alignment stage estimates) plus timings.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol

from ofs_mission.errors import ReconstructionError
from ofs_mission.recon.geometry.options import GeometryOptions
from ofs_mission.recon.geometry.priors import PosePriorENU


@dataclass(frozen=True, kw_only=True)
class ChunkJob:
    """Everything one chunk needs: where the images and features are, which images, which pairs."""

    chunk_id: int
    image_dir: str
    work_dir: str
    features_db: str  # database with keypoints + descriptors of every image (pycolmap backend)
    priors: tuple[PosePriorENU, ...]
    pairs: tuple[tuple[str, str], ...]
    options: GeometryOptions
    backend: str = "colmap"
    checkpoint: str | None = None


@dataclass(frozen=True, kw_only=True)
class ChunkResult:
    """A solved chunk: its model directory, the database holding its verified matches, timings."""

    chunk_id: int
    model_dir: str
    database: str | None
    timings_s: dict[str, float] = field(default_factory=dict)
    stats: dict[str, float] = field(default_factory=dict)


class GeometryBackend(Protocol):
    """Solves one chunk; implementations are looked up by name in ``BACKENDS``."""

    name: str

    def solve(self, job: ChunkJob) -> ChunkResult:
        """Reconstruct the chunk's images into ``job.work_dir``."""
        ...

    def versions(self) -> dict[str, str]:
        """Library versions to record in geometry.json."""
        ...


def get_backend(name: str) -> GeometryBackend:
    """The backend called ``name`` (``colmap`` or ``pi3x``)."""
    if name == "colmap":
        from ofs_mission.recon.geometry.colmap_backend import ColmapBackend

        return ColmapBackend()
    if name == "pi3x":
        from ofs_mission.recon.geometry.pi3x_backend import Pi3XBackend

        return Pi3XBackend()
    raise ReconstructionError(f"unknown geometry backend {name!r} (choose colmap or pi3x)")


def solve_chunk(job: ChunkJob) -> ChunkResult:
    """The plain function an executor runs: look up the job's backend and solve its chunk."""
    return get_backend(job.backend).solve(job)
