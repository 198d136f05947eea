"""Hostile connections: stalled unauthenticated uploads hold no memory, slow peers are cut off after the timeout."""

from __future__ import annotations

import socket
import time
from pathlib import Path

import pytest

pytestmark = pytest.mark.network
TIMEOUT_S = 1.0  # the server's --read-timeout in these tests
STALLED = 8
OFFERED_BYTES = 24 * 1024 * 1024  # per stalled upload; the server would buffer up to its 32 MiB limit


@pytest.fixture(scope="module")
def quick_service(tmp_path_factory: pytest.TempPathFactory, svc):
    """A server with a one-second read timeout, shared by this module's tests."""
    data = tmp_path_factory.mktemp("quick") / "data"
    data.mkdir()
    service = svc.start_service(data, 0, "--read-timeout", str(TIMEOUT_S))
    yield service
    service.stop()


def _rss_kib(pid: int) -> int:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1])
    raise AssertionError("no VmRSS")


def _open(service, head: bytes) -> socket.socket:
    sock = socket.create_connection(("127.0.0.1", service.port), timeout=5)
    sock.sendall(head)
    return sock


def _push(sock: socket.socket, total: int, budget_s: float) -> int:
    """Send up to ``total`` bytes of chunked body within ``budget_s``; how many went out (the server may stop reading)."""
    chunk = b"%x\r\n" % 65536 + b"\0" * 65536 + b"\r\n"
    sent, deadline = 0, time.monotonic() + budget_s
    sock.settimeout(0.05)
    while sent < total and time.monotonic() < deadline:
        try:
            sock.sendall(chunk)
        except (TimeoutError, BlockingIOError):
            continue
        except OSError:  # reset: the server has already answered and closed
            break
        sent += 65536
    return sent


def _closed_within(sock: socket.socket, seconds: float) -> tuple[bool, bytes]:
    """Whether the server closes the connection within ``seconds``, and what it sent before."""
    got, deadline = b"", time.monotonic() + seconds
    sock.settimeout(0.1)
    while time.monotonic() < deadline:
        try:
            data = sock.recv(65536)
        except TimeoutError:
            continue
        except OSError:
            return True, got
        if not data:
            return True, got
        got += data
    return False, got


def _upload_head(service, survey_id: str, token: str | None) -> bytes:
    auth = f"Authorization: Bearer {token}\r\n" if token else ""
    return (f"POST /v1/surveys/{survey_id}/captures HTTP/1.1\r\nHost: x\r\n{auth}"
            "Content-Type: multipart/form-data; boundary=xyz\r\nTransfer-Encoding: chunked\r\n\r\n").encode()


def test_stalled_unauthenticated_chunked_uploads_hold_no_memory_and_are_dropped(quick_service, svc):
    sid = svc.create_survey(quick_service)["id"]
    before = _rss_kib(quick_service.proc.pid)
    socks = [_open(quick_service, _upload_head(quick_service, sid, None)) for _ in range(STALLED)]
    offered = [_push(s, OFFERED_BYTES, 1.0) for s in socks]
    time.sleep(0.3)  # the stall: the clients send nothing more and do not close
    grown_mib = (_rss_kib(quick_service.proc.pid) - before) / 1024
    outcomes = [_closed_within(s, TIMEOUT_S + 3) for s in socks]
    for s in socks:
        s.close()
    print(f"offered {sum(offered) / 2**20:.0f} MiB, server RSS grew {grown_mib:.1f} MiB")
    assert grown_mib < 8, f"server RSS grew {grown_mib:.1f} MiB for {STALLED} unauthenticated stalled uploads"
    assert all(closed for closed, _ in outcomes), "a stalled connection was kept open past the timeout"
    assert all(reply.startswith(b"HTTP/1.1 401") for _, reply in outcomes if reply)


def test_authenticated_upload_that_stalls_mid_body_is_cut_after_the_read_timeout(quick_service, svc):
    sid = svc.create_survey(quick_service)["id"]
    sock = _open(quick_service, _upload_head(quick_service, sid, quick_service.token))
    sock.sendall(b"10\r\n--xyz\r\nContent-D\r\n")  # 16 bytes of a multipart body, then silence
    start = time.monotonic()
    closed, reply = _closed_within(sock, TIMEOUT_S + 4)
    waited = time.monotonic() - start
    sock.close()
    assert closed and TIMEOUT_S * 0.8 <= waited <= TIMEOUT_S + 3, waited
    assert reply.startswith(b"HTTP/1.1 408"), reply[:200]
    with quick_service.client() as c:  # and the service still works
        assert c.get(f"/v1/surveys/{sid}/captures").json()["count"] == 0


@pytest.mark.parametrize("head", [b"", b"POST /v1/surveys HTTP/1.1\r\nHost: x\r\nContent-Le"],
                         ids=["silent", "half-headers"])
def test_half_open_connections_are_closed_after_the_timeout(quick_service, head):
    sock = _open(quick_service, head)
    start = time.monotonic()
    closed, _ = _closed_within(sock, TIMEOUT_S + 4)
    waited = time.monotonic() - start
    sock.close()
    assert closed and waited <= TIMEOUT_S + 3, waited


def test_a_body_sent_on_after_its_answer_does_not_keep_the_connection(quick_service):
    """A 405 on the status page is answered without reading the body; the trickle that follows is cut off."""
    sock = _open(quick_service, b"POST / HTTP/1.1\r\nHost: x\r\nTransfer-Encoding: chunked\r\n\r\n")
    start, reply = time.monotonic(), b""
    while time.monotonic() - start < TIMEOUT_S + 4:
        try:
            sock.sendall(b"1\r\nx\r\n")  # one byte every 0.2 s, for ever
            closed, got = _closed_within(sock, 0.2)
        except OSError:
            closed, got = True, b""
        reply += got
        if closed:
            break
    waited = time.monotonic() - start
    sock.close()
    assert closed and waited <= TIMEOUT_S + 3, waited
    assert reply.startswith(b"HTTP/1.1 405"), reply[:100]


def test_body_of_a_request_without_token_is_never_read(quick_service, svc):
    """401 comes first, even for a declared size over the limit and for a malformed body."""
    with quick_service.client(token="") as c:
        assert c.post("/v1/surveys", content=b"{not json", headers={"Content-Type": "application/json"}
                      ).status_code == 401
    sock = _open(quick_service, b"POST /v1/surveys/0123456789ab/captures HTTP/1.1\r\nHost: x\r\n"
                                b"Content-Type: multipart/form-data; boundary=x\r\nContent-Length: 1000000000\r\n\r\n")
    closed, reply = _closed_within(sock, TIMEOUT_S)
    sock.close()
    assert closed and reply.startswith(b"HTTP/1.1 401") and b"www-authenticate: Bearer" in reply.lower().replace(
        b"bearer", b"Bearer"), reply[:300]
