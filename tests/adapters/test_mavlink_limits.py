"""Every transfer ends: misbehaving fake vehicles (conftest ``FakeVehicle``) against the deadline, the stall
detector, reboot and system-id detection; and connection strings checked before anything opens."""

from __future__ import annotations

import time

import pytest

from ofs_mission.adapters.mavlink import transport
from ofs_mission.adapters.mavlink.items import MissionItem
from ofs_mission.adapters.mavlink.transport import Limits, parse_connection
from ofs_mission.cli import main
from ofs_mission.errors import LinkError
from ofs_mission.mission import save_mission


@pytest.fixture
def mission_file(tmp_path, mav_mission):
    path = tmp_path / "mission.json"
    save_mission(mav_mission, path)
    return path


def _items(n: int) -> list[MissionItem]:
    return [MissionItem(seq=k, frame=6, command=16, current=int(k == 0), x=473700000 + 100 * k, y=85400000, z=60.0)
            for k in range(n)]


def _fails(vehicle, items, limits: Limits, timeout_s: float = 5.0) -> tuple[str, float]:  # type: ignore[no-untyped-def]
    """(error message, seconds) of an upload that must fail with LinkError."""
    t0 = time.monotonic()
    with pytest.raises(LinkError) as err:
        transport.upload(f"udpout:127.0.0.1:{vehicle.port}", items, timeout_s=timeout_s, limits=limits, retries=0)
    return str(err.value), time.monotonic() - t0


@pytest.mark.network
def test_vehicle_requesting_item_zero_forever_is_a_stall(fake_vehicle):
    msg, secs = _fails(fake_vehicle("repeat_zero"), _items(10), Limits(stall_s=0.6))
    assert msg == "the vehicle kept requesting item 0 for 0.6 s without progress (upload of 10 items)"
    assert 0.6 <= secs < 2.5  # ended by the stall detector, not the (never reached) silence timeout


@pytest.mark.network
def test_request_beyond_the_count_is_named(fake_vehicle):
    msg, secs = _fails(fake_vehicle("beyond"), _items(10), Limits(stall_s=0.5))
    assert "kept requesting item 15, beyond the 10 items sent, for 0.5 s" in msg
    assert secs < 2.5


@pytest.mark.network
def test_overall_deadline_scales_with_item_count(fake_vehicle):
    # 30 items at 50 ms each need ≥ 1.5 s; the deadline is 0.3 s + 0.01 s × 30 = 0.6 s
    msg, secs = _fails(fake_vehicle("slow", delay_s=0.05), _items(30), Limits(base_s=0.3, per_item_s=0.01))
    assert msg.startswith("the upload of 30 items did not finish within 0.6 s (0.3 s + 0.01 s per item)")
    assert 0.6 <= secs < 2.0
    assert Limits().deadline_s(1000) == 30.0 + 0.5 * 1000


@pytest.mark.network
def test_slow_vehicle_passes_and_the_timeout_learns_its_round_trip(fake_vehicle):
    """A vehicle answering 40 ms late: the default deadline holds, and the retransmission timeout
    backs off and then measures the round trip instead of resending every item (30 before)."""
    v = fake_vehicle("slow", delay_s=0.04)
    result = transport.upload(f"udpout:127.0.0.1:{v.port}", _items(30), timeout_s=5.0)
    assert result.verified and len(v.items) == 30
    assert result.retransmissions <= 6


@pytest.mark.network
def test_reboot_mid_upload_is_named(fake_vehicle):
    msg, secs = _fails(fake_vehicle("reboot", after=3), _items(10), Limits())
    assert msg.startswith("the vehicle rebooted during the upload of 10 items (its clock went back from 6")
    assert secs < 2.0  # named at the next SYSTEM_TIME, well before the 5 s silence timeout


@pytest.mark.network
def test_sysid_change_mid_upload_is_named(fake_vehicle):
    msg, secs = _fails(fake_vehicle("sysid", after=3), _items(10), Limits(sysid_gap_s=0.6))
    assert msg.startswith("the vehicle's system id changed from 1 to 2 during the upload of 10 items")
    assert secs < 3.0


@pytest.mark.network
def test_read_back_that_never_moves_on_ends(fake_vehicle):
    msg, secs = _fails(fake_vehicle("wrong_readback"), _items(5), Limits(stall_s=0.5))
    assert msg == ("the mission read-back made no progress for 0.5 s "
                   "(stuck at item 1/5; the vehicle keeps sending MISSION_ITEM_INT 0)")
    assert secs < 3.0


@pytest.mark.network
def test_cli_upload_stall_is_one_line_exit_2(mission_file, fake_vehicle, capsys):
    v = fake_vehicle("repeat_zero")
    code = main(["upload", str(mission_file), "--sortie", "1", "--connect", f"udpout:127.0.0.1:{v.port}",
                 "--stall-timeout", "0.5"])
    err = capsys.readouterr().err
    assert code == 2 and err.startswith("error: the vehicle kept requesting item 0 for 0.5 s") and err.count("\n") == 1


@pytest.mark.parametrize(("text", "expected"), [
    ("udpout:127.0.0.1:14540", ("udpout", "127.0.0.1", 14540, "udpout:127.0.0.1:14540")),
    ("udpin:0.0.0.0:14550", ("udpin", "0.0.0.0", 14550, "udpin:0.0.0.0:14550")),
    ("tcp:10.0.0.2:5760", ("tcp", "10.0.0.2", 5760, "tcp:10.0.0.2:5760")),
    (" tcpin:0.0.0.0:65535 ", ("tcpin", "0.0.0.0", 65535, "tcpin:0.0.0.0:65535")),
    ("/dev/ttyUSB0,57600", ("serial", "/dev/ttyUSB0", 57600, "/dev/ttyUSB0,57600")),
    ("/dev/ttyACM0", ("serial", "/dev/ttyACM0", 57600, "/dev/ttyACM0,57600")),
    ("COM3,921600", ("serial", "COM3", 921600, "COM3,921600")),
])
def test_connection_strings_parse(text, expected):
    c = parse_connection(text)
    got = (c.kind, c.host or c.device, c.port or c.baud, c.pymavlink)
    assert got == expected


@pytest.mark.parametrize(("text", "message"), [
    ("", "--connect is empty"), ("   ", "--connect is empty"),
    ("udpout:127.0.0.1:70000", "port 70000 is outside 1..65535"), ("udpout:127.0.0.1:0", "port 0 is outside"),
    ("udpout:127.0.0.1", "must be udpout:HOST:PORT"), ("tcp::5760", "must be tcp:HOST:PORT"),
    ("udpout:host:port", "must be udpout:HOST:PORT"), ("/dev/ttyUSB0,fast", "baud rate 'fast'"),
    ("mission.tlog", "is not udpout:HOST:PORT"),  # pymavlink would open this as a log file
])
def test_bad_connection_strings_are_one_line(text, message):
    with pytest.raises(LinkError, match=message) as err:
        parse_connection(text)
    assert "\n" not in str(err.value)


def test_serial_links_open_through_pyserial():
    """pyserial is installed: a missing serial device is a clear error, not 'No module named serial'."""
    with pytest.raises(LinkError) as err:
        transport.upload("/dev/ttyOFS_missing,57600", _items(2), timeout_s=0.2)
    msg = str(err.value)
    assert msg.startswith("cannot open MAVLink connection '/dev/ttyOFS_missing,57600'")
    assert "No module named" not in msg and "ttyOFS_missing" in msg


@pytest.mark.parametrize(("connect", "message"), [
    ("", "error: --connect is empty"), ("udpout:127.0.0.1:70000", "error: connection 'udpout:127.0.0.1:70000': port 70000"),
])
def test_cli_bad_connect_is_one_line(mission_file, capsys, connect, message):
    code = main(["upload", str(mission_file), "--sortie", "1", "--connect", connect])
    err = capsys.readouterr().err
    assert code == 2 and err.startswith(message) and err.count("\n") == 1
