"""Geometry against truth on seeded scenes of each preset (``ofs recon geometry``, COLMAP backend).

Per preset: registered fraction, camera-centre error (median / p95, in the survey frame and after a
Sim(3) to truth), rotation error, point accuracy (median distance to the truth mesh, share within
1 m), completeness (share of truth surface samples within 0.5 m of a filtered point) and how well
``confidence`` ranks accuracy (Spearman vs distance; negative = confident points are closer).
Targets (issue 12, 200×200 m block, 640×480, 1.5 m GNSS): ≥ 98 % registered, median centre error
≤ 0.5 m, median point error ≤ 0.15 m, Spearman ≤ −0.4.

    nice -n 10 .venv/bin/python benchmarks/eval_geometry.py [--presets block,campus,lakeside] [--area 40]
        [--set first_octave=0 ...] [--fresh]
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))


def evaluate(preset: str, seed: int, area: float, width: int, fresh: bool = False,
             settings: dict | None = None) -> dict:
    """Run (or reuse) the geometry of one survey (``settings``: GeometryOptions fields) and score it."""
    import numpy as np
    import pycolmap
    from geometry_data import CACHE, survey

    from ofs_mission.captures import load_captures
    from ofs_mission.recon.geometry.evaluate import score_model
    from ofs_mission.recon.geometry.options import GeometryOptions
    from ofs_mission.recon.geometry.pipeline import run_geometry
    from ofs_mission.recon.geometry.ply import read_points_ply
    from ofs_mission.sitl.scene.io import load_scene, load_surface_samples

    scene_dir, cap = survey(seed, preset, 200.0, area, width)
    tag = "".join(f"-{k}{v}" for k, v in sorted((settings or {}).items()))
    out = CACHE / "eval-out" / f"{preset}-{cap.name}{tag}"
    if not (out / "geometry.json").exists() or fresh:
        run_geometry(cap, out, GeometryOptions(**(settings or {})), force=True)
    doc = json.loads((out / "geometry.json").read_text())
    ply = read_points_ply(out / "points.ply")
    scores = score_model(pycolmap.Reconstruction(out / "sparse" / "0"), cap, load_captures(cap),
                         load_scene(scene_dir), load_surface_samples(scene_dir)["points"], ply["confidence"],
                         np.column_stack([ply["x"], ply["y"], ply["z"]]),
                         {e["name"] for e in doc["images"] if e["registered"]})
    return {"preset": preset, "images": doc["image_count"], "points": len(ply),
            "seconds": sum(doc["timings_s"].values()), "cpu_s": sum(doc.get("cpu_s", {}).values()),
            **scores.to_dict()}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--presets", default="block,campus,lakeside")
    ap.add_argument("--seed", type=int, default=3)
    ap.add_argument("--area", type=float, default=40.0, help="central planning square [m] (~150 images)")
    ap.add_argument("--width", type=int, default=640)
    ap.add_argument("--fresh", action="store_true", help="recompute geometry already in the cache")
    ap.add_argument("--set", action="append", default=[], metavar="FIELD=VALUE",
                    help="a GeometryOptions field, e.g. --set first_octave=0 (repeatable; its own output dir)")
    args = ap.parse_args()
    settings = {k: json.loads(v) for k, v in (a.split("=", 1) for a in args.set)}
    rows = [evaluate(p, args.seed, args.area, args.width, args.fresh, settings) for p in args.presets.split(",")]
    for r in rows:
        print(json.dumps(r), file=sys.stderr)
    print("| preset | images | registered | centre err median / p95 m | after Sim(3) m | rotation err ° | "
          "points | point err median m | within 1 m | completeness 0.5 m | Spearman conf–err |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['preset']} | {r['images']} | {r['registered_fraction']:.1%} | {r['centre_error_median_m']:.2f} / "
              f"{r['centre_error_p95_m']:.2f} | {r['centre_error_sim3_median_m']:.2f} | "
              f"{r['rotation_error_median_deg']:.2f} | {r['points']} | {r['point_error_median_m']:.3f} | "
              f"{r['point_within_1m']:.1%} | {r['completeness_0_5m']:.1%} | {r['confidence_spearman']:+.2f} |")


if __name__ == "__main__":
    main()
