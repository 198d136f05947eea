"""Run the service: bind the socket first (so ``--port 0`` picks a free port), then hand it to uvicorn."""

from __future__ import annotations

import json
import logging
import os
import socket
import sys

from ofs_mission.errors import ServiceError
from ofs_mission.fileio import atomic_write_text
from ofs_mission.service.config import ServiceConfig

log = logging.getLogger(__name__)


def bind(host: str, port: int) -> socket.socket:
    """A listening TCP socket on ``host:port`` (0 = any free port); one readable error if taken."""
    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    sock = socket.socket(family, socket.SOCK_STREAM)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)  # accepted sockets inherit it: no 40 ms stalls
    try:
        sock.bind((host, port))
    except OSError as exc:
        sock.close()
        raise ServiceError(f"cannot listen on {host}:{port} ({exc.strerror or exc})") from None
    sock.listen(128)
    return sock


def serve(config: ServiceConfig, host: str = "127.0.0.1", port: int = 8765, echo=print,  # type: ignore[no-untyped-def]
          show_token: bool | None = None) -> None:
    """Start the app on ``host:port`` and block until interrupted; prints the URL (and a new token once).

    The token itself is printed only to a terminal (``show_token=None``): stdout sent to a log file must
    not carry the secret that the 0600 token file protects.
    """
    import uvicorn

    from ofs_mission.service.app import create_app

    sock = bind(host, port)  # first: a busy port must not leave a fresh data directory behind
    app = create_app(config)
    state = app.state.ofs
    actual = sock.getsockname()[1]
    url = f"http://{'[' + host + ']' if ':' in host else host}:{actual}"
    atomic_write_text(config.data_dir / "service.json",
                      json.dumps({"url": url, "pid": os.getpid(), "port": actual}) + "\n", mode=0o600)
    echo(f"ofs serve: listening on {url} (data in {config.data_dir})")
    if show_token is None:
        show_token = sys.stdout.isatty()
    if state.token_created and show_token:
        echo(f"token (shown once; stored in {config.token_path}, mode 0600): {state.token}")
        echo(f"status page: {url}/?token={state.token}")
    else:
        echo(f"token: in {config.token_path}; status page: {url}/?token=<token>")
    if host not in ("127.0.0.1", "::1", "localhost"):
        log.warning("listening on %s: reachable from the network; keep the token secret", host)
    protocol = header_timeout_protocol(config.read_timeout_s)
    server = uvicorn.Server(uvicorn.Config(app, log_level="warning", access_log=False, lifespan="on",
                                           timeout_graceful_shutdown=3, http=protocol,  # type: ignore[arg-type]
                                           timeout_keep_alive=min(5, config.read_timeout_s)))  # type: ignore[arg-type]
    server.run(sockets=[sock])


def header_timeout_protocol(timeout_s: float) -> type:
    """uvicorn's h11 protocol, closing a connection whose request headers are not complete ``timeout_s`` after
    it opened or after its previous response, or that is still sending a body ``timeout_s`` after its answer
    (uvicorn alone waits forever for a silent or half-open peer, and reads and drops an endless body)."""
    import h11
    from uvicorn.protocols.http.h11_impl import H11Protocol

    class HeaderTimeoutProtocol(H11Protocol):
        _header_timer = None

        def connection_made(self, transport) -> None:  # type: ignore[no-untyped-def, override]
            super().connection_made(transport)
            self._arm()

        def data_received(self, data: bytes) -> None:
            super().data_received(data)
            if self.conn.their_state is not h11.IDLE and self.conn.our_state is not h11.DONE:
                self._disarm()  # a request is in and not yet answered: its body has its own read timeout

        def on_response_complete(self) -> None:
            super().on_response_complete()
            self._arm()

        def connection_lost(self, exc: Exception | None) -> None:
            self._disarm()
            super().connection_lost(exc)

        def _arm(self) -> None:
            self._disarm()
            if not self.transport.is_closing():
                self._header_timer = self.loop.call_later(timeout_s, self._expire)

        def _disarm(self) -> None:
            if self._header_timer is not None:
                self._header_timer.cancel()
                self._header_timer = None

        def _expire(self) -> None:
            self._header_timer = None
            # no complete request yet, or answered while the peer keeps sending a body nobody reads
            stalled = self.conn.their_state is h11.IDLE or self.conn.our_state is h11.DONE
            if stalled and not self.transport.is_closing():
                log.info("closing a connection that sent no complete request in %g s", timeout_s)
                self.transport.close()

    return HeaderTimeoutProtocol
