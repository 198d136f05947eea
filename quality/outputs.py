"""What prediction hands on: ``targets.json`` (``ofs.targets/1``, what ``ofs reacquire`` reads), a centres
PLY coloured by predicted error, and a top-down map PNG. All files are written atomically.
"""

from __future__ import annotations

import io
from pathlib import Path
from typing import Any

import numpy as np

from ofs_mission.fileio import atomic_write_bytes, atomic_write_text, strict_json_dumps
from ofs_mission.quality.errors import QualityError
from ofs_mission.quality.regions import RegionSet
from ofs_mission.quality.regions_io import write_centres_ply

TARGETS_SCHEMA = "ofs.targets/1"
COLOUR_MAP = "plasma"  # violet (low predicted error) → yellow (high), as the paper's figure


def targets_document(regions: RegionSet, error: np.ndarray, origin: dict[str, float]) -> dict[str, Any]:
    """``ofs.targets/1`` with every region and its normalised predicted error (clipped to [0, 1])."""
    e = np.asarray(error, float)
    if e.shape != (len(regions),) or not np.isfinite(e).all():
        raise QualityError(f"need one finite predicted error per region ({len(regions)}), got shape {e.shape}")
    rows = [{"id": r.id, "chunk": r.chunk, "enu_m": list(r.centre_m), "normal": list(r.normal),
             "radius_m": r.radius_m, "error": float(np.clip(x, 0.0, 1.0)),
             "confidence": float(np.clip(r.confidence.mean, 0.0, 1.0))}
            for r, x in zip(regions.regions, e, strict=True)]
    return {"schema": TARGETS_SCHEMA, "origin": {k: float(origin[k]) for k in ("lat_deg", "lon_deg", "alt_m")},
            "regions": rows}


def write_targets(path: str | Path, regions: RegionSet, error: np.ndarray, origin: dict[str, float]) -> None:
    """Write ``targets.json`` atomically."""
    atomic_write_text(Path(path), strict_json_dumps(targets_document(regions, error, origin), indent=1) + "\n")


def error_colours(error: np.ndarray) -> np.ndarray:
    """(N, 3) uint8 colours of errors in [0, 1] on ``COLOUR_MAP``."""
    from matplotlib import colormaps

    return (colormaps[COLOUR_MAP](np.clip(np.asarray(error, float), 0, 1))[:, :3] * 255).round().astype(np.uint8)


def write_error_ply(path: str | Path, regions: RegionSet, error: np.ndarray) -> None:
    """Region centres coloured by predicted error."""
    write_centres_ply(path, regions, error_colours(error))


def error_map_png(regions: RegionSet, error: np.ndarray, title: str = "predicted regional error") -> bytes:
    """Top-down map of the region centres coloured by error (higher drawn on top)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    c, e = regions.centres(), np.clip(np.asarray(error, float), 0, 1)
    order = np.argsort(e, kind="stable")
    fig, ax = plt.subplots(figsize=(6, 6), dpi=100)
    try:
        art = ax.scatter(c[order, 0], c[order, 1], c=e[order], cmap=COLOUR_MAP, vmin=0, vmax=1, s=6, linewidths=0)
        ax.set_aspect("equal")
        ax.set_xlabel("east [m]")
        ax.set_ylabel("north [m]")
        ax.set_title(title)
        fig.colorbar(art, ax=ax, label="error (0 best, 1 worst)", shrink=0.8)
        buf = io.BytesIO()
        fig.savefig(buf, format="png", bbox_inches="tight")
    finally:
        plt.close(fig)
    return buf.getvalue()


def write_error_map(path: str | Path, regions: RegionSet, error: np.ndarray, title: str = "predicted regional error",
                    ) -> None:
    """Write the map PNG atomically."""
    atomic_write_bytes(Path(path), error_map_png(regions, error, title))
