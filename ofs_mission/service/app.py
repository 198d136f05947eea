"""``create_app(config) -> FastAPI``: wires storage, token, job runner, limits and the routes together."""

from __future__ import annotations

import logging
import threading
from collections.abc import Sequence
from contextlib import asynccontextmanager
from typing import Any

from fastapi import Depends, FastAPI, HTTPException, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse

from ofs_mission.errors import OfsError
from ofs_mission.mission import Mission, load_mission
from ofs_mission.service.auth import COOKIE_NAME, bearer_from_header, load_or_create_token, token_matches
from ofs_mission.service.config import ServiceConfig
from ofs_mission.service.jobs import JobRunner
from ofs_mission.service.limits import RequestGuardMiddleware
from ofs_mission.service.storage import Store, private_dir
from ofs_mission.service.triggers import AutoJobs

log = logging.getLogger(__name__)
API_VERSION = "v1"


class ServiceState:
    """Everything a request handler needs, created once per process."""

    def __init__(self, config: ServiceConfig) -> None:
        self.config = config
        private_dir(config.data_dir)
        self.token, self.token_created = load_or_create_token(config.token_path)
        self.store = Store(config.data_dir)
        self.recovered = self.store.recover()
        self._missions: dict[str, Mission] = {}
        self._lock = threading.Lock()
        self.jobs = JobRunner(self.store, workers=config.job_workers, mission_of=self.mission,
                              options={"quality_model": config.quality_model})
        self.auto_jobs = AutoJobs(self.store, self.jobs, enabled=config.auto_jobs,
                                  quality_params=config.auto_quality_params)

    def cached_mission(self, survey_id: str) -> Mission | None:
        """The survey's mission if it was read before (no I/O: the event loop may call it), else None."""
        with self._lock:
            return self._missions.get(survey_id)

    def mission(self, survey_id: str) -> Mission:
        """The survey's mission (missions never change, so each is read once); 404 if unknown."""
        with self._lock:
            cached = self._missions.get(survey_id)
        if cached is not None:
            return cached
        if self.store.survey_row(survey_id) is None:
            raise HTTPException(404, f"no survey {survey_id!r}")
        mission = load_mission(self.store.mission_path(survey_id))
        with self._lock:
            self._missions[survey_id] = mission
        return mission


def state_of(request: Request) -> ServiceState:
    """The service state of the app handling ``request``."""
    return request.app.state.ofs  # type: ignore[no-any-return]


async def require_token(request: Request) -> None:
    """Dependency: a valid ``Authorization: Bearer`` token, compared in constant time, or 401.

    ``async`` because it only compares bytes: FastAPI would send a plain function to the thread pool,
    one thread hop per request.
    """
    offered = bearer_from_header(request.headers.get("authorization"))
    if not token_matches(state_of(request).token, offered):
        raise HTTPException(401, "missing or wrong bearer token", headers={"WWW-Authenticate": "Bearer"})


async def require_token_or_cookie(request: Request) -> None:
    """Dependency for pages a browser opens: the bearer header or the status page's cookie, or 401."""
    offered = bearer_from_header(request.headers.get("authorization")) or request.cookies.get(COOKIE_NAME)
    if not token_matches(state_of(request).token, offered):
        raise HTTPException(401, "missing or wrong token (open /?token=... first)",
                            headers={"WWW-Authenticate": "Bearer"})


def create_app(config: ServiceConfig) -> FastAPI:
    """The service application for ``config``; opening it recovers from any earlier crash."""
    from ofs_mission.service import routes_assess, routes_captures, routes_surveys, status_page

    state = ServiceState(config)

    @asynccontextmanager
    async def lifespan(app: FastAPI):  # type: ignore[no-untyped-def]
        yield
        state.jobs.shutdown()
        state.store.close()

    app = FastAPI(title="OpenFlyScan workstation", version="1", lifespan=lifespan, docs_url=None,
                  openapi_url=None, description="Missions down, frames up during flight, coverage feedback back.")
    app.state.ofs = state
    secured = [Depends(require_token)]
    _add_docs(app)
    app.include_router(routes_captures.router, prefix=f"/{API_VERSION}", dependencies=secured)  # first: uploads
    app.include_router(routes_surveys.router, prefix=f"/{API_VERSION}", dependencies=secured)
    app.include_router(routes_assess.router, prefix=f"/{API_VERSION}", dependencies=secured)
    app.include_router(status_page.router)

    @app.get(f"/{API_VERSION}/health", tags=["service"])
    def health() -> dict[str, Any]:
        """Liveness probe; the only route that needs no token."""
        return {"status": "ok", "api": API_VERSION}

    @app.exception_handler(OfsError)
    async def ofs_error(request: Request, exc: OfsError) -> JSONResponse:
        return JSONResponse({"detail": str(exc)}, status_code=422)

    @app.exception_handler(RequestValidationError)
    async def invalid_request(request: Request, exc: RequestValidationError) -> JSONResponse:
        return JSONResponse({"detail": validation_message(exc.errors())}, status_code=422)

    def limit_for(path: str) -> int:
        return config.max_upload_bytes if path.endswith("/captures") else config.max_json_bytes

    def authorized(scope: dict[str, Any]) -> bool:
        header = dict(scope.get("headers") or []).get(b"authorization", b"").decode("latin-1")
        return token_matches(state.token, bearer_from_header(header))

    def needs_token(path: str) -> bool:
        return path.startswith(f"/{API_VERSION}/") and path != f"/{API_VERSION}/health"

    app.add_middleware(RequestGuardMiddleware, authorized=authorized, needs_token=needs_token,
                       limit_for=limit_for, read_timeout_s=config.read_timeout_s)
    return app


def validation_message(errors: Sequence[Any]) -> str:
    """One readable line for pydantic's errors, without echoing the input (it may be NaN, or huge)."""
    parts = []
    for err in list(errors)[:3]:
        if err.get("type") == "json_invalid":
            parts.append(f"the body is not valid JSON ({(err.get('ctx') or {}).get('error', 'cannot parse')})")
            continue
        where = ".".join(str(p) for p in err.get("loc", ()) if p != "body") or "body"
        if where == "body" and err.get("type") in ("model_attributes_type", "dict_type"):
            parts.append("the body must be a JSON object (Content-Type: application/json)")
            continue
        parts.append(f"{where}: {err.get('msg', 'invalid')}")
    more = f" (and {len(errors) - 3} more)" if len(errors) > 3 else ""
    return "; ".join(parts) + more


def _add_docs(app: FastAPI) -> None:
    """The OpenAPI document and its Swagger page, behind the token like everything but health."""
    from fastapi.openapi.docs import get_swagger_ui_html
    from fastapi.responses import HTMLResponse

    browser = [Depends(require_token_or_cookie)]

    @app.get("/openapi.json", include_in_schema=False, dependencies=browser)
    def openapi() -> JSONResponse:
        return JSONResponse(app.openapi())

    @app.get("/docs", include_in_schema=False, dependencies=browser)
    def docs() -> HTMLResponse:
        return get_swagger_ui_html(openapi_url="/openapi.json", title="OpenFlyScan workstation API")
