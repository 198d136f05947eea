"""Fly one sortie in PX4 SITL with the built-in SIH quadrotor (no Gazebo), and record what it did.

Following PX4 v1.16's SITL behaviour (see shared/reference/survey-planning.md): the build directory
``build/px4_sitl_default`` holds ``bin/px4`` and ``etc/``; we start ``bin/px4 -d`` from its ``rootfs/``
with ``PX4_SIMULATOR=sihsim PX4_SIM_MODEL=sihsim_quadx``, home at the mission's home
(``PX4_HOME_LAT/LON/ALT``), an optional lockstep speed-up (``PX4_SIM_SPEED_FACTOR``, ≤ 10 on 2 cores)
and the survey's parameters as ``PX4_PARAM_<NAME>``. The mission goes up on the GCS link (UDP 14550)
through our MAVLink adapter; telemetry (``CAMERA_TRIGGER`` only appears there) is recorded on the API
link (UDP 14540), which also arms and starts the mission. The PX4 process we started is always stopped
(SIGTERM, then SIGKILL), whatever happens.
"""

from __future__ import annotations

import logging
import math
import os
import shutil
import signal
import socket
import subprocess
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ofs_mission.adapters.mavlink.items import PX4_ACCEPTANCE_RADIUS_M
from ofs_mission.errors import SitlError
from ofs_mission.flight_time import FlightModel
from ofs_mission.mission import Mission
from ofs_mission.sitl.flightlog import SortieFlight
from ofs_mission.sitl.px4_link import record_tlog, stop_on_sigterm
from ofs_mission.sitl.px4_telemetry import RECORDED_TYPES, Telemetry, telemetry_to_flight

log = logging.getLogger(__name__)

GCS_PORT, API_PORT = 14550, 14540  # where PX4 instance 0 sends its GCS and API links
PX4_LOCAL_PORTS = (18570, 14580, 14280, 13030)  # what PX4 instance 0 binds: GCS, API, payload, gimbal links
PX4_SITL_ENV = "PX4_SITL_DIR"
MAX_SPEED_FACTOR = 10.0  # 20× fails preflight checks on 2 cores
SIH_DRAG_N_PER_M_S, SIH_MASS_KG, G = 1.0, 1.0, 9.80665  # SIH_KDV, SIH_MASS defaults (the SIH quad)
MAV_CMD_COMPONENT_ARM_DISARM, MAV_CMD_MISSION_START = 400, 300
MAV_RESULT_DENIED, MAV_RESULT_TEMPORARILY_REJECTED = 2, 1
START_RETRY_S = 15.0  # wall seconds to retry MISSION_START while the navigator validates the upload
MAV_SYS_STATUS_PREARM_CHECK = 0x10000000
SETTLE_S = 8.0  # without a pre-arm bit: positions for this long, then try to arm
ARM_ATTEMPTS = 10  # arming is retried every 2 s while pre-arm checks still fail
ProgressFn = Callable[[str], None]


@dataclass(frozen=True, kw_only=True)
class Px4Options:
    """Where PX4 is and how to run it."""

    build_dir: Path
    speed_factor: float = 1.0
    ready_timeout_s: float = 90.0  # wall seconds until the vehicle is ready to arm
    flight_timeout_factor: float = 2.0  # give up after this × the planned flight time (simulated seconds)

    def __post_init__(self) -> None:
        if not 0.1 <= self.speed_factor <= MAX_SPEED_FACTOR:
            raise SitlError(f"PX4 speed factor must be in [0.1, {MAX_SPEED_FACTOR:g}], got {self.speed_factor:g}")


def find_px4_build(path: str | Path | None = None, env: Mapping[str, str] = os.environ) -> Path:
    """The PX4 SITL build from ``--px4 DIR`` or ``$PX4_SITL_DIR``: a PX4 tree, its build dir, or a ready
    bundle (``bin/px4``, ``bin/modules.txt``, ``etc/``, as ``../shared/px4-sitl``)."""
    given = path or env.get(PX4_SITL_ENV)
    if not given:
        raise SitlError(f"no PX4 SITL build given: pass --px4 DIR or set {PX4_SITL_ENV}")
    root = Path(given).expanduser().resolve()
    for candidate in (root, root / "build" / "px4_sitl_default"):
        if (candidate / "bin" / "px4").is_file() and (candidate / "etc").is_dir():
            return candidate
    raise SitlError(f"{root} is not a PX4 SITL build (no bin/px4 and etc/ there or in build/px4_sitl_default); "
                    "build it with `make px4_sitl_default` in PX4-Autopilot")


def px4_parameters(mission: Mission) -> dict[str, str]:
    """Boot parameters for a survey: camera trigger, gimbal from MAVLink, altitudes and the drone's limits."""
    cam, alt = mission.camera, mission.settings.altitude_m
    transit = FlightModel.from_camera(cam, mission.settings.transit_speed_m_s).transit_speed_m_s
    params = {
        "TRIG_MODE": 4,  # distance-based camera trigger, driven by DO_SET_CAM_TRIGG_DIST in the mission
        "TRIG_INTERFACE": 3,  # MAVLink: CAMERA_TRIGGER messages
        "MNT_MODE_IN": 4, "MNT_MODE_OUT": 0,  # gimbal manager fed by MAVLink; AUX output, which reports
        # GIMBAL_DEVICE_ATTITUDE_STATUS (MNT_MODE_OUT=2 reports nothing)
        "MNT_RANGE_PITCH": 180.0,  # ±90°: the default 90 (±45°) clamps a nadir command to −45°
        "MIS_TAKEOFF_ALT": alt, "RTL_RETURN_ALT": alt, "RTL_DESCEND_ALT": alt, "RTL_LAND_DELAY": 0,
        "MPC_XY_VEL_MAX": cam.max_speed_m_s, "MPC_XY_CRUISE": transit,
        "MPC_ACC_HOR": cam.max_accel_m_s2, "MPC_YAWRAUTO_MAX": cam.max_yaw_rate_deg_s,
        "MPC_Z_V_AUTO_UP": cam.climb_rate_m_s, "MPC_Z_V_AUTO_DN": cam.descent_rate_m_s,
        # the auto climb/descent speeds are clamped by these (defaults 3 / 1.5 m/s)
        "MPC_Z_VEL_MAX_UP": max(3.0, cam.climb_rate_m_s), "MPC_Z_VEL_MAX_DN": max(1.5, cam.descent_rate_m_s),
        "MPC_TKO_SPEED": cam.climb_rate_m_s,  # the take-off climbs at the climb rate (default 1.5 m/s)
        "NAV_ACC_RAD": PX4_ACCEPTANCE_RADIUS_M,  # the acceptance radius the strips' run-outs allow for
        "MPC_TILTMAX_AIR": sih_tilt_for(cam.max_speed_m_s),  # SIH's drag caps 45° of tilt at 9.8 m/s
        # SIH's drag makes the quad trail its trajectory by > 2 m while accelerating; at the default 2 m PX4 then
        # stops the trajectory to wait for it (4–5 s crawls at strip entries, +7 % flight time in SITL)
        "MPC_XY_ERR_MAX": 10.0,
        # SIH's drag makes it fly a sideways-looking (E/W) oblique strip rolled 40-55°, where every lateral correction
        # turns the heading, and the heading decides that strip's front overlap; PX4's default yaw weight (0.4) gives
        # way to roll/pitch there. With 1, an E/W strip's first photo was off by a median 0.18° over 11 SITL flights
        # (0.95° over 3 without), but still up to 2.1° after a fast entry; the export now flies them nose first with the
        # gimbal yawed (adapters/mavlink/items.py ``flown_heading``); the weight is kept (not re-measured since)
        "MC_YAW_WEIGHT": 1.0,
        "COM_RCL_EXCEPT": 4, "NAV_DLL_ACT": 0,  # no RC and no GCS link loss action in a dry run
    }
    return {k: f"{v:g}" if isinstance(v, float) else str(v) for k, v in params.items()}


def sih_tilt_for(speed_m_s: float, margin_deg: float = 5.0) -> float:
    """Tilt (°) the SIH quad needs to hold ``speed_m_s`` against its linear drag, plus room to accelerate: at
    PX4's default 45° it tops out at g·m/k = 9.8 m/s, below the airframe's planned transit speed."""
    need = math.degrees(math.atan(speed_m_s * SIH_DRAG_N_PER_M_S / (SIH_MASS_KG * G)))
    return round(min(70.0, max(45.0, need + margin_deg)), 1)


def px4_environment(mission: Mission, speed_factor: float = 1.0,
                    base: Mapping[str, str] = os.environ) -> dict[str, str]:
    """The environment PX4 starts with: SIH model, home at the mission's home, speed-up, parameters."""
    env = {k: v for k, v in base.items() if not k.startswith("PX4_PARAM_")}
    env.update({
        "PX4_SIMULATOR": "sihsim", "PX4_SIM_MODEL": "sihsim_quadx",
        "PX4_HOME_LAT": f"{mission.home.lat_deg:.9f}", "PX4_HOME_LON": f"{mission.home.lon_deg:.9f}",
        "PX4_HOME_ALT": f"{mission.home.alt_amsl_m:.3f}", "PX4_SIM_SPEED_FACTOR": f"{speed_factor:g}",
    })
    env.update({f"PX4_PARAM_{k}": v for k, v in px4_parameters(mission).items()})
    return env


def is_bundle(build_dir: Path) -> bool:
    """True for a read-only ready bundle (``bin/modules.txt`` lists the module links to lay out)."""
    return (Path(build_dir) / "bin" / "modules.txt").is_file()


def px4_command(build_dir: Path, instance_dir: Path | None = None) -> tuple[list[str], Path]:
    """(argv, working directory): ``bin/px4 -d <build>/etc`` run from ``<build>/rootfs`` for a build tree;
    for a bundle, from an instance folder laid out under ``instance_dir`` (the bundle stays read-only)."""
    build_dir = Path(build_dir).resolve()
    if instance_dir is None or not is_bundle(build_dir):
        return [str(build_dir / "bin" / "px4"), "-d", str(build_dir / "etc")], build_dir / "rootfs"
    inst = lay_out_instance(build_dir, Path(instance_dir))
    return [str(inst / "bin" / "px4"), "-d", str(inst / "etc")], inst


def lay_out_instance(bundle: Path, instance_dir: Path) -> Path:
    """What the bundle's ``start_sitl.sh`` does, without starting PX4: ``bin/px4`` and its module links,
    ``px4-alias.sh`` and a writable copy of ``etc/`` in ``instance_dir`` (parameters and logs go there)."""
    inst = Path(instance_dir).resolve()
    if inst.exists():
        shutil.rmtree(inst)
    (inst / "bin").mkdir(parents=True)
    (inst / "bin" / "px4").symlink_to(bundle / "bin" / "px4")
    alias = bundle / "bin" / "px4-alias.sh"
    if alias.is_file():
        shutil.copy(alias, inst / "bin" / "px4-alias.sh")
    for name in (bundle / "bin" / "modules.txt").read_text(encoding="utf-8").split():
        (inst / "bin" / name).symlink_to("px4")
    shutil.copytree(bundle / "etc", inst / "etc")
    for path in (inst / "etc").rglob("*"):
        path.chmod(path.stat().st_mode | 0o200)
    return inst


def busy_udp_ports(ports: tuple[int, ...] = (*PX4_LOCAL_PORTS, GCS_PORT, API_PORT)) -> list[int]:
    """The UDP ports among ``ports`` that something already holds (another SITL, a ground station)."""
    busy = []
    for port in ports:
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
            try:
                sock.bind(("0.0.0.0", port))
            except OSError:
                busy.append(port)
    return busy


def fresh_vehicle(rootfs: Path) -> None:
    """Delete stored parameters and mission storage so PX4 boots a fresh vehicle."""
    rootfs.mkdir(parents=True, exist_ok=True)
    for path in [*rootfs.glob("parameters*.bson"), rootfs / "dataman"]:
        if path.is_file():
            path.unlink()


class Px4Process:
    """The PX4 process we started; ``with`` guarantees it is stopped."""

    def __init__(self, options: Px4Options, mission: Mission, log_path: Path,
                 ports: tuple[int, ...] = (*PX4_LOCAL_PORTS, GCS_PORT, API_PORT)) -> None:
        self.options, self.mission, self.log_path, self.ports = options, mission, log_path, ports
        self.proc: subprocess.Popen[bytes] | None = None

    def __enter__(self) -> Px4Process:
        busy = busy_udp_ports(self.ports)
        if busy:
            raise SitlError(f"UDP port(s) {', '.join(map(str, busy))} are in use: is another PX4 SITL or a "
                            "ground station running? Stop it first")
        argv, cwd = px4_command(self.options.build_dir, self.log_path.parent / "px4-instance")
        fresh_vehicle(cwd)
        self.log_path.parent.mkdir(parents=True, exist_ok=True)
        with open(self.log_path, "wb") as out:
            self.proc = subprocess.Popen(argv, cwd=cwd, env=px4_environment(self.mission, self.options.speed_factor),
                                         stdin=subprocess.DEVNULL, stdout=out, stderr=subprocess.STDOUT,
                                         start_new_session=True)
        log.info("started PX4 (pid %d), log %s", self.proc.pid, self.log_path)
        return self

    def alive(self) -> bool:
        """True while the PX4 process runs."""
        return self.proc is not None and self.proc.poll() is None

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def stop(self, grace_s: float = 10.0) -> None:
        """SIGTERM the process group we started, SIGKILL it after ``grace_s``."""
        if self.proc is None or self.proc.poll() is not None:
            return
        for sig, wait_s in ((signal.SIGTERM, grace_s), (signal.SIGKILL, 5.0)):
            try:
                os.killpg(self.proc.pid, sig)
            except ProcessLookupError:
                return
            try:
                self.proc.wait(timeout=wait_s)
                return
            except subprocess.TimeoutExpired:
                continue


def fly_px4(mission: Mission, sortie_index: int, options: Px4Options, work_dir: Path,
            progress: ProgressFn | None = None) -> SortieFlight:
    """Boot PX4 SITL, upload sortie ``sortie_index``, fly it and return the recorded flight."""
    from pymavlink import mavutil

    from ofs_mission.adapters.mavlink.items import mission_items
    from ofs_mission.adapters.mavlink.transport import upload

    say = progress or (lambda _msg: None)
    items = mission_items(mission, sortie_index, firmware="px4")
    with stop_on_sigterm(), Px4Process(options, mission, work_dir / f"px4_sortie{sortie_index + 1}.log") as px4:
        conn = mavutil.mavlink_connection(f"udpin:0.0.0.0:{API_PORT}", source_system=254, source_component=190)
        _enlarge_receive_buffer(conn)
        tlog = record_tlog(conn, work_dir / f"telemetry_sortie{sortie_index + 1}.tlog")
        try:
            say("waiting for PX4 to be ready to arm")
            _wait_ready(conn, px4, options.ready_timeout_s)
            say(f"uploading {len(items)} mission items")
            upload(f"udpin:0.0.0.0:{GCS_PORT}", items, backend="pymavlink", timeout_s=10.0)
            tel = Telemetry()
            _arm_and_start(conn, tel)
            limit_s = options.flight_timeout_factor * mission.sorties[sortie_index].flight_time_s + 120.0
            _record(conn, px4, tel, limit_s / options.speed_factor, say)
        finally:
            tlog.close()
            conn.close()
    flight = telemetry_to_flight(tel, mission, sortie_index)
    if not tel.landed:
        flight.completed = False
        flight.notes.append(f"no landing within {limit_s:.0f} simulated seconds")
    return flight


RECEIVE_BUFFER_BYTES = 8 << 20


def _enlarge_receive_buffer(conn: Any) -> None:
    """An 8 MiB socket buffer: PX4 streams ~250 messages/s at speed 5, and with the default 208 KiB a busy
    recorder lost ~3 % of CAMERA_TRIGGER messages (the kernel caps the size at net.core.rmem_max)."""
    sock = getattr(conn, "port", None)
    if isinstance(sock, socket.socket):
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, RECEIVE_BUFFER_BYTES)


def _wait_ready(conn: Any, px4: Px4Process, timeout_s: float) -> None:
    """Wait for the vehicle's heartbeat and position, then for its pre-arm check bit (SYS_STATUS) where it
    reports one, else for ``SETTLE_S`` of positions (SIH is ready to arm about 6 s after start)."""
    deadline = time.monotonic() + timeout_s
    first_pos: float | None = None
    while time.monotonic() < deadline:
        if not px4.alive():
            raise SitlError(f"PX4 exited during start-up; see {px4.log_path}")
        _heartbeat(conn)
        m = conn.recv_match(type=["SYS_STATUS", "GLOBAL_POSITION_INT", "HEARTBEAT"], blocking=True, timeout=0.5)
        if m is None:
            continue
        kind = m.get_type()
        if kind == "HEARTBEAT" and m.autopilot != 8 and conn.target_system == 0:
            conn.target_system, conn.target_component = m.get_srcSystem(), m.get_srcComponent()
        if kind == "GLOBAL_POSITION_INT" and first_pos is None:
            first_pos = time.monotonic()
        if first_pos is None or conn.target_system == 0:
            continue
        if kind == "SYS_STATUS" and m.onboard_control_sensors_present & MAV_SYS_STATUS_PREARM_CHECK:
            if m.onboard_control_sensors_health & MAV_SYS_STATUS_PREARM_CHECK:
                return
        elif time.monotonic() - first_pos >= SETTLE_S:
            return
    raise SitlError(f"PX4 was not ready to arm within {timeout_s:g} s; see {px4.log_path}")


_LAST_HEARTBEAT = {"at": 0.0}


def _heartbeat(conn: Any) -> None:
    """Our 1 Hz GCS heartbeat, so PX4 keeps its link to us."""
    now = time.monotonic()
    if now - _LAST_HEARTBEAT["at"] >= 1.0:
        conn.mav.heartbeat_send(6, 8, 0, 0, 0)  # MAV_TYPE_GCS, MAV_AUTOPILOT_INVALID
        _LAST_HEARTBEAT["at"] = now


class CommandRefused(SitlError):
    """PX4 answered a command with a MAV_RESULT other than accepted / in progress."""

    def __init__(self, command: int, result: int) -> None:
        super().__init__(f"PX4 refused command {command} (MAV_RESULT {result})")
        self.command, self.result = command, result


def _command(conn: Any, tel: Telemetry, command: int, *params: float) -> None:
    """COMMAND_LONG and its COMMAND_ACK (our heartbeats keep flowing meanwhile); a refusal is CommandRefused."""
    p = list(params) + [0.0] * (7 - len(params))
    conn.mav.command_long_send(conn.target_system, conn.target_component, command, 0, *p)
    deadline = time.monotonic() + 5.0
    while time.monotonic() < deadline:
        _heartbeat(conn)  # at speed 5 PX4 otherwise declares the ground station lost and disarms
        m = conn.recv_match(blocking=True, timeout=0.2)
        if m is None:
            continue
        tel.add(m)
        if m.get_type() == "COMMAND_ACK" and m.command == command:
            if m.result not in (0, 5):  # MAV_RESULT_ACCEPTED, MAV_RESULT_IN_PROGRESS
                raise CommandRefused(command, m.result)
            return
    raise SitlError(f"PX4 did not acknowledge command {command}")


def _arm_and_start(conn: Any, tel: Telemetry) -> None:
    """Arm (retrying while pre-arm checks settle), then start the mission from its first item."""
    for attempt in range(1, ARM_ATTEMPTS + 1):
        try:
            _command(conn, tel, MAV_CMD_COMPONENT_ARM_DISARM, 1.0)
            break
        except SitlError:
            if attempt == ARM_ATTEMPTS:
                raise
            _idle(conn, tel, 2.0)
    _start_mission(conn, tel)


def _start_mission(conn: Any, tel: Telemetry, retry_s: float = START_RETRY_S) -> None:
    """MISSION_START, retried while PX4 denies it: an accepted upload becomes a valid mission for the
    navigator only ≈ 0.5 s later (``No valid mission``, MAV_RESULT 2)."""
    deadline, wait = time.monotonic() + retry_s, 0.25
    while True:
        try:
            _command(conn, tel, MAV_CMD_MISSION_START, 0.0, 0.0)
            return
        except CommandRefused as exc:
            if exc.result not in (MAV_RESULT_DENIED, MAV_RESULT_TEMPORARILY_REJECTED) or time.monotonic() > deadline:
                raise
            log.info("mission start refused (MAV_RESULT %d), retrying in %.2f s", exc.result, wait)
            _idle(conn, tel, wait)
            wait = min(2.0, wait * 2)


def _idle(conn: Any, tel: Telemetry, seconds: float) -> None:
    """Wait ``seconds`` while still sending heartbeats and reading telemetry."""
    until = time.monotonic() + seconds
    while time.monotonic() < until:
        _heartbeat(conn)
        m = conn.recv_match(blocking=True, timeout=min(0.2, max(0.01, until - time.monotonic())))
        if m is not None:
            tel.add(m)


def _record(conn: Any, px4: Px4Process, tel: Telemetry, wall_limit_s: float, say: ProgressFn) -> None:
    """Record until the vehicle has landed (or disarmed) after flying, PX4 exits, or the time runs out."""
    deadline = time.monotonic() + wall_limit_s
    reached = -1
    while time.monotonic() < deadline and px4.alive() and not tel.landed:
        _heartbeat(conn)
        m = conn.recv_match(type=list(RECORDED_TYPES), blocking=True, timeout=0.5)
        if m is None:
            continue
        tel.add(m)
        if m.get_type() == "MISSION_ITEM_REACHED" and m.seq != reached:
            reached = m.seq
            say(f"mission item {reached} reached")
