"""What prediction hands on: ``targets.json`` (``ofs.targets/1``, what ``ofs reacquire`` reads), a centres
PLY coloured by predicted error, and a top-down map PNG. All files are written atomically; the JSON is
compact (one line, ``orjson`` when installed: 100 k regions in about 0.2 s against 2 s for ``json``).
"""

from __future__ import annotations

import gc
import io
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np

from ofs_mission.fileio import atomic_write_bytes, strict_json_dumps
from ofs_mission.quality.errors import QualityError
from ofs_mission.quality.regions import RegionSet
from ofs_mission.quality.regions_io import SCHEMA as REGIONS_SCHEMA
from ofs_mission.quality.regions_io import write_centres_ply

TARGETS_SCHEMA = "ofs.targets/1"
COLOUR_MAP = "plasma"  # violet (low predicted error) → yellow (high), as the paper's figure


def targets_document(regions: RegionSet, error: np.ndarray, origin: dict[str, float]) -> dict[str, Any]:
    """``ofs.targets/1`` with every region and its normalised predicted error (clipped to [0, 1])."""
    e = np.asarray(error, float)
    if e.shape != (len(regions),) or not np.isfinite(e).all():
        raise QualityError(f"need one finite predicted error per region ({len(regions)}), got shape {e.shape}")
    conf = np.clip([r.confidence.mean for r in regions.regions], 0.0, 1.0).tolist() if len(regions) else []
    rows = [{"id": r.id, "chunk": r.chunk, "enu_m": list(r.centre_m), "normal": list(r.normal),
             "radius_m": r.radius_m, "error": x, "confidence": c}
            for r, x, c in zip(regions.regions, np.clip(e, 0.0, 1.0).tolist(), conf, strict=True)]
    return {"schema": TARGETS_SCHEMA, "origin": {k: float(origin[k]) for k in ("lat_deg", "lon_deg", "alt_m")},
            "regions": rows}


def regions_document(regions: RegionSet, error: np.ndarray, views: np.ndarray, rank: np.ndarray,
                     **extra: Any) -> dict[str, Any]:
    """``ofs.regions/1`` (``regions_io.to_dict``'s document) with ``predicted_error``, ``views`` and ``rank``
    per region, built without a per-region ``dataclasses.replace`` (100 k regions in well under a second)."""
    rows = []
    for r, e, n, k in zip(regions.regions, np.asarray(error, float).tolist(), np.asarray(views).tolist(),
                          np.asarray(rank).tolist(), strict=True):
        c = r.confidence
        rows.append({**r.extra, "id": r.id, "chunk": r.chunk, "centre_m": list(r.centre_m), "normal": list(r.normal),
                     "eigenvalues_m2": list(r.eigenvalues_m2), "radius_m": r.radius_m, "point_count": r.point_count,
                     "confidence": {"mean": c.mean, "min": c.min, "median": c.median, "std": c.std},
                     "merged_ids": list(r.merged_ids), "predicted_error": e, "views": int(n), "rank": int(k)})
    return {**extra, "schema": REGIONS_SCHEMA, "regions": rows}


def json_bytes(doc: Any) -> bytes:
    """Compact JSON of ``doc`` plus a newline, refusing NaN/∞ exactly as ``strict_json_dumps`` does.

    orjson writes a non-finite float as ``null``; any ``null`` in its output sends the document through
    ``strict_json_dumps``, which names the offending value (or writes the legitimate ``null`` itself)."""
    try:
        import orjson
    except ImportError:  # optional speed-up: the standard encoder gives the same document
        return (strict_json_dumps(doc) + "\n").encode()
    try:
        data = orjson.dumps(doc, option=orjson.OPT_SERIALIZE_NUMPY | orjson.OPT_APPEND_NEWLINE)
    except TypeError:  # a type orjson does not know (e.g. in a region's unknown keys)
        return (strict_json_dumps(doc) + "\n").encode()
    return data if b"null" not in data else (strict_json_dumps(doc) + "\n").encode()


@contextmanager
def no_gc() -> Iterator[None]:
    """Pause the cyclic garbage collector while building millions of small containers (6× faster here)."""
    was = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if was:
            gc.enable()


def write_targets(path: str | Path, regions: RegionSet, error: np.ndarray, origin: dict[str, float]) -> None:
    """Write ``targets.json`` atomically."""
    with no_gc():
        atomic_write_bytes(Path(path), json_bytes(targets_document(regions, error, origin)))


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
