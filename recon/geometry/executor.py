"""Run chunk jobs: in this process (default) or as Ray tasks (``ray_address``: ``auto``, ``HOST:PORT``,
or ``local`` to start a private instance). Jobs and results are plain picklable data."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

from ofs_mission.errors import ReconstructionError


def run_jobs(fn: Callable[[Any], Any], jobs: Sequence[Any], ray_address: str | None = None,
             cpus_per_job: int = 1, on_done: Callable[[Any], None] | None = None) -> list[Any]:
    """``[fn(job) for job in jobs]``, on Ray when an address is given; ``on_done`` sees each result."""
    if not ray_address:
        results = []
        for job in jobs:
            results.append(fn(job))
            if on_done:
                on_done(results[-1])
        return results
    return _run_on_ray(fn, jobs, ray_address, cpus_per_job, on_done)


def _run_on_ray(fn: Callable[[Any], Any], jobs: Sequence[Any], address: str, cpus_per_job: int,
                on_done: Callable[[Any], None] | None) -> list[Any]:
    try:
        import ray
    except ImportError:
        raise ReconstructionError("--ray-address needs Ray: pip install 'openflyscan[ray]'") from None
    started_here = not ray.is_initialized()
    if started_here:
        try:
            if address == "local":
                ray.init(include_dashboard=False, log_to_driver=False)
            else:
                ray.init(address=address, log_to_driver=False)
        except (ConnectionError, RuntimeError, ValueError) as exc:
            raise ReconstructionError(f"cannot reach the Ray cluster at {address!r}: {exc}") from None
    try:
        remote = ray.remote(num_cpus=cpus_per_job)(fn)
        pending = {remote.remote(job): k for k, job in enumerate(jobs)}
        results: list[Any] = [None] * len(jobs)
        while pending:
            done, _ = ray.wait(list(pending), num_returns=1)
            for ref in done:
                result = ray.get(ref)
                results[pending.pop(ref)] = result
                if on_done:
                    on_done(result)
        return results
    finally:
        if started_here:
            ray.shutdown()
