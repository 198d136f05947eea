"""Reacquisition planner at scale: 10,000 regions and ~1,000 candidate strips, stage by stage.

Target (issue 6): the whole plan in ≤ 10 s on the project machine (2 shared cores). The script prints
a table of stage times, counts, and the total as a fraction of the 10 s budget; run it with

    .venv/bin/python benchmarks/bench_reacq.py [--regions 10000] [--grid 7 6] [--max-images 2500]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from ofs_mission.geo.camera import load_camera
from ofs_mission.reacq.config import ReacqConfig, ReacqLimits
from ofs_mission.reacq.plan import prepare, select
from ofs_mission.reacq.synthetic import DEMO_ORIGIN, Box, box_world_samples, survey_captures
from ofs_mission.reacq.targets import Region, TargetSet, vec3
from ofs_mission.settings import PlanSettings

BUDGET_S = 10.0


def city(nx: int, ny: int, pitch_m: float, rng: np.random.Generator) -> list[Box]:
    """``nx × ny`` buildings, 20–30 m wide, 12–40 m high, on a ``pitch_m`` raster."""
    boxes = []
    for i in range(nx):
        for j in range(ny):
            cx, cy = (i - (nx - 1) / 2) * pitch_m, (j - (ny - 1) / 2) * pitch_m
            w, d, h = rng.uniform(20, 30), rng.uniform(20, 30), rng.uniform(12, 40)
            boxes.append(Box(cx - w / 2, cy - d / 2, cx + w / 2, cy + d / 2, h))
    return boxes


def regions(samples, n: int, rng: np.random.Generator, chunks: int = 1, radius_m: float = 1.0) -> TargetSet:
    """``n`` regions on walls and roofs (90 % walls) spread over ``chunks`` chunks, errors uniform."""
    walls = np.flatnonzero((np.abs(samples.normals[:, 2]) < 0.1) & (samples.points[:, 2] > 1.0))
    roofs = np.flatnonzero((samples.normals[:, 2] > 0.9) & (samples.points[:, 2] > 1.0))
    idx = np.concatenate([rng.choice(walls, int(0.9 * n), replace=False), rng.choice(roofs, n - int(0.9 * n))])
    err = rng.uniform(0.2, 1.0, n)
    regs = tuple(Region(id=int(k), chunk=int(k % chunks), enu_m=vec3(samples.points[i]),
                        normal=vec3(samples.normals[i]), radius_m=radius_m, error=float(e))
                 for k, (i, e) in enumerate(zip(idx, err, strict=True)))
    return TargetSet(origin=DEMO_ORIGIN, regions=regs)


def main() -> None:
    """Build the scene, then time each planner stage."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--regions", type=int, default=10000)
    ap.add_argument("--grid", type=int, nargs=2, default=(7, 6), metavar=("NX", "NY"), help="buildings")
    ap.add_argument("--samples-per-target", type=int, default=1)
    ap.add_argument("--radius-m", type=float, default=1.0,
                    help="region radius; above the 3 m sample spacing, targets get extra surface samples")
    ap.add_argument("--max-images", type=int, default=2500, help="image budget (the CLI default is 150)")
    args = ap.parse_args()
    rng = np.random.default_rng(1)
    camera = load_camera("mini4pro")
    pitch = 90.0
    boxes = city(*args.grid, pitch, rng)
    half = max(args.grid) * pitch / 2 + 20
    surface = box_world_samples(boxes, half, 3.0)
    captures = survey_captures(DEMO_ORIGIN, half, camera, PlanSettings(altitude_m=90, directions=("nadir",),
                                                                       front_overlap=0.7, side_overlap=0.6))
    targets = regions(surface, args.regions, rng, radius_m=args.radius_m)
    cfg = ReacqConfig(samples_per_target=args.samples_per_target, occlusion="splat")
    limits = ReacqLimits(n_targets=args.regions, max_images=args.max_images, max_path_m=1e6, max_time_s=1e6)
    print(f"scene: {len(boxes)} buildings, {len(surface.points):,} surface samples, "
          f"{len(captures.records):,} initial captures, {len(targets.regions):,} regions")
    from ofs_mission.reacq.ordering import order_rows
    from ofs_mission.reacq.surface import splat_occluder

    times = {}
    t = time.perf_counter()
    occ = splat_occluder(surface)
    times["occluder (splat BVH)"] = time.perf_counter() - t
    t = time.perf_counter()
    state = prepare(targets, captures, surface, camera, limits, cfg, occ, interval_mode=True)
    times["merge, group, candidates, view tables"] = time.perf_counter() - t
    t = time.perf_counter()
    select(state, limits, cfg)
    times["coverage + support greedy"] = time.perf_counter() - t
    t = time.perf_counter()
    order = order_rows(state.selection.all_rows(), np.zeros(2), initial=state.selection.tour)
    times["TSP order (elkai)"] = time.perf_counter() - t
    n_strips = sum(len(f.rows) for f in state.families)
    total = sum(times.values())
    print(f"targets {len(state.target_ids):,} · tasks {len(state.tasks)} · families {len(state.families)} · "
          f"candidate strips {n_strips:,} · accepted packages {len(state.selection.log)} · "
          f"selected strips {len(order)} · images {state.selection.images:,}")
    print(f"{'stage':42s} {'s':>7s} {'share':>6s}")
    for k, v in times.items():
        print(f"{k:42s} {v:7.2f} {v / total:6.1%}")
    print(f"{'total':42s} {total:7.2f}  = {total / BUDGET_S:.2f} × the {BUDGET_S:.0f} s budget")


if __name__ == "__main__":
    main()
