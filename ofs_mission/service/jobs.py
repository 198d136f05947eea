"""Background assessment jobs: a name registry of job kinds and a small thread-pool runner.

A job kind is a function ``(JobContext) -> dict`` (a JSON-ready result). ``coverage`` is the fast first
answer and runs in the service; ``quality`` (``ofs assess``) and ``register`` (``ofs recon register``) are
heavy: they run in a pool of their own, one at a time, each as a child process (``children.py``), so
uploads and coverage answers never wait for them.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from typing import Any

from ofs_mission.captures import CaptureRecord
from ofs_mission.errors import OfsError
from ofs_mission.mission import Mission, load_mission
from ofs_mission.service.storage import Store

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class JobContext:
    """What a job sees: the survey's mission, the captures received so far, its parameters."""

    survey_id: str
    mission: Mission
    records: tuple[CaptureRecord, ...]
    params: dict[str, Any]
    store: Store
    job_id: str = ""
    options: dict[str, Any] = field(default_factory=dict)  # service settings a job needs (quality model)


JobFunction = Callable[[JobContext], dict[str, Any]]


def _coverage(ctx: JobContext) -> dict[str, Any]:
    from ofs_mission.service.coverage import coverage_job

    return coverage_job(ctx)


def _quality(ctx: JobContext) -> dict[str, Any]:
    from ofs_mission.service.quality_job import quality_job

    return quality_job(ctx)


def _register(ctx: JobContext) -> dict[str, Any]:
    from ofs_mission.service.quality_job import register_job

    return register_job(ctx)


# name → job function
JOB_KINDS: dict[str, JobFunction] = {
    "coverage": _coverage,
    "quality": _quality,
    "register": _register,
}
HEAVY_KINDS = frozenset({"quality", "register"})  # child processes, in their own one-worker pool


@dataclass(frozen=True)
class Param:
    """One job parameter: its type and inclusive range, checked when the job is submitted."""

    kind: type
    low: float
    high: float


# name → its parameters; a job whose parameters break these is refused (422), not run into a traceback.
JOB_PARAMS: dict[str, dict[str, Param]] = {
    "coverage": {"min_views": Param(int, 1, 100), "min_gap_m2": Param(float, 0.0, 1e8)},
    "quality": {"targets": Param(int, 1, 1000), "max_images": Param(int, 1, 10_000),
                "max_path_m": Param(float, 1.0, 1e6), "max_time_s": Param(float, 1.0, 1e6),
                "min_height_m": Param(float, 1.0, 500.0), "max_height_m": Param(float, 1.0, 500.0),
                "sortie": Param(int, 1, 10_000)},
    "register": {"sortie": Param(int, 1, 10_000)},
}


def check_params(kind: str, params: dict[str, Any]) -> None:
    """Raise ``ValueError`` naming the first unknown, mistyped or out-of-range parameter of a ``kind`` job."""
    spec = JOB_PARAMS.get(kind)
    if spec is None:
        return
    unknown = sorted(set(params) - set(spec))
    if unknown:
        raise ValueError(f"unknown {kind} job parameter(s) {', '.join(unknown)}; known: {', '.join(sorted(spec))}")
    for name, value in params.items():
        p = spec[name]
        number = isinstance(value, (int, float)) and not isinstance(value, bool)
        if p.kind is int and not (isinstance(value, int) and not isinstance(value, bool)):
            raise ValueError(f"{kind} job parameter {name} must be an integer, got {value!r:.60}")
        if not (number and p.low <= value <= p.high):
            raise ValueError(f"{kind} job parameter {name} must be a number in [{p.low:g}, {p.high:g}], "
                             f"got {value!r:.60}")


class JobRunner:
    """Runs queued jobs in worker threads and records their state and result in the store."""

    def __init__(self, store: Store, workers: int = 1, kinds: dict[str, JobFunction] | None = None,
                 mission_of: Callable[[str], Mission] | None = None, options: dict[str, Any] | None = None) -> None:
        self.store = store
        self.kinds = JOB_KINDS if kinds is None else kinds
        # the service passes its per-process mission cache; standalone, each job reads mission.json
        self.mission_of = mission_of or (lambda survey_id: load_mission(store.mission_path(survey_id)))
        self.options = options or {}
        self._pool = ThreadPoolExecutor(max_workers=workers, thread_name_prefix="ofs-job")
        self._heavy = ThreadPoolExecutor(max_workers=1, thread_name_prefix="ofs-heavy-job")

    def submit(self, survey_id: str, kind: str, params: dict[str, Any]) -> str:
        """Queue a job and return its id; unknown kinds raise ``KeyError``, bad parameters ``ValueError``."""
        if kind not in self.kinds:
            raise KeyError(kind)
        check_params(kind, params)
        job_id = self.store.add_job(survey_id, kind, params)
        pool = self._heavy if kind in HEAVY_KINDS else self._pool
        pool.submit(self._run, job_id, survey_id, kind, params)
        return job_id

    def _run(self, job_id: str, survey_id: str, kind: str, params: dict[str, Any]) -> None:
        self.store.set_job(job_id, "running")
        try:
            ctx = JobContext(survey_id=survey_id, mission=self.mission_of(survey_id),
                             records=received_records(self.store, survey_id), params=params, store=self.store,
                             job_id=job_id, options=self.options)
            result = self.kinds[kind](ctx)
        except OfsError as exc:
            self.store.set_job(job_id, "failed", error=str(exc))
        except Exception as exc:  # a job bug must not kill the worker; the operator sees the message
            log.exception("job %s (%s) failed", job_id, kind)
            self.store.set_job(job_id, "failed", error=f"{type(exc).__name__}: {exc}")
        else:
            self.store.set_job(job_id, "done", result=result)

    def shutdown(self) -> None:
        """Stop taking jobs; running ones are killed or abandoned (marked failed at the next start)."""
        from ofs_mission.service.children import kill_children

        self._pool.shutdown(wait=False, cancel_futures=True)
        self._heavy.shutdown(wait=False, cancel_futures=True)
        kill_children()


def received_records(store: Store, survey_id: str) -> tuple[CaptureRecord, ...]:
    """The capture records committed so far, in arrival order."""
    from ofs_mission.service.records import record_from_dict

    return tuple(record_from_dict(c.metadata) for c in store.list_captures(survey_id))
