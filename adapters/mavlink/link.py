"""One open MAVLink connection to one vehicle: our heartbeat, filtered receive, the retransmission
timeout, and the watch for a reboot or a changed system id.

The retransmission timeout is RFC 6298's: smoothed round trip plus four mean deviations (gains 1/8
and 1/4) from Karn-filtered samples, bounded to [MIN_GAP_S, MAX_GAP_S] and doubled per backoff step.
As in TCP the backoff a timeout reached carries over to the next exchanges until a clean sample
comes back: Karn's rule drops the samples of repeated exchanges, so without it a link slower than
the timeout (a 57600-baud radio) would be retransmitted to forever and never measured.
A vehicle whose clock since boot jumps back (or whose heartbeat reports BOOT again) rebooted, and
another autopilot's heartbeat replacing the target's is a changed system id; either ends the
transfer at once with a ``LinkError`` that says so.
"""

from __future__ import annotations

import os
import time
from collections.abc import Sequence
from typing import Any

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil  # noqa: E402

from ofs_mission.adapters.mavlink.items import MissionItem  # noqa: E402
from ofs_mission.adapters.mavlink.transport import Limits  # noqa: E402
from ofs_mission.errors import LinkError  # noqa: E402

MAV = mavutil.mavlink
GCS_SYSTEM, GCS_COMPONENT = 255, MAV.MAV_COMP_ID_MISSIONPLANNER
MISSION = MAV.MAV_MISSION_TYPE_MISSION
MIN_GAP_S, MAX_GAP_S = 0.0015, 0.5  # bounds of the retransmission timeout
MAX_FLOOR = 4  # most doublings a timeout carries over to the next exchanges (16 × RTO)
REBOOT_BACKSTEP_MS = 2000  # a boot clock this far behind the latest one seen means the vehicle rebooted
BOOT_CLOCK_MESSAGES = ("SYSTEM_TIME", "ATTITUDE", "GLOBAL_POSITION_INT")


class Link:
    """One open MAVLink connection to one vehicle, with our own 1 Hz heartbeat."""

    def __init__(self, connection: str, timeout_s: float, limits: Limits | None = None) -> None:
        self.timeout_s = timeout_s
        self.limits = limits or Limits()
        self.phase = "transfer"  # named in reboot / system-id messages
        try:
            self.conn = mavutil.mavlink_connection(connection, source_system=GCS_SYSTEM,
                                                   source_component=GCS_COMPONENT, autoreconnect=False)
        except Exception as exc:  # pymavlink raises bare OSError/SerialException/ValueError
            raise LinkError(f"cannot open MAVLink connection {connection!r}: {exc}") from None
        self.connection = connection
        self.target = (0, 0)
        self.srtt, self.rttvar = 0.005, 0.0025
        self.backoff_floor = 0  # doublings carried over from the last timeout until a clean sample
        self._last_hb = 0.0
        self._target_hb = 0.0  # when the target's heartbeat was last heard
        self._boot_ms: int | None = None  # latest time_boot_ms of the target
        self._ready_seen = False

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
            if m is not None and m.get_srcSystem() != GCS_SYSTEM and _is_autopilot(m):
                self.target = (m.get_srcSystem(), m.get_srcComponent())
                self._target_hb = time.monotonic()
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
            m = self.conn.recv_match(blocking=True, timeout=min(left, 0.5))
            if m is None:
                continue
            self._watch(m)
            if m.get_type() not in types or m.get_srcSystem() != self.target[0]:
                continue
            if getattr(m, "target_system", GCS_SYSTEM) not in (0, GCS_SYSTEM):
                continue
            if getattr(m, "mission_type", MISSION) != MISSION:
                continue
            return m

    def _watch(self, m: Any) -> None:
        """Raise ``LinkError`` when ``m`` shows the target rebooted or changed its system id."""
        now, kind, src = time.monotonic(), m.get_type(), m.get_srcSystem()
        if (src, m.get_srcComponent()) == self.target:
            if kind in BOOT_CLOCK_MESSAGES:
                boot = int(m.time_boot_ms)
                if self._boot_ms is not None and boot + REBOOT_BACKSTEP_MS < self._boot_ms:
                    raise LinkError(f"the vehicle rebooted during the {self.phase} (its clock went back from "
                                    f"{self._boot_ms / 1000:.1f} s to {boot / 1000:.1f} s since boot); upload again")
                self._boot_ms = max(boot, self._boot_ms or 0)
            elif kind == "HEARTBEAT":
                self._target_hb = now
                if m.system_status in (MAV.MAV_STATE_UNINIT, MAV.MAV_STATE_BOOT) and self._ready_seen:
                    raise LinkError(f"the vehicle rebooted during the {self.phase} (its heartbeat reports "
                                    "booting again); upload again")
                self._ready_seen = self._ready_seen or m.system_status >= MAV.MAV_STATE_STANDBY
        elif kind == "HEARTBEAT" and src not in (GCS_SYSTEM, self.target[0]) and _is_autopilot(m) \
                and now - self._target_hb > self.limits.sysid_gap_s:
            raise LinkError(f"the vehicle's system id changed from {self.target[0]} to {src} during the "
                            f"{self.phase} (system {self.target[0]} silent for {now - self._target_hb:.1f} s); "
                            "check SYSID_THISMAV / MAV_SYS_ID and upload again")

    def heartbeat_age(self) -> float:
        """Seconds since the target's last heartbeat."""
        return time.monotonic() - self._target_hb

    def gap(self, backoff: int = 0) -> float:
        """How long to wait for an answer before retransmitting: RFC 6298's RTO, doubled ``backoff`` times."""
        rto = max(MIN_GAP_S, self.srtt + 4.0 * self.rttvar)
        return min(MAX_GAP_S, rto * 2.0 ** min(max(backoff, self.backoff_floor), 10))

    def timed_out(self, backoff: int) -> None:
        """A wait of ``gap(backoff)`` ran out: every later wait is doubled once more, until a clean sample."""
        self.backoff_floor = min(MAX_FLOOR, max(backoff, self.backoff_floor) + 1)

    def sample_rtt(self, seconds: float) -> None:
        """Fold one round-trip sample into the smoothed mean (gain 1/8) and deviation (gain 1/4)."""
        self.rttvar = 0.75 * self.rttvar + 0.25 * abs(self.srtt - seconds)
        self.srtt = 0.875 * self.srtt + 0.125 * seconds
        self.backoff_floor = 0

    def item_msg(self, it: MissionItem) -> Any:
        """MISSION_ITEM_INT for ``it`` addressed to the target."""
        return MAV.MAVLink_mission_item_int_message(*self.target, **it.as_fields())


def _is_autopilot(m: Any) -> bool:
    """A HEARTBEAT from a vehicle's autopilot (not a GCS, camera or other component)."""
    return m.autopilot != MAV.MAV_AUTOPILOT_INVALID and m.type != MAV.MAV_TYPE_GCS


def no_heartbeat(link: Link) -> str:
    """'; no heartbeat for N s either: …' when the target's heartbeat stopped too (power, range, reboot)."""
    age = link.heartbeat_age()
    return f"; no heartbeat for {age:.1f} s either: out of range, powered off or rebooting?" if age > 2.0 else ""
