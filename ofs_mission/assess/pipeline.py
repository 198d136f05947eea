"""``run_assessment``: arrived frames → geometry → quality prediction → targets → reacquisition → OUT.

Every file is written into a staging folder beside OUT and renamed into place at the end, so OUT holds
a whole assessment or none (``assess.json``, which names the others, is published last).
"""

from __future__ import annotations

import shutil
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np

from ofs_mission.assess.inputs import arrived_manifest, link_arrived
from ofs_mission.assess.options import OUTPUT_FILES, AssessmentError, AssessOptions, AssessResult
from ofs_mission.assess.outputs import error_ply_bytes, export_payloads, markers_geojson, point_errors, write_payloads
from ofs_mission.assess.surface import read_sparse_cloud, surface_from_cloud
from ofs_mission.assess.targets import choose_targets
from ofs_mission.fileio import check_output_dir, staged_directory, strict_json_dumps
from ofs_mission.mission import Mission, load_mission

SCHEMA = "ofs.assessment/1"
Progress = Callable[[str, int, int], None]
Predict = Callable[..., Any]  # the signature of ofs_mission.quality.predict.predict_quality


class StageClock:
    """Wall and CPU seconds per stage (CPU: this process and its waited-for children)."""

    def __init__(self) -> None:
        self.wall: dict[str, float] = {}
        self.cpu: dict[str, float] = {}

    @contextmanager
    def stage(self, name: str) -> Iterator[None]:
        t, c = time.perf_counter(), _cpu()
        try:
            yield
        finally:
            self.wall[name] = round(time.perf_counter() - t, 3)
            self.cpu[name] = round(_cpu() - c, 3)


def run_assessment(captures_dir: str | Path, mission: str | Path | Mission, out_dir: str | Path,
                   options: AssessOptions | None = None, progress: Progress | None = None, force: bool = False,
                   ) -> AssessResult:
    """Assess what has arrived in ``captures_dir`` against the survey ``mission``; write the results to ``out_dir``."""
    options = options or AssessOptions()
    tick = progress or (lambda stage, done, total: None)
    captures_dir, out_dir = Path(captures_dir), Path(out_dir)
    clock = StageClock()
    with clock.stage("inputs"):
        check_output_dir(out_dir, OUTPUT_FILES, force)
        survey = mission if isinstance(mission, Mission) else load_mission(Path(mission))
        camera = _camera(options, survey)
        manifest, listed = arrived_manifest(captures_dir)
        predict = _predict_quality(options.model_path)
    with staged_directory(out_dir, last=("assess.json",)) as stage:
        work = stage / ".work"
        arrived = link_arrived(captures_dir, manifest, work)
        with clock.stage("geometry"):
            from ofs_mission.recon.geometry.pipeline import run_geometry

            geo = run_geometry(arrived, stage / "geometry", options.geometry,
                               progress=lambda s, d, t: tick(f"geometry: {s}", d, t))
            _point_at_captures(stage / "geometry" / "geometry.json", geo.doc, captures_dir)
        with clock.stage("quality"):
            tick("quality prediction", 0, 1)
            predicted_run = predict(stage / "geometry", arrived, stage / "quality", model_path=options.model_path,
                                    n_targets=options.limits.n_targets,
                                    progress=lambda s, d, t: tick(f"quality: {s}", d, t))
            tick("quality prediction", 1, 1)
        with clock.stage("targets"):
            tick("targets", 0, 1)
            from ofs_mission.reacq.targets import TargetSet, save_targets

            predicted = TargetSet.from_dict(predicted_run.targets, validate=False)  # what it wrote to targets.json
            cloud = read_sparse_cloud(stage / "geometry" / "sparse" / "0")
            surface = surface_from_cloud(cloud, options.normal_neighbours)
            targets = choose_targets(predicted, surface, options.limits.n_targets)
            save_targets(targets, stage / "targets.json")
            tick("targets", 1, 1)
        with clock.stage("reacquisition"):
            reacq, report = _plan(targets, manifest, surface, camera, options, tick)
        with clock.stage("outputs"):
            tick("outputs", 0, 1)
            error = point_errors(cloud.points, predicted)
            paths = _write(stage, survey, manifest, cloud.points, error, targets, reacq, report)
            tick("outputs", 1, 1)
        doc = _document(geo.doc, predicted_run, predicted, targets, reacq, report, manifest, listed, options, clock,
                        camera.name, error)
        write_payloads(stage, {"assess.json": (strict_json_dumps(doc, indent=1) + "\n").encode()})
        shutil.rmtree(work)
    paths = {k: out_dir / v.relative_to(stage) for k, v in paths.items()}
    paths["assess.json"] = out_dir / "assess.json"
    paths["geometry"] = out_dir / "geometry"
    return AssessResult(out_dir=out_dir, doc=doc, paths=paths)


def _point_at_captures(path: Path, doc: dict[str, Any], captures_dir: Path) -> None:
    """geometry.json names the folder its images are in (``ofs recon register`` reads them from there): the
    capture folder itself, not the temporary folder of links to its arrived frames."""
    from ofs_mission.fileio import atomic_write_text

    doc["captures"] = str(captures_dir.resolve())
    atomic_write_text(path, strict_json_dumps(doc, indent=1) + "\n")


def _plan(targets: Any, manifest: Any, surface: Any, camera: Any, options: AssessOptions,
          tick: Progress) -> tuple[Mission, dict[str, Any]]:
    from ofs_mission.reacq.config import ReacqConfig
    from ofs_mission.reacq.plan import plan_reacquisition

    config = ReacqConfig(occlusion="splat" if options.occlusion else "none")
    tick("reacquisition", 0, 1)
    mission, report = plan_reacquisition(targets, manifest, surface, camera, options.limits, config,
                                         progress=lambda s, d, t: tick(f"reacq: {s}", d, t))
    tick("reacquisition", 1, 1)
    return mission, report


def _write(stage: Path, survey: Mission, manifest: Any, points: np.ndarray, error: np.ndarray, targets: Any,
           reacq: Mission, report: dict[str, Any]) -> dict[str, Path]:
    """Render everything, then write it into the staging folder (mission.json after its exports)."""
    from ofs_mission.assess.plot import render_assess_png
    from ofs_mission.mission_geojson import mission_to_geojson
    from ofs_mission.reacq.report import render_reacq_png

    frame = targets.origin.frame()
    s = reacq.summary
    title = (f"assessment: {len(manifest.records)} frames, {len(targets.regions)} targets → {len(reacq.legs)} "
             f"strips, {s.image_count} images, {s.flight_time_s / 60:.1f} min")
    payloads = [
        ("points.ply", error_ply_bytes(points, error)),
        ("markers.geojson", strict_json_dumps(markers_geojson(targets, frame)).encode()),
        ("assess.png", render_assess_png(frame, survey, manifest, points, error, targets, reacq, title)),
        ("reacq.png", render_reacq_png(reacq, report)),
        ("reacq_report.json", (strict_json_dumps(report, indent=1) + "\n").encode()),
        ("mission.geojson", strict_json_dumps(mission_to_geojson(reacq)).encode()),
        *export_payloads(reacq),
        ("mission.json", (strict_json_dumps(reacq.to_dict(), indent=1) + "\n").encode()),
    ]
    return write_payloads(stage, payloads)


def _document(geo_doc: dict[str, Any], predicted_run: Any, predicted: Any, targets: Any, reacq: Mission,
              report: dict[str, Any], manifest: Any, listed: int, options: AssessOptions, clock: StageClock,
              camera: str, error: np.ndarray) -> dict[str, Any]:
    s = reacq.summary
    return {
        "schema": SCHEMA,
        "counts": {"frames_listed": listed, "frames_arrived": len(manifest.records),
                   "images_registered": geo_doc.get("registered"), "points": int(len(error)),
                   "regions": len(predicted.regions), "targets": len(targets.regions),
                   "strips": len(reacq.legs), "reacq_images": s.image_count, "sorties": s.sortie_count},
        "reacquisition": {"path_length_m": s.path_length_m, "flight_time_s": s.flight_time_s,
                          "limits_met": report.get("limits_met"), "support": report.get("support")},
        "targets": [{"id": str(r.id), "rank": r.extra.get("rank"), "predicted_error": r.error,
                     "enu_m": list(r.enu_m)} for r in targets.regions],
        "timings_s": clock.wall, "cpu_s": clock.cpu,
        "geometry_timings_s": geo_doc.get("timings_s"),
        "quality_timings_s": _timings_of(predicted_run),
        "settings": {"camera": camera, "limits": options.limits.to_dict(), "occlusion": options.occlusion,
                     "model": str(options.model_path) if options.model_path else "bundled"},
        "versions": _versions(),
    }


def _timings_of(run: Any) -> Any:
    timings = getattr(run, "timings_s", None) or getattr(run, "timings", None)
    return {k: round(float(v), 3) for k, v in timings.items()} if isinstance(timings, dict) else None


def _versions() -> dict[str, str]:
    out = {}
    for dist in ("openflyscan", "pycolmap", "open3d-cpu", "open3d", "torch", "numpy"):
        try:
            out[dist] = metadata.version(dist)
        except metadata.PackageNotFoundError:
            continue
    return out


def _camera(options: AssessOptions, survey: Mission) -> Any:
    if options.camera is None:
        return survey.camera
    from ofs_mission.geo.camera import load_camera

    return load_camera(options.camera)


def _predict_quality(model_path: Path | None) -> Predict:
    """The quality stage, after checking (before any geometry is computed) that its model file is there."""
    from ofs_mission.quality.predict import bundled_model_path, predict_quality

    if model_path is None:
        bundled_model_path()  # one line when the package ships no model
    elif not Path(model_path).is_file():
        raise AssessmentError(f"--model {model_path}: no such file")
    return predict_quality


def _cpu() -> float:
    import resource

    own = resource.getrusage(resource.RUSAGE_SELF)
    kids = resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + kids.ru_utime + kids.ru_stime
