"""The ``mavsdk`` backend: MAVSDK's MissionRaw (mavsdk 4.x native binding) behind the transport interface.

Only this module imports mavsdk. MAVSDK retransmits internally and does not report how often, so its
sessions report 0 retransmissions. Connection strings are translated from pymavlink's form.
"""

from __future__ import annotations

import logging
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from typing import Any

from ofs_mission.adapters.mavlink.items import MissionItem
from ofs_mission.adapters.mavlink.transport import Limits, ProgressFn
from ofs_mission.errors import LinkError, MissionRejectedError

log = logging.getLogger(__name__)


def mavsdk_url(connection: str) -> str:
    """pymavlink connection string → MAVSDK URL (``udpout:h:p`` → ``udpout://h:p``, serial → ``serial://``)."""
    if "://" in connection:
        return connection
    kind, _, rest = connection.partition(":")
    if kind in ("udpout", "udpin", "udp"):
        return f"{'udpin' if kind == 'udp' else kind}://{rest}"
    if kind in ("tcp", "tcpout"):
        return f"tcpout://{rest}"
    if kind == "tcpin":
        return f"tcpin://{rest}"
    device, _, baud = connection.partition(",")
    return f"serial://{device}:{baud or 57600}"


class Session:
    """MissionRaw on the first autopilot MAVSDK finds on the link."""

    def __init__(self, mission_raw: Any, raw_mod: Any) -> None:
        self.raw, self.mod = mission_raw, raw_mod

    def _call(self, what: str, fn: Any, *args: Any) -> Any:
        try:
            return fn(*args)
        except self.mod.MissionRawError as exc:
            name = exc.result.name
            cls = LinkError if name in ("TIMEOUT", "NO_SYSTEM", "CONNECTION_ERROR") else MissionRejectedError
            raise cls(f"{what} failed: MAVSDK MissionRaw {name}") from None

    def upload(self, items: Sequence[MissionItem], progress: ProgressFn | None = None) -> int:
        """Upload through MissionRaw.upload_mission (blocking); 0 retransmissions reported."""
        raw = [self.mod.MissionItem(**it.as_fields()) for it in items]
        self._call(f"mission upload of {len(items)} items", self.raw.upload_mission, raw)
        if progress:
            progress("upload", len(items), len(items))
        return 0

    def download(self, progress: ProgressFn | None = None) -> tuple[list[MissionItem], int]:
        """MissionRaw.download_mission; an empty vehicle mission reads as []."""
        try:
            raw = self.raw.download_mission()
        except self.mod.MissionRawError as exc:
            if exc.result.name == "NO_MISSION_AVAILABLE":
                return [], 0
            raise LinkError(f"mission download failed: MAVSDK MissionRaw {exc.result.name}") from None
        items = [MissionItem.from_fields(r) for r in raw]
        if progress:
            progress("verify", len(items), len(items))
        return items, 0

    def clear(self) -> None:
        """MissionRaw.clear_mission."""
        self._call("mission clear", self.raw.clear_mission)


@contextmanager
def session(connection: str, *, timeout_s: float, limits: Limits | None = None) -> Iterator[Session]:
    """A ground-station MAVSDK instance on ``connection`` with the first autopilot it sees.

    ``limits`` is accepted for the common interface; MAVSDK's MissionRaw applies its own retry limits.
    """
    from mavsdk import ComponentType, Configuration, Mavsdk
    from mavsdk.plugins import mission_raw

    _route_mavsdk_log()
    sdk = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
    try:
        url = mavsdk_url(connection)
        result = sdk.add_any_connection(url)
        if int(result) != 0:  # ConnectionResult.SUCCESS
            raise LinkError(f"cannot open MAVLink connection {url!r}: {getattr(result, 'name', result)}")
        system = sdk.first_autopilot(timeout_s)
        if system is None:
            raise LinkError(f"no vehicle heartbeat on {connection} within {timeout_s:g} s")
        yield Session(mission_raw.MissionRaw(system), mission_raw)
    finally:
        sdk.destroy()


def _route_mavsdk_log() -> None:
    """MAVSDK's own log (version banner, link chatter) goes to the ``logging`` tree, not to the terminal."""
    from mavsdk import LogLevel, log_subscribe

    def forward(level: LogLevel, message: str, file: str | None, line: int) -> bool:
        log.log(logging.INFO if level >= LogLevel.ERROR else logging.DEBUG, "mavsdk: %s", message)
        return True  # suppress MAVSDK's default printing

    log_subscribe(forward)
