"""The ``pymavlink`` backend: MAVLink's mission protocol (MISSION_COUNT → MISSION_REQUEST_INT →
MISSION_ITEM_INT → MISSION_ACK) with fast retransmission, so a lossy link still finishes quickly.

The vehicle drives an upload, re-requesting on its own timer (0.25 s in PX4, 0.5 s in MAVSDK, which
gives up after 5 tries); waiting for that makes a 10 %-loss upload of 1,000 items take minutes. So
when no new request arrives within the retransmission timeout (``Link.gap``, doubled each silent
round) we resend the requested item followed by the next one: the vehicle takes the first if our
item was lost and the second if it took ours and its request was lost, so either way one message
went out again; the window widens by one item each silent round. A request for an item sent within
two timeouts is a duplicate and is not answered twice. PX4 and MAVSDK silently ignore an item whose
seq is not the one they wait for (PX4 ``handle_mission_item_both``; MAVSDK 4.1 measured);
ArduPilot answers it with MAV_MISSION_INVALID_SEQUENCE, which we ignore during a transfer. A count
nobody answers is repeated after three silent rounds; after RESTART_S of silence the transfer
starts over with MISSION_COUNT. If the final MISSION_ACK is lost, the read-back decides.

A read-back request is repeated with the same timeout and backoff; after GIVE_UP_RESENDS unanswered
repeats the read-back starts over (MAVSDK's server aborts a download after 5 sends of one item).
``resent`` counts messages sent again: an item's second and later transmissions, repeated requests
and counts (a speculative first transmission of the next item is not counted).
Every transfer also ends by ``Limits``: an overall deadline scaled by the item count and a stall
time without progress. Both MISSION_REQUEST and MISSION_REQUEST_INT are answered with
MISSION_ITEM_INT (mavlink/mavlink#1389: a GCS answers the old request with the _INT item).
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from typing import Any

from ofs_mission.adapters.mavlink import ack
from ofs_mission.adapters.mavlink.items import MissionItem
from ofs_mission.adapters.mavlink.link import MAV, MISSION, Link, no_heartbeat
from ofs_mission.adapters.mavlink.transport import Limits, ProgressFn
from ofs_mission.errors import LinkError

log = logging.getLogger(__name__)
MAX_AHEAD = 8  # most items a probe goes past the last request heard
ACK_WAIT_S = 0.3  # silence after the last item before the read-back takes over (the ACK may be lost)
RESTART_S = 1.0  # silence after which an upload starts over with MISSION_COUNT
GIVE_UP_RESENDS = 10  # unanswered read-back requests for one item before the read-back starts over
WALK_BACK_AT = 3  # unanswered read-back repeats after which the item before is asked for first


class _Upload:
    """State of one upload: which item the vehicle asked for last, and what we resent."""

    def __init__(self, link: Link, items: Sequence[MissionItem], progress: ProgressFn | None) -> None:
        self.link, self.progress = link, progress
        self.msgs = [link.item_msg(it) for it in items]
        self.n = len(items)
        self.resent = 0
        self.ever_sent: set[int] = set()  # items sent at least once, over every restart
        self.last_heard = self.progress_at = time.monotonic()
        self.deadline = self.last_heard + link.limits.deadline_s(self.n)
        self.last_seq: int | None = None  # the seq of the latest request heard
        self.deferred: int | None = None  # a MAV_MISSION_ERROR that may only answer a speculative item
        link.phase = f"upload of {self.n} items"
        self.start()

    def start(self) -> None:
        """(Re)send MISSION_COUNT and forget progress: the vehicle starts the transfer over."""
        self.last_req = -1  # highest seq requested so far
        self.nudges = 0  # nudges since the last new request
        self.sent_at: dict[int, float] = {}  # first send of each item in this round
        self.last_sent: dict[int, float] = {}
        self.sent_twice: set[int] = set()
        self.count_sent = time.monotonic()
        self.link.send(MAV.MAVLink_mission_count_message(*self.link.target, self.n, MISSION))

    def send_item(self, seq: int) -> None:
        """Send item ``seq`` and remember when (and whether it went out before: then it is a retransmission)."""
        self.link.send(self.msgs[seq])
        now = time.monotonic()
        if seq in self.sent_at:
            self.sent_twice.add(seq)
        if seq in self.ever_sent:
            self.resent += 1
        self.ever_sent.add(seq)
        self.sent_at.setdefault(seq, now)
        self.last_sent[seq] = now

    def on_request(self, seq: int) -> None:
        """Answer a MISSION_REQUEST(_INT) for ``seq``; a new highest request is progress."""
        self.last_seq = seq
        if seq >= self.n:
            return
        if seq > self.last_req:
            self.progress_at = time.monotonic()
            if seq - 1 in self.sent_at and seq - 1 not in self.sent_twice:  # Karn: no ambiguous samples
                self.link.sample_rtt(time.monotonic() - self.sent_at[seq - 1])
            self.last_req, self.nudges = seq, 0
            if self.progress:
                self.progress("upload", seq, self.n)
        if time.monotonic() - self.last_sent.get(seq, -math.inf) < 2.0 * self.link.gap():
            return  # sent within two timeouts (a window item, or a duplicated request): not again yet
        self.send_item(seq)

    def nudge(self, now: float) -> None:
        """Nothing heard within the timeout: resend the requested item k, then k+1 … k+nudges.

        The vehicle waits for k (our item was lost) or for k+1 (its request was lost), or further
        ahead after a speculative item; it takes whichever comes in order and ignores the rest.
        MISSION_COUNT is repeated after RESTART_S of silence, or after three silent rounds when
        nothing at all answered it (the count itself was lost); before that the vehicle, if it got
        the count, takes a speculative item 0.
        """
        count_lost = self.last_req < 0 and self.nudges >= 3 and self.last_heard <= self.count_sent
        if count_lost or (now - self.last_heard > RESTART_S and now - self.count_sent > RESTART_S):
            self.resent += 1
            self.start()
            return
        self.link.timed_out(self.nudges)
        self.nudges += 1
        base = max(self.last_req, 0)
        for seq in range(base, min(self.n, base + 1 + min(self.nudges, MAX_AHEAD))):
            self.send_item(seq)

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

    def check_limits(self, now: float) -> None:
        """Raise ``LinkError`` when the upload made no progress for ``stall_s`` or ran past its deadline."""
        lim = self.link.limits
        if now - self.progress_at > lim.stall_s:
            seq = self.last_seq
            if seq is None:
                raise LinkError(f"the vehicle answered for {lim.stall_s:g} s without requesting any item "
                                f"(upload of {self.n} items)")
            beyond = f", beyond the {self.n} items sent," if seq >= self.n else ""
            raise LinkError(f"the vehicle kept requesting item {seq}{beyond} for {lim.stall_s:g} s without "
                            f"progress (upload of {self.n} items)")
        if now > self.deadline:
            raise LinkError(f"the upload of {self.n} items did not finish within {lim.deadline_s(self.n):g} s "
                            f"({lim.base_s:g} s + {lim.per_item_s:g} s per item); it reached item "
                            f"{max(self.last_req, 0)}")

    def run(self) -> int:
        """Drive the upload until the vehicle's MISSION_ACK; the number of retransmissions."""
        link = self.link
        while True:
            m = link.recv(("MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK"), link.gap(self.nudges))
            now = time.monotonic()
            self.check_limits(now)
            if m is None:
                if now - self.last_heard > link.timeout_s:
                    if self.deferred is not None:
                        raise ack.rejected(self.deferred, f"mission upload of {self.n} items")
                    raise LinkError(f"the vehicle stopped answering during the upload (item {max(self.last_req, 0)}"
                                    f" of {self.n}, silent for {link.timeout_s:g} s{no_heartbeat(link)})")
                ack_wait = min(ACK_WAIT_S, max(0.05, 10.0 * link.gap()))
                if self.last_req >= self.n - 2 and self.n - 1 in self.sent_at and now - self.last_heard > ack_wait:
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
        self._t0 = self._progress_at = self._answered_at = time.monotonic()
        self._count, self._best = 0, -1

    def upload(self, items: Sequence[MissionItem], progress: ProgressFn | None = None) -> int:
        """Send ``items``; the number of retransmitted messages."""
        return _Upload(self.link, items, progress).run()

    def download(self, progress: ProgressFn | None = None) -> tuple[list[MissionItem], int]:
        """Read the vehicle's mission item by item; (items, retransmissions).

        A vehicle gives up a download after a few unanswered re-requests (MAVSDK after 5), so a stall
        (GIVE_UP_RESENDS repeats, or RESTART_S) starts the download over, until ``timeout_s`` passes
        without an answer.
        """
        resent = 0
        self._t0 = self._progress_at = self._answered_at = time.monotonic()
        self._count, self._best = 0, -1
        self.link.phase = "mission read-back"
        while True:
            try:
                items, n = self._download_once(progress)
                return items, resent + n
            except _Stalled as stall:
                resent += stall.resent + 1
                if time.monotonic() - self._answered_at >= self.link.timeout_s:
                    if stall.wrong:
                        raise LinkError(f"the vehicle kept answering {stall.what} with {stall.wrong} for "
                                        f"{self.link.timeout_s:g} s (mission read-back)") from None
                    raise LinkError(f"the vehicle stopped answering the mission download "
                                    f"(silent for {self.link.timeout_s:g} s{no_heartbeat(self.link)})") from None
                log.info("download stalled; starting over")

    def _check_limits(self, now: float, what: str, wrong: str = "") -> None:
        """Raise ``LinkError`` when the read-back made no progress for ``stall_s`` or ran past its deadline."""
        lim = self.link.limits
        if now - self._progress_at > lim.stall_s:
            sent = f"; the vehicle keeps sending {wrong}" if wrong else ""
            raise LinkError(f"the {self.link.phase} made no progress for {lim.stall_s:g} s (stuck at {what}{sent})")
        if now - self._t0 > lim.deadline_s(self._count):
            raise LinkError(f"the read-back of {self._count} items did not finish within "
                            f"{lim.deadline_s(self._count):g} s ({lim.base_s:g} s + {lim.per_item_s:g} s per item); "
                            f"it reached {what}")

    def _download_once(self, progress: ProgressFn | None) -> tuple[list[MissionItem], int]:
        link = self.link
        count_msg = MAV.MAVLink_mission_request_list_message(*link.target, MISSION)
        reply, resent = self._exchange(count_msg, ("MISSION_COUNT",), lambda m: True, "mission count", RESTART_S)
        count = self._count = reply.count
        items: list[MissionItem] = []
        for seq in range(count):
            req = MAV.MAVLink_mission_request_int_message(*link.target, seq, MISSION)
            m, n = self._exchange(req, ("MISSION_ITEM_INT",), lambda m, s=seq: m.seq == s, f"item {seq}/{count}",
                                  RESTART_S, seq)
            items.append(MissionItem.from_fields(m))
            if seq > self._best:
                self._best, self._progress_at = seq, time.monotonic()
            resent += n
            if progress:
                progress("verify", seq + 1, count)
        link.send(MAV.MAVLink_mission_ack_message(*link.target, ack.ACCEPTED, MISSION))
        return items, resent

    def clear(self) -> None:
        """MISSION_CLEAR_ALL, until the vehicle acknowledges it."""
        msg = MAV.MAVLink_mission_clear_all_message(*self.link.target, MISSION)
        self._t0 = self._progress_at = time.monotonic()
        self.link.phase = "mission clear"
        m, _ = self._exchange(msg, ("MISSION_ACK",), lambda m: True, "mission clear")
        if m.type != ack.ACCEPTED:
            raise ack.rejected(m.type, "mission clear")

    def _exchange(self, msg: Any, types: tuple[str, ...], match: Any, what: str,
                  give_up_s: float | None = None, seq: int | None = None) -> tuple[Any, int]:
        """Send ``msg`` until an answer of ``types`` that ``match``es arrives; (answer, resends).

        A MISSION_ACK error is held back while we keep asking: a late answer to a stray item (PX4
        acknowledges items outside a transfer with MAV_MISSION_ERROR) must not end a good download.
        It is raised if no proper answer comes within the timeout. After ``give_up_s`` without a
        proper answer ``_Stalled`` is raised so the caller can start over. Stray answers do not keep
        it alive: the timeout counts from the first send, and the read-back's limits apply.

        For item ``seq``: a stale request (a retransmission overtaken by the next request) can move
        the vehicle back, and MAVSDK's server then ignores requests past its pointer. So an older item
        s < seq − 1 arriving makes us ask for s + 1, …, up to ``seq`` as each answer comes, and the
        repeats ask for every item from the oldest such s + 1 up to ``seq`` back to back (only the
        first of a chain counts towards MAVSDK's limit of 5 sends of one item; the rest are the ones
        it expects). Without such evidence the chain starts 1, 3, 7 items back at the 3rd, 5th and
        7th repeat.
        """
        link, resent, tries, refused, wrong, walking = self.link, 0, 0, None, "", False
        low = seq or 0  # after a stale item s: s + 1, the oldest item the vehicle may wait to be asked for
        t_send = t_start = time.monotonic()
        link.send(msg)
        while True:
            m = link.recv((*types, "MISSION_ACK"), max(0.0, t_send + link.gap(tries) - time.monotonic()))
            now = time.monotonic()
            if m is not None and m.get_type() in types and match(m):
                if tries == 0:  # Karn: no samples from repeated requests
                    link.sample_rtt(now - t_send)
                self._answered_at = now
                return m, resent
            if m is not None and m.get_type() == "MISSION_ACK":
                if m.type not in (ack.ACCEPTED, ack.INVALID_SEQUENCE):
                    refused = m.type
            elif m is not None:
                wrong = f"{m.get_type()} {getattr(m, 'seq', '')}".strip()
                if seq is not None and m.get_type() == "MISSION_ITEM_INT" and m.seq < seq \
                        and (m.seq + 1 < seq or walking):
                    walking, low = m.seq + 1 < seq, min(low, m.seq + 1)
                    link.send(MAV.MAVLink_mission_request_int_message(*link.target, m.seq + 1, MISSION))
                    resent += 1
            self._check_limits(now, what, wrong)
            if now - t_start > link.timeout_s:
                if refused is not None:
                    raise ack.rejected(refused, what)
                if wrong:
                    raise LinkError(f"the vehicle kept answering {what} with {wrong} for {link.timeout_s:g} s")
                raise LinkError(f"no answer from the vehicle for {what} within {link.timeout_s:g} s")
            if give_up_s is not None and (now - t_start > give_up_s or tries >= GIVE_UP_RESENDS):
                raise _Stalled(resent, what, wrong)
            if m is None or now - t_send >= link.gap(tries):
                if seq is not None and tries >= WALK_BACK_AT and tries % 2 == 1:  # 3, 5, 7: 1, 3, 7 back
                    low = min(low, max(0, seq + 1 - 2 ** ((tries - 1) // 2)))
                back = list(range(low, seq)) if seq is not None and tries >= 1 else []
                for s in back:  # the vehicle may sit back after a stale request: ask in order up to seq
                    link.send(MAV.MAVLink_mission_request_int_message(*link.target, s, MISSION))
                link.send(msg)
                t_send = now
                link.timed_out(tries)
                resent, tries = resent + 1 + len(back), tries + 1


class _Stalled(Exception):
    """The vehicle stopped answering a transfer it may have abandoned; start it over."""

    def __init__(self, resent: int, what: str = "", wrong: str = "") -> None:
        super().__init__(resent)
        self.resent, self.what, self.wrong = resent, what, wrong


@contextmanager
def session(connection: str, *, timeout_s: float, limits: Limits | None = None) -> Iterator[Session]:
    """An open link to the vehicle on ``connection`` (waits for its heartbeat)."""
    link = Link(connection, timeout_s, limits)
    try:
        link.wait_vehicle()
        yield Session(link)
    finally:
        link.close()
