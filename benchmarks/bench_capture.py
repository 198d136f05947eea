"""Capture-simulator throughput: images/s for a planned mission over a 200×200 m block.

Targets (issue 11 item 5): ≥ 20 images/s at 640×480 with shadows on 2 cores, and 2 workers faster
than 1. Each row renders the first ``--images`` captures of the same mission through
``simulate_captures`` (render, develop, JPEG, write, optional truth maps) in a *fresh* interpreter,
as ``ofs sim capture`` would run (so a worker pool starts as it does for a user: forked when the
process has rendered nothing yet). ``CPU ms/img`` is process + worker CPU time per image and
``2-core CPU bound`` the rate two idle cores would reach at that CPU cost (the machine is shared,
so wall-clock img/s swings with the load; compare rows of one run). ``--compare DIR`` runs every
row also against another checkout (``DIR/ofs_mission`` importable, e.g. ``git archive HEAD``
unpacked with the package-dir layout rebuilt), alternating, and prints the ratios.
Last runs (2 cores, load average 14–20 from other jobs, so wall-clock rates mean little; 60 images,
``--quick --compare`` against the previous commit 3fd1611, two runs alternating): 1 worker 101–102 vs
109–110 CPU ms/img (0.93×), 2 workers 104–105 vs 116–118 (0.88–0.90×), i.e. 2-core CPU bound 19.1–19.8
img/s vs 17.0–18.3; wall clock 1.11–1.21× the previous commit's, 2 workers 3.5–3.8 img/s vs 1 worker
2.5–3.1. Where it went: the noise evaluates its live octaves block-wise in a SIMD loop and the shading
kernels skip Python's zero-division checks (noise + shading 0.79–0.84× in an alternating A/B of the
kernels alone), open3d loads without its plotly/dash viewer (−0.4 CPU-s per process start) and numba's
first-call registries load before the workers fork (−0.3 CPU-s per worker). open3d's casts are ~55 % of
a single-threaded render's CPU (primary 33 ms, shadow 15 ms, mirror rays ~5 ms per 640×480 image).

    .venv/bin/python benchmarks/bench_capture.py [--images 60] [--quick] [--compare DIR]
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path


def _cpu_s() -> float:
    own = resource.getrusage(resource.RUSAGE_SELF)
    kids = resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + kids.ru_utime + kids.ru_stime


def _mission(scene):  # type: ignore[no-untyped-def]
    from ofs_mission.geo.area import load_area
    from ofs_mission.geo.camera import load_camera
    from ofs_mission.settings import PlanSettings
    from ofs_mission.survey import plan_survey

    return plan_survey(load_area(scene.area_geojson()), load_camera("mini4pro"), PlanSettings(altitude_m=70))


def _cast_only(scene, width: int, shots, mission) -> tuple[float, float]:  # type: ignore[no-untyped-def]
    """Seconds per image open3d alone spends on the primary batch and on a full-size shadow batch."""
    from ofs_mission.sitl.capture.simulate import _true_pose
    from ofs_mission.sitl.render.camera import PinholeCamera
    from ofs_mission.sitl.render.raycast import Renderer

    cam = PinholeCamera.from_profile(mission.camera, width_px=width)
    r = Renderer(scene.mesh, scene.textures)
    rc = cam.unit_rays_camera()
    primary = shadow = 0.0
    for shot in shots:
        pose = _true_pose(scene, shot)
        rays = r.primary_rays(rc, pose)  # element-wise: a BLAS matmul's spinning threads would slow the cast
        t0 = time.perf_counter()
        r.cast(rays)
        t1 = time.perf_counter()
        r.occluded(rays)
        primary, shadow = primary + t1 - t0, shadow + time.perf_counter() - t1
    return primary / len(shots), shadow / len(shots)


ROWS = [(640, True, False, 1), (640, True, False, 2), (640, False, False, 1), (640, True, True, 1),
        (320, True, False, 1), (320, True, True, 1)]


def _row(args: argparse.Namespace) -> dict:
    """One row in this (fresh) process: the first ``--images`` central-block captures through ``simulate_captures``."""
    from ofs_mission.sitl.capture.shots import shots_from_mission
    from ofs_mission.sitl.capture.simulate import CaptureOptions, simulate_captures
    from ofs_mission.sitl.render.raycast import Lighting
    from ofs_mission.sitl.scene.world import generate_scene

    width, shadows, truth, workers = (int(v) for v in args.row.split(","))
    scene = generate_scene(1, (200.0, 200.0), "block", max_height_m=60.0)
    mission = _mission(scene)
    all_shots = shots_from_mission(mission)
    shots = all_shots[len(all_shots) // 3:][: args.images]  # skip lead-in photos outside the block
    if args.ceiling:
        prim, shad = _cast_only(scene, width, shots[:10], mission)
        return {"primary_s": prim, "shadow_s": shad}
    opts = CaptureOptions(width_px=width, truth_maps=bool(truth), workers=workers,
                          lighting=replace(Lighting(), shadows=bool(shadows)))
    with tempfile.TemporaryDirectory() as tmp:
        cpu0, t0 = _cpu_s(), time.perf_counter()
        simulate_captures(mission, scene, shots, Path(tmp), opts)
        wall, cpu = time.perf_counter() - t0, _cpu_s() - cpu0
    return {"images": len(shots), "wall_s": wall, "cpu_s": cpu, "triangles": scene.meta["triangle_count"]}


def _run(row: str, images: int, pythonpath: str | None, ceiling: bool = False) -> dict:
    """Run one row in a fresh interpreter (as ``ofs sim capture`` would), against this tree or ``pythonpath``."""
    env = dict(os.environ)
    if pythonpath:
        env["PYTHONPATH"] = pythonpath
    cmd = [sys.executable, __file__, "--row", row, "--images", str(images)] + (["--ceiling"] if ceiling else [])
    out = subprocess.run(cmd, env=env, capture_output=True, text=True, check=True).stdout
    return json.loads(out.strip().splitlines()[-1])


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark table (each row in a fresh process; with ``--compare``, rows alternate between trees)."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--images", type=int, default=60)
    ap.add_argument("--quick", action="store_true", help="Only the 640×480 shadows rows (1 and 2 workers).")
    ap.add_argument("--compare", metavar="PYTHONPATH", help="Also run every row against another checkout "
                    "(a directory holding its ofs_mission package), alternating, and print the ratios.")
    ap.add_argument("--row", help=argparse.SUPPRESS)
    ap.add_argument("--ceiling", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.row:
        print(json.dumps(_row(args)))
        return 0
    rows = ROWS[:2] if args.quick else ROWS
    trees = [("this", None)] + ([("other", args.compare)] if args.compare else [])
    print(f"capture benchmark: {args.images} images per row, {len(os.sched_getaffinity(0))} CPU cores visible, "
          f"load average {os.getloadavg()[0]:.2f} at the start")
    for width in sorted({r[0] for r in rows}):
        c = _run(f"{width},1,0,1", args.images, None, ceiling=True)
        prim, shad = c["primary_s"], c["shadow_s"]
        print(f"open3d alone at {width} px wide: primary {1000 * prim:.0f} ms + full shadow batch {1000 * shad:.0f} ms"
              f" → ceiling {1 / (prim + shad):.1f} img/s with shadows, {1 / prim:.1f} without")
    print(f"{'tree':>5} {'size':>8} {'shadows':>7} {'truth':>5} {'workers':>7} {'img/s':>7} {'CPU ms/img':>10} "
          f"{'2-core CPU bound':>16}")
    results: dict[tuple, dict[str, dict]] = {}
    for width, shadows, truth, workers in rows:
        row = f"{width},{int(shadows)},{int(truth)},{workers}"
        for name, path in trees:
            r = _run(row, args.images, path)
            results.setdefault((width, shadows, truth, workers), {})[name] = r
            rate, cpu_ms = r["images"] / r["wall_s"], 1000 * r["cpu_s"] / r["images"]
            print(f"{name:>5} {width}x{width * 3 // 4:<4} {str(shadows):>7} {str(truth):>5} {workers:>7} {rate:7.1f} "
                  f"{cpu_ms:10.0f} {2000 / cpu_ms:16.1f}")
    if args.compare:
        print("ratios this / other (img/s; CPU per image):")
        for key, by in results.items():
            a, b = by["this"], by["other"]
            print(f"  {key}: {b['wall_s'] / a['wall_s']:.2f}× throughput, {a['cpu_s'] / b['cpu_s']:.2f}× CPU")
    print(f"load average {os.getloadavg()[0]:.2f} at the end")
    return 0


if __name__ == "__main__":
    sys.exit(main())
