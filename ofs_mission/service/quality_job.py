"""The ``quality`` job (``ofs assess`` on what has arrived) and the ``register`` job (reacquisition frames into
the model), each run as a child process over a capture folder made from the stored frames.

A quality job that plans a mission also creates a *reacquisition survey* whose mission is that plan: the
phone downloads it and uploads its frames exactly as for any survey, and when that survey's last frame
arrives the service registers them into the assessed model.
"""

from __future__ import annotations

import os
from collections import Counter
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from ofs_mission.captures import CaptureCamera, CaptureManifest, CaptureOrigin, save_captures
from ofs_mission.errors import OfsError
from ofs_mission.service.children import run_ofs
from ofs_mission.service.storage import Store, private_dir

RESULT_FILES = {"markers.geojson": "application/geo+json", "points.ply": "application/octet-stream",
                "assess.png": "image/png", "reacq.png": "image/png", "assess.json": "application/json",
                "targets.json": "application/json", "mission.json": "application/json",
                "mission.geojson": "application/geo+json", "reacq_report.json": "application/json"}
LIMIT_PARAMS = {"targets": "--targets", "max_images": "--max-images", "max_path_m": "--max-path-m",
                "max_time_s": "--max-time-s", "min_height_m": "--min-height-m", "max_height_m": "--max-height-m"}
JOB_TIMEOUT_S = 3600.0


def job_dir(store: Store, survey_id: str, job_id: str) -> Path:
    """Where a job's files live: ``surveys/<id>/jobs/<job id>/`` (server-made ids only)."""
    if not job_id or not all(c in "0123456789abcdef" for c in job_id):
        raise KeyError(job_id)
    return store.survey_dir(survey_id) / "jobs" / job_id


def capture_folder(store: Store, survey_id: str, home: Any, folder: Path) -> tuple[Path, int]:
    """An ``ofs.captures/1`` folder of the survey's stored frames (hard links, named by capture id).

    The origin is home (the records' heights are above it; its altitude AMSL from GNSS minus barometer);
    frames of another camera than the most common one are left out. Returns (folder, frames left out).
    """
    private_dir(folder)
    captures = store.list_captures(survey_id)
    from ofs_mission.service.records import record_from_dict

    records = [record_from_dict(c.metadata) for c in captures]
    if not records:
        raise OfsError("no frame has arrived for this survey yet")
    key = Counter((r.camera_model, r.width_px, r.height_px, r.fx_px, r.fy_px, r.cx_px, r.cy_px) for r in records)
    camera = key.most_common(1)[0][0]
    kept = []
    for c, r in zip(captures, records, strict=True):
        if (r.camera_model, r.width_px, r.height_px, r.fx_px, r.fy_px, r.cx_px, r.cy_px) != camera:
            continue
        name = c.capture_id + Path(c.stored_name).suffix
        _link(store.survey_dir(survey_id) / "frames" / c.stored_name, folder / name)
        kept.append(replace(r, file_name=name))
    alt = float(np.median([r.alt_m - r.alt_rel_m for r in kept]))
    manifest = CaptureManifest(
        origin=CaptureOrigin(lat_deg=home.lat_deg, lon_deg=home.lon_deg, alt_amsl_m=alt),
        camera=CaptureCamera(model=camera[0], width_px=camera[1], height_px=camera[2], fx_px=camera[3],
                             fy_px=camera[4], cx_px=camera[5], cy_px=camera[6]),
        records=tuple(kept))
    save_captures(manifest, folder / "captures.json")
    return folder, len(records) - len(kept)


def quality_job(ctx: Any) -> dict[str, Any]:
    """``ofs assess`` over the arrived frames; registers the planned mission as a reacquisition survey."""
    folder = job_dir(ctx.store, ctx.survey_id, ctx.job_id)
    private_dir(folder)
    captures, left_out = capture_folder(ctx.store, ctx.survey_id, ctx.mission.home, folder / "captures")
    out = folder / "out"
    args = ["assess", str(captures), "--mission", str(ctx.store.mission_path(ctx.survey_id)), "-o", str(out)]
    for name, flag in LIMIT_PARAMS.items():
        if name in ctx.params:
            args += [flag, str(ctx.params[name])]
    model = ctx.options.get("quality_model")
    if model:
        args += ["--model", str(model)]
    summary = run_ofs(args, folder / "assess.log", JOB_TIMEOUT_S)
    from ofs_mission.mission import load_mission

    reacq = load_mission(out / "mission.json")
    name = (ctx.store.survey_row(ctx.survey_id) or {}).get("name", "survey")
    reacq_id = ctx.store.add_survey(f"{name}-reacquisition"[:100], reacq.to_dict(),
                                    {"reacquisition_of": ctx.survey_id, "job": ctx.job_id})
    base = f"/v1/jobs/{ctx.job_id}/files"
    return {**summary, "frames_left_out": left_out, "reacquisition_survey": reacq_id,
            "sortie": ctx.params.get("sortie"),
            "links": {"files": {n: f"{base}/{n}" for n in RESULT_FILES},
                      "reacquisition": f"/v1/surveys/{reacq_id}",
                      "sorties": [f"/v1/surveys/{reacq_id}/sorties/{s.index + 1}/mission?format=dji-json"
                                  for s in reacq.sorties]}}


def register_job(ctx: Any) -> dict[str, Any]:
    """``ofs recon register`` of a reacquisition survey's frames into the model its quality job assessed."""
    request = ctx.store.survey_request(ctx.survey_id)
    parent, parent_job = request.get("reacquisition_of"), request.get("job")
    if not parent or not parent_job:
        raise OfsError("register jobs run on reacquisition surveys (made by a quality job)")
    geometry = job_dir(ctx.store, parent, parent_job) / "out" / "geometry"
    folder = job_dir(ctx.store, ctx.survey_id, ctx.job_id)
    private_dir(folder)
    captures, left_out = capture_folder(ctx.store, ctx.survey_id, ctx.mission.home, folder / "reacq")
    reg = run_ofs(["recon", "register", str(geometry), str(captures), "-o", str(folder / "joint")],
                  folder / "register.log", JOB_TIMEOUT_S)
    return {"accepted": reg.get("accepted"), "rejected": reg.get("rejected"), "frames_left_out": left_out,
            "new_images": reg.get("new_images", []), "initial_pose_max_change": reg.get("initial_pose_max_change"),
            "survey": parent, "quality_job": parent_job}


def _link(src: Path, dst: Path) -> None:
    try:
        os.link(src, dst)
    except OSError:  # another file system
        os.symlink(src.resolve(), dst)
