"""The ``pymavlink`` backend: MAVLink's mission protocol (MISSION_COUNT → MISSION_REQUEST_INT →
MISSION_ITEM_INT → MISSION_ACK) with fast retransmission, so a lossy link still finishes quickly.

The vehicle drives an upload, re-requesting on its own timer (0.25 s in PX4, 0.5 s in MAVSDK, which
gives up after 5 tries); waiting for that makes a 10 %-loss upload of 1,000 items take minutes. So
when no new request arrives within a few smoothed round trips we resend the requested item and a
window after it that widens with each silent round (the vehicle may have taken a speculative item and
its next request may be lost too). PX4 and MAVSDK silently ignore an item whose seq is not the one
they wait for (PX4 ``handle_mission_item_both``; MAVSDK 4.1 measured); ArduPilot answers it with
MAV_MISSION_INVALID_SEQUENCE, which we ignore during a transfer. After RESTART_S of silence the
transfer starts over with MISSION_COUNT. If the final MISSION_ACK is lost, the read-back decides.
Both MISSION_REQUEST and MISSION_REQUEST_INT are answered with MISSION_ITEM_INT (mavlink/mavlink#1389:
a GCS answers the old request with the _INT item).
"""

from __future__ import annotations

import logging
import os
import time
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from typing import Any

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil  # noqa: E402

from ofs_mission.adapters.mavlink import ack  # noqa: E402
from ofs_mission.adapters.mavlink.items import MissionItem  # noqa: E402
from ofs_mission.adapters.mavlink.transport import ProgressFn  # noqa: E402
from ofs_mission.errors import LinkError  # noqa: E402

log = logging.getLogger(__name__)
MAV = mavutil.mavlink
GCS_SYSTEM, GCS_COMPONENT = 255, MAV.MAV_COMP_ID_MISSIONPLANNER
MISSION = MAV.MAV_MISSION_TYPE_MISSION
MIN_GAP_S, MAX_GAP_S = 0.005, 0.5
MAX_AHEAD = 8  # most items a nudge sends past the last request heard
ACK_WAIT_S = 0.3  # silence after the last item before the read-back takes over (the ACK may be lost)
RESTART_S = 1.0  # silence after which an upload starts over with MISSION_COUNT


class Link:
    """One open MAVLink connection to one vehicle, with our own 1 Hz heartbeat."""

    def __init__(self, connection: str, timeout_s: float) -> None:
        self.timeout_s = timeout_s
        try:
            self.conn = mavutil.mavlink_connection(connection, source_system=GCS_SYSTEM,
                                                   source_component=GCS_COMPONENT, autoreconnect=False)
        except Exception as exc:  # pymavlink raises bare OSError/SerialException/ValueError
            raise LinkError(f"cannot open MAVLink connection {connection!r}: {exc}") from None
        self.connection = connection
        self.target = (0, 0)
        self.srtt = 0.005
        self._last_hb = 0.0

    def close(self) -> None:
        """Close the connection."""
        self.conn.close()

    def heartbeat(self, force: bool = False) -> None:
        """Our GCS heartbeat, at most once a second (vehicles drop partners that stay silent)."""
        now = time.monotonic()
        if force or now - self._last_hb >= 1.0:
            self.conn.mav.heartbeat_send(MAV.MAV_TYPE_GCS, MAV.MAV_AUTOPILOT_INVALID, 0, 0, 0)
            self._last_hb = now

    def wait_vehicle(self) -> None:
        """Wait for an autopilot's HEARTBEAT and target it."""
        deadline = time.monotonic() + self.timeout_s
        self.heartbeat(force=True)
        while time.monotonic() < deadline:
            self.heartbeat()
            m = self.conn.recv_match(type="HEARTBEAT", blocking=True, timeout=0.2)
            if m is not None and m.get_srcSystem() != GCS_SYSTEM and m.autopilot != MAV.MAV_AUTOPILOT_INVALID \
                    and m.type != MAV.MAV_TYPE_GCS:
                self.target = (m.get_srcSystem(), m.get_srcComponent())
                return
        raise LinkError(f"no vehicle heartbeat on {self.connection} within {self.timeout_s:g} s")

    def send(self, msg: Any) -> None:
        """Send one MAVLink message."""
        self.conn.mav.send(msg)

    def recv(self, types: Sequence[str], timeout: float) -> Any | None:
        """The next message of ``types`` from the target addressed to us, or None after ``timeout``."""
        deadline = time.monotonic() + timeout
        while True:
            self.heartbeat()
            left = deadline - time.monotonic()
            if left <= 0:
                return None
            m = self.conn.recv_match(type=list(types), blocking=True, timeout=min(left, 0.5))
            if m is None or m.get_srcSystem() != self.target[0]:
                continue
            if getattr(m, "target_system", GCS_SYSTEM) not in (0, GCS_SYSTEM):
                continue
            if getattr(m, "mission_type", MISSION) != MISSION:
                continue
            return m

    def gap(self) -> float:
        """How long to wait for an answer before retransmitting: a few smoothed round trips."""
        return min(MAX_GAP_S, max(MIN_GAP_S, 2.5 * self.srtt + 0.002))

    def sample_rtt(self, seconds: float) -> None:
        """Fold one round-trip sample into the smoothed estimate (TCP's 1/8 gain)."""
        self.srtt = 0.875 * self.srtt + 0.125 * seconds

    def item_msg(self, it: MissionItem) -> Any:
        """MISSION_ITEM_INT for ``it`` addressed to the target."""
        return MAV.MAVLink_mission_item_int_message(*self.target, **it.as_fields())


class _Upload:
    """State of one upload: which item the vehicle asked for last, and what we resent."""

    def __init__(self, link: Link, items: Sequence[MissionItem], progress: ProgressFn | None) -> None:
        self.link, self.progress = link, progress
        self.msgs = [link.item_msg(it) for it in items]
        self.n = len(items)
        self.resent = 0
        self.last_heard = time.monotonic()
        self.deferred: int | None = None  # a MAV_MISSION_ERROR that may only answer a speculative item
        self.start()

    def start(self) -> None:
        """(Re)send MISSION_COUNT and forget progress: the vehicle starts the transfer over."""
        self.last_req = -1  # highest seq requested so far
        self.nudges = 0  # nudges since the last new request
        self.sent_at: dict[int, float] = {}
        self.sent_twice: set[int] = set()
        self.count_sent = time.monotonic()
        self.link.send(MAV.MAVLink_mission_count_message(*self.link.target, self.n, MISSION))

    def send_item(self, seq: int) -> None:
        """Send item ``seq`` and remember when (and whether it went out before)."""
        self.link.send(self.msgs[seq])
        if seq in self.sent_at:
            self.sent_twice.add(seq)
        self.sent_at.setdefault(seq, time.monotonic())

    def on_request(self, seq: int) -> None:
        """Answer a MISSION_REQUEST(_INT) for ``seq``; a new highest request is progress."""
        if seq >= self.n:
            return
        if seq > self.last_req:
            if seq - 1 in self.sent_at and seq - 1 not in self.sent_twice:  # Karn: no ambiguous samples
                self.link.sample_rtt(time.monotonic() - self.sent_at[seq - 1])
            self.last_req, self.nudges = seq, 0
            if self.progress:
                self.progress("upload", seq, self.n)
        else:
            self.resent += 1
        self.send_item(seq)

    def nudge(self, now: float) -> None:
        """Nothing heard for a few round trips: resend the requested item and a growing window after it.

        A speculative item the vehicle accepts makes it request the next, and that request may be lost
        too, so the window widens with each silent round.
        MISSION_COUNT is repeated only after RESTART_S of silence (MAVSDK answers a repeated count with
        BUSY); before that the vehicle, if it got the count, takes a speculative item 0.
        """
        if now - self.last_heard > RESTART_S and now - self.count_sent > RESTART_S:
            self.resent += 1
            self.start()
            return
        self.nudges += 1  # the vehicle may be several items ahead of the last request we heard
        for seq in range(max(self.last_req, 0), min(self.n, self.last_req + 2 + min(self.nudges, MAX_AHEAD))):
            self.send_item(seq)
            self.resent += 1

    def on_ack(self, result: int) -> bool:
        """True when the upload is complete; raises on a refusal."""
        if result == ack.ACCEPTED:
            done = self.last_req >= self.n - 2 and self.n - 1 in self.sent_at
            if done and self.progress:
                self.progress("upload", self.n, self.n)
            return done
        if result == ack.INVALID_SEQUENCE:  # ArduPilot's answer to a speculative item
            return False
        if result == MAV.MAV_MISSION_ERROR and self.sent_at:  # PX4's answer to an item outside a transfer
            self.deferred = result
            return False
        raise ack.rejected(result, f"mission upload of {self.n} items")

    def run(self) -> int:
        """Drive the upload until the vehicle's MISSION_ACK; the number of retransmissions."""
        link = self.link
        while True:
            m = link.recv(("MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK"), link.gap())
            now = time.monotonic()
            if m is None:
                if now - self.last_heard > link.timeout_s:
                    if self.deferred is not None:
                        raise ack.rejected(self.deferred, f"mission upload of {self.n} items")
                    raise LinkError(f"the vehicle stopped answering during the upload (item {max(self.last_req, 0)}"
                                    f" of {self.n}, silent for {link.timeout_s:g} s)")
                if self.last_req >= self.n - 2 and self.n - 1 in self.sent_at and now - self.last_heard > ACK_WAIT_S:
                    log.info("no MISSION_ACK after the last item; the read-back decides")
                    return self.resent
                self.nudge(now)
                continue
            self.last_heard = now
            if m.get_type() != "MISSION_ACK":
                self.deferred = None
                self.on_request(m.seq)
            elif self.on_ack(m.type):
                return self.resent


class Session:
    """The pymavlink backend's transfers over one open link."""

    def __init__(self, link: Link) -> None:
        self.link = link

    def upload(self, items: Sequence[MissionItem], progress: ProgressFn | None = None) -> int:
        """Send ``items``; the number of retransmitted messages."""
        return _Upload(self.link, items, progress).run()

    def download(self, progress: ProgressFn | None = None) -> tuple[list[MissionItem], int]:
        """Read the vehicle's mission item by item; (items, retransmissions).

        A vehicle gives up a download after a few unanswered re-requests (MAVSDK after 5), so a stall of
        RESTART_S starts the download over, until ``timeout_s`` passes without progress.
        """
        resent, stalls = 0, 0
        while True:
            try:
                items, n = self._download_once(progress)
                return items, resent + n
            except _Stalled as stall:
                resent, stalls = resent + stall.resent + 1, stalls + 1
                if stalls * RESTART_S >= self.link.timeout_s:
                    raise LinkError(f"the vehicle stopped answering the mission download "
                                    f"(silent for {self.link.timeout_s:g} s)") from None
                log.info("download stalled; starting over")

    def _download_once(self, progress: ProgressFn | None) -> tuple[list[MissionItem], int]:
        link = self.link
        count_msg = MAV.MAVLink_mission_request_list_message(*link.target, MISSION)
        reply, resent = self._exchange(count_msg, ("MISSION_COUNT",), lambda m: True, "mission count", RESTART_S)
        count = reply.count
        items: list[MissionItem] = []
        for seq in range(count):
            req = MAV.MAVLink_mission_request_int_message(*link.target, seq, MISSION)
            m, n = self._exchange(req, ("MISSION_ITEM_INT",), lambda m, s=seq: m.seq == s, f"item {seq}/{count}",
                                  RESTART_S)
            items.append(MissionItem.from_fields(m))
            resent += n
            if progress:
                progress("verify", seq + 1, count)
        link.send(MAV.MAVLink_mission_ack_message(*link.target, ack.ACCEPTED, MISSION))
        return items, resent

    def clear(self) -> None:
        """MISSION_CLEAR_ALL, until the vehicle acknowledges it."""
        msg = MAV.MAVLink_mission_clear_all_message(*self.link.target, MISSION)
        m, _ = self._exchange(msg, ("MISSION_ACK",), lambda m: True, "mission clear")
        if m.type != ack.ACCEPTED:
            raise ack.rejected(m.type, "mission clear")

    def _exchange(self, msg: Any, types: tuple[str, ...], match: Any, what: str,
                  give_up_s: float | None = None) -> tuple[Any, int]:
        """Send ``msg`` until an answer of ``types`` that ``match``es arrives; (answer, resends).

        A MISSION_ACK error is held back while we keep asking: a late answer to a stray item (PX4
        acknowledges items outside a transfer with MAV_MISSION_ERROR) must not end a good download.
        It is raised if no proper answer comes within the timeout. After ``give_up_s`` without any
        answer ``_Stalled`` is raised so the caller can start over.
        """
        link, resent, refused = self.link, 0, None
        t_send = t_start = time.monotonic()
        link.send(msg)
        while True:
            m = link.recv((*types, "MISSION_ACK"), link.gap())
            now = time.monotonic()
            if m is not None and m.get_type() in types and match(m):
                if resent == 0:  # Karn: no samples from retransmitted requests
                    link.sample_rtt(now - t_send)
                return m, resent
            if m is not None and m.get_type() == "MISSION_ACK" and m.type not in (ack.ACCEPTED, ack.INVALID_SEQUENCE):
                refused = m.type
            if m is not None:
                continue
            if now - t_start > link.timeout_s:
                if refused is not None:
                    raise ack.rejected(refused, what)
                raise LinkError(f"no answer from the vehicle for {what} within {link.timeout_s:g} s")
            if give_up_s is not None and now - t_start > give_up_s:
                raise _Stalled(resent)
            link.send(msg)
            t_send = now
            resent += 1


class _Stalled(Exception):
    """The vehicle stopped answering a transfer it may have abandoned; start it over."""

    def __init__(self, resent: int) -> None:
        super().__init__(resent)
        self.resent = resent


@contextmanager
def session(connection: str, *, timeout_s: float) -> Iterator[Session]:
    """An open link to the vehicle on ``connection`` (waits for its heartbeat)."""
    link = Link(connection, timeout_s)
    try:
        link.wait_vehicle()
        yield Session(link)
    finally:
        link.close()
