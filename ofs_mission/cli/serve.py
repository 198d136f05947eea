"""``ofs serve``: the field workstation service (missions down, frames up, feedback back)."""

from __future__ import annotations

import click


@click.command("serve")
@click.option("--data", "data_dir", default="ofs-data", show_default=True, type=click.Path(file_okay=False),
              help="Data directory (SQLite ofs.db, surveys/, token).")
@click.option("--host", default="127.0.0.1", show_default=True, help="Interface to bind (loopback unless told).")
@click.option("--port", type=click.IntRange(0, 65535), default=8765, show_default=True,
              help="TCP port (0 = any free port; the URL goes to DATA/service.json).")
@click.option("--max-upload-mb", type=click.FloatRange(0.01, 1024), default=32.0, show_default=True,
              help="Largest accepted upload (frame + metadata).")
def command(data_dir: str, host: str, port: int, max_upload_mb: float) -> None:
    """Serve the workstation API (/v1, OpenAPI at /docs) and the status page at /."""
    from pathlib import Path

    from ofs_mission.service.config import MIB, ServiceConfig
    from ofs_mission.service.server import serve

    config = ServiceConfig(data_dir=Path(data_dir), max_upload_bytes=int(max_upload_mb * MIB))
    serve(config, host, port, echo=lambda line: click.echo(line, err=False))
