"""Bearer-token security: one random token made at first start, kept with mode 0600, compared in constant time."""

from __future__ import annotations

import hmac
import logging
import os
import secrets
import stat
from pathlib import Path

from ofs_mission.errors import ServiceError

log = logging.getLogger(__name__)
COOKIE_NAME = "ofs_token"


def load_or_create_token(path: Path) -> tuple[str, bool]:
    """The service token and whether it was just created (then the caller prints it, once)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    token = secrets.token_urlsafe(32)
    try:
        fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    except FileExistsError:
        return _read_token(path), False
    with os.fdopen(fd, "w", encoding="ascii") as fh:
        fh.write(token + "\n")
        fh.flush()
        os.fsync(fh.fileno())
    return token, True


def _read_token(path: Path) -> str:
    mode = stat.S_IMODE(path.stat().st_mode)
    if mode & 0o077:
        log.warning("%s is readable by others (mode %o); tightening to 0600", path, mode)
        path.chmod(0o600)
    token = path.read_text(encoding="ascii").strip()
    if len(token) < 16:
        raise ServiceError(f"{path}: the token file is empty or truncated; delete it to make a new one")
    return token


def token_matches(expected: str, offered: str | None) -> bool:
    """Constant-time comparison of the offered token with the service's."""
    if not offered:
        return False
    return hmac.compare_digest(expected.encode(), offered.encode())


def bearer_from_header(value: str | None) -> str | None:
    """The token of an ``Authorization: Bearer <token>`` header, or None."""
    if not value:
        return None
    scheme, _, token = value.partition(" ")
    return token.strip() if scheme.lower() == "bearer" else None
