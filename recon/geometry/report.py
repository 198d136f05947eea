"""The outputs of a geometry run: ``sparse/0``, ``points.ply``, ``geometry.json`` (``ofs.geometry/1``)
and ``geometry.png`` (points coloured by confidence over the capture footprints)."""

from __future__ import annotations

import json
import platform
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pycolmap

from ofs_mission.fileio import atomic_write_text
from ofs_mission.recon.geometry.align import Sim3
from ofs_mission.recon.geometry.backend import ChunkResult, GeometryBackend
from ofs_mission.recon.geometry.chunks import Chunk
from ofs_mission.recon.geometry.confidence import PointTable, point_table
from ofs_mission.recon.geometry.inputs import CaptureInputs
from ofs_mission.recon.geometry.options import GeometryOptions
from ofs_mission.recon.geometry.ply import write_points_ply
from ofs_mission.recon.geometry.priors import PosePriorENU

SCHEMA = "ofs.geometry/1"
MIN_REGISTERED_POINTS = 12  # an image with fewer 3D observations keeps only its prior pose


def rotation_change_deg(r_a: np.ndarray, r_b: np.ndarray) -> float:
    """Angle of the relative rotation between two rotation matrices."""
    cos = (np.trace(r_a @ r_b.T) - 1.0) / 2.0
    return float(np.degrees(np.arccos(np.clip(cos, -1.0, 1.0))))


def image_entries(rec: pycolmap.Reconstruction, priors: Sequence[PosePriorENU],
                  chunks: Sequence[Chunk]) -> list[dict[str, Any]]:
    """Per image: registered flag, observations, estimated vs prior centre and rotation."""
    by_name = {rec.image(i).name: rec.image(i) for i in rec.reg_image_ids()}
    home = {i: c.id for c in chunks for i in c.core}
    out = []
    for k, prior in enumerate(priors):
        image = by_name.get(prior.name)
        entry: dict[str, Any] = {"name": prior.name, "chunk": home.get(k), "prior_centre_m": list(prior.centre_m)}
        if image is None:
            out.append({**entry, "registered": False, "num_points3D": 0})
            continue
        pose = image.cam_from_world()
        r = np.asarray(pose.rotation.matrix())
        c = np.asarray(image.projection_center())
        out.append({**entry, "registered": bool(image.num_points3D >= MIN_REGISTERED_POINTS),
                    "num_points3D": int(image.num_points3D), "centre_m": [float(v) for v in c],
                    "cam_from_world": np.hstack([r, np.asarray(pose.translation)[:, None]]).round(12).tolist(),
                    "centre_change_m": float(np.linalg.norm(c - prior.centre)),
                    "rotation_change_deg": rotation_change_deg(r, prior.r_wc)})
    return out


def points_summary(table: PointTable) -> dict[str, Any]:
    """Counts and medians of the confidence cues."""
    if len(table.ids) == 0:
        return {"count": 0}
    return {"count": int(len(table.ids)), "median_track_length": float(np.median(table.track_length)),
            "median_reprojection_error_px": float(np.median(table.reprojection_error_px)),
            "median_triangulation_angle_deg": float(np.median(table.triangulation_angle_deg)),
            "median_confidence": float(np.median(table.confidence)),
            **({"median_uncertainty_m": float(np.median(table.uncertainty_m))}
               if table.uncertainty_m is not None else {})}


def write_outputs(stage: Path, rec: pycolmap.Reconstruction, inputs: CaptureInputs,
                  priors: Sequence[PosePriorENU], chunks: Sequence[Chunk], results: Sequence[ChunkResult],
                  sims: Sequence[Sim3], pairs: Sequence[tuple[int, int]], options: GeometryOptions,
                  backend: GeometryBackend, timings: dict[str, float], t0: float,
                  confidence: dict[int, float] | None = None,
                  cpu: dict[str, float] | None = None) -> dict[str, Any]:
    """Write the model, the PLY, the picture and ``geometry.json`` into ``stage``; returns the JSON doc."""
    cpu0 = time.process_time()
    sparse = stage / "sparse" / "0"
    sparse.mkdir(parents=True)
    try:
        rec.extract_colors_for_all_images(str(inputs.image_dir))
    except (RuntimeError, ValueError):
        pass
    rec.write_binary(str(sparse))
    table = point_table(rec, confidence)
    write_points_ply(stage / "points.ply", table)
    images = image_entries(rec, priors, chunks)
    plot_geometry(stage / "geometry.png", table, priors)
    timings["write"] = time.perf_counter() - t0
    cpu = {**(cpu or {}), "write": time.process_time() - cpu0}
    names = [p.name for p in priors]
    origin = inputs.manifest.origin
    doc = {
        "schema": SCHEMA,
        "frame": {"origin_lat_deg": origin.lat_deg, "origin_lon_deg": origin.lon_deg,
                  "origin_alt_amsl_m": origin.alt_amsl_m,
                  "axes": "local ENU: x east, y north (transverse Mercator at the origin), z up from the origin [m]",
                  "camera_convention": "COLMAP/OpenCV cam_from_world = [R | t], x right, y down, z forward"},
        "captures": str(inputs.image_dir.resolve()), "mission": inputs.manifest.mission,
        "backend": {"name": backend.name, "versions": {**backend.versions(), "python": platform.python_version(),
                                                        "numpy": np.__version__}},
        "options": options.to_dict(),
        "pairs": len(pairs),
        "chunks": [{**c.to_dict(), "images": [names[i] for i in c.images], "core": [names[i] for i in c.core],
                    "sim3": s.to_dict(), "timings_s": r.timings_s, "stats": r.stats}
                   for c, s, r in zip(chunks, sims, results, strict=True)],
        "images": images,
        "registered": sum(e["registered"] for e in images), "image_count": len(images),
        "points": points_summary(table),
        "timings_s": {k: round(v, 3) for k, v in timings.items()},
        "cpu_s": {k: round(v, 3) for k, v in cpu.items()},  # this process; Ray chunk jobs count in chunks[].stats
        "outputs": {"model": "sparse/0", "points": "points.ply", "picture": "geometry.png",
                    "database": "database.db" if (stage / "database.db").exists() else None},
    }
    atomic_write_text(stage / "geometry.json", json.dumps(doc, indent=1) + "\n")
    return doc


def plot_geometry(path: Path, table: PointTable, priors: Sequence[PosePriorENU]) -> None:
    """Top view: capture footprints (outlines) and points coloured by confidence."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ofs_mission.recon.geometry.pairs import footprints

    fig, ax = plt.subplots(figsize=(7, 6), dpi=110)
    for poly in footprints(priors):
        x, y = poly.exterior.xy
        ax.plot(x, y, color="0.75", lw=0.4, zorder=1)
    cams = np.array([p.centre_m for p in priors])
    ax.plot(cams[:, 0], cams[:, 1], "k.", ms=2, zorder=2, label="cameras (prior)")
    if len(table.ids):
        order = np.argsort(table.confidence)
        sc = ax.scatter(table.xyz[order, 0], table.xyz[order, 1], c=table.confidence[order], s=1.5,
                        cmap="viridis", vmin=0, vmax=1, zorder=3)
        fig.colorbar(sc, ax=ax, label="confidence")
        span = np.percentile(table.xyz[:, :2], [1, 99], axis=0)
        pad = 0.3 * (span[1] - span[0]).max()
        ax.set_xlim(span[0, 0] - pad, span[1, 0] + pad)
        ax.set_ylim(span[0, 1] - pad, span[1, 1] + pad)
    ax.set_aspect("equal")
    ax.set_xlabel("east [m]")
    ax.set_ylabel("north [m]")
    ax.set_title(f"{len(table.ids)} points, {len(priors)} images")
    ax.legend(loc="upper right", fontsize=7)
    fig.tight_layout()
    import io

    from ofs_mission.fileio import atomic_write_bytes

    buf = io.BytesIO()
    fig.savefig(buf, format="png")
    plt.close(fig)
    atomic_write_bytes(path, buf.getvalue())
