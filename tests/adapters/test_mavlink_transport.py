"""Upload, read-back and clear against real peers: MAVSDK's MissionRawServer, a lossy relay, fake vehicles."""

from __future__ import annotations

import time

import pytest

from ofs_mission.adapters.mavlink import transport
from ofs_mission.adapters.mavlink.items import MissionItem, mission_items
from ofs_mission.errors import LinkError, MissionRejectedError

pytestmark = pytest.mark.network


def _synthetic(n: int) -> list[MissionItem]:
    """``n`` waypoints on a line (positional items only; enough to load the protocol)."""
    return [MissionItem(seq=k, frame=6, command=16, current=int(k == 0), param4=float(k % 360),
                        x=473700000 + 100 * k, y=85400000, z=60.0) for k in range(n)]


def test_upload_survey_sortie_to_mavsdk_server(mavsdk_vehicle, mav_mission):
    items = mission_items(mav_mission, 0)
    seen: list[tuple[str, int, int]] = []
    conn = f"udpout:127.0.0.1:{mavsdk_vehicle.port}"
    result = transport.upload(conn, items, progress=lambda ph, d, t: seen.append((ph, d, t)))
    assert result.verified and result.item_count == len(items)
    assert mavsdk_vehicle.received[-1] == (1, len(items))  # MissionRawServerResult.SUCCESS, all items
    assert ("upload", len(items), len(items)) in seen and ("verify", len(items), len(items)) in seen
    stored = transport.download(conn)
    assert transport.compare(items, stored) == ""
    assert [it.key() for it in stored] == [it.key() for it in items]


def test_mavsdk_backend_against_mavsdk_server(mavsdk_vehicle, dji_mission):
    items = mission_items(dji_mission, 0)
    result = transport.upload(f"udpout:127.0.0.1:{mavsdk_vehicle.port}", items, backend="mavsdk")
    assert result.verified and result.backend == "mavsdk" and result.item_count == len(items)
    assert mavsdk_vehicle.received[-1] == (1, len(items))


def test_lossy_link_still_verifies(lossy_link):
    conn, vehicle, relay = lossy_link
    items = _synthetic(300)
    result = transport.upload(conn, items, timeout_s=5.0)
    assert result.verified and result.item_count == 300
    assert relay.stats["dropped"] > 0 and relay.stats["duplicated"] + relay.stats["reordered"] > 0
    assert result.retransmissions > 0
    assert vehicle.received[-1] == (1, 300)


def test_clear_then_download_is_empty(mavsdk_vehicle):
    conn = f"udpout:127.0.0.1:{mavsdk_vehicle.port}"
    transport.upload(conn, _synthetic(5))
    transport.clear(conn)
    assert transport.download(conn) == []


def test_no_space_is_a_clear_error(fake_vehicle):
    v = fake_vehicle("no_space")
    t0 = time.monotonic()
    with pytest.raises(MissionRejectedError, match="NO_SPACE") as err:
        transport.upload(f"udpout:127.0.0.1:{v.port}", _synthetic(10), timeout_s=20.0)
    assert err.value.result == 4
    assert time.monotonic() - t0 < 20.0  # a refusal is reported at once, not after the silence budget


def test_silent_vehicle_times_out(fake_vehicle):
    v = fake_vehicle("silent")
    t0 = time.monotonic()
    with pytest.raises(LinkError, match="stopped answering"):
        transport.upload(f"udpout:127.0.0.1:{v.port}", _synthetic(10), timeout_s=0.8)
    assert 0.8 <= time.monotonic() - t0 < 0.8 + 5.0  # waited out the silence budget, then gave up


def test_no_vehicle_at_all(udp_port):
    with pytest.raises(LinkError, match="no vehicle heartbeat"):
        transport.upload(f"udpout:127.0.0.1:{udp_port}", _synthetic(3), timeout_s=0.5)


def test_old_mission_request_is_answered_with_item_int(fake_vehicle):
    v = fake_vehicle("float_requests")
    items = _synthetic(20)
    result = transport.upload(f"udpout:127.0.0.1:{v.port}", items, timeout_s=2.0)
    assert result.verified and v.answered_types == {"MISSION_ITEM_INT"}
    assert [m.x for m in v.items] == [it.x for it in items]


def test_read_back_mismatch_is_detected():
    items = _synthetic(3)
    stored = [items[0], items[1], MissionItem(**{**items[2].__dict__, "z": 61.0})]
    assert "item 2 differs" in transport.compare(items, stored)
    assert "holds 2 items" in transport.compare(items, items[:2])
    wrapped = MissionItem(**{**items[1].__dict__, "param4": items[1].param4 + 360.0})
    assert transport.same_item(items[1], wrapped)  # PX4 reads yaw back wrapped to [0, 360)


def test_unknown_backend():
    with pytest.raises(LinkError, match="unknown MAVLink backend"):
        transport.upload("udpout:127.0.0.1:9", _synthetic(2), backend="carrier-pigeon")


def test_every_mission_result_has_a_message():
    """Every MAV_MISSION_RESULT pymavlink knows maps to an operator sentence naming the code."""
    from pymavlink import mavutil

    from ofs_mission.adapters.mavlink import ack

    codes = {k: e.name for k, e in mavutil.mavlink.enums["MAV_MISSION_RESULT"].items()
             if not e.name.endswith("ENUM_END")}
    assert set(codes) == set(ack.MESSAGES)
    for code, name in codes.items():
        if code:
            assert name in ack.describe(code) and name in str(ack.rejected(code, "upload"))
    assert "unknown MAV_MISSION_RESULT 99" in ack.describe(99)


@pytest.mark.parametrize(("connection", "url"), [
    ("udpout:127.0.0.1:14540", "udpout://127.0.0.1:14540"), ("udpin:0.0.0.0:14550", "udpin://0.0.0.0:14550"),
    ("udp:0.0.0.0:14550", "udpin://0.0.0.0:14550"), ("tcp:10.0.0.2:5760", "tcpout://10.0.0.2:5760"),
    ("tcpin:0.0.0.0:5760", "tcpin://0.0.0.0:5760"), ("/dev/ttyUSB0,921600", "serial:///dev/ttyUSB0:921600"),
    ("/dev/ttyACM0", "serial:///dev/ttyACM0:57600"), ("udpin://0.0.0.0:14550", "udpin://0.0.0.0:14550")])
def test_mavsdk_url(connection, url):
    from ofs_mission.adapters.mavlink.mavsdk_backend import mavsdk_url

    assert mavsdk_url(connection) == url
