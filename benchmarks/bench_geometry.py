"""Speed and memory of ``ofs recon geometry`` (COLMAP backend, CPU) against image count.

Targets (issue 12, 2 cores, 640×480): 150 images ≤ 60 s, 700 images ≤ 6 min end to end, wall time
linear in the image count (cost per image at ~150, ~400, ~700), peak memory ≤ 4 GB at 700 images.
Anchors: the paper's geometry stage, 304 s for 1,115 images on an RTX 4090; the reference route here,
1–2 min for 142 images and ~15 min for 706. Surveys are seeded 200×200 m blocks planned over a central
square (nadir + 4 obliques at 60 m), rendered once and cached in $OFS_BENCH_CACHE (default: the temp dir). Each row
runs in a fresh process (peak RSS = that process). The machine is shared: quote CPU-s next to wall-s;
the second table gives each stage's CPU-s (geometry.json ``cpu_s``) and the load average is printed.

Measured 2026-12-15 (load average 8–19, so CPU-s only): chunks + merge on the same matched database,
old → new code side by side: 384 images 147 → 75 CPU-s, 668 images 303 → 194 CPU-s (4 × 250 → 4 × 217
images per chunk, BA stopping at a 1e-4 relative cost decrease); 152 images end to end 79 CPU-s
(features 0.29, matching 0.14, chunk 0.08 CPU-s per image). Whole route ≈ 0.52 / 0.62 / 0.72 CPU-s per
image at 152 / 384 / 668 (was ≈ 0.55 / 0.81 / 0.88). This script at load 3.6–8.8, 11:45–12:02: 152 images
79 CPU-s (0.52 / image), 384: 208 (0.54), 668: 398 (0.60; wall 422 s at that load; the quiet run before
the changes: 481 CPU-s, 386 s). Idle machine (load 0.3–1.8, 12:08–12:17): 152 images 39 s wall / 70 CPU-s,
384: 122 / 204, 668: 243 / 394 (0.26 / 0.32 / 0.36 wall s per image). README "Geometry between flights" has the tables.

    nice -n 10 .venv/bin/python benchmarks/bench_geometry.py [--areas 40,130,200] [--width 640]
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

RUN = r"""
import json, os, resource, sys, time
from ofs_mission.recon.geometry.options import GeometryOptions
from ofs_mission.recon.geometry.pipeline import run_geometry
t, load0 = time.perf_counter(), os.getloadavg()[0]
doc = run_geometry(sys.argv[1], sys.argv[2], GeometryOptions(chunk_images=int(sys.argv[3])),
                   force=True).doc
u = resource.getrusage(resource.RUSAGE_SELF)
print(json.dumps({"wall_s": time.perf_counter() - t, "cpu_s": u.ru_utime + u.ru_stime,
                  "peak_mb": u.ru_maxrss / 1024, "images": doc["image_count"], "registered": doc["registered"],
                  "points": doc["points"]["count"], "pairs": doc["pairs"], "chunks": len(doc["chunks"]),
                  "chunk_images": sum(len(c["images"]) for c in doc["chunks"]),
                  "ba_rounds": [c["stats"].get("ba_rounds") for c in doc["chunks"]],
                  "stages": doc["timings_s"], "stages_cpu": doc["cpu_s"],
                  "load": [round(load0, 1), round(os.getloadavg()[0], 1)]}))
"""
STAGES = ("features", "matching", "chunks", "merge", "write")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--areas", default="40,130,200", help="central planning squares [m] (~150, ~400, ~700 images)")
    ap.add_argument("--width", type=int, default=640)
    ap.add_argument("--chunk-images", type=int, default=250)
    ap.add_argument("--seed", type=int, default=3)
    args = ap.parse_args()
    from geometry_data import CACHE, survey

    rows = []
    for area in [float(a) for a in args.areas.split(",")]:
        _, cap = survey(args.seed, "block", 200.0, area, args.width)
        out = CACHE / "bench-out" / f"{cap.name}-c{args.chunk_images}"
        done = subprocess.run([sys.executable, "-c", RUN, str(cap), str(out), str(args.chunk_images)],
                              check=True, capture_output=True, text=True)
        rows.append(json.loads(done.stdout.strip().splitlines()[-1]))
        print(json.dumps(rows[-1]), file=sys.stderr)
    print("| images | chunks (images solved) | pairs | wall s | CPU s | wall s / image | CPU s / image | peak MB "
          "| registered | points | load avg |\n|---|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['images']} | {r['chunks']} ({r['chunk_images']}) | {r['pairs']:,} | {r['wall_s']:.0f} | "
              f"{r['cpu_s']:.0f} | {r['wall_s'] / r['images']:.2f} | {r['cpu_s'] / r['images']:.2f} | "
              f"{r['peak_mb']:.0f} | {r['registered']} | {r['points']:,} | {r['load'][0]}–{r['load'][1]} |")
    header = " | ".join(f"{s} CPU s (/ image)" for s in STAGES)
    print(f"\n| images | {header} |\n" + "|---" * (len(STAGES) + 1) + "|")
    for r in rows:
        cells = [f"{r['stages_cpu'].get(s, 0):.0f} ({r['stages_cpu'].get(s, 0) / r['images']:.3f})" for s in STAGES]
        print(f"| {r['images']} | " + " | ".join(cells) + " |")
    for r in rows:
        stages = ", ".join(f"{k} {v:.0f}" for k, v in r["stages"].items())
        print(f"{r['images']} images, stage wall s: {stages}; BA rounds per chunk {r['ba_rounds']}")

if __name__ == "__main__":
    main()
