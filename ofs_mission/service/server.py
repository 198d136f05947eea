"""Run the service: bind the socket first (so ``--port 0`` picks a free port), then hand it to uvicorn."""

from __future__ import annotations

import json
import logging
import os
import socket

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


def serve(config: ServiceConfig, host: str = "127.0.0.1", port: int = 8765, echo=print) -> None:  # type: ignore[no-untyped-def]
    """Start the app on ``host:port`` and block until interrupted; prints the URL (and a new token once)."""
    import uvicorn

    from ofs_mission.service.app import create_app

    sock = bind(host, port)  # first: a busy port must not leave a fresh data directory behind
    app = create_app(config)
    state = app.state.ofs
    actual = sock.getsockname()[1]
    url = f"http://{'[' + host + ']' if ':' in host else host}:{actual}"
    atomic_write_text(config.data_dir / "service.json",
                      json.dumps({"url": url, "pid": os.getpid(), "port": actual}) + "\n")
    echo(f"ofs serve: listening on {url} (data in {config.data_dir})")
    if state.token_created:
        echo(f"token (shown once; stored in {config.token_path}, mode 0600): {state.token}")
        echo(f"status page: {url}/?token={state.token}")
    else:
        echo(f"token: in {config.token_path}; status page: {url}/?token=<token>")
    if host not in ("127.0.0.1", "::1", "localhost"):
        log.warning("listening on %s: reachable from the network; keep the token secret", host)
    server = uvicorn.Server(uvicorn.Config(app, log_level="warning", access_log=False, lifespan="on",
                                           timeout_graceful_shutdown=3))
    server.run(sockets=[sock])
