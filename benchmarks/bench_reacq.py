"""Reacquisition planner at scale: 10,000 regions on 42 buildings, stage by stage.

Target (issue 11, carried from milestone 1): the whole plan in ≤ 5 s on the project machine (2 cores).
The script prints wall-clock and process CPU seconds per stage (on a shared, loaded machine the CPU
time is the steadier number; it also counts open3d's worker threads) and the total as a fraction of
the budget. The paper's candidate sets give ~600 candidate strips here; ``--extra-families`` adds the
optional normal-facing and gap families (~1,000 strips, the milestone-1 workload).

    .venv/bin/python benchmarks/bench_reacq.py [--regions 10000] [--grid 7 6] [--max-images 2500] [--extra-families]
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

BUDGET_S = 5.0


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
    ap.add_argument("--extra-families", action="store_true", help="add the optional (non-paper) families")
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
    cfg = ReacqConfig(samples_per_target=args.samples_per_target, occlusion="splat",
                      extra_families=args.extra_families)
    limits = ReacqLimits(n_targets=args.regions, max_images=args.max_images, max_path_m=1e6, max_time_s=1e6)
    print(f"scene: {len(boxes)} buildings, {len(surface.points):,} surface samples, "
          f"{len(captures.records):,} initial captures, {len(targets.regions):,} regions")
    from ofs_mission.reacq.ordering import order_rows
    from ofs_mission.reacq.surface import splat_occluder

    times: dict[str, tuple[float, float]] = {}

    def timed(name: str, fn):  # type: ignore[no-untyped-def]
        w, c = time.perf_counter(), time.process_time()
        out = fn()
        times[name] = (time.perf_counter() - w, time.process_time() - c)
        return out

    occ = timed("occluder (splat BVH)", lambda: splat_occluder(surface))
    state = timed("merge, group, candidates, view tables",
                  lambda: prepare(targets, captures, surface, camera, limits, cfg, occ, interval_mode=True))
    timed("coverage + support greedy", lambda: select(state, limits, cfg))
    order = timed("TSP order (elkai)",
                  lambda: order_rows(state.selection.all_rows(), np.zeros(2), initial=state.selection.tour))
    n_strips = sum(len(f.rows) for f in state.families)
    wall, cpu = (sum(t[k] for t in times.values()) for k in (0, 1))
    print(f"targets {len(state.target_ids):,} · tasks {len(state.tasks)} · families {len(state.families)} · "
          f"candidate strips {n_strips:,} · accepted packages {len(state.selection.log)} · "
          f"selected strips {len(order)} · images {state.selection.images:,}")
    print(f"{'stage':42s} {'wall s':>7s} {'cpu s':>7s} {'share':>6s}")
    for k, (w, c) in times.items():
        print(f"{k:42s} {w:7.2f} {c:7.2f} {c / cpu:6.1%}")
    print(f"{'total':42s} {wall:7.2f} {cpu:7.2f}  = {wall / BUDGET_S:.2f} (wall) / {cpu / BUDGET_S:.2f} (cpu) × the "
          f"{BUDGET_S:.0f} s budget")


if __name__ == "__main__":
    main()
