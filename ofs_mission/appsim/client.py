"""HTTP client of the workstation API, as the phone uses it: JSON calls and one-frame uploads.

``upload`` can inject the two failures a phone link really has: the connection dropping in the middle
of the body (``cut``) and the reply never arriving after the server stored the frame (``lost-ack``).
"""

from __future__ import annotations

import json
import secrets
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

import httpx

from ofs_mission.errors import ServiceError


class InjectedDrop(ConnectionError):
    """A failure the simulator caused on purpose."""


@dataclass(frozen=True)
class UploadReply:
    """What came back for one upload attempt."""

    status: int
    detail: str


class ServiceClient:
    """Bearer-token client of one service (``base_url`` like ``http://127.0.0.1:8765``)."""

    def __init__(self, base_url: str, token: str, timeout_s: float = 30.0) -> None:
        self.base_url = base_url.rstrip("/")
        self._http = httpx.Client(base_url=self.base_url, timeout=timeout_s,
                                  headers={"Authorization": f"Bearer {token}"})

    def close(self) -> None:
        """Close the connection pool."""
        self._http.close()

    def __enter__(self) -> ServiceClient:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def get_json(self, path: str) -> Any:
        """GET a JSON resource; HTTP errors become one-line ``ServiceError``s."""
        return _json_or_raise(self._http.get(path), path)

    def post_json(self, path: str, body: dict[str, Any]) -> Any:
        """POST a JSON body, return the JSON reply."""
        return _json_or_raise(self._http.post(path, json=body), path)

    def get_bytes(self, path: str) -> bytes:
        """GET a file (a sortie export) as bytes."""
        reply = self._http.get(path)
        _raise_for(reply, path)
        return reply.content

    def upload(self, survey_id: str, record: dict[str, Any], frame: bytes, content_type: str = "image/jpeg",
               drop: str | None = None) -> UploadReply:
        """POST one capture; ``drop`` = ``"cut"`` or ``"lost-ack"`` injects that failure."""
        boundary = secrets.token_hex(16)
        body = multipart_body(boundary, record, frame, content_type)
        headers = {"Content-Type": f"multipart/form-data; boundary={boundary}", "Content-Length": str(len(body))}
        path = f"/v1/surveys/{survey_id}/captures"
        if drop == "cut":
            self._http.post(path, content=_cut_after(body, len(body) // 2), headers=headers)
            raise InjectedDrop("connection cut in the middle of the body")  # pragma: no cover - raised above
        reply = self._http.post(path, content=body, headers=headers)
        if drop == "lost-ack":
            raise InjectedDrop(f"reply lost (the server answered {reply.status_code})")
        return UploadReply(reply.status_code, _detail(reply))


def multipart_body(boundary: str, record: dict[str, Any], frame: bytes, content_type: str) -> bytes:
    """A ``multipart/form-data`` body with a ``metadata`` JSON part and a ``frame`` file part."""
    meta = json.dumps(record).encode()
    name = str(record.get("file_name", "frame")).replace('"', "_")
    return b"".join([
        f"--{boundary}\r\nContent-Disposition: form-data; name=\"metadata\"\r\n"
        "Content-Type: application/json\r\n\r\n".encode(), meta, b"\r\n",
        f"--{boundary}\r\nContent-Disposition: form-data; name=\"frame\"; filename=\"{name}\"\r\n"
        f"Content-Type: {content_type}\r\n\r\n".encode(), frame, f"\r\n--{boundary}--\r\n".encode(),
    ])


def _cut_after(body: bytes, n: int) -> Iterator[bytes]:
    yield body[:n]
    raise InjectedDrop("connection cut in the middle of the body")


def _detail(reply: httpx.Response) -> str:
    try:
        return str(reply.json().get("detail", reply.json().get("status", "")))
    except (ValueError, AttributeError):
        return reply.text[:200]


def _raise_for(reply: httpx.Response, path: str) -> None:
    if reply.status_code == 401:
        raise ServiceError(f"{path}: the service refused the token (401)")
    if reply.status_code >= 400:
        raise ServiceError(f"{path}: HTTP {reply.status_code}: {_detail(reply)}")


def _json_or_raise(reply: httpx.Response, path: str) -> Any:
    _raise_for(reply, path)
    return reply.json()
