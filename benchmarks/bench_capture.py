"""Capture-simulator throughput: images/s for a planned mission over a 200×200 m block.

Target (issue 5): ≥ 10 images/s at 640×480 with shadows on 2 cores. Each row renders the first
``--images`` captures of the same mission through ``simulate_captures`` (render, develop, JPEG,
write, optional truth maps). ``cast share`` is the part of the wall time that open3d alone would
need for the primary and (full-size) shadow batches; ``CPU ms/img`` is process + worker CPU time
per image. The 2-worker row includes spawning two render processes (seconds): only long runs gain.
Last run (2 cores, quiet): 640×480 shadows 16.5–17.2 img/s, + truth maps 14.5–14.8, no shadows
19–21; before the BLAS-free ray set-up, parked shadow rays and the writer thread: 10.1, 8.1–8.6, 13.6.

    .venv/bin/python benchmarks/bench_capture.py [--images 60] [--quick]
"""

from __future__ import annotations

import argparse
import os
import resource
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


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark table."""
    from ofs_mission.sitl.capture.shots import shots_from_mission
    from ofs_mission.sitl.capture.simulate import CaptureOptions, simulate_captures
    from ofs_mission.sitl.render.raycast import Lighting
    from ofs_mission.sitl.scene.world import generate_scene

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--images", type=int, default=60)
    ap.add_argument("--quick", action="store_true", help="Only the 640×480 shadows row (one worker).")
    args = ap.parse_args(argv)
    scene = generate_scene(1, (200.0, 200.0), "block", max_height_m=60.0)
    mission = _mission(scene)
    all_shots = shots_from_mission(mission)
    shots = all_shots[len(all_shots) // 3:][: args.images]  # skip lead-in photos outside the block
    rows = [(640, True, False, 1)]
    if not args.quick:
        rows += [(640, False, False, 1), (640, True, True, 1), (320, True, False, 1), (320, True, True, 1),
                 (640, True, False, 2)]
    cores = len(os.sched_getaffinity(0))
    print(f"capture benchmark: {len(shots)} images per row, {cores} CPU cores visible, "
          f"load average {os.getloadavg()[0]:.2f}, scene {scene.meta['triangle_count']} triangles")
    cast_s = {w: _cast_only(scene, w, shots[:10], mission) for w in {r[0] for r in rows}}
    for w, (prim, shad) in sorted(cast_s.items()):
        print(f"open3d alone at {w} px wide: primary {1000 * prim:.0f} ms + full shadow batch {1000 * shad:.0f} ms"
              f" → ceiling {1 / (prim + shad):.1f} img/s with shadows, {1 / prim:.1f} without")
    print(f"{'size':>8} {'shadows':>7} {'truth':>5} {'workers':>7} {'img/s':>7} {'CPU ms/img':>10} {'cast share':>10}")
    for width, shadows, truth, workers in rows:
        opts = CaptureOptions(width_px=width, truth_maps=truth, workers=workers,
                              lighting=replace(Lighting(), shadows=shadows))
        with tempfile.TemporaryDirectory() as tmp:
            cpu0, t0 = _cpu_s(), time.perf_counter()
            simulate_captures(mission, scene, shots, Path(tmp), opts)
            wall, cpu = time.perf_counter() - t0, _cpu_s() - cpu0
        rate = len(shots) / wall
        prim, shad = cast_s[width]
        share = (prim + (shad if shadows else 0.0)) * rate / max(workers, 1)
        print(f"{width}x{width * 3 // 4:<4} {str(shadows):>7} {str(truth):>5} {workers:>7} {rate:7.1f} "
              f"{1000 * cpu / len(shots):10.0f} {share:10.0%}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
