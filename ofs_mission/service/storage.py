"""SQLite rows plus a durable file store under ``DIR/surveys/<id>/``.

A frame is written to a temp file, fsynced, renamed to a server-chosen name (its SHA-256), the
directory fsynced, and only then its row committed; the last two are shared by the uploads that arrive
together (``commits.py``: one directory fsync and one SQLite commit per batch, each upload answered only
once its batch is durable). A process killed at any point therefore leaves
either no capture row (and at worst an unreferenced file or a temp file, removed at the next start)
or a whole one. No client-supplied string is ever used as a path. Frames are shared by hash between
capture ids; a file is unlinked only when no row and no in-flight request refers to it. Everything
under DIR is private to its owner (0700 folders, 0600 files, the database and its WAL included).
"""

from __future__ import annotations

import json
import logging
import os
import re
import secrets
import shutil
import sqlite3
import stat
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ofs_mission.fileio import atomic_write_bytes, atomic_write_text
from ofs_mission.service.commits import GroupCommit

log = logging.getLogger(__name__)
SERVER_ID = re.compile(r"^[0-9a-f]{12}$")
CAPTURE_ID = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._-]{0,127}$")

_SCHEMA = """
CREATE TABLE IF NOT EXISTS surveys (
  id TEXT PRIMARY KEY, name TEXT NOT NULL, created_at REAL NOT NULL, request_json TEXT NOT NULL);
CREATE TABLE IF NOT EXISTS captures (
  seq INTEGER PRIMARY KEY AUTOINCREMENT, survey_id TEXT NOT NULL, capture_id TEXT NOT NULL,
  sortie INTEGER NOT NULL, leg INTEGER NOT NULL, sha256 TEXT NOT NULL, meta_hash TEXT NOT NULL,
  meta_json TEXT NOT NULL, stored_name TEXT NOT NULL, size_bytes INTEGER NOT NULL,
  content_type TEXT NOT NULL, received_at REAL NOT NULL, UNIQUE (survey_id, capture_id));
CREATE TABLE IF NOT EXISTS jobs (
  id TEXT PRIMARY KEY, survey_id TEXT NOT NULL, kind TEXT NOT NULL, params_json TEXT NOT NULL,
  state TEXT NOT NULL, created_at REAL NOT NULL, started_at REAL, finished_at REAL,
  result_json TEXT, error TEXT);
CREATE INDEX IF NOT EXISTS captures_by_sortie ON captures (survey_id, sortie);
"""


def new_id() -> str:
    """A server-made identifier (12 hex digits): the only kind of name that becomes a path."""
    return secrets.token_hex(6)


@dataclass(frozen=True)
class StoredCapture:
    """One committed capture row."""

    seq: int
    capture_id: str
    sortie: int
    leg: int
    sha256: str
    meta_hash: str
    metadata: dict[str, Any]
    stored_name: str
    size_bytes: int
    content_type: str
    received_at: float

    def to_dict(self) -> dict[str, Any]:
        """JSON view of the row (what the API lists)."""
        return {"seq": self.seq, "id": self.capture_id, "sortie": self.sortie, "leg": self.leg,
                "sha256": self.sha256, "size_bytes": self.size_bytes, "content_type": self.content_type,
                "received_at": self.received_at, "metadata": self.metadata}


class Store:
    """All persistent state of the service; safe to share between request threads."""

    def __init__(self, data_dir: Path) -> None:
        self.data_dir = Path(data_dir)
        self.surveys_dir = self.data_dir / "surveys"
        private_dir(self.data_dir)
        private_dir(self.surveys_dir)
        self._lock = threading.Lock()  # the reading connection and the in-flight frames below
        self._pending: dict[tuple[str, str], int] = {}  # (survey, stored name) → requests storing it now
        db_path = self.data_dir / "ofs.db"
        os.close(os.open(db_path, os.O_WRONLY | os.O_CREAT, 0o600))  # SQLite gives its WAL and -shm this mode
        self._writer = GroupCommit(db_path, _SCHEMA)  # every write, durable when it returns
        self._db = sqlite3.connect(db_path, check_same_thread=False, isolation_level=None)
        self._db.execute("PRAGMA query_only=ON")  # reads only: WAL readers never wait for the writer's fsyncs
        for path in (db_path, *(db_path.with_name(db_path.name + end) for end in ("-wal", "-shm"))):
            if path.exists() and _tighten(path, 0o600):  # a database made by an older version
                log.warning("%s was readable by other users; made it 0600", path)

    def close(self) -> None:
        """Commit what is queued and close both database connections."""
        self._writer.close()
        with self._lock:
            self._db.close()

    # ---- surveys -------------------------------------------------------------------------------
    def survey_dir(self, survey_id: str) -> Path:
        """The directory of a survey; refuses anything but a server-made id."""
        if not SERVER_ID.match(survey_id):
            raise KeyError(survey_id)
        return self.surveys_dir / survey_id

    def add_survey(self, name: str, mission_dict: dict[str, Any], request: dict[str, Any]) -> str:
        """Write the mission file, then commit the row; returns the new survey id."""
        survey_id = new_id()
        folder = self.survey_dir(survey_id)
        text = json.dumps(mission_dict, indent=1, allow_nan=False) + "\n"  # NaN is not JSON: refused before any file
        private_dir(folder)
        private_dir(folder / "frames")
        atomic_write_text(folder / "mission.json", text, mode=0o600)
        self._writer.write("INSERT INTO surveys VALUES (?, ?, ?, ?)",
                           (survey_id, name, time.time(), json.dumps(request)))
        return survey_id

    def survey_row(self, survey_id: str) -> dict[str, Any] | None:
        """The survey's row, or None (also for ids that are not server-made)."""
        if not SERVER_ID.match(survey_id):
            return None
        with self._lock:
            row = self._db.execute("SELECT id, name, created_at FROM surveys WHERE id = ?",
                                   (survey_id,)).fetchone()
        return None if row is None else {"id": row[0], "name": row[1], "created_at": row[2]}

    def list_surveys(self) -> list[dict[str, Any]]:
        """All surveys, oldest first, with their capture counts."""
        with self._lock:
            rows = self._db.execute(
                "SELECT s.id, s.name, s.created_at, COUNT(c.seq) FROM surveys s "
                "LEFT JOIN captures c ON c.survey_id = s.id GROUP BY s.id ORDER BY s.created_at").fetchall()
        return [{"id": r[0], "name": r[1], "created_at": r[2], "capture_count": r[3]} for r in rows]

    def survey_request(self, survey_id: str) -> dict[str, Any]:
        """The request a survey was made from (a reacquisition survey: its parent survey and quality job)."""
        with self._lock:
            row = self._db.execute("SELECT request_json FROM surveys WHERE id = ?", (survey_id,)).fetchone()
        return {} if row is None else dict(json.loads(row[0]))

    def mission_path(self, survey_id: str) -> Path:
        """Where the survey's ``ofs.mission/1`` file lives."""
        return self.survey_dir(survey_id) / "mission.json"

    # ---- captures ------------------------------------------------------------------------------
    def get_capture(self, survey_id: str, capture_id: str) -> StoredCapture | None:
        """One committed capture by its client id, or None."""
        with self._lock:
            row = self._db.execute(
                "SELECT seq, capture_id, sortie, leg, sha256, meta_hash, meta_json, stored_name, size_bytes, "
                "content_type, received_at FROM captures WHERE survey_id = ? AND capture_id = ?",
                (survey_id, capture_id)).fetchone()
        return None if row is None else _capture(row)

    def list_captures(self, survey_id: str) -> list[StoredCapture]:
        """The survey's committed captures in arrival order."""
        with self._lock:
            rows = self._db.execute(
                "SELECT seq, capture_id, sortie, leg, sha256, meta_hash, meta_json, stored_name, size_bytes, "
                "content_type, received_at FROM captures WHERE survey_id = ? ORDER BY seq",
                (survey_id,)).fetchall()
        return [_capture(r) for r in rows]

    def capture_count(self, survey_id: str) -> int:
        """How many captures of the survey are committed."""
        with self._lock:
            return int(self._db.execute("SELECT COUNT(*) FROM captures WHERE survey_id = ?",
                                        (survey_id,)).fetchone()[0])

    def sortie_capture_count(self, survey_id: str, sortie: int) -> int:
        """How many captures of one sortie (0-based) are committed."""
        with self._lock:
            return int(self._db.execute("SELECT COUNT(*) FROM captures WHERE survey_id = ? AND sortie = ?",
                                        (survey_id, sortie)).fetchone()[0])

    def add_capture(self, survey_id: str, capture_id: str, sortie: int, leg: int, sha256: str,
                    meta_hash: str, metadata: dict[str, Any], data: bytes, content_type: str,
                    suffix: str) -> tuple[StoredCapture, bool]:
        """Store a frame durably, then commit its row; ``(capture, created)``.

        When the id already exists (another request won the race) nothing new is committed and the
        existing row comes back with ``created=False``; the caller compares the hashes.
        """
        existing = self.get_capture(survey_id, capture_id)
        if existing is not None:
            return existing, False
        stored_name = sha256 + suffix
        frames = self.survey_dir(survey_id) / "frames"
        key = (survey_id, stored_name)
        with self._lock:  # from here until the row is in (or given up) nobody may unlink the shared file
            self._pending[key] = self._pending.get(key, 0) + 1
        try:
            if not (frames / stored_name).exists():
                # temp file, fsync, rename (0600); the batch's commit fsyncs the folder
                atomic_write_bytes(frames / stored_name, data, mode=0o600, fsync_dir=False)
            now = time.time()
            written = self._writer.write(
                "INSERT INTO captures (survey_id, capture_id, sortie, leg, sha256, meta_hash, meta_json, "
                "stored_name, size_bytes, content_type, received_at) VALUES (?,?,?,?,?,?,?,?,?,?,?)",
                (survey_id, capture_id, sortie, leg, sha256, meta_hash, json.dumps(metadata), stored_name,
                 len(data), content_type, now), sync_dir=frames)
            with self._lock:
                self._release(key)
        except BaseException as exc:  # lost the race for this id (IntegrityError) or failed to write
            self._drop_if_unreferenced(key)
            winner = self.get_capture(survey_id, capture_id) if isinstance(exc, sqlite3.IntegrityError) else None
            if winner is None:
                raise
            return winner, False
        return StoredCapture(seq=written.lastrowid, capture_id=capture_id, sortie=sortie, leg=leg,
                             sha256=sha256, meta_hash=meta_hash, metadata=metadata, stored_name=stored_name,
                             size_bytes=len(data), content_type=content_type, received_at=now), True

    def _release(self, key: tuple[str, str]) -> None:
        """One in-flight store of ``key`` is over (call with the lock held)."""
        left = self._pending.pop(key) - 1
        if left:
            self._pending[key] = left

    def _drop_if_unreferenced(self, key: tuple[str, str]) -> None:
        """Give up one in-flight store; unlink the file only if no row and no other request needs it."""
        survey_id, stored_name = key
        with self._lock:
            self._release(key)
            if self._pending.get(key):
                return  # another request found (or is writing) this very file and will commit a row for it
            used = self._db.execute("SELECT 1 FROM captures WHERE survey_id = ? AND stored_name = ?",
                                    (survey_id, stored_name)).fetchone()
            if used is None:
                (self.survey_dir(survey_id) / "frames" / stored_name).unlink(missing_ok=True)

    # ---- jobs ----------------------------------------------------------------------------------
    def add_job(self, survey_id: str, kind: str, params: dict[str, Any]) -> str:
        """A queued job row; returns its new id."""
        job_id = new_id()
        self._writer.write("INSERT INTO jobs (id, survey_id, kind, params_json, state, created_at) "
                           "VALUES (?, ?, ?, ?, 'queued', ?)",
                           (job_id, survey_id, kind, json.dumps(params), time.time()))
        return job_id

    def set_job(self, job_id: str, state: str, result: dict[str, Any] | None = None,
                error: str | None = None) -> None:
        """Move a job to ``state`` (running, done, failed) with its result or error."""
        column = "started_at" if state == "running" else "finished_at"
        self._writer.write(f"UPDATE jobs SET state = ?, {column} = ?, result_json = ?, error = ? WHERE id = ?",
                           (state, time.time(), None if result is None else json.dumps(result), error, job_id))

    def get_job(self, job_id: str) -> dict[str, Any] | None:
        """One job by id, or None."""
        if not SERVER_ID.match(job_id):
            return None
        with self._lock:
            row = self._db.execute("SELECT id, survey_id, kind, params_json, state, created_at, started_at, "
                                   "finished_at, result_json, error FROM jobs WHERE id = ?", (job_id,)).fetchone()
        return None if row is None else _job(row)

    def latest_job(self, survey_id: str, kind: str, state: str = "done") -> dict[str, Any] | None:
        """The newest job of ``kind`` in ``state`` for the survey, or None."""
        with self._lock:
            row = self._db.execute("SELECT id, survey_id, kind, params_json, state, created_at, started_at, "
                                   "finished_at, result_json, error FROM jobs WHERE survey_id = ? AND kind = ? "
                                   "AND state = ? ORDER BY created_at DESC LIMIT 1",
                                   (survey_id, kind, state)).fetchone()
        return None if row is None else _job(row)

    def list_jobs(self, survey_id: str, kind: str | None = None) -> list[dict[str, Any]]:
        """The survey's jobs (of one kind, or all), oldest first, without their results."""
        with self._lock:
            rows = self._db.execute("SELECT id, survey_id, kind, params_json, state, created_at, started_at, "
                                    "finished_at, NULL, error FROM jobs WHERE survey_id = ? "
                                    "AND (? IS NULL OR kind = ?) ORDER BY created_at",
                                    (survey_id, kind, kind)).fetchall()
        return [_job(r) for r in rows]

    # ---- start-up recovery ---------------------------------------------------------------------
    def recover(self) -> dict[str, int]:
        """Remove what a killed process left behind: temp files, unreferenced frames, dead jobs."""
        counts = {"orphan_surveys": 0, "temp_files": 0, "orphan_files": 0, "missing_rows": 0, "interrupted_jobs": 0}
        with self._lock:
            rows = self._db.execute("SELECT seq, survey_id, stored_name FROM captures").fetchall()
        counts["interrupted_jobs"] = self._writer.write(
            "UPDATE jobs SET state = 'failed', error = 'interrupted by a restart', finished_at = ? "
            "WHERE state IN ('queued', 'running')", (time.time(),)).rowcount
        referenced = {(survey, name) for _, survey, name in rows}
        with self._lock:
            known = {r[0] for r in self._db.execute("SELECT id FROM surveys").fetchall()}
        for folder in list(self.surveys_dir.iterdir()):
            if folder.name not in known:  # killed between writing the mission file and its row
                shutil.rmtree(folder) if folder.is_dir() else folder.unlink()
                counts["orphan_surveys"] += 1
                continue
            loose = int(_tighten(folder, 0o700))  # older versions left surveys readable by everyone
            for path in folder.rglob("*"):
                loose += _tighten(path, 0o700 if path.is_dir() else 0o600)
                if path.is_file() and path.name.endswith(".tmp"):
                    path.unlink()
                    counts["temp_files"] += 1
                elif path.is_file() and path.parent.name == "frames" and (folder.name, path.name) not in referenced:
                    path.unlink()
                    counts["orphan_files"] += 1
            if loose:
                log.warning("%s: %d files or folders were open to other users; made them private", folder, loose)
        for seq, survey, name in rows:
            if not (self.surveys_dir / survey / "frames" / name).is_file():
                self._writer.write("DELETE FROM captures WHERE seq = ?", (seq,))
                counts["missing_rows"] += 1
        if any(counts.values()):
            log.warning("start-up recovery: %s", counts)
        return counts


def private_dir(path: Path) -> None:
    """Make ``path`` (and missing parents) a directory only its owner can enter: 0700, tightened if looser."""
    path.mkdir(mode=0o700, parents=True, exist_ok=True)
    if _tighten(path, 0o700):
        log.warning("%s was open to other users; made it 0700", path)


def _tighten(path: Path, mode: int) -> bool:
    """Give ``path`` exactly ``mode`` when the group or others have any access; whether it had to."""
    if stat.S_IMODE(path.stat().st_mode) & 0o077:
        path.chmod(mode)
        return True
    return False


def _capture(row: tuple) -> StoredCapture:
    return StoredCapture(seq=row[0], capture_id=row[1], sortie=row[2], leg=row[3], sha256=row[4],
                         meta_hash=row[5], metadata=json.loads(row[6]), stored_name=row[7],
                         size_bytes=row[8], content_type=row[9], received_at=row[10])


def _job(row: tuple) -> dict[str, Any]:
    return {"id": row[0], "survey_id": row[1], "kind": row[2], "params": json.loads(row[3]), "state": row[4],
            "created_at": row[5], "started_at": row[6], "finished_at": row[7],
            "result": None if row[8] is None else json.loads(row[8]), "error": row[9]}
