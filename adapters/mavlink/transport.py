"""Upload, download and clear a vehicle's mission; an upload is proven by reading the mission back.

Backends sit behind a small name registry: ``pymavlink`` (our own mission-protocol client, the default)
and ``mavsdk`` (MAVSDK's MissionRaw; imported only when chosen). Connection strings are pymavlink's
(``udpout:127.0.0.1:14540``, ``udpin:0.0.0.0:14550``, ``tcp:host:5760``, ``/dev/ttyUSB0,57600``), checked
by ``parse_connection`` before anything opens. Every transfer ends: besides the silence timeout, a
``Limits`` deadline scales with the item count and a stall detector fails a transfer that stops making
progress (a vehicle re-requesting one item forever).
"""

from __future__ import annotations

import importlib
import logging
import math
import re
import time
from collections.abc import Callable, Sequence
from contextlib import AbstractContextManager
from dataclasses import dataclass
from typing import Protocol

from ofs_mission.adapters.mavlink.items import NAV_TAKEOFF, NAV_WAYPOINT, MissionItem, f32
from ofs_mission.errors import LinkError, MissionFormatError

log = logging.getLogger(__name__)

BACKENDS = {
    "pymavlink": "ofs_mission.adapters.mavlink.protocol",
    "mavsdk": "ofs_mission.adapters.mavlink.mavsdk_backend",
}
ProgressFn = Callable[[str, int, int], None]  # (phase "upload" | "verify", done, total)
DEFAULT_TIMEOUT_S = 5.0
DEFAULT_RETRIES = 2
NETWORK_KINDS = ("udpin", "udpout", "udp", "udpbcast", "tcp", "tcpin")
_SERIAL_DEVICE = re.compile(r"^(/dev/\S+|COM\d+)$", re.IGNORECASE)


@dataclass(frozen=True, kw_only=True)
class Limits:
    """When a transfer that is not silent must still give up (defaults fit a 57600-baud radio)."""

    stall_s: float = 20.0  # longest without progress (a new item requested or read back)
    base_s: float = 30.0  # each upload / read-back must finish within base_s + per_item_s × items
    per_item_s: float = 0.5
    sysid_gap_s: float = 2.5  # target heartbeat missing this long while another autopilot beats: sysid changed

    def deadline_s(self, items: int) -> float:
        """The overall time one transfer of ``items`` items may take."""
        return self.base_s + self.per_item_s * items


@dataclass(frozen=True, kw_only=True)
class Connection:
    """A checked connection string: a network endpoint (kind, host, port) or a serial device and baud."""

    kind: str  # one of NETWORK_KINDS, or "serial"
    host: str = ""
    port: int = 0
    device: str = ""
    baud: int = 57600

    @property
    def pymavlink(self) -> str:
        """The string pymavlink's ``mavlink_connection`` opens."""
        return f"{self.device},{self.baud}" if self.kind == "serial" else f"{self.kind}:{self.host}:{self.port}"


def parse_connection(text: str) -> Connection:
    """``udpout:HOST:PORT`` / ``udpin:`` / ``udp:`` / ``tcp:`` / ``tcpin:`` or ``/dev/ttyUSB0[,BAUD]`` → Connection.

    Anything else is a ``LinkError`` naming the problem (pymavlink would open an unknown string as a
    log file, and an out-of-range port only fails deep inside the socket layer).
    """
    text = (text or "").strip()
    if not text:
        raise LinkError("--connect is empty: give udpout:HOST:PORT, udpin:0.0.0.0:PORT, tcp:HOST:PORT "
                        "or a serial device such as /dev/ttyUSB0,57600")
    kind, sep, rest = text.partition(":")
    if sep and kind in NETWORK_KINDS:
        host, colon, port_text = rest.rpartition(":")
        if not colon or not host or not port_text.isdigit():
            raise LinkError(f"connection {text!r} must be {kind}:HOST:PORT")
        port = int(port_text)
        if not 1 <= port <= 65535:
            raise LinkError(f"connection {text!r}: port {port} is outside 1..65535")
        return Connection(kind=kind, host=host, port=port)
    device, comma, baud_text = text.partition(",")
    if _SERIAL_DEVICE.match(device):
        if comma and not (baud_text.isdigit() and int(baud_text) > 0):
            raise LinkError(f"connection {text!r}: baud rate {baud_text!r} is not a positive integer")
        return Connection(kind="serial", device=device, baud=int(baud_text) if comma else 57600)
    raise LinkError(f"connection {text!r} is not udpout:HOST:PORT, udpin:HOST:PORT, udp:, tcp:, tcpin: "
                    "or a serial device (/dev/ttyUSB0,57600, COM3,57600)")


@dataclass(frozen=True, kw_only=True)
class UploadResult:
    """What a verified upload achieved."""

    item_count: int
    retransmissions: int  # messages this side sent again (lost or late answers); 0 where a backend cannot tell
    seconds: float  # upload plus read-back, from the vehicle's first heartbeat on
    verified: bool  # the read-back matched the items sent, item by item
    attempts: int = 1
    backend: str = "pymavlink"


class Session(Protocol):
    """An open link to one vehicle; every backend's ``session()`` yields one."""

    def upload(self, items: Sequence[MissionItem], progress: ProgressFn | None = None) -> int:
        """Send the items; returns the number of retransmitted messages."""

    def download(self, progress: ProgressFn | None = None) -> tuple[list[MissionItem], int]:
        """The vehicle's mission and the number of retransmitted messages."""

    def clear(self) -> None:
        """Delete the vehicle's mission."""


class Backend(Protocol):
    """A backend module: ``session(connection, timeout_s=...)`` is a context manager yielding a Session."""

    def session(self, connection: str, *, timeout_s: float, limits: Limits) -> AbstractContextManager[Session]:
        """Open a link to the vehicle (waits for its heartbeat)."""


def get_backend(name: str) -> Backend:
    """The backend module registered as ``name``."""
    if name not in BACKENDS:
        raise LinkError(f"unknown MAVLink backend {name!r} (choose {', '.join(BACKENDS)})")
    return importlib.import_module(BACKENDS[name])  # type: ignore[return-value]


def upload(connection: str, items: Sequence[MissionItem], *, backend: str = "pymavlink",
           timeout_s: float = DEFAULT_TIMEOUT_S, retries: int = DEFAULT_RETRIES,
           progress: ProgressFn | None = None, limits: Limits | None = None) -> UploadResult:
    """Upload ``items``, read them back and compare; retry the whole transfer up to ``retries`` times.

    ``timeout_s`` is the longest the vehicle may stay silent before the transfer fails; ``limits``
    bounds a transfer that is not silent but makes no progress. A refusal (e.g.
    MAV_MISSION_NO_SPACE) raises ``MissionRejectedError`` at once; silence, a stall, a reboot or a
    changed system id raise ``LinkError``.
    """
    items = list(items)
    if not items:
        raise MissionFormatError("nothing to upload: the mission has no items")
    _check_sequence(items)
    conn = parse_connection(connection).pymavlink
    impl = get_backend(backend)
    resent, last_diff = 0, ""
    with impl.session(conn, timeout_s=timeout_s, limits=limits or Limits()) as link:
        t0 = time.monotonic()  # after the vehicle's heartbeat: transfer time only
        for attempt in range(1, retries + 2):
            resent += link.upload(items, progress)
            stored, n = link.download(progress)
            resent += n
            last_diff = compare(items, stored)
            if not last_diff:
                return UploadResult(item_count=len(items), retransmissions=resent, seconds=time.monotonic() - t0,
                                    verified=True, attempts=attempt, backend=backend)
            log.warning("read-back attempt %d does not match: %s", attempt, last_diff)
    raise LinkError(f"the vehicle's mission does not match what was sent after {retries + 1} attempts: {last_diff}")


def download(connection: str, *, backend: str = "pymavlink", timeout_s: float = DEFAULT_TIMEOUT_S,
             progress: ProgressFn | None = None, limits: Limits | None = None) -> list[MissionItem]:
    """The mission the vehicle holds now."""
    conn = parse_connection(connection).pymavlink
    with get_backend(backend).session(conn, timeout_s=timeout_s, limits=limits or Limits()) as link:
        return link.download(progress)[0]


def clear(connection: str, *, backend: str = "pymavlink", timeout_s: float = DEFAULT_TIMEOUT_S,
          limits: Limits | None = None) -> None:
    """Delete the vehicle's mission (MISSION_CLEAR_ALL, acknowledged)."""
    conn = parse_connection(connection).pymavlink
    with get_backend(backend).session(conn, timeout_s=timeout_s, limits=limits or Limits()) as link:
        link.clear()


def _check_sequence(items: list[MissionItem]) -> None:
    bad = [i for i, it in enumerate(items) if it.seq != i]
    if bad:
        raise MissionFormatError(f"mission items must be numbered 0..{len(items) - 1}; item {bad[0]} has seq "
                                 f"{items[bad[0]].seq}")


def _same_float(a: float, b: float, angle: bool) -> bool:
    a, b = f32(a), f32(b)
    if math.isnan(a) or math.isnan(b):
        return math.isnan(a) and math.isnan(b)
    tol = 1e-4 * max(1.0, abs(a))
    if angle:
        return abs((a - b + 180.0) % 360.0 - 180.0) <= tol
    return abs(a - b) <= tol


def same_item(sent: MissionItem, stored: MissionItem) -> bool:
    """True when the vehicle stores ``sent`` (float32, PX4's yaw wrapping and radian round trip allowed)."""
    ints = ("seq", "frame", "command", "autocontinue", "x", "y", "mission_type")
    if any(getattr(sent, k) != getattr(stored, k) for k in ints):
        return False
    yaw_param = sent.command in (NAV_WAYPOINT, NAV_TAKEOFF)
    return all(_same_float(getattr(sent, k), getattr(stored, k), yaw_param and k == "param4")
               for k in ("param1", "param2", "param3", "param4", "z"))


def compare(sent: Sequence[MissionItem], stored: Sequence[MissionItem]) -> str:
    """'' when ``stored`` holds exactly ``sent``; else the first difference in words.

    An ArduPilot home item (seq 0, NAV_WAYPOINT in MAV_FRAME_GLOBAL) is not compared: the vehicle
    replaces it with its own home.
    """
    if len(sent) != len(stored):
        return f"the vehicle holds {len(stored)} items, {len(sent)} were sent"
    for a, b in zip(sent, stored, strict=True):
        if not a.is_home and not same_item(a, b):
            return f"item {a.seq} differs: sent {a}, vehicle holds {b}"
    return ""
