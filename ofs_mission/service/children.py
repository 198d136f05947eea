"""Heavy jobs run as child processes: uploads never wait on their CPU or the GIL, and they die with the service.

Each child is niced and in the idle I/O class (the service's request threads and their fsyncs keep
priority on a shared CPU and disk), gets SIGKILL from the
kernel if the service dies first (``PR_SET_PDEATHSIG``: a service killed with SIGKILL leaves no orphan
assessment running), and is killed at shutdown.
"""

from __future__ import annotations

import ctypes
import json
import logging
import os
import signal
import subprocess
import sys
import threading
from pathlib import Path
from typing import Any

from ofs_mission.errors import OfsError

log = logging.getLogger(__name__)
CHILD_NICE = 10
PR_SET_PDEATHSIG = 1
SYS_IOPRIO_SET = {"x86_64": 251, "aarch64": 30}
IOPRIO_IDLE = 3 << 13  # class IDLE, data 0; who = IOPRIO_WHO_PROCESS (1), pid 0 = this process
_children: set[subprocess.Popen] = set()
_lock = threading.Lock()


class JobFailed(OfsError, RuntimeError):
    """A child job exited with an error; the message is its last ``error:`` line."""


_IOPRIO_SYSCALL = SYS_IOPRIO_SET.get(os.uname().machine)
try:  # resolved here, not between fork and exec
    _libc = ctypes.CDLL(None)
    _CALLS: tuple[Any, Any] | None = (_libc.prctl, _libc.syscall)
except (OSError, AttributeError):  # not Linux: the shutdown hook still kills the children
    _CALLS = None


def _in_child() -> None:  # runs between fork and exec: only plain system calls
    os.nice(CHILD_NICE)
    if _CALLS is not None:
        prctl, syscall = _CALLS
        prctl(PR_SET_PDEATHSIG, signal.SIGKILL)
        if _IOPRIO_SYSCALL is not None:
            syscall(_IOPRIO_SYSCALL, 1, 0, IOPRIO_IDLE)


def run_ofs(args: list[str], log_path: Path, timeout_s: float | None = None) -> Any:
    """Run ``ofs ARGS --json`` as a child; its JSON reply, or ``JobFailed`` with its one-line error."""
    argv = [sys.executable, "-m", "ofs_mission.cli", *args, "--json"]
    with open(log_path, "wb") as err:
        proc = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=err, preexec_fn=_in_child)  # noqa: PLW1509
        with _lock:
            _children.add(proc)
        try:
            out, _ = proc.communicate(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.communicate()
            raise JobFailed(f"ofs {' '.join(args[:2])} did not finish within {timeout_s:g} s") from None
        finally:
            with _lock:
                _children.discard(proc)
    if proc.returncode != 0:
        raise JobFailed(_last_error(log_path) or f"ofs {args[0]} exited with {proc.returncode}")
    try:
        return json.loads(out)
    except ValueError:
        raise JobFailed(f"ofs {args[0]} printed no JSON summary") from None


def kill_children() -> None:
    """Kill every running child (the service is stopping; its jobs are marked failed at the next start)."""
    with _lock:
        running = list(_children)
    for proc in running:
        if proc.poll() is None:
            proc.kill()


def _last_error(path: Path) -> str:
    lines = [line for line in path.read_text(errors="replace").splitlines() if line.startswith("error:")]
    return lines[-1][len("error:"):].strip() if lines else ""
