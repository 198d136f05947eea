"""Group commit: concurrent uploads share one directory fsync and one SQLite commit, and none is answered before
its batch is durable; a failed batch answers none of its writes; a kill inside a batch leaves none of it."""

from __future__ import annotations

import hashlib
import os
import sqlite3
import stat
import subprocess
import sys
import textwrap
import threading

import pytest

from ofs_mission.service import commits
from ofs_mission.service.storage import Store


def _frame(i: int) -> tuple[bytes, str]:
    data = b"\xff\xd8\xff" + i.to_bytes(4, "big") * 500
    return data, hashlib.sha256(data).hexdigest()


def _add(store: Store, sid: str, cid: str, i: int):  # type: ignore[no-untyped-def]
    data, sha = _frame(i)
    return store.add_capture(sid, cid, 0, 0, sha, "m" + cid, {"id": cid}, data, "image/jpeg", ".jpg")


def _one_then_a_batch(monkeypatch, store: Store, first, rest) -> list:  # type: ignore[no-untyped-def]
    """Run ``first`` and hold its commit in the directory fsync until all of ``rest`` (run in threads meanwhile)
    are queued behind it, so that they make exactly one batch; what each call returned or raised."""
    real, holding, first_call = commits.fsync_dir, threading.Event(), [True]

    def held(folder):  # type: ignore[no-untyped-def]
        if first_call[0]:
            first_call[0] = False
            holding.set()
            for _ in range(1000):
                with store._writer._cond:
                    if len(store._writer._queue) >= len(rest):
                        break
                threading.Event().wait(0.01)
        real(folder)

    monkeypatch.setattr(commits, "fsync_dir", held)
    calls = [first, *rest]
    results: list = [None] * len(calls)

    def one(k: int) -> None:
        results[k] = _outcome(calls[k])

    threads = [threading.Thread(target=one, args=(k,)) for k in range(len(calls))]
    threads[0].start()
    assert holding.wait(30)
    for t in threads[1:]:
        t.start()
    for t in threads:
        t.join(30)
    monkeypatch.setattr(commits, "fsync_dir", real)
    return results


def _outcome(call):  # type: ignore[no-untyped-def]
    """What one caller got: its result, or the exception it raised."""
    try:
        return call()
    except Exception as exc:  # noqa: BLE001 - the test looks at what each caller got
        return exc


def _in_threads(calls) -> list:  # type: ignore[no-untyped-def]
    results: list = [None] * len(calls)

    def one(k: int) -> None:
        results[k] = _outcome(calls[k])

    threads = [threading.Thread(target=one, args=(k,)) for k in range(len(calls))]
    for t in threads:
        t.start()
    for t in threads:
        t.join(30)
    return results


def test_eight_concurrent_uploads_take_two_commits_and_all_survive_a_reopen(tmp_path, monkeypatch):
    store = Store(tmp_path)
    sid = store.add_survey("x", {"schema": "none"}, {})
    before = store._writer.batches, store._writer.statements
    results = _one_then_a_batch(monkeypatch, store, lambda: _add(store, sid, "c0", 0),
                                [lambda i=i: _add(store, sid, f"c{i}", i) for i in range(1, 8)])
    assert all(created for _, created in results)
    assert (store._writer.batches - before[0], store._writer.statements - before[1]) == (2, 8)
    assert sorted(c.seq for c, _ in results) == sorted({c.seq for c, _ in results})  # distinct row ids
    store.close()
    reopened = Store(tmp_path)
    assert reopened.recover()["missing_rows"] == 0
    rows = {c.capture_id: c for c in reopened.list_captures(sid)}
    assert sorted(rows) == [f"c{i}" for i in range(8)]
    for i in range(8):
        data = (tmp_path / "surveys" / sid / "frames" / rows[f"c{i}"].stored_name).read_bytes()
        assert data == _frame(i)[0]
    reopened.close()


def test_a_duplicate_id_in_a_batch_fails_alone(tmp_path, monkeypatch):
    store = Store(tmp_path)
    sid = store.add_survey("x", {"schema": "none"}, {})
    batches = store._writer.batches
    # behind the first write, one batch: two writes of id "dup" (different frames) and one of "b"
    results = _one_then_a_batch(monkeypatch, store, lambda: _add(store, sid, "a", 0),
                                [lambda: _add(store, sid, "dup", 1), lambda: _add(store, sid, "dup", 2),
                                 lambda: _add(store, sid, "b", 3)])
    assert store._writer.batches - batches == 2
    created = [r[1] for r in results]
    assert created[0] and created[3] and sorted(created[1:3]) == [False, True]
    dup = store.get_capture(sid, "dup")
    assert results[1][0] == dup and results[2][0] == dup  # the loser gets the winner's row back (→ 200 or 409)
    assert [c.capture_id for c in store.list_captures(sid)].count("dup") == 1
    names = sorted(p.name for p in (tmp_path / "surveys" / sid / "frames").iterdir())
    assert names == sorted(c.stored_name for c in store.list_captures(sid))  # the loser's frame is gone
    store.close()


def test_a_batch_whose_fsync_fails_answers_none_of_its_writes(tmp_path, monkeypatch):
    store = Store(tmp_path)
    sid = store.add_survey("x", {"schema": "none"}, {})
    _add(store, sid, "before", 0)

    def broken(folder):  # type: ignore[no-untyped-def]
        raise OSError(5, "Input/output error")

    monkeypatch.setattr(commits, "fsync_dir", broken)
    results = _in_threads([lambda i=i: _add(store, sid, f"lost{i}", i + 1) for i in range(4)])
    assert all(isinstance(r, OSError) for r in results)
    monkeypatch.undo()
    assert [c.capture_id for c in store.list_captures(sid)] == ["before"]
    assert len(list((tmp_path / "surveys" / sid / "frames").iterdir())) == 1  # no frame left without a row
    assert _add(store, sid, "after", 9)[1]  # the store still works
    store.close()


def test_an_upload_returns_only_after_its_frame_folder_and_commit_are_synced(tmp_path, monkeypatch):
    store = Store(tmp_path)
    sid = store.add_survey("x", {"schema": "none"}, {})
    events: list[str] = []
    real_fsync, real_replace = os.fsync, os.replace

    def fsync(fd: int) -> None:
        real_fsync(fd)
        events.append("fsync dir" if stat.S_ISDIR(os.fstat(fd).st_mode) else "fsync file")

    def replace(a, b) -> None:  # type: ignore[no-untyped-def]
        real_replace(a, b)
        events.append("rename")

    monkeypatch.setattr(os, "fsync", fsync)
    monkeypatch.setattr(os, "replace", replace)
    store._writer._db.set_trace_callback(lambda sql: events.append(sql) if sql in ("BEGIN IMMEDIATE", "COMMIT")
                                         else None)
    _add(store, sid, "c1", 1)
    events.append("returned")
    assert events == ["fsync file", "rename", "fsync dir", "BEGIN IMMEDIATE", "COMMIT", "returned"]
    assert store._writer._db.execute("PRAGMA synchronous").fetchone()[0] == 2  # FULL: the commit fsyncs the WAL
    store.close()


CRASHER = textwrap.dedent("""
    import hashlib, os, sys, threading
    from pathlib import Path
    from ofs_mission.service import commits
    from ofs_mission.service.storage import Store
    data_dir, survey_id = Path(sys.argv[1]), sys.argv[2]
    store = Store(data_dir)
    real_fsync_dir, holding, commits_seen = commits.fsync_dir, threading.Event(), []
    def at_statement(sql):  # the real commit path; killed as the batch of c1..c3 starts its COMMIT
        if sql == "COMMIT":
            commits_seen.append(sql)
            if len(commits_seen) == 2:
                os._exit(9)
    store._writer._db.set_trace_callback(at_statement)
    def held(folder):  # c0's commit (the first) waits until c1..c3 are queued behind it
        if not holding.is_set():
            holding.set()
            while len(store._writer._queue) < 3:
                threading.Event().wait(0.01)
        real_fsync_dir(folder)
    commits.fsync_dir = held
    def add(i):
        data = b"\\xff\\xd8\\xff" + bytes([i]) * 3000
        store.add_capture(survey_id, f"c{i}", 0, 0, hashlib.sha256(data).hexdigest(), "m", {}, data,
                          "image/jpeg", ".jpg")
    threads = [threading.Thread(target=add, args=(i,)) for i in range(4)]
    threads[0].start()
    holding.wait(30)
    for t in threads[1:]:
        t.start()
    for t in threads:
        t.join()
    print("all committed")
""")


def test_a_kill_inside_a_batch_leaves_none_of_it(tmp_path):
    store = Store(tmp_path)
    sid = store.add_survey("x", {"schema": "none"}, {})
    store.close()
    run = subprocess.run([sys.executable, "-c", CRASHER, str(tmp_path), sid], capture_output=True, text=True,
                         timeout=60)
    assert run.returncode == 9, run.stderr
    store = Store(tmp_path)
    counts = store.recover()
    assert [c.capture_id for c in store.list_captures(sid)] == ["c0"]
    assert counts["orphan_files"] == 3 and counts["missing_rows"] == 0
    assert [p.name for p in (tmp_path / "surveys" / sid / "frames").iterdir()] == [c.stored_name for c in
                                                                                  store.list_captures(sid)]
    store.close()


def test_writes_after_close_are_refused(tmp_path):
    store = Store(tmp_path)
    store.close()
    with pytest.raises(sqlite3.ProgrammingError):
        store.add_survey("x", {"schema": "none"}, {})
