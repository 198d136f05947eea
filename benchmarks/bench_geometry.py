"""Speed and memory of ``ofs recon geometry`` (COLMAP backend, CPU) against image count.

Targets (issue 12, 2 cores, 640×480): 150 images ≤ 60 s, 700 images ≤ 6 min end to end, wall time
linear in the image count (cost per image at ~150, ~400, ~700), peak memory ≤ 4 GB at 700 images.
Anchors: the paper's geometry stage, 304 s for 1,115 images on an RTX 4090; the reference route here,
1–2 min for 142 images and ~15 min for 706. Surveys are seeded 200×200 m blocks planned over a central
square (nadir + 4 obliques at 60 m), rendered once and cached in $OFS_BENCH_CACHE (default: the temp dir). Each row
runs in a fresh process (peak RSS = that process). The machine is shared: quote CPU-s next to wall-s.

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
import json, resource, sys, time
from ofs_mission.recon.geometry.options import GeometryOptions
from ofs_mission.recon.geometry.pipeline import run_geometry
t = time.perf_counter()
doc = run_geometry(sys.argv[1], sys.argv[2], GeometryOptions(chunk_images=int(sys.argv[3])),
                   force=True).doc
u = resource.getrusage(resource.RUSAGE_SELF)
print(json.dumps({"wall_s": time.perf_counter() - t, "cpu_s": u.ru_utime + u.ru_stime,
                  "peak_mb": u.ru_maxrss / 1024, "images": doc["image_count"], "registered": doc["registered"],
                  "points": doc["points"]["count"], "pairs": doc["pairs"], "chunks": len(doc["chunks"]),
                  "stages": doc["timings_s"]}))
"""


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
    print("| images | chunks | pairs | wall s | CPU s | wall s / image | CPU s / image | peak MB | registered "
          "| points |\n|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['images']} | {r['chunks']} | {r['pairs']} | {r['wall_s']:.0f} | {r['cpu_s']:.0f} | "
              f"{r['wall_s'] / r['images']:.3f} | {r['cpu_s'] / r['images']:.2f} | {r['peak_mb']:.0f} | "
              f"{r['registered']} | {r['points']} |")
    for r in rows:
        stages = ", ".join(f"{k} {v:.0f}" for k, v in r["stages"].items())
        print(f"{r['images']} images, stage wall s: {stages}")


if __name__ == "__main__":
    main()
