"""Does SfM work on the synthetic world? The acceptance measurement of issue 12 item 0.

A seeded 200×200 m block (max height 60 m), a nadir + N/E/S/W plan at 70 m, the ``--images``
captures whose optical axis meets the ground nearest the scene centre (L∞), rendered at 640×480
with shadows; then ``ofs_mission.sitl.capture.sfm_probe``: SIFT (pycolmap, CPU), spatial pairs
from the noisy GNSS positions, triangulation with the true poses (share of points > 1 m from the
mesh) and incremental mapping from scratch (largest model's registered share and median centre
error after a Sim(3) to truth). Targets: ≥ 95 % registered in one model, median centre error
≤ 0.3 m, ≤ 5 % of truth-pose points > 1 m from the mesh. Renders are kept in ``--work`` and
reused when the scene hash matches (resumable). Takes a few minutes on 2 cores.

    nice -n 10 .venv/bin/python benchmarks/eval_scene_sfm.py [--seed 3] [--images 142] [--work DIR]
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

TARGETS = {"registered_fraction": 0.95, "centre_error_median_m": 0.3, "truth_outlier_fraction": 0.05}


def render(args: argparse.Namespace, work: Path) -> tuple:
    """Scene, and the capture directory (rendered now, or reused)."""
    from ofs_mission.geo.area import load_area
    from ofs_mission.geo.camera import load_camera
    from ofs_mission.settings import PlanSettings
    from ofs_mission.sitl.capture.shots import central_shots, shots_from_mission
    from ofs_mission.sitl.capture.simulate import CaptureOptions, simulate_captures
    from ofs_mission.sitl.scene.world import generate_scene
    from ofs_mission.survey import plan_survey

    scene = generate_scene(args.seed, (200.0, 200.0), "block", max_height_m=60.0)
    cap = work / f"captures-{args.seed}-{args.images}-{args.width}"
    stamp = cap / "scene_hash.txt"
    if stamp.exists() and stamp.read_text().strip() == scene.meta["hash"]:
        print(f"reusing renders in {cap}")
        return scene, cap, 0.0
    mission = plan_survey(load_area(scene.area_geojson()), load_camera("mini4pro"), PlanSettings(altitude_m=70))
    all_shots = shots_from_mission(mission)
    shots = central_shots(all_shots, scene.frame, args.images)
    print(f"plan: {len(all_shots)} captures, rendering {len(shots)} at {args.width} px wide")
    t0 = time.perf_counter()
    simulate_captures(mission, scene, shots, cap, CaptureOptions(width_px=args.width, truth_maps=False,
                                                                  workers=args.workers))
    stamp.write_text(scene.meta["hash"] + "\n")
    return scene, cap, time.perf_counter() - t0


def main(argv: list[str] | None = None) -> int:
    """Render (or reuse), probe, print the table and write ``result-<seed>.json`` into ``--work``."""
    from ofs_mission.sitl.capture.sfm_probe import ProbeOptions, probe_captures

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, default=3)
    ap.add_argument("--images", type=int, default=142)
    ap.add_argument("--width", type=int, default=640)
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--no-mapping", action="store_true", help="Only the truth-pose triangulation score.")
    ap.add_argument("--work", type=Path, default=Path("/tmp/ofs-eval-scene-sfm"))
    args = ap.parse_args(argv)
    args.work.mkdir(parents=True, exist_ok=True)
    scene, cap, render_s = render(args, args.work)
    res = probe_captures(cap, scene, args.work / f"sfm-{args.seed}", ProbeOptions(mapping=not args.no_mapping))
    res.timings_s["render"] = round(render_s, 1)
    doc = {"seed": args.seed, "images": args.images, "width": args.width, "scene_hash": scene.meta["hash"],
           **res.to_dict()}
    (args.work / f"result-{args.seed}.json").write_text(json.dumps(doc, indent=1) + "\n")
    print(f"{'measure':<40} {'value':>10} {'target':>10}")
    rows = [("registered in the largest model", res.registered_fraction, "≥ 0.95"),
            ("median centre error after Sim(3) [m]", res.centre_error_median_m, "≤ 0.3"),
            ("p95 centre error [m]", res.centre_error_p95_m, ""),
            ("truth-pose points > 1 m from the mesh", res.truth_outlier_fraction, "≤ 0.05"),
            ("  of those over the scene square", res.truth_outlier_fraction_inside, ""),
            ("  of those seen in ≥ 3 images", res.truth_outlier_fraction_track3, ""),
            ("truth-pose points", res.truth_points, ""),
            ("  over the square", res.truth_points_inside, ""), ("median keypoints / image", res.keypoints_median, ""),
            ("verified pairs", res.verified_pairs, "")]
    for name, value, target in rows:
        print(f"{name:<40} {value:10.3f} {target:>10}" if isinstance(value, float)
              else f"{name:<40} {value:10d} {target:>10}")
    print(f"models (registered images): {res.models}")
    print(f"outlier share by closest material: {res.outliers_by_material}")
    print(f"timings [s]: {res.timings_s}")
    ok = (res.registered_fraction >= TARGETS["registered_fraction"]
          and res.centre_error_median_m <= TARGETS["centre_error_median_m"]
          and res.truth_outlier_fraction <= TARGETS["truth_outlier_fraction"])
    print("targets met" if ok else "targets NOT met")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
