"""Survey routes: plan from a GeoJSON area, read back, download a sortie, progress, assessment jobs."""

from __future__ import annotations

import logging
import math
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import fields, replace
from typing import Any

from fastapi import APIRouter, HTTPException, Request, Response
from pydantic import BaseModel, ConfigDict, Field

from ofs_mission.errors import CameraError, OfsError, PlanningError
from ofs_mission.service.app import state_of

log = logging.getLogger(__name__)
router = APIRouter(tags=["surveys"])
# inline camera fields that are divided by or must be physical (Camera checks the optics itself)
POSITIVE_CAMERA_FIELDS = {"battery_wh", "max_yaw_rate_deg_s", "max_accel_m_s2", "climb_rate_m_s", "descent_rate_m_s",
                          "flight_time_s", "max_speed_m_s", "max_waypoints"}
NULLABLE = {"grid_angle_deg", "speed_m_s", "transit_speed_m_s"}  # None = automatic
MEDIA_TYPES = {"dji-json": "application/json", "kmz": "application/vnd.google-earth.kmz",
               "plan": "application/json", "waypoints": "text/plain; charset=utf-8"}


class Strict(BaseModel):
    """Request models refuse NaN and ±Infinity (not JSON, no planner input) and unknown keys (typos)."""

    model_config = ConfigDict(allow_inf_nan=False, extra="forbid")


class HomeIn(Strict):
    lat_deg: float = Field(ge=-90, le=90)
    lon_deg: float = Field(ge=-180, le=180)
    alt_amsl_m: float = 0.0


class SurveyIn(Strict):
    """A survey request: the same inputs as ``ofs plan``."""

    area: dict[str, Any] = Field(description="GeoJSON Polygon/MultiPolygon/Feature(Collection), WGS84")
    camera: str | dict[str, Any] = Field("mini4pro", description="built-in profile name or a profile object")
    settings: dict[str, Any] = Field(default_factory=dict, description="PlanSettings fields")
    home: HomeIn | None = None
    name: str = Field("survey", min_length=1, max_length=100)
    max_area_km2: float = Field(5.0, gt=0, le=100)


class JobIn(Strict):
    kind: str = "coverage"
    params: dict[str, Any] = Field(default_factory=dict)


@router.post("/surveys", status_code=201)
def create_survey(body: SurveyIn, request: Request) -> dict[str, Any]:
    """Plan a survey with ``plan_survey``; bad input is 422 with the message ``ofs plan`` prints."""
    from ofs_mission.geo.area import load_area
    from ofs_mission.mission import Home
    from ofs_mission.survey import plan_survey

    state = state_of(request)
    _finite(body.model_dump(), "the request")  # JSON allows no NaN, but Python's parser lets it through
    with planning_input_errors():
        area = load_area(body.area, body.max_area_km2)
        home = Home(**body.home.model_dump()) if body.home else None
        mission = replace(plan_survey(area, _camera(body.camera), _settings(body.settings), home), name=body.name)
        mission_dict = mission.to_dict()
        _finite(mission_dict, "the planned mission")
    survey_id = state.store.add_survey(body.name, mission_dict, body.model_dump())
    return survey_view(request, survey_id)


@contextmanager
def planning_input_errors() -> Iterator[None]:
    """Planning is a pure function of the request, so a Python error inside it is the request's fault: 422.

    Our own errors (``OfsError``) keep their message; anything else is logged with its traceback (it
    names a check the planner lacks) and answered with a readable line instead of a 500.
    """
    from shapely.errors import ShapelyError

    try:
        yield
    except OfsError:
        raise
    except (ArithmeticError, ValueError, TypeError, AttributeError, KeyError, IndexError, RecursionError,
            ShapelyError) as exc:
        log.warning("survey request refused by an unchecked planner error", exc_info=True)
        raise HTTPException(422, f"cannot plan this request: {type(exc).__name__}: {exc}"[:500]) from None


@router.get("/surveys")
def list_surveys(request: Request) -> dict[str, Any]:
    """All surveys with their received-capture counts."""
    return {"surveys": state_of(request).store.list_surveys()}


@router.get("/surveys/{survey_id}")
def get_survey(survey_id: str, request: Request) -> dict[str, Any]:
    """One survey: summary, sorties and links."""
    return survey_view(request, survey_id)


@router.get("/surveys/{survey_id}/mission")
def get_mission(survey_id: str, request: Request) -> dict[str, Any]:
    """The whole ``ofs.mission/1`` document."""
    return state_of(request).mission(survey_id).to_dict()


@router.get("/surveys/{survey_id}/sorties/{sortie}/mission")
def download_sortie(survey_id: str, sortie: int, request: Request, format: str = "dji-json") -> Response:
    """One sortie (numbered from 1, as pilots count batteries) in ``dji-json``, ``kmz``, ``plan`` or ``waypoints``."""
    from ofs_mission.adapters.export import FORMATS, default_filename, export_mission, is_bundle

    mission = state_of(request).mission(survey_id)
    if format not in FORMATS:
        raise HTTPException(422, f"unknown format {format!r}; use one of {', '.join(FORMATS)}")
    count = len(mission.sorties)
    if not 1 <= sortie <= count:
        raise HTTPException(404, f"sortie {sortie} of {count} does not exist (sorties are numbered 1…{count})")
    index = sortie - 1
    data = export_mission(mission, format, index)
    name = default_filename(mission, format, index)
    media = "application/zip" if is_bundle(mission, format, index) else MEDIA_TYPES.get(format)
    return Response(data, media_type=media or "application/octet-stream",
                    headers={"Content-Disposition": f'attachment; filename="{_safe(name)}"'})


@router.get("/surveys/{survey_id}/progress")
def progress(survey_id: str, request: Request) -> dict[str, Any]:
    """Received versus planned images, per sortie and in total."""
    state = state_of(request)
    return progress_view(state.mission(survey_id), state.store.list_captures(survey_id))


@router.post("/surveys/{survey_id}/jobs", status_code=202)
def start_job(survey_id: str, body: JobIn, request: Request) -> dict[str, Any]:
    """Start an assessment job in the background; poll ``/v1/jobs/{id}``."""
    state = state_of(request)
    state.mission(survey_id)
    try:
        job_id = state.jobs.submit(survey_id, body.kind, body.params)
    except KeyError:
        raise HTTPException(422, f"unknown job kind {body.kind!r}; known: {', '.join(state.jobs.kinds)}") from None
    except ValueError as exc:  # parameters the job would choke on
        raise HTTPException(422, str(exc)) from None
    return {"id": job_id, "state": "queued", "kind": body.kind, "href": f"/v1/jobs/{job_id}"}


@router.get("/jobs/{job_id}")
def get_job(job_id: str, request: Request) -> dict[str, Any]:
    """A job's state (queued, running, done, failed) and, when done, its result."""
    job = state_of(request).store.get_job(job_id)
    if job is None:
        raise HTTPException(404, f"no job {job_id!r}")
    return job


@router.get("/job-kinds")
def job_kinds(request: Request) -> dict[str, Any]:
    """The registered assessment job kinds."""
    return {"kinds": sorted(state_of(request).jobs.kinds)}


def survey_view(request: Request, survey_id: str) -> dict[str, Any]:
    """The survey's public description (what POST and GET return)."""
    from ofs_mission.plan_outputs import summary_dict

    state = state_of(request)
    mission = state.mission(survey_id)
    row = state.store.survey_row(survey_id) or {}
    base = f"/v1/surveys/{survey_id}"
    return {**row, "summary": summary_dict(mission), "capture_count": state.store.capture_count(survey_id),
            "links": {"self": base, "mission": f"{base}/mission", "captures": f"{base}/captures",
                      "progress": f"{base}/progress", "jobs": f"{base}/jobs",
                      "sorties": [f"{base}/sorties/{s.index + 1}/mission?format=dji-json" for s in mission.sorties]}}


def progress_view(mission: Any, captures: list[Any]) -> dict[str, Any]:
    """Per-sortie counts of planned and received images and of strips with every photo in."""
    per_leg: dict[int, int] = {}
    for c in captures:
        per_leg[c.leg] = per_leg.get(c.leg, 0) + 1
    sorties = []
    for s in mission.sorties:
        received = sum(per_leg.get(i, 0) for i in s.leg_indices)
        done = sum(1 for i in s.leg_indices if per_leg.get(i, 0) >= mission.legs[i].photo_count)
        sorties.append({"index": s.index, "number": s.index + 1,
                        "planned_images": s.image_count, "received_images": received,
                        "fraction": round(received / s.image_count, 4) if s.image_count else 1.0,
                        "legs_total": len(s.leg_indices), "legs_complete": done})
    return {"planned_images": mission.summary.image_count, "received_images": len(captures), "sorties": sorties}


def _finite(value: Any, what: str) -> None:
    """Refuse NaN/Infinity anywhere in ``value`` (a mission file with them is not JSON); no recursion limit."""
    stack: list[tuple[str, Any]] = [("", value)]
    while stack:
        path, item = stack.pop()
        if isinstance(item, float) and not math.isfinite(item):
            raise PlanningError(f"{what} has a non-finite number at {path or 'top level'}")
        children = item.items() if isinstance(item, dict) else enumerate(item) if isinstance(item, list) else ()
        stack.extend((f"{path}.{key}" if path else str(key), child) for key, child in children)


def _camera(spec: str | dict[str, Any]) -> Any:
    """A built-in profile by name or an inline profile; never a client-supplied file path."""
    from ofs_mission.geo.camera import Camera
    from ofs_mission.geo.camera_profiles import PROFILES

    if isinstance(spec, dict):
        for name in POSITIVE_CAMERA_FIELDS & set(spec):
            value = spec[name]
            if not (isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)
                    and value > 0):
                raise CameraError(f"camera profile: {name} must be a positive number, got {value!r:.60}")
        try:
            return Camera.from_dict(spec)
        except (TypeError, KeyError, ValueError) as exc:
            if isinstance(exc, CameraError):
                raise
            raise CameraError(f"camera profile: {exc}") from None
    if spec not in PROFILES:
        raise CameraError(f"unknown camera {spec!r}; built-in: {', '.join(PROFILES)} (or a profile object)")
    return PROFILES[spec]


def _settings(values: dict[str, Any]) -> Any:
    from ofs_mission.settings import PlanSettings

    known = {f.name for f in fields(PlanSettings)}
    unknown = sorted(set(values) - known)
    if unknown:
        raise PlanningError(f"unknown plan setting(s) {', '.join(unknown)}; known: {', '.join(sorted(known))}")
    for name, value in values.items():
        if name == "directions":
            ok = isinstance(value, list) and all(isinstance(d, str) for d in value)
            _need(ok, f"plan setting directions must be a list of names, got {value!r}")
        elif name == "capture_mode":
            _need(value is None or isinstance(value, str), f"plan setting capture_mode must be a name, got {value!r}")
        else:
            number = isinstance(value, (int, float)) and not isinstance(value, bool)
            ok = number or (value is None and name in NULLABLE)
            _need(ok, f"plan setting {name} must be a number, got {value!r}")
    return PlanSettings.from_dict(values)


def _need(ok: bool, message: str) -> None:
    if not ok:
        raise PlanningError(message)


def _safe(name: str) -> str:
    return "".join(c if c.isalnum() or c in "._-" else "_" for c in name)[:120] or "mission"
