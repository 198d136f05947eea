"""Request guard as plain ASGI middleware: token first, then size and read-timeout limits while the body streams.

Nothing of a request body is read before its token is checked, so an unauthenticated client cannot make
the server buffer anything; a 401 closes the connection at once (an authenticated client that declared
too big a body is drained first, without keeping it, so that it reads its 413).
The body is never buffered here: the route reads it chunk by chunk (multipart parts spool to disk).
"""

from __future__ import annotations

import asyncio
import json
from collections.abc import Awaitable, Callable
from typing import Any

from starlette.exceptions import HTTPException

Scope = dict[str, Any]
Message = dict[str, Any]
Receive = Callable[[], Awaitable[Message]]
Send = Callable[[Message], Awaitable[None]]
ASGIApp = Callable[[Scope, Receive, Send], Awaitable[None]]
CLOSE = {"Connection": "close"}
DRAIN_MAX_BYTES = 256 * 1024 * 1024  # an authenticated over-size body is read and dropped up to this


class BodyRejected(HTTPException):
    """The body broke a limit while streaming (413 too big, 408 too slow); the connection is then closed."""

    def __init__(self, status: int, detail: str) -> None:
        super().__init__(status, detail, headers=CLOSE)


class RequestGuardMiddleware:
    """401 before anything else where ``needs_token(path)``; 413 by Content-Length or while reading; 408 on silence."""

    def __init__(self, app: ASGIApp, *, authorized: Callable[[Scope], bool], needs_token: Callable[[str], bool],
                 limit_for: Callable[[str], int], read_timeout_s: float) -> None:
        self.app = app
        self.authorized = authorized
        self.needs_token = needs_token
        self.limit_for = limit_for
        self.read_timeout_s = read_timeout_s

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        if self.needs_token(scope["path"]) and not self.authorized(scope):
            await _reply(send, 401, "missing or wrong bearer token", [(b"www-authenticate", b"Bearer")])
            return
        limit = self.limit_for(scope["path"])
        declared = dict(scope.get("headers") or []).get(b"content-length")
        if declared is not None:
            try:
                too_big = int(declared) > limit
            except ValueError:
                await _reply(send, 400, "Content-Length is not a number")
                return
            if too_big:  # the client is known: let it finish sending, so that it gets to read the 413
                await _drain(receive, self.read_timeout_s)
                await _reply(send, 413, f"request body over the {limit} byte limit")
                return
        await self.app(scope, _guarded(receive, limit, self.read_timeout_s), send)


def _guarded(receive: Receive, limit: int, timeout_s: float) -> Receive:
    """``receive`` that counts body bytes against ``limit`` and gives up after ``timeout_s`` of silence."""
    size, done = 0, False

    async def guarded() -> Message:
        nonlocal size, done
        if done:  # after the body only a disconnect can come; waiting for it is no read
            return await receive()
        try:
            message = await asyncio.wait_for(receive(), timeout_s)
        except TimeoutError:
            raise BodyRejected(408, f"no request data for {timeout_s:g} s; connection closed") from None
        if message["type"] != "http.request":
            done = True
            return message
        size += len(message.get("body", b""))
        if size > limit:
            raise BodyRejected(413, f"request body over the {limit} byte limit")
        done = not message.get("more_body", False)
        return message

    return guarded


async def _drain(receive: Receive, timeout_s: float) -> None:
    """Read and drop the body (up to ``DRAIN_MAX_BYTES``, while it keeps coming); nothing is kept."""
    drained = 0
    while drained < DRAIN_MAX_BYTES:
        try:
            message = await asyncio.wait_for(receive(), timeout_s)
        except TimeoutError:
            return
        if message["type"] != "http.request" or not message.get("more_body", False):
            return
        drained += len(message.get("body", b""))


async def _reply(send: Send, status: int, detail: str, extra: list[tuple[bytes, bytes]] | None = None) -> None:
    """A JSON error answered without reading the body; ``Connection: close`` so the rest is never read."""
    payload = json.dumps({"detail": detail}).encode()
    await send({"type": "http.response.start", "status": status,
                "headers": [(b"content-type", b"application/json"), (b"content-length", str(len(payload)).encode()),
                            (b"connection", b"close"), *(extra or [])]})
    await send({"type": "http.response.body", "body": payload})
