"""Group commit: the SQLite writes of concurrent requests become one durable transaction.

Every write of the service goes through ``GroupCommit.write``, which returns only once the write is
durable. A caller that finds no commit in progress commits everything queued, its own write included (a
lone upload is committed at once, in its own thread); one that arrives while a commit is in progress
waits, and the first of the waiters then commits all that queued up meanwhile. A batch fsyncs each
directory it names once (the renames of its frames), runs its statements in one transaction and commits
it with ``synchronous=FULL`` (the WAL is fsynced); only then is any caller of the batch answered. A
statement that breaks a constraint fails alone (SQLite undoes just that statement); an error that ends
the transaction fails the whole batch, and nothing of it is acknowledged.
"""

from __future__ import annotations

import logging
import os
import sqlite3
import threading
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class Written:
    """What one committed statement reports: the new row's id and how many rows it changed."""

    lastrowid: int
    rowcount: int


@dataclass
class _Item:
    sql: str
    params: Sequence[Any]
    sync_dir: Path | None
    done: bool = False
    result: Written | BaseException | None = None


class GroupCommit:
    """The service's only writing SQLite connection, shared by whichever caller commits the next batch."""

    def __init__(self, db_path: Path, schema: str = "") -> None:
        self._db = sqlite3.connect(db_path, check_same_thread=False, isolation_level=None)
        self._db.execute("PRAGMA journal_mode=WAL")
        self._db.execute("PRAGMA synchronous=FULL")
        self._db.executescript(schema)
        self._queue: list[_Item] = []
        self._cond = threading.Condition()
        self._committing = False
        self._closed = False
        self.batches = 0  # transactions committed (the tests check that concurrent uploads share them)
        self.statements = 0

    def write(self, sql: str, params: Sequence[Any] = (), sync_dir: Path | None = None) -> Written:
        """Run one statement; returns once it is durable (after ``sync_dir`` is fsynced, if given)."""
        item = _Item(sql, params, sync_dir)
        with self._cond:
            if self._closed:
                raise sqlite3.ProgrammingError("the store is closed")
            self._queue.append(item)
            while not item.done:
                if self._committing:
                    self._cond.wait()
                    continue
                batch, self._queue, self._committing = self._queue, [], True
                self._cond.release()
                try:
                    self._commit(batch)
                finally:
                    self._cond.acquire()
                    self._committing = False
                    self._cond.notify_all()
        if isinstance(item.result, BaseException):
            raise item.result
        assert item.result is not None
        return item.result

    def close(self) -> None:
        """Wait for a commit in progress, then close the connection."""
        with self._cond:
            self._closed = True
            while self._committing:
                self._cond.wait()
            self._db.close()

    def _commit(self, batch: list[_Item]) -> None:
        """Commit one batch and answer each of its items (every item gets an answer, whatever fails)."""
        try:
            outcomes = self._transaction(batch)
        except BaseException as exc:  # the transaction is gone (or never began): nothing of the batch is durable
            self._rollback()
            log.warning("a commit of %d writes failed: %s", len(batch), exc)
            outcomes = [exc] * len(batch)
        else:
            self.batches += 1
            self.statements += len(batch)
        for item, outcome in zip(batch, outcomes, strict=True):
            item.result, item.done = outcome, True

    def _transaction(self, batch: list[_Item]) -> list[Written | BaseException]:
        """fsync the batch's directories, then run its statements in one transaction and commit it."""
        for folder in dict.fromkeys(i.sync_dir for i in batch if i.sync_dir is not None):
            fsync_dir(folder)
        self._db.execute("BEGIN IMMEDIATE")
        outcomes = [self._run(item) for item in batch]
        self._db.execute("COMMIT")
        return outcomes

    def _rollback(self) -> None:
        try:
            if self._db.in_transaction:
                self._db.execute("ROLLBACK")
        except sqlite3.Error:  # closed, or the rollback itself failed: SQLite undoes it at the next open
            pass

    def _run(self, item: _Item) -> Written | BaseException:
        """One statement inside the open transaction; a constraint error is that statement's alone."""
        try:
            cursor = self._db.execute(item.sql, item.params)
        except sqlite3.Error as exc:
            if not self._db.in_transaction:  # SQLite rolled the whole transaction back (disk full, I/O error)
                raise
            return exc
        return Written(int(cursor.lastrowid or 0), cursor.rowcount)


def fsync_dir(folder: Path) -> None:
    """fsync a directory, so the renames and creations in it survive a power cut."""
    fd = os.open(folder, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)
