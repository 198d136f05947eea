"""Adapter fixtures: two small fixed missions, and real MAVLink peers on loopback.

Peers: MAVSDK's ``MissionRawServer`` as the vehicle, a lossy UDP relay (drops, duplicates and reorders
packets) and a small pymavlink vehicle that refuses (NO_SPACE), stays silent, or asks with the old
MISSION_REQUEST. Golden missions live in ``golden/``. A missing golden file fails its test; writing them
is an explicit step to review: ``make golden`` (``OFS_REGEN_GOLDEN=1``) rewrites every golden file.
"""

from __future__ import annotations

import os
import random
import socket
import threading
import time
from pathlib import Path

import pytest

os.environ.setdefault("MAVLINK20", "1")

from ofs_mission.mission import Mission, load_mission, save_mission  # noqa: E402

GOLDEN = Path(__file__).with_name("golden")
REGEN = os.environ.get("OFS_REGEN_GOLDEN") == "1"
HOLE_AREA = {"type": "Polygon", "coordinates": [
    [[8.54, 47.37], [8.542, 47.37], [8.542, 47.3715], [8.54, 47.3715], [8.54, 47.37]],
    [[8.5408, 47.3705], [8.5408, 47.3710], [8.5412, 47.3710], [8.5412, 47.3705], [8.5408, 47.3705]]]}


def _golden_mission(name: str, camera: str) -> Mission:
    """A mission planned once and kept as a file, so planner changes do not move adapter goldens."""
    path = GOLDEN / f"{name}.mission.json"
    if not REGEN:
        _require(path)
    else:
        from ofs_mission.geo.area import load_area
        from ofs_mission.geo.camera import load_camera
        from ofs_mission.settings import PlanSettings
        from ofs_mission.survey import plan_survey

        m = plan_survey(load_area(HOLE_AREA), load_camera(camera), PlanSettings(altitude_m=60, directions=("nadir", "N")))
        save_mission(m, path)
    return load_mission(path)


@pytest.fixture(scope="session")
def dji_mission() -> Mission:
    """Mini 4 Pro (interval shooting, waypoint mode), a no-fly hole so some legs have approach detours."""
    return _golden_mission("small_mini4pro", "mini4pro")


@pytest.fixture(scope="session")
def mav_mission() -> Mission:
    """Generic MAVLink camera (distance triggers), same area."""
    return _golden_mission("small_generic", "generic")


@pytest.fixture(scope="session")
def two_sorties() -> Mission:
    """A larger area that needs two batteries (planned fresh; behaviour tests only, no goldens)."""
    from ofs_mission.geo.area import load_area
    from ofs_mission.geo.camera import load_camera
    from ofs_mission.settings import PlanSettings
    from ofs_mission.survey import plan_survey

    area = {"type": "Polygon", "coordinates": [HOLE_AREA["coordinates"][0]]}
    m = plan_survey(load_area(area), load_camera("mini4pro"), PlanSettings(altitude_m=60))
    assert len(m.sorties) == 2, "fixture expects a two-sortie mission"
    return m


def _require(path: Path) -> None:
    """Fail (never write) when a golden file is missing: regenerating is ``make golden``, then review."""
    if not path.exists():
        pytest.fail(f"golden file {path.name} is missing: run `make golden` (OFS_REGEN_GOLDEN=1) and review "
                    "the diff", pytrace=False)


def check_golden(name: str, data: bytes) -> None:
    """Compare ``data`` with ``golden/name`` (rewrite it only when OFS_REGEN_GOLDEN=1)."""
    path = GOLDEN / name
    if REGEN:
        path.write_bytes(data)
    _require(path)
    assert data == path.read_bytes(), f"{name} differs from its golden file (OFS_REGEN_GOLDEN=1 regenerates)"


@pytest.fixture
def golden():
    """``golden(name, data)``: compare with (or regenerate) ``golden/name``."""
    return check_golden


def free_udp_port() -> int:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port


@pytest.fixture
def udp_port() -> int:
    """A loopback UDP port nobody listens on."""
    return free_udp_port()


class MavsdkVehicle:
    """MAVSDK MissionRawServer as an autopilot listening on ``udpin://127.0.0.1:port``."""

    def __init__(self) -> None:
        from mavsdk import ComponentType, Configuration, Mavsdk
        from mavsdk.plugins.mission_raw_server import MissionRawServer

        self.port = free_udp_port()
        self.sdk = Mavsdk(Configuration.create_with_component_type(ComponentType.AUTOPILOT))
        self.sdk.add_any_connection(f"udpin://127.0.0.1:{self.port}")
        self.server = MissionRawServer(self.sdk.server_component())
        self.received: list[tuple[int, int]] = []  # (MissionRawServerResult, item count)
        self.server.subscribe_incoming_mission(lambda r, plan, ud: self.received.append((int(r), len(plan.mission_items))))

    def close(self) -> None:
        self.sdk.destroy()


@pytest.fixture
def mavsdk_vehicle():
    v = MavsdkVehicle()
    yield v
    v.close()


class LossyRelay:
    """UDP relay between a GCS and a vehicle: drops ``loss`` of packets, duplicates and reorders some."""

    def __init__(self, vehicle_port: int, loss: float = 0.10, dup: float = 0.03, reorder: float = 0.03,
                 seed: int = 7) -> None:
        self.gcs_side = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.gcs_side.bind(("127.0.0.1", 0))
        self.port = self.gcs_side.getsockname()[1]
        self.vehicle_side = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.vehicle_side.bind(("127.0.0.1", 0))
        self.vehicle = ("127.0.0.1", vehicle_port)
        self.gcs: tuple[str, int] | None = None
        self.rng = random.Random(seed)
        self.loss, self.dup, self.reorder = loss, dup, reorder
        self.stats = {"forwarded": 0, "dropped": 0, "duplicated": 0, "reordered": 0}
        self._held: dict[int, tuple[bytes, tuple[str, int]] | None] = {0: None, 1: None}
        self._stop = threading.Event()
        self._threads = [threading.Thread(target=self._pump, args=(0,), daemon=True),
                         threading.Thread(target=self._pump, args=(1,), daemon=True)]
        for t in self._threads:
            t.start()

    def _pump(self, direction: int) -> None:
        src = self.gcs_side if direction == 0 else self.vehicle_side
        out = self.vehicle_side if direction == 0 else self.gcs_side
        src.settimeout(0.05)
        while not self._stop.is_set():
            try:
                data, addr = src.recvfrom(65535)
            except (TimeoutError, OSError):
                continue
            if direction == 0:
                self.gcs = addr
                dest = self.vehicle
            elif self.gcs is None:
                continue
            else:
                dest = self.gcs
            self._forward(direction, out, data, dest)

    def _forward(self, direction: int, out: socket.socket, data: bytes, dest: tuple[str, int]) -> None:
        r = self.rng.random()
        if r < self.loss:
            self.stats["dropped"] += 1
            return
        held = self._held[direction]
        if held is None and r < self.loss + self.reorder:
            self._held[direction] = (data, dest)  # sent after the next packet
            self.stats["reordered"] += 1
            return
        copies = 2 if r > 1.0 - self.dup else 1
        self.stats["duplicated"] += copies - 1
        for _ in range(copies):
            out.sendto(data, dest)
        self.stats["forwarded"] += 1
        if held is not None:
            out.sendto(*held)
            self._held[direction] = None

    def close(self) -> None:
        self._stop.set()
        for t in self._threads:
            t.join(timeout=1)
        self.gcs_side.close()
        self.vehicle_side.close()


@pytest.fixture
def lossy_link(mavsdk_vehicle):
    """(connection string through a 10 %-loss relay, vehicle, relay)."""
    relay = LossyRelay(mavsdk_vehicle.port)
    yield f"udpout:127.0.0.1:{relay.port}", mavsdk_vehicle, relay
    relay.close()


class FakeVehicle:
    """A pymavlink autopilot on loopback: ``no_space`` refuses, ``silent`` never answers mission
    messages, ``float_requests`` stores the mission asking with MISSION_REQUEST (not _INT).
    Misbehaving ones: ``repeat_zero`` asks for item 0 forever, ``beyond`` asks for an item past the
    count, ``slow`` takes each item ``delay_s`` late, ``reboot`` / ``sysid`` reboot (boot clock back to 0)
    or change their system id after ``after`` items, ``wrong_readback`` answers every read-back
    request with item 0. Every vehicle sends SYSTEM_TIME with its boot clock at each heartbeat."""

    def __init__(self, mode: str, after: int = 3, delay_s: float = 0.05) -> None:
        from pymavlink import mavutil

        self.mode, self.port, self.after, self.delay_s = mode, free_udp_port(), after, delay_s
        self.boot_t0 = time.monotonic() - 60.0  # up for a minute
        self.conn = mavutil.mavlink_connection(f"udpin:127.0.0.1:{self.port}", source_system=1, source_component=1)
        self.mav = mavutil.mavlink
        self.items: list = []
        self.answered_types: set[str] = set()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _beat(self) -> None:
        """HEARTBEAT and SYSTEM_TIME (a udpin link sends once the GCS has spoken)."""
        try:
            self.conn.mav.heartbeat_send(self.mav.MAV_TYPE_QUADROTOR, self.mav.MAV_AUTOPILOT_PX4, 0, 0,
                                         self.mav.MAV_STATE_STANDBY)
            self.conn.mav.system_time_send(0, int((time.monotonic() - self.boot_t0) * 1000))
        except OSError:
            pass

    def _misbehave(self, expected: int) -> bool:
        """Reboot or change system id once ``after`` items are in; True while the transfer is dead."""
        if self.mode not in ("reboot", "sysid") or expected < self.after:
            return False
        if self.mode == "reboot":
            self.boot_t0 = time.monotonic()  # back up, with a fresh boot clock and no transfer
        else:
            self.conn.mav.srcSystem = 2
        return True

    def _run(self) -> None:
        last_hb, expected, count, dead = 0.0, 0, 0, False
        while not self._stop.is_set():
            if time.monotonic() - last_hb > 0.2:
                self._beat()
                last_hb = time.monotonic()
            m = self.conn.recv_match(blocking=True, timeout=0.05)
            if m is None or self.mode == "silent" or dead:
                continue
            t = m.get_type()
            if t == "MISSION_COUNT":
                if self.mode == "no_space":
                    self.conn.mav.mission_ack_send(255, 190, self.mav.MAV_MISSION_NO_SPACE, 0)
                    continue
                count, expected, self.items = m.count, 0, []
                self.conn.mav.mission_request_send(255, 190, count + 5 if self.mode == "beyond" else 0, 0)
            elif self.mode in ("repeat_zero", "beyond") and t in ("MISSION_ITEM_INT", "MISSION_ITEM"):
                self.conn.mav.mission_request_send(255, 190, count + 5 if self.mode == "beyond" else 0, 0)
            elif t in ("MISSION_ITEM_INT", "MISSION_ITEM") and m.seq == expected and expected < count:
                self.answered_types.add(t)
                self.items.append(m)
                expected += 1
                dead = self._misbehave(expected)
                if dead:
                    continue
                if self.mode == "slow":
                    time.sleep(self.delay_s)
                if expected == count:
                    self.conn.mav.mission_ack_send(255, 190, self.mav.MAV_MISSION_ACCEPTED, 0)
                else:
                    self.conn.mav.mission_request_send(255, 190, expected, 0)
            elif t == "MISSION_REQUEST_LIST":
                self.conn.mav.mission_count_send(255, 190, len(self.items), 0)
            elif t == "MISSION_REQUEST_INT" and m.seq < len(self.items):
                i = self.items[0 if self.mode == "wrong_readback" else m.seq]
                self.conn.mav.mission_item_int_send(255, 190, i.seq, i.frame, i.command, i.current, i.autocontinue,
                                                    i.param1, i.param2, i.param3, i.param4, i.x, i.y, i.z, 0)

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=1)
        self.conn.close()


@pytest.fixture
def fake_vehicle():
    made: list[FakeVehicle] = []

    def make(mode: str, **kwargs) -> FakeVehicle:  # type: ignore[no-untyped-def]
        made.append(FakeVehicle(mode, **kwargs))
        return made[-1]

    yield make
    for v in made:
        v.close()
