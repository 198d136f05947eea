"""Assessment results: a job's files (markers GeoJSON, points PLY, PNGs, the reacquisition mission), a
survey's jobs, and its latest assessment. The reacquisition mission itself is a survey of its own, so the
phone downloads it through ``/v1/surveys/{id}/sorties/{n}/mission`` like any other (``ofs.dji-mission/1``)."""

from __future__ import annotations

from typing import Any

from fastapi import APIRouter, HTTPException, Request
from fastapi.responses import FileResponse

from ofs_mission.service.app import state_of
from ofs_mission.service.quality_job import RESULT_FILES, job_dir

router = APIRouter(tags=["assessment"])


@router.get("/jobs/{job_id}/files/{name}")
def job_file(job_id: str, name: str, request: Request) -> FileResponse:
    """One output file of a finished quality job (names listed in the job's ``links.files``)."""
    state = state_of(request)
    job = state.store.get_job(job_id)
    if job is None:
        raise HTTPException(404, f"no job {job_id!r}")
    if name not in RESULT_FILES:
        raise HTTPException(404, f"no file {name!r}; a quality job has {', '.join(RESULT_FILES)}")
    if job["kind"] != "quality" or job["state"] != "done":
        raise HTTPException(409, f"job {job_id} is a {job['state']} {job['kind']} job; "
                                 "files come with done quality jobs")
    path = job_dir(state.store, job["survey_id"], job_id) / "out" / name
    if not path.is_file():
        raise HTTPException(404, f"job {job_id} has no {name}")
    return FileResponse(path, media_type=RESULT_FILES[name], filename=name)


@router.get("/surveys/{survey_id}/jobs")
def list_jobs(survey_id: str, request: Request, kind: str | None = None) -> dict[str, Any]:
    """The survey's jobs, oldest first (without results; ``/v1/jobs/{id}`` has them)."""
    state = state_of(request)
    state.mission(survey_id)
    return {"jobs": state.store.list_jobs(survey_id, kind)}


@router.get("/surveys/{survey_id}/assessment")
def latest_assessment(survey_id: str, request: Request) -> dict[str, Any]:
    """The newest finished quality job of the survey: counts, timings, file links, the reacquisition survey."""
    state = state_of(request)
    state.mission(survey_id)
    job = state.store.latest_job(survey_id, "quality")
    if job is None:
        raise HTTPException(404, f"survey {survey_id} has no finished quality assessment yet")
    return job
