"""PX4 SITL runner: environment, command, ports, process stop, telemetry → flight log, the link loop against
a pymavlink peer; a real flight when PX4 is given."""

from __future__ import annotations

import math
import os
import socket
import stat
import threading
import time
from dataclasses import replace
from pathlib import Path

import pytest

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil  # noqa: E402
from pymavlink.dialects.v20 import common as mavlink2  # noqa: E402

from ofs_mission.errors import SitlError  # noqa: E402
from ofs_mission.flight_time import FlightModel  # noqa: E402
from ofs_mission.geo.area import load_area  # noqa: E402
from ofs_mission.geo.camera import load_camera  # noqa: E402
from ofs_mission.mission import Mission  # noqa: E402
from ofs_mission.settings import PlanSettings  # noqa: E402
from ofs_mission.sitl import px4  # noqa: E402
from ofs_mission.sitl.dryrun_report import build_report  # noqa: E402
from ofs_mission.sitl.flightlog import SortieFlight  # noqa: E402
from ofs_mission.sitl.kinematic import fly_kinematic  # noqa: E402
from ofs_mission.sitl.px4 import (  # noqa: E402
    Px4Options,
    Px4Process,
    busy_udp_ports,
    find_px4_build,
    fresh_vehicle,
    px4_command,
    px4_environment,
)
from ofs_mission.sitl.px4_telemetry import Telemetry, telemetry_from, telemetry_to_flight  # noqa: E402
from ofs_mission.survey import plan_survey  # noqa: E402

AREA = {"type": "Polygon", "coordinates": [[[8.54, 47.37], [8.5408, 47.37], [8.5408, 47.3706], [8.54, 47.3706],
                                            [8.54, 47.37]]]}
SMALL = {"type": "Polygon", "coordinates": [[[8.54, 47.37], [8.5406, 47.37], [8.5406, 47.3705], [8.54, 47.3705],
                                             [8.54, 47.37]]]}
BOOT_S = 250.0  # vehicle boot time at take-off in the synthetic telemetry


@pytest.fixture(scope="module")
def mission() -> Mission:
    return plan_survey(load_area(AREA), load_camera("generic"), PlanSettings(altitude_m=50, directions=("nadir", "E")))


def fake_build(root: Path, script: str = "#!/bin/sh\nexec sleep 30\n") -> Path:
    build = root / "build" / "px4_sitl_default"
    (build / "etc").mkdir(parents=True)
    (build / "bin").mkdir()
    px4 = build / "bin" / "px4"
    px4.write_text(script)
    px4.chmod(px4.stat().st_mode | stat.S_IEXEC)
    return build


def test_environment_sets_sih_home_and_survey_parameters(mission: Mission) -> None:
    env = px4_environment(mission, 5.0, base={"PATH": "/usr/bin", "PX4_PARAM_STALE": "1"})
    assert env["PX4_SIMULATOR"] == "sihsim" and env["PX4_SIM_MODEL"] == "sihsim_quadx"
    assert float(env["PX4_HOME_LAT"]) == pytest.approx(mission.home.lat_deg, abs=1e-9)
    assert float(env["PX4_HOME_LON"]) == pytest.approx(mission.home.lon_deg, abs=1e-9)
    assert float(env["PX4_HOME_ALT"]) == mission.home.alt_amsl_m
    assert env["PX4_SIM_SPEED_FACTOR"] == "5"
    assert env["PX4_PARAM_TRIG_MODE"] == "4" and env["PX4_PARAM_MNT_MODE_IN"] == "4"
    assert float(env["PX4_PARAM_MIS_TAKEOFF_ALT"]) == 50.0 and float(env["PX4_PARAM_RTL_RETURN_ALT"]) == 50.0
    assert float(env["PX4_PARAM_MPC_ACC_HOR"]) == mission.camera.max_accel_m_s2
    transit = FlightModel.from_camera(mission.camera, mission.settings.transit_speed_m_s).transit_speed_m_s
    assert float(env["PX4_PARAM_MPC_XY_CRUISE"]) == pytest.approx(transit, rel=1e-5)  # as the planner timed it
    assert float(env["PX4_PARAM_MPC_XY_VEL_MAX"]) == pytest.approx(mission.camera.max_speed_m_s, rel=1e-5)
    assert "PX4_PARAM_STALE" not in env and env["PATH"] == "/usr/bin"


def test_find_build_from_tree_build_dir_or_env(tmp_path: Path) -> None:
    build = fake_build(tmp_path)
    assert find_px4_build(tmp_path) == build.resolve()
    assert find_px4_build(build) == build.resolve()
    assert find_px4_build(None, env={"PX4_SITL_DIR": str(tmp_path)}) == build.resolve()
    with pytest.raises(SitlError, match="PX4_SITL_DIR"):
        find_px4_build(None, env={})
    with pytest.raises(SitlError, match="not a PX4 SITL build"):
        find_px4_build(tmp_path / "build")
    argv, cwd = px4_command(build)
    assert argv == [str(build.resolve() / "bin" / "px4"), "-d", str(build.resolve() / "etc")]
    assert cwd == build.resolve() / "rootfs"


def fake_bundle(root: Path) -> Path:
    """The layout of ``../shared/px4-sitl``: bin/px4, bin/modules.txt, bin/px4-alias.sh, etc/ (read-only)."""
    bundle = root / "px4-sitl"
    (bundle / "etc" / "init.d-posix").mkdir(parents=True)
    (bundle / "etc" / "init.d-posix" / "rcS").write_text("# rc\n")
    (bundle / "bin").mkdir()
    (bundle / "bin" / "px4").write_text("#!/bin/sh\nexec sleep 30\n")
    (bundle / "bin" / "px4").chmod(0o755)
    (bundle / "bin" / "px4-alias.sh").write_text("# aliases\n")
    (bundle / "bin" / "modules.txt").write_text("px4-param\npx4-commander\n")
    for path in [*(bundle / "etc").rglob("*"), bundle / "etc"]:
        path.chmod(path.stat().st_mode & ~0o222)  # as read-only as CI's copy
    return bundle


def test_a_bundle_runs_from_an_instance_folder_it_leaves_untouched(tmp_path: Path) -> None:
    bundle = fake_bundle(tmp_path)
    assert find_px4_build(bundle) == bundle.resolve()
    assert find_px4_build(None, env={"PX4_SITL_DIR": str(bundle)}) == bundle.resolve()
    inst = tmp_path / "work" / "px4-instance"
    argv, cwd = px4_command(bundle, inst)
    assert cwd == inst.resolve() and argv == [str(inst.resolve() / "bin" / "px4"), "-d", str(inst.resolve() / "etc")]
    assert (inst / "bin" / "px4").resolve() == (bundle / "bin" / "px4").resolve()
    assert os.readlink(inst / "bin" / "px4-param") == "px4" and os.readlink(inst / "bin" / "px4-commander") == "px4"
    assert (inst / "etc" / "init.d-posix" / "rcS").read_text() == "# rc\n"
    (inst / "etc" / "init.d-posix" / "rcS").write_text("edited")  # the copy is writable, the bundle is not
    assert (bundle / "etc" / "init.d-posix" / "rcS").read_text() == "# rc\n"
    assert px4_command(bundle, inst)[1] == inst.resolve()  # laid out afresh on every run


def test_survey_parameters_report_the_gimbal_and_let_the_climb_rates_through(mission: Mission) -> None:
    params = px4.px4_parameters(mission)
    assert params["MNT_MODE_OUT"] == "0"  # AUX output: PX4 then streams GIMBAL_DEVICE_ATTITUDE_STATUS
    assert params["MC_YAW_WEIGHT"] == "1"  # heading held like roll/pitch: sideways-looking obliques keep their overlap
    assert float(params["MPC_Z_VEL_MAX_UP"]) >= float(params["MPC_Z_V_AUTO_UP"])
    assert float(params["MPC_Z_VEL_MAX_DN"]) >= float(params["MPC_Z_V_AUTO_DN"])


def test_speed_factor_is_bounded(tmp_path: Path) -> None:
    with pytest.raises(SitlError, match="speed factor"):
        Px4Options(build_dir=tmp_path, speed_factor=20.0)


def test_busy_port_is_reported() -> None:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sock.bind(("0.0.0.0", 0))
        port = sock.getsockname()[1]
        assert busy_udp_ports((port,)) == [port]
    assert busy_udp_ports((port,)) == []


def test_fresh_vehicle_removes_stored_state(tmp_path: Path) -> None:
    for name in ("parameters.bson", "parameters_backup.bson", "dataman", "keep.txt"):
        (tmp_path / name).write_text("x")
    fresh_vehicle(tmp_path)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["keep.txt"]


def test_process_gets_env_and_rootfs_and_is_always_stopped(tmp_path: Path, mission: Mission) -> None:
    """A stand-in px4 that ignores SIGTERM: we still stop it (SIGKILL after the grace period)."""
    out = tmp_path / "seen.txt"
    script = f'#!/bin/sh\ntrap "" TERM\necho "$PX4_SIM_MODEL $(pwd) $1" > {out}\nwhile true; do sleep 0.1; done\n'
    build = fake_build(tmp_path, script)
    (build / "rootfs").mkdir()
    (build / "rootfs" / "parameters.bson").write_text("old")
    px4 = Px4Process(Px4Options(build_dir=build), mission, tmp_path / "px4.log", ports=())
    with pytest.raises(RuntimeError, match="boom"), px4:
        deadline = time.monotonic() + 10
        while not out.exists() and time.monotonic() < deadline:
            time.sleep(0.05)
        px4.stop(grace_s=0.3)
        assert not px4.alive()
        raise RuntimeError("boom")
    assert out.read_text().split() == ["sihsim_quadx", str(build.resolve() / "rootfs"), "-d"]
    assert not (build / "rootfs" / "parameters.bson").exists()
    assert px4.proc is not None and px4.proc.poll() is not None


def synthetic_telemetry(mission: Mission, flight: SortieFlight, gimbal_yaw_deg: float = 0.0, gimbal_flags: int = 0) -> list:
    """What PX4 would send for ``flight``: encoded to MAVLink 2 bytes and parsed back by pymavlink. With a gimbal
    yaw, obliques fly their nose that far left of where the camera looks (the gimbal reports its yaw in the vehicle
    frame), or, with earth-frame ``gimbal_flags``, 30° off it (the gimbal reports the camera's own heading)."""
    mav = mavlink2.MAVLink(None, srcSystem=1, srcComponent=1)
    home = flight.rows[0]
    frames: list[tuple[float, object]] = [  # PX4 streams positions on the ground before arming
        (t, mavlink2.MAVLink_global_position_int_message(int((BOOT_S + t) * 1000), int(round(home.lat_deg * 1e7)),
                                                         int(round(home.lon_deg * 1e7)), 400_000, 0, 0, 0, 0, 0))
        for t in (-3.0, -2.5, -1.5, -0.5)
    ] + [
        (-2.0, mavlink2.MAVLink_heartbeat_message(2, 12, 0, 0, 3, 3)),
        (-1.0, mavlink2.MAVLink_extended_sys_state_message(0, 1)),
        (0.0, mavlink2.MAVLink_heartbeat_message(2, 12, 128, 0, 4, 3)),
        (0.0, mavlink2.MAVLink_extended_sys_state_message(0, 3)),
    ]
    for r in flight.rows:
        ms = int((BOOT_S + r.time_s) * 1000)  # floored: a fix is never stamped after the trigger it belongs to
        half = math.radians(r.gimbal_pitch_deg) / 2
        earth, oblique = bool(gimbal_flags), r.gimbal_pitch_deg > -80.0  # a nadir camera's yaw is its roll (Z-Y-X)
        yaw = (r.heading_deg if earth else gimbal_yaw_deg) if oblique else 0.0
        yaw_half = math.radians(yaw) / 2
        nose = r.heading_deg - ((30.0 if earth else gimbal_yaw_deg) if oblique else 0.0)
        q = [math.cos(half) * math.cos(yaw_half), -math.sin(half) * math.sin(yaw_half),
             math.sin(half) * math.cos(yaw_half), math.cos(half) * math.sin(yaw_half)]
        frames += [
            (r.time_s, mavlink2.MAVLink_global_position_int_message(
                ms, int(round(r.lat_deg * 1e7)), int(round(r.lon_deg * 1e7)), int(r.alt_m * 1000) + 400_000,
                int(round(r.alt_m * 1000)), 0, 0, 0, int(round(r.heading_deg * 100)) % 36000)),
            (r.time_s, mavlink2.MAVLink_attitude_message(ms, 0.0, 0.0, math.radians(nose), 0, 0, 0)),
            (r.time_s, mavlink2.MAVLink_gimbal_device_attitude_status_message(0, 0, ms, gimbal_flags, q, 0, 0, 0, 0)),
        ]
    frames += [(s.time_s, mavlink2.MAVLink_camera_trigger_message(int(round((BOOT_S + s.time_s) * 1e6)), k))
               for k, s in enumerate(flight.shots)]
    end = flight.rows[-1].time_s
    frames += [(end, mavlink2.MAVLink_extended_sys_state_message(0, 1)),
               (end + 1.0, mavlink2.MAVLink_heartbeat_message(2, 12, 0, 0, 3, 3))]
    frames.sort(key=lambda f: (f[0], not hasattr(f[1], "time_boot_ms")))  # state messages after that instant's fix
    data = b"".join(msg.pack(mav) for _, msg in frames)
    parser = mavlink2.MAVLink(None)
    return parser.parse_buffer(data) or []


@pytest.mark.parametrize("speed_factor", [1.0, 1.6])
def test_telemetry_to_flight_matches_the_flown_track(mission: Mission, speed_factor: float) -> None:
    t_min = mission.camera.min_capture_interval_s
    m = mission if speed_factor == 1.0 else replace(mission, legs=tuple(
        replace(leg, speed_m_s=speed_factor * leg.capture.distance_m / t_min) for leg in mission.legs))
    truth = fly_kinematic(m, 0)
    messages = synthetic_telemetry(m, truth)
    assert {msg.get_type() for msg in messages} >= {"GLOBAL_POSITION_INT", "CAMERA_TRIGGER", "EXTENDED_SYS_STATE"}
    flight = telemetry_to_flight(telemetry_from(messages), m, 0)
    assert flight.completed and flight.engine == "px4"
    assert flight.duration_s == pytest.approx(truth.duration_s, abs=0.01)
    assert [s.leg_index for s in flight.shots] == [s.leg_index for s in truth.shots]
    assert [s.taken for s in flight.shots] == [s.taken for s in truth.shots]
    for got, want in zip(flight.shots, truth.shots, strict=True):
        assert math.hypot(got.x_m - want.x_m, got.y_m - want.y_m) < 0.02  # 1e-7° quantisation
        assert got.gimbal_pitch_deg == pytest.approx(want.gimbal_pitch_deg, abs=0.05)  # float32 quaternion at -90°
    assert sum(r.event == "photo" for r in flight.rows) == len(truth.taken)
    a, b = build_report(m, [truth], "kinematic"), build_report(m, [flight], "px4")
    assert [p.kind for p in a.problems] == [p.kind for p in b.problems]
    for da, db in zip(a.directions, b.directions, strict=True):
        assert db.front_overlap_min == pytest.approx(da.front_overlap_min, abs=0.005)
        assert db.side_overlap_min == pytest.approx(da.side_overlap_min, abs=0.005)


@pytest.mark.parametrize("gimbal_yaw_deg, gimbal_flags", [(90.0, 12), (-90.0, 12 | 32), (0.0, 12 | 16), (0.0, 64)])
def test_camera_heading_is_the_nose_plus_the_gimbal_yaw(mission: Mission, gimbal_yaw_deg: float,
                                                        gimbal_flags: int) -> None:
    """A strip flown nose first with the camera yawed across it (PX4 export of E/W obliques on N-S lines): the
    photos look where the plan looks, the nose's heading plus the gimbal's vehicle-frame yaw; a gimbal reporting an
    earth-frame yaw (YAW_LOCK without YAW_IN_VEHICLE_FRAME, or YAW_IN_EARTH_FRAME) gives the heading itself."""
    truth = fly_kinematic(mission, 0)
    vehicle_frame = not (gimbal_flags & 64 or (gimbal_flags & 16 and not gimbal_flags & 32))
    messages = synthetic_telemetry(mission, truth, gimbal_yaw_deg, 0 if vehicle_frame else gimbal_flags)
    flight = telemetry_to_flight(telemetry_from(messages), mission, 0)
    assert [s.leg_index for s in flight.shots] == [s.leg_index for s in truth.shots]
    for got, want in zip(flight.shots, truth.shots, strict=True):
        assert abs((got.heading_deg - want.heading_deg + 180.0) % 360.0 - 180.0) < 0.05
        assert got.gimbal_pitch_deg == pytest.approx(want.gimbal_pitch_deg, abs=0.05)
    rows = [r for r in flight.rows if r.event == "photo"]
    assert [round(r.heading_deg, 1) % 360 for r in rows] == [round(s.heading_deg, 1) % 360 for s in truth.taken]


def test_triggers_lost_on_the_link_are_put_back_from_their_sequence_numbers(mission: Mission) -> None:
    """At speed 5 on 2 cores the UDP link drops ~3 % of CAMERA_TRIGGER messages (seq 0…254 arrived as 247):
    the photos were taken; a gap in ``seq`` puts them back between their neighbours."""
    truth = fly_kinematic(mission, 0)
    messages = synthetic_telemetry(mission, truth)
    triggers = [k for k, m in enumerate(messages) if m.get_type() == "CAMERA_TRIGGER"]
    lost = {triggers[3], triggers[5], triggers[6]}  # one alone, two in a row, inside the first strip
    flight = telemetry_to_flight(telemetry_from([m for k, m in enumerate(messages) if k not in lost]), mission, 0)
    assert len(flight.shots) == len(truth.shots) and len(flight.taken) == len(truth.taken)
    for k in (3, 5, 6):  # evenly spaced in time between the neighbours: on the leg, within a fraction of a spacing
        got, want = flight.shots[k], truth.shots[k]
        assert got.leg_index == want.leg_index
        assert math.hypot(got.x_m - want.x_m, got.y_m - want.y_m) < 0.2 * mission.legs[want.leg_index].capture.distance_m
    far = [m for k, m in enumerate(messages) if k not in set(triggers[20:30])]  # 10 in a row: not guessed
    assert len(telemetry_to_flight(telemetry_from(far), mission, 0).shots) == len(truth.shots) - 10


def test_telemetry_without_positions_is_an_incomplete_flight(mission: Mission) -> None:
    flight = telemetry_to_flight(telemetry_from([]), mission, 0)
    assert not flight.completed and flight.rows == [] and "no GLOBAL_POSITION_INT" in flight.notes[0]


class RunningVehicle:
    """Stands in for the PX4 process handle: always alive."""

    log_path = Path("px4.log")

    def alive(self) -> bool:
        return True


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


def vehicle(port: int, replay: list, stop: threading.Event, deny_starts: int = 0) -> None:
    """Ground idle until armed and started (denying the first ``deny_starts`` MISSION_STARTs as PX4 does
    before the navigator has validated the upload), then replay the flight and go quiet."""
    conn = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=1, source_component=1)
    armed = started = False
    denied = 0
    boot_ms = 240_000
    while not stop.is_set() and not started:
        boot_ms += 50
        conn.mav.heartbeat_send(2, 12, 128 if armed else 0, 0, 3, 3)
        conn.mav.global_position_int_send(boot_ms, 473700000, 85400000, 400000, 0, 0, 0, 0, 0)
        prearm_ok = px4.MAV_SYS_STATUS_PREARM_CHECK if boot_ms > 241_000 else 0  # checks pass after 1 s
        conn.mav.sys_status_send(px4.MAV_SYS_STATUS_PREARM_CHECK, 0, prearm_ok, 0, 12000, -1, -1, 0, 0, 0, 0, 0, 0)
        m = conn.recv_match(type="COMMAND_LONG", blocking=True, timeout=0.05)
        if m is not None and m.command == px4.MAV_CMD_MISSION_START and denied < deny_starts:
            denied += 1
            conn.mav.command_ack_send(m.command, px4.MAV_RESULT_DENIED)
        elif m is not None:
            conn.mav.command_ack_send(m.command, 0)
            armed |= m.command == px4.MAV_CMD_COMPONENT_ARM_DISARM
            started |= m.command == px4.MAV_CMD_MISSION_START
    for msg in replay:
        if stop.is_set():
            break
        conn.mav.send(msg)
        time.sleep(0.0003)
    conn.close()


@pytest.mark.network
def test_runner_records_until_landed_against_a_mavlink_peer(tmp_path: Path) -> None:
    """wait ready → arm → mission start (denied twice first) → record until landed, against a pymavlink vehicle
    over UDP; the tlog we write holds what was received."""
    mission = plan_survey(load_area(SMALL), load_camera("generic"), PlanSettings(altitude_m=40, directions=("nadir",)))
    truth = fly_kinematic(mission, 0)
    replay = synthetic_telemetry(mission, truth)
    port = free_udp_port()
    conn = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=254, source_component=190)
    tlog = px4.record_tlog(conn, tmp_path / "t.tlog")
    stop = threading.Event()
    peer = threading.Thread(target=vehicle, args=(port, replay, stop, 2), daemon=True)
    peer.start()
    try:
        px4._wait_ready(conn, RunningVehicle(), timeout_s=20.0)
        assert conn.target_system == 1
        tel = Telemetry()
        px4._arm_and_start(conn, tel)
        px4._record(conn, RunningVehicle(), tel, wall_limit_s=30.0, say=lambda _m: None)
    finally:
        stop.set()
        peer.join(timeout=5)
        tlog.close()
        conn.close()
    assert tel.landed
    log = mavutil.mavlink_connection(str(tmp_path / "t.tlog"))  # read back by pymavlink's own tlog reader
    read: dict[str, int] = {}
    stamps: list[float] = []
    start_results = []
    while (m := log.recv_match()) is not None:
        read[m.get_type()] = read.get(m.get_type(), 0) + 1
        stamps.append(m._timestamp)
        if m.get_type() == "COMMAND_ACK" and m.command == px4.MAV_CMD_MISSION_START:
            start_results.append(m.result)
    log.close()
    assert start_results == [px4.MAV_RESULT_DENIED, px4.MAV_RESULT_DENIED, 0]  # retried until accepted
    assert tlog.count == sum(read.values()) > 0
    assert read["CAMERA_TRIGGER"] == mission.summary.image_count
    recorded = sum(1 for _, m in tel.messages if m.get_type() == "GLOBAL_POSITION_INT")
    assert recorded <= read["GLOBAL_POSITION_INT"] <= recorded + 200  # + the ground positions before arming
    assert stamps == sorted(stamps) and stamps[-1] - stamps[0] < 120.0  # wall-clock µs stamps of this run
    flight = telemetry_to_flight(tel, mission, 0)
    assert flight.completed
    assert len(flight.taken) == len(truth.taken) == mission.summary.image_count
    assert flight.duration_s == pytest.approx(truth.duration_s, abs=0.05)
