"""Closed-loop evaluation, the synthetic world: settings, resumable stages, scene, survey, captures, geometry.

Every stage writes its outputs and then a stamp (``<stage>.done``, JSON); a rerun skips a stamped stage, so
a killed evaluation continues where it stopped. The library functions behind ``ofs sim scene``, ``ofs plan``,
``ofs sim capture``, ``ofs recon geometry`` and ``ofs recon register`` run in this process.
"""

from __future__ import annotations

import json
import shutil
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any

from ofs_mission.fileio import atomic_write_text


@dataclass(frozen=True, kw_only=True)
class LoopSettings:
    """One evaluation mode: scene size, survey, image sizes, GS iterations and the reacquisition limits."""

    size_m: float = 200.0
    max_height_m: float = 40.0
    altitude_m: float = 80.0
    front_overlap: float = 0.75
    side_overlap: float = 0.6
    capture_width_px: int = 640  # what SIFT sees (captures and reacquisition)
    splat_size: tuple[int, int] = (320, 240)  # GS training and every rendered evaluation view
    iterations: int = 3000
    max_gaussians: int = 300_000
    max_features: int = 2048
    n_targets: int = 24
    max_images: int = 150
    max_path_m: float = 2500.0
    max_time_s: float = 1500.0
    truth_buildings: int = 8  # buildings that get truth views (largest first)
    weak_fraction: float = 0.25  # the fixed weak-view subset: this share of the truth views, worst first
    scan_budgets: tuple[float, ...] = (1.0, 1.5, 2.0)  # five-direction scans at these × the reference's images
    camera: str = "mini4pro"

    def to_dict(self) -> dict[str, Any]:
        """JSON form (recorded with the results)."""
        return asdict(self)


FULL = LoopSettings()
QUICK = replace(FULL, size_m=80.0, max_height_m=20.0, altitude_m=60.0, front_overlap=0.7, side_overlap=0.5,
                capture_width_px=320, splat_size=(160, 120), iterations=200, max_gaussians=20_000,
                max_features=1024, max_images=40, max_path_m=1500.0, max_time_s=900.0, truth_buildings=6,
                scan_budgets=(1.0,))
SMALL = replace(QUICK, scan_budgets=FULL.scan_budgets)  # quick-size scenes, every preset and seed


class Stages:
    """Stamped stages under one directory: ``run(name, fn)`` calls ``fn()`` only when ``name.done`` is missing."""

    def __init__(self, root: Path, tick: Callable[[str], None] | None = None) -> None:
        self.root = Path(root)
        self.root.mkdir(parents=True, exist_ok=True)
        self.tick = tick or (lambda _name: None)

    def stamp(self, name: str) -> Path:
        """Where the stamp of ``name`` lives."""
        return self.root / f"{name.replace('/', '__')}.done"

    def done(self, name: str) -> bool:
        """Whether ``name`` completed in an earlier (or this) run."""
        return self.stamp(name).exists()

    def run(self, name: str, fn: Callable[[], dict[str, Any] | None],
            keep: Callable[[dict[str, Any]], bool] = lambda _record: True) -> dict[str, Any]:
        """The stamp's record of ``name``, running it first when it has none; leftovers of a crash are redone.

        A record ``keep`` refuses is returned but not stamped (the next run tries again)."""
        if self.done(name):
            return json.loads(self.stamp(name).read_text())
        self.tick(name)
        t0 = time.process_time()
        w0 = time.perf_counter()
        record = dict(fn() or {})
        record.setdefault("cpu_s", round(time.process_time() - t0, 2))
        record.setdefault("wall_s", round(time.perf_counter() - w0, 2))
        if keep(record):
            atomic_write_text(self.stamp(name), json.dumps(record, indent=1) + "\n")
        return record


def fresh(path: Path) -> Path:
    """``path`` emptied (a crashed stage's partial output is removed before it runs again)."""
    if path.exists():
        shutil.rmtree(path)
    return path


def make_scene(out: Path, preset: str, seed: int, s: LoopSettings) -> dict[str, Any]:
    """``ofs sim scene``: the seeded world and its files."""
    from ofs_mission.sitl.scene.io import write_scene
    from ofs_mission.sitl.scene.world import generate_scene

    scene = generate_scene(seed, (s.size_m, s.size_m), preset, max_height_m=s.max_height_m)
    write_scene(scene, fresh(out), sample_spacing_m=2.0, preview=False)  # the planner's surface, as eval_reacq
    return {"buildings": len(scene.meta["buildings"]), "triangles": scene.meta["triangle_count"]}


def plan_survey(scene_dir: Path, out: Path, s: LoopSettings) -> dict[str, Any]:
    """``ofs plan``: nadir + four obliques over the scene's area."""
    from ofs_mission.cli import main
    from ofs_mission.mission import load_mission

    argv = ["plan", str(scene_dir / "area.geojson"), "--camera", s.camera, "--altitude", f"{s.altitude_m:g}",
            "--directions", "nadir,N,E,S,W", "--front-overlap", f"{s.front_overlap:g}",
            "--side-overlap", f"{s.side_overlap:g}", "--json", "-o", str(fresh(out))]
    code = main(argv)
    if code != 0:
        raise RuntimeError(f"ofs plan exited with {code}")
    m = load_mission(out / "mission.json")
    return {"images": m.summary.image_count, "path_m": round(m.summary.path_length_m, 1),
            "flight_time_s": round(m.summary.flight_time_s, 1)}


def capture(mission_path: Path, scene_dir: Path, out: Path, s: LoopSettings, seed: int) -> dict[str, Any]:
    """``ofs sim capture``: render a mission's photos in the scene (noisy GNSS in captures.json, truth/)."""
    from ofs_mission.mission import load_mission
    from ofs_mission.sitl.capture.shots import shots_from_mission
    from ofs_mission.sitl.capture.simulate import CaptureOptions, simulate_captures
    from ofs_mission.sitl.scene.io import load_scene

    mission = load_mission(mission_path)
    scene = load_scene(scene_dir)
    shots = shots_from_mission(mission)
    res = simulate_captures(mission, scene, shots, fresh(out),
                            CaptureOptions(width_px=s.capture_width_px, seed=seed, truth_maps=False))
    return {"images": len(res.manifest.records)}


def geometry(captures_dir: Path, out: Path, s: LoopSettings) -> dict[str, Any]:
    """``ofs recon geometry``: SIFT, prior-pose triangulation, pose-prior BA."""
    from ofs_mission.recon.geometry.options import GeometryOptions
    from ofs_mission.recon.geometry.pipeline import run_geometry

    run = run_geometry(captures_dir, fresh(out), GeometryOptions(max_features=s.max_features), force=True)
    return {"registered": run.doc["registered"], "images": run.doc["image_count"],
            "points": run.doc["points"]["count"]}


REACQ_TAG = "reacq"  # the prefix of the reacquisition images in the joint model


def register(geometry_dir: Path, new_dir: Path, out: Path, s: LoopSettings) -> dict[str, Any]:
    """``ofs recon register``: the reacquisition images into the fixed initial model."""
    from ofs_mission.recon.geometry.options import GeometryOptions
    from ofs_mission.recon.geometry.register_run import run_register

    doc = run_register(geometry_dir, new_dir, fresh(out), GeometryOptions(max_features=s.max_features),
                       tag=REACQ_TAG, force=True)
    reg = doc["registration"]
    return {"accepted": reg["accepted"], "rejected": reg["rejected"],
            "initial_pose_max_change": reg["initial_pose_max_change"], "points": doc["points"]["count"]}
