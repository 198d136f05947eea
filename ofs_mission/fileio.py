"""Atomic file writes and strict JSON: a reader (or a crash) never sees half a file, nor a NaN."""

from __future__ import annotations

import glob
import json
import logging
import math
import os
import sys
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from ofs_mission.errors import OfsError


def atomic_write_bytes(path: Path, data: bytes, mode: int = 0o644, fsync_dir: bool = False) -> None:
    """Write ``data`` to a temp file beside ``path``, fsync, then rename over ``path`` (file mode ``mode``).

    With ``fsync_dir`` the directory is synced too, so the rename itself survives a power cut.
    """
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name[:100]}.", suffix=".tmp")  # fits NAME_MAX
    try:
        os.fchmod(fd, mode)  # mkstemp makes 0600; outputs are meant to be shared
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    if fsync_dir:
        dir_fd = os.open(path.parent, os.O_RDONLY)
        try:
            os.fsync(dir_fd)
        finally:
            os.close(dir_fd)


def atomic_write_text(path: Path, text: str, mode: int = 0o644) -> None:
    atomic_write_bytes(path, text.encode("utf-8"), mode)


def strict_json_dumps(data: Any, **kwargs: Any) -> str:
    """``json.dumps`` that refuses NaN/Infinity (they are not JSON; other parsers reject the file)."""
    try:
        return json.dumps(data, allow_nan=False, **kwargs)
    except ValueError as exc:
        if "JSON compliant" not in str(exc):
            raise
        raise NonFiniteJSONError(f"refusing to write a non-finite number at {_first_non_finite(data, '')}; "
                                 "nothing was written") from None


class NonFiniteJSONError(OfsError, ValueError):
    """A value to be written as JSON is NaN or infinite."""


class OutputPathError(OfsError, ValueError):
    """An output folder cannot be written, or holds results that must not be replaced silently."""


def check_output_dir(out_dir: Path, keep: tuple[str, ...] = (), force: bool = False, option: str = "-o") -> None:
    """Before any work: ``out_dir`` is (or can become) a writable folder, holding none of ``keep`` unless ``force``."""
    base = out_dir
    while not base.exists() and base != base.parent:
        base = base.parent
    if not base.is_dir():
        raise OutputPathError(f"{option} {out_dir}: {base} is a file, not a folder")
    try:
        os.rmdir(tempfile.mkdtemp(dir=base, prefix=".ofs-write-probe-"))
    except OSError as exc:
        raise OutputPathError(f"{option} {out_dir}: cannot write in {base} ({exc.strerror or exc})") from None
    found = [name for name in keep if (out_dir / name).exists()] if out_dir.is_dir() else []
    if found and not force:
        raise OutputPathError(f"{out_dir} already holds {', '.join(found)}; pass --force to replace it")


def write_file_synced(path: Path, data: bytes, mode: int = 0o644) -> None:
    """Write and fsync one file (inside a staging folder, where nobody reads it yet)."""
    with open(path, "wb") as fh:
        fh.write(data)
        fh.flush()
        os.fsync(fh.fileno())
    os.chmod(path, mode)


def _first_non_finite(value: Any, path: str) -> str | None:
    if isinstance(value, float) and not math.isfinite(value):
        return f"{path or 'top level'} = {value}"
    items = value.items() if isinstance(value, dict) else enumerate(value) if isinstance(value, (list, tuple)) else ()
    for key, item in items:
        found = _first_non_finite(item, f"{path}[{key}]" if isinstance(key, int) else f"{path}.{key}".lstrip("."))
        if found:
            return found
    return None


def _reject_constant(name: str) -> Any:
    raise ValueError(f"{name} is not a JSON number")


def read_json(path: Path, error: type[Exception], what: str) -> Any:
    """Parse a JSON file strictly (no NaN/Infinity); any unreadable or unparsable file raises ``error``, one line."""
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise error(f"{path}: no such {what}") from None
    except IsADirectoryError:
        raise error(f"{path}: is a directory, not a {what}") from None
    except UnicodeDecodeError as exc:
        raise error(f"{path}: not valid JSON (not UTF-8 text: byte {exc.start})") from None
    except OSError as exc:
        raise error(f"{_short(path)}: cannot read the {what} ({exc.strerror or exc})") from None
    try:
        return json.loads(text, parse_constant=_reject_constant)
    except json.JSONDecodeError as exc:
        raise error(f"{path}: not valid JSON ({exc})") from None
    except ValueError as exc:
        raise error(f"{path}: not valid JSON ({exc})") from None
    except RecursionError:
        raise error(f"{path}: not valid JSON (nested too deeply)") from None


def _short(path: Path) -> str:
    """A path for an error line (a 5000-character name is cut)."""
    text = str(path)
    return text if len(text) <= 120 else text[:60] + "…" + text[-40:]


@contextmanager
def native_output_to_log(logger: logging.Logger) -> Iterator[None]:
    """Capture what libraries print on fd 1/2 and sys.stdout/err (open3d's ``RPly:`` lines); log it at debug level."""
    sys.stdout.flush()
    sys.stderr.flush()
    import contextlib
    import io

    saved = [os.dup(1), os.dup(2)]
    text = io.StringIO()  # open3d's logger prints through Python's sys.stdout
    with tempfile.TemporaryFile() as sink:
        try:
            os.dup2(sink.fileno(), 1)
            os.dup2(sink.fileno(), 2)
            with contextlib.redirect_stdout(text), contextlib.redirect_stderr(text):
                yield
        finally:
            _flush_c_stdio()  # C/C++ buffers still hold lines meant for the captured descriptors
            os.dup2(saved[0], 1)
            os.dup2(saved[1], 2)
            for fd in saved:
                os.close(fd)
            sink.seek(0)
            for line in (sink.read().decode("utf-8", "replace") + text.getvalue()).splitlines():
                logger.debug("native: %s", line)


def _flush_c_stdio() -> None:
    import ctypes

    try:
        ctypes.CDLL(None).fflush(None)
    except (OSError, AttributeError):
        pass


STAGING_MARK = ".staging-"
STALE_TEMP_AGE_S = 60.0  # an atomic write lives for milliseconds; a temp file this old was left by a crash


@contextmanager
def staged_directory(target: Path, last: tuple[str, ...] = ()) -> Iterator[Path]:
    """A hidden folder beside ``target`` to write into; on success it becomes ``target``, on error it vanishes.

    A missing or empty ``target`` is replaced by one ``rename`` (readers see all files or none). Into a
    folder that already holds other files, each entry is renamed into place, ``last`` ones at the end
    (the file that names the others, e.g. ``mission.json``). Stale staging folders and temp files left by
    a crashed run are removed first.
    """
    target.parent.mkdir(parents=True, exist_ok=True)
    remove_stale_temp(target)
    staging = Path(tempfile.mkdtemp(dir=target.parent, prefix=f".{target.name[:100]}{STAGING_MARK}{os.getpid()}-"))
    try:
        os.chmod(staging, 0o755)  # mkdtemp makes 0700; outputs are meant to be shared
        yield staging
        _publish(staging, target, last)
    finally:
        if staging.exists():
            import shutil

            shutil.rmtree(staging, ignore_errors=True)


def _publish(staging: Path, target: Path, last: tuple[str, ...]) -> None:
    import shutil

    try:
        os.rename(staging, target)  # atomic when target is missing or an empty folder
        return
    except OSError:
        if not target.is_dir():
            raise
    entries = sorted(staging.iterdir(), key=lambda p: (p.name in last, last.index(p.name) if p.name in last else 0))
    for entry in entries:
        dest = target / entry.name
        if entry.is_dir() and dest.is_dir():
            old = target / f".{entry.name[:100]}.old-{os.getpid()}"
            os.rename(dest, old)
            os.rename(entry, dest)
            shutil.rmtree(old, ignore_errors=True)
        else:
            os.replace(entry, dest)


def remove_stale_temp(target: Path) -> list[Path]:
    """Remove staging folders of dead processes beside ``target`` and old ``.NAME.*.tmp`` files inside it."""
    import shutil
    import time

    removed = []
    prefix = f".{target.name[:100]}{STAGING_MARK}"
    for path in target.parent.glob(f"{glob.escape(prefix)}*"):
        pid = path.name[len(prefix):].split("-", 1)[0]
        if path.is_dir() and pid.isdigit() and not _alive(int(pid)):
            shutil.rmtree(path, ignore_errors=True)
            removed.append(path)
    if target.is_dir():
        now = time.time()
        for path in target.glob(".*.tmp"):
            try:
                if path.is_file() and now - path.stat().st_mtime > STALE_TEMP_AGE_S:
                    path.unlink()
                    removed.append(path)
            except OSError:
                continue
    return removed


def _alive(pid: int) -> bool:
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True
