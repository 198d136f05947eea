"""Held-out quality of ``ofs recon splat`` on a seeded synthetic block (issue 13 item 3).

A seeded 200×200 m block (max height 60 m), nadir + N/E/S/W at 60 m, the ``--images`` captures nearest the
centre rendered at the training size (auto-exposure and white-balance jitter as the simulator does), every
8th held out; initialised from ``--geometry DIR`` (an ``ofs recon geometry`` output) or, without it, from
the scene's surface samples and true poses. Each row is one ``ofs recon splat`` process (so its peak RSS is
its own): colour compact vs sh3, exposure compensation on vs off, per ``--iterations`` value. Runs resume
from their checkpoints in ``--work``. Targets: held-out corrected PSNR ≥ 24 dB within 45 min on 2 cores;
exposure compensation ≥ +1 dB over none on jittered captures (held-out raw and corrected PSNR, both reported);
compact ≤ 0.55× the SH3 memory with ≤ 0.3 dB loss.

    nice -n 10 .venv/bin/python benchmarks/eval_splat.py [--images 142] [--iterations 3000,7000] [--work DIR]
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path


def prepare(args: argparse.Namespace, work: Path) -> tuple[Path, Path]:
    """Scene dir and capture dir (rendered now, or reused when the scene hash matches)."""
    from ofs_mission.geo.area import load_area
    from ofs_mission.geo.camera import load_camera
    from ofs_mission.settings import PlanSettings
    from ofs_mission.sitl.capture.shots import central_shots, shots_from_mission
    from ofs_mission.sitl.capture.simulate import CaptureOptions, simulate_captures
    from ofs_mission.sitl.scene.io import write_scene
    from ofs_mission.sitl.scene.world import generate_scene
    from ofs_mission.survey import plan_survey

    scene = generate_scene(args.seed, (200.0, 200.0), "block", max_height_m=60.0)
    scene_dir, cap = work / f"scene-{args.seed}", work / f"captures-{args.seed}-{args.images}-{args.width}"
    stamp = cap / "scene_hash.txt"
    if stamp.exists() and stamp.read_text().strip() == scene.meta["hash"]:
        return scene_dir, cap
    write_scene(scene, scene_dir, sample_spacing_m=args.sample_spacing, preview=False)
    mission = plan_survey(load_area(scene.area_geojson()), load_camera("mini4pro"), PlanSettings(altitude_m=60))
    shots = central_shots(shots_from_mission(mission), scene.frame, args.images)
    simulate_captures(mission, scene, shots, cap, CaptureOptions(width_px=args.width, truth_maps=False))
    stamp.write_text(scene.meta["hash"] + "\n")
    return scene_dir, cap


def run(geometry: Path, cap: Path, out: Path, iterations: int, color: str, exposure: bool, size: str) -> dict:
    """One ``ofs recon splat`` process; returns its splat.json and wall seconds."""
    cmd = [sys.executable, "-m", "ofs_mission.cli", "recon", "splat", str(geometry), "--captures", str(cap),
           "-o", str(out), "--iterations", str(iterations), "--color", color, "--resolution", size,
           "--device", "cpu", "--exposure" if exposure else "--no-exposure"]
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
    doc = json.loads((out / "splat.json").read_text())
    doc["wall_s"] = time.perf_counter() - t0
    return doc


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, default=3)
    ap.add_argument("--images", type=int, default=142)
    ap.add_argument("--width", type=int, default=320)
    ap.add_argument("--resolution", default="320x240")
    ap.add_argument("--iterations", default="3000,7000")
    ap.add_argument("--sample-spacing", type=float, default=1.0)
    ap.add_argument("--geometry", type=Path, default=None)
    ap.add_argument("--configs", default="compact+exp,sh3+exp,compact-exp")
    ap.add_argument("--work", type=Path, default=Path("out/eval_splat"))
    args = ap.parse_args()
    args.work.mkdir(parents=True, exist_ok=True)
    scene_dir, cap = prepare(args, args.work)
    geometry = args.geometry or scene_dir
    print("| iterations | colour | exposure | held-out PSNR raw | corrected | train s | Gaussians | "
          "params/G | state MiB | peak RSS MiB | PLY MiB |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    rows = []
    for it in (int(v) for v in args.iterations.split(",")):
        for cfg in args.configs.split(","):
            color, exposure = cfg.replace("+exp", "").replace("-exp", ""), cfg.endswith("+exp")
            out = args.work / f"run-{args.seed}-{args.images}-{args.resolution}-{it}-{cfg}"
            doc = run(geometry, cap, out, it, color, exposure, args.resolution)
            s = doc["summary"]
            rows.append({"iterations": it, "config": cfg, **s, "seconds": doc["seconds"], "gaussians": doc["gaussians"],
                         "memory": doc["memory"], "ply": doc["scene_ply_bytes"]})
            print(f"| {it} | {color} | {'on' if exposure else 'off'} | {s['heldout_psnr_raw_db']} | "
                  f"{s['heldout_psnr_corrected_db']} | {doc['seconds']['train']:.0f} | {doc['gaussians']:,} | "
                  f"{doc['parameters_per_gaussian']} | {doc['memory']['state_bytes'] / 2**20:.1f} | "
                  f"{doc['memory']['peak_rss_bytes'] / 2**20:.0f} | {doc['scene_ply_bytes'] / 2**20:.1f} |", flush=True)
    (args.work / f"result-{args.seed}-{args.images}.json").write_text(json.dumps(rows, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
