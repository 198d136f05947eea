"""Closed-loop evaluation, reacquisition missions: the planner for every target method, and the two strip
baselines at the same image budget around the same targets.

* planner: ``ofs_mission.reacq.plan.plan_reacquisition`` with the same limits for every target method;
* five-direction local scan: local nadir + four-oblique grids around the reference method's targets,
  middle rows of every task first (tasks by decreasing error), then outward, until the reference plan's
  image count (``benchmarks/eval_reacq.five_direction_rows``);
* nearest-view: per target by decreasing error, the candidate strip with the nearest photo that sees it
  (ray cast against the scene mesh), until the same count (``benchmarks/eval_reacq.nearest_view_rows``).

Both baselines are built into missions exactly like the planner's (TSP order, sorties, the same camera).
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))  # eval_reacq beside this script

STRIP_METHODS = ("five-direction", "nearest-view")


def surface_in_frame(scene_dir: Path, captures_dir: Path):  # type: ignore[no-untyped-def]
    """The scene's surface samples (points + normals) in the captures' ENU frame, as ``SurfaceSamples``."""
    from ofs_mission.captures import load_captures
    from ofs_mission.reacq.surface import SurfaceSamples
    from ofs_mission.recon.geometry.evaluate import to_frame
    from ofs_mission.sitl.scene.io import load_scene

    scene = load_scene(scene_dir)
    with np.load(Path(scene_dir) / "surface_samples.npz") as z:
        pts, nrm = np.asarray(z["points"], float), np.asarray(z["normals"], float)
    return SurfaceSamples(to_frame(pts, scene.frame, load_captures(captures_dir).frame()), nrm)


def limits_of(s) -> Any:  # type: ignore[no-untyped-def]
    """The operator limits every method plans under."""
    from ofs_mission.reacq.config import ReacqLimits

    return ReacqLimits(n_targets=s.n_targets, max_images=s.max_images, max_path_m=s.max_path_m,
                       max_time_s=s.max_time_s)


def plan_targets(targets_path: Path, captures_dir: Path, surface, camera, limits) -> tuple[Any, dict]:  # type: ignore[no-untyped-def]
    """The planner's mission and report for one targets file."""
    from ofs_mission.captures import load_captures
    from ofs_mission.reacq.plan import plan_reacquisition
    from ofs_mission.reacq.targets import load_targets

    return plan_reacquisition(load_targets(targets_path), load_captures(captures_dir), surface, camera, limits)


def strip_missions(targets_path: Path, captures_dir: Path, surface, camera, limits, budget: int,  # type: ignore[no-untyped-def]
                   mesh, methods: tuple[str, ...] = STRIP_METHODS) -> dict[str, tuple[Any, list[str]]]:
    """{method: (mission, target ids)} of the strip baselines at ``budget`` images around the same targets.

    ``mesh`` has ``free(origins, targets)`` in the captures' frame (``eval_loop_truth.MeshRays``)."""
    from eval_reacq import five_direction_rows, nearest_view_rows

    from ofs_mission.captures import load_captures
    from ofs_mission.mission import Home
    from ofs_mission.reacq.build import build_reacq_mission
    from ofs_mission.reacq.config import ReacqConfig
    from ofs_mission.reacq.ordering import order_rows
    from ofs_mission.reacq.plan import prepare
    from ofs_mission.reacq.surface import splat_occluder
    from ofs_mission.reacq.targets import load_targets
    from ofs_mission.settings import PlanSettings
    from ofs_mission.survey import capture_mode_for

    targets = load_targets(targets_path)
    cfg = ReacqConfig()
    interval = capture_mode_for(camera, PlanSettings()) == "interval"
    five = prepare(targets, load_captures(captures_dir), surface, camera, limits, cfg, splat_occluder(surface),
                   interval, five_only=True)
    rows = {}
    if "five-direction" in methods:
        rows["five-direction"] = five_direction_rows(five, budget)
    if "nearest-view" in methods:
        rows["nearest-view"] = nearest_view_rows(five, budget, camera, mesh)
    o = targets.origin
    home = Home(lat_deg=o.lat_deg, lon_deg=o.lon_deg, alt_amsl_m=o.alt_m)
    out = {}
    for name, picked in rows.items():
        if not picked:
            continue
        mission = build_reacq_mission(order_rows(picked, np.zeros(2)), o.frame(), home, camera, cfg, interval,
                                      five.targets["pos"][:, :2])
        out[name] = (mission, [str(t) for t in five.target_ids])
    return out


def mission_numbers(mission) -> dict[str, float]:  # type: ignore[no-untyped-def]
    """Images, strips, path and flight time of a mission."""
    s = mission.summary
    return {"images": int(s.image_count), "strips": len(mission.legs), "path_m": round(float(s.path_length_m), 1),
            "flight_time_s": round(float(s.flight_time_s), 1)}
