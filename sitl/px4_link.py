"""Link helpers for the PX4 runner: our own tlog of everything received, and PX4 stopped on SIGTERM."""

from __future__ import annotations

import signal
import struct
import threading
import time
from pathlib import Path
from typing import Any


class stop_on_sigterm:  # noqa: N801 - used as a context manager
    """While flying: SIGTERM raises SystemExit (SIGINT already raises KeyboardInterrupt), so the ``with``
    around ``Px4Process`` stops PX4 instead of leaving it orphaned, holding the ports."""

    def __enter__(self) -> None:
        self.previous = None
        if threading.current_thread() is threading.main_thread():
            self.previous = signal.signal(signal.SIGTERM, _raise_exit)

    def __exit__(self, *exc: object) -> None:
        if self.previous is not None:
            signal.signal(signal.SIGTERM, self.previous)


def _raise_exit(signum: int, _frame: Any) -> None:
    raise SystemExit(128 + signum)


class TlogWriter:
    """Every message ``conn`` receives, written as a tlog (8-byte big-endian µs timestamp + the raw packet).

    pymavlink's own ``setup_logfile`` never writes on its UDP receive path, so we do it ourselves.
    """

    def __init__(self, path: Path) -> None:
        self.path = Path(path)
        self.file = open(self.path, "wb")  # noqa: SIM115 - closed by close()
        self.count = 0

    def write(self, msg: Any) -> None:
        if msg is None or self.file.closed or msg.get_type() == "BAD_DATA":
            return
        self.file.write(struct.pack(">Q", int(time.time() * 1e6)) + bytes(msg.get_msgbuf()))
        self.count += 1

    def close(self) -> None:
        if not self.file.closed:
            self.file.close()


def record_tlog(conn: Any, path: Path) -> TlogWriter:
    """Make ``conn`` write every received message to the tlog at ``path`` (recv_match reads via recv_msg)."""
    writer = TlogWriter(path)
    receive = conn.recv_msg

    def recv_msg() -> Any:
        msg = receive()
        writer.write(msg)
        return msg

    conn.recv_msg = recv_msg
    return writer
