"""Seeded synthetic surveys for the geometry benchmarks, cached on disk (each step skipped when done).

A survey is: ``ofs sim scene`` (seed, preset, size) → a plan over a central square of ``area_m``
(nadir + 4 obliques, 60 m, default overlaps) → ``ofs sim capture`` at ``width`` px with 1.5 m GNSS.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

CACHE = Path(os.environ.get("OFS_BENCH_CACHE", Path(tempfile.gettempdir()) / "ofs-bench")) / "geometry"


def survey(seed: int, preset: str, size_m: float, area_m: float, width: int, altitude_m: float = 60.0,
           cache: Path = CACHE) -> tuple[Path, Path]:
    """(scene dir, capture dir) of one seeded survey, rendered once."""
    from ofs_mission.sitl.capture.shots import shots_from_mission
    from ofs_mission.sitl.capture.simulate import CaptureOptions, simulate_captures
    from ofs_mission.sitl.scene.io import load_scene, write_scene
    from ofs_mission.sitl.scene.world import generate_scene

    root = cache / f"{preset}-s{seed}-{size_m:g}m"
    scene_dir = root / "scene"
    if not (scene_dir / "scene.json").exists():
        write_scene(generate_scene(seed, (size_m, size_m), preset, max_height_m=40.0), scene_dir,
                    sample_spacing_m=1.0, preview=False)
    cap = root / f"cap-a{area_m:g}-w{width}-h{altitude_m:g}"
    if not (cap / "captures.json").exists():
        scene = load_scene(scene_dir)
        mission = central_survey(scene, area_m, altitude_m)
        simulate_captures(mission, scene, shots_from_mission(mission), cap,
                          CaptureOptions(width_px=width, truth_maps=False, seed=seed))
    return scene_dir, cap


def central_survey(scene, area_m: float, altitude_m: float = 60.0):  # type: ignore[no-untyped-def]
    """The Mini 4 Pro survey (nadir + 4 obliques) planned over the scene's central ``area_m`` square."""
    import numpy as np

    from ofs_mission.geo.area import load_area
    from ofs_mission.geo.camera import load_camera
    from ofs_mission.settings import PlanSettings
    from ofs_mission.survey import plan_survey

    area = scene.area_geojson()
    x0, y0, x1, y1 = scene.extent_m
    cx, cy, h = (x0 + x1) / 2, (y0 + y1) / 2, area_m / 2
    ring = np.array([[cx - h, cy - h], [cx + h, cy - h], [cx + h, cy + h], [cx - h, cy + h], [cx - h, cy - h]])
    area["geometry"]["coordinates"] = [[[float(a), float(b)] for a, b in scene.frame.to_wgs84_array(ring)]]
    return plan_survey(load_area(area), load_camera("mini4pro"), PlanSettings(altitude_m=altitude_m))
