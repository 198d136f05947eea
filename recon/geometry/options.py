"""Settings of the geometry stage, one frozen dataclass that crosses process (and Ray) boundaries."""

from __future__ import annotations

from dataclasses import asdict, dataclass

from ofs_mission.errors import ReconstructionError


@dataclass(frozen=True, kw_only=True)
class GeometryOptions:
    """SIFT, pairing, bundle adjustment, filtering and chunking settings (units in the names)."""

    max_features: int = 2048
    first_octave: int = -1
    pair_neighbours: int = 12
    min_pair_score: float = 0.1
    ba_rounds: int = 6  # at most; a chunk stops once a round moves the median camera < ba_converged_m
    ba_converged_m: float = 0.02
    ba_max_iterations: int = 25
    # Ceres, in the geometry's BA rounds (not register's): a BA stops once a step lowers the cost by less
    # than this share (COLMAP: 0, i.e. always ba_max_iterations). 152-image block: same accuracy
    ba_function_tolerance: float = 1e-4
    tri_refinements: int = 5  # point-only BA / merge / filter passes in each retriangulation (COLMAP's 5)
    merge_ba_rounds: int = 1  # pose-prior BA rounds on the merged model (several chunks only)
    gnss_sigma_m: float = 1.5
    height_sigma_m: float = 0.5
    max_reproj_error_px: float = 2.0
    min_tri_angle_deg: float = 1.5
    chunk_images: int = 250
    chunk_margin_m: float | None = None  # None: half the median footprint width
    chunk_overlap: float = 0.3  # a chunk adds at most this share of its core from its neighbours
    threads: int = 0  # 0: all cores this process may use
    seed: int = 0

    def __post_init__(self) -> None:
        if self.max_features < 64:
            raise ReconstructionError(f"max_features must be ≥ 64, got {self.max_features}")
        if self.pair_neighbours < 1:
            raise ReconstructionError(f"pair_neighbours must be ≥ 1, got {self.pair_neighbours}")
        if self.ba_rounds < 0 or self.merge_ba_rounds < 0 or self.ba_max_iterations < 1 or self.tri_refinements < 1:
            raise ReconstructionError("BA rounds must be ≥ 0, ba_max_iterations and tri_refinements ≥ 1")
        if self.ba_function_tolerance < 0:
            raise ReconstructionError(f"ba_function_tolerance must be ≥ 0, got {self.ba_function_tolerance}")
        if self.ba_converged_m < 0:
            raise ReconstructionError(f"ba_converged_m must be ≥ 0, got {self.ba_converged_m}")
        if self.gnss_sigma_m <= 0 or self.height_sigma_m <= 0:
            raise ReconstructionError("GNSS and height sigmas must be positive")
        if not 0.0 < self.chunk_overlap <= 1.0:
            raise ReconstructionError(f"chunk_overlap must be in (0, 1], got {self.chunk_overlap}")
        if self.chunk_images < 3:
            raise ReconstructionError(f"chunk_images must be at least 3, got {self.chunk_images}")

    def to_dict(self) -> dict:
        """JSON form (recorded in geometry.json)."""
        return asdict(self)
