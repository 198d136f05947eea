"""The CLI's last line of defence: whatever escapes a subcommand is one ``error:`` line and exit code 2.

Known failures are ``OfsError`` with a message written for the operator. An ``OSError`` (a read-only
folder, a full disk, a name too long) names the file and the reason. Anything else is a bug: one line
saying so, with the traceback only in the debug log (``ofs -vv``), never on the terminal by default.
"""

from __future__ import annotations

import logging
import warnings
from collections.abc import Callable

import click

log = logging.getLogger("ofs_mission.cli")


def one_line(text: object, limit: int = 400) -> str:
    """An error message as one line of at most ``limit`` characters."""
    flat = " ".join(str(text).split())
    return flat if len(flat) <= limit else flat[: limit - 1] + "…"


def os_error_line(exc: OSError) -> str:
    """``PATH: reason`` for an OSError (the path cut when absurdly long)."""
    name = str(exc.filename) if exc.filename is not None else ""
    if len(name) > 120:
        name = name[:60] + "…" + name[-40:]
    reason = exc.strerror or str(exc)
    return f"{name}: {reason}" if name else reason


def run_guarded(body: Callable[[], int]) -> int:
    """Run ``body`` with library warnings contained; unexpected exceptions become one line and exit 2."""
    with warnings.catch_warnings():
        try:
            return body()
        except OSError as exc:
            click.echo(f"error: {one_line(os_error_line(exc))}", err=True)
            return 2
        except RecursionError:
            click.echo("error: input nested too deeply to process", err=True)
            return 2
        except MemoryError:
            click.echo("error: out of memory (the input is too large for this machine)", err=True)
            return 2
        except Exception as exc:  # noqa: BLE001 - the CLI must never print a traceback
            log.debug("unexpected error", exc_info=True)
            click.echo(f"error: internal error ({type(exc).__name__}: {one_line(exc, 200)}); "
                       "this is a bug, rerun with -vv for details", err=True)
            return 2


def click_error_line(exc: click.ClickException) -> str:
    """A click usage error as ``error: ... (see `ofs plan --help`)``."""
    ctx = getattr(exc, "ctx", None)
    hint = f" (see `{ctx.command_path} --help`)" if ctx is not None and isinstance(exc, click.UsageError) else ""
    return f"error: {one_line(exc.format_message())}{hint}"
