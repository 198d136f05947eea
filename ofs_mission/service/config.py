"""Service settings: where the data lives and how much a client may send."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

MIB = 1024 * 1024
IMAGE_TYPES = {"image/jpeg": ".jpg", "image/png": ".png"}
IMAGE_MAGIC = {"image/jpeg": (b"\xff\xd8\xff",), "image/png": (b"\x89PNG\r\n\x1a\n",)}


@dataclass(frozen=True, kw_only=True)
class ServiceConfig:
    """Data directory and request limits of one service instance."""

    data_dir: Path
    max_upload_bytes: int = 32 * MIB  # one frame plus its metadata
    max_json_bytes: int = 4 * MIB  # survey requests (GeoJSON areas) and job parameters
    max_metadata_bytes: int = 64 * 1024
    job_workers: int = 1
    read_timeout_s: float = 30.0  # silence after which a half-sent request or idle connection is closed
    quality_model: Path | None = None  # the quality job's Quality Predictor (None: the bundled model)
    auto_jobs: bool = True  # assess a sortie (register a reacquisition sortie) when its last frame arrives
    auto_quality_params: dict | None = None  # the operator's limits for those quality jobs (JOB_PARAMS names)

    def __post_init__(self) -> None:
        object.__setattr__(self, "data_dir", Path(self.data_dir))

    @property
    def token_path(self) -> Path:
        """The bearer-token file (mode 0600); the database and survey files are the ``Store``'s."""
        return self.data_dir / "token"
