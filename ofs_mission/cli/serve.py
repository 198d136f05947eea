"""``ofs serve``: the field workstation service (missions down, frames up, feedback back)."""

from __future__ import annotations

from pathlib import Path

import click

from ofs_mission.cli.options import FiniteFloatRange
from ofs_mission.errors import ServiceError

SQLITE_MAGIC = b"SQLite format 3\x00"


def check_data_dir(data_dir: Path) -> None:
    """Start-up checks, one line each: a writable folder, an ASCII token file, an ``ofs.db`` SQLite can open."""
    import sqlite3

    from ofs_mission.fileio import OutputPathError, check_output_dir

    try:
        check_output_dir(data_dir, option="--data")
    except OutputPathError as exc:
        raise ServiceError(str(exc)) from None
    token = data_dir / "token"
    if token.exists():
        try:
            token.read_text(encoding="ascii")
        except (OSError, UnicodeDecodeError) as exc:
            why = "not ASCII text" if isinstance(exc, UnicodeDecodeError) else (exc.strerror or str(exc))
            raise ServiceError(f"{token}: unusable token file ({why}); delete it to make a new token") from None
    db = data_dir / "ofs.db"
    if db.exists():
        try:
            with open(db, "rb") as fh:
                head = fh.read(16)
            if head and head != SQLITE_MAGIC:
                raise sqlite3.DatabaseError("file is not a database")
            con = sqlite3.connect(db)  # exists: nothing is created; only the schema is read
            try:
                con.execute("PRAGMA schema_version").fetchone()
            finally:
                con.close()
        except (OSError, sqlite3.Error) as exc:
            raise ServiceError(f"{db}: cannot open the database ({exc}); restore it from a backup or move it "
                               "away to start empty") from None


@click.command("serve")
@click.option("--data", "data_dir", default="ofs-data", show_default=True, type=click.Path(file_okay=False),
              help="Data directory (SQLite ofs.db, surveys/, token).")
@click.option("--host", default="127.0.0.1", show_default=True, help="Interface to bind (loopback unless told).")
@click.option("--port", type=click.IntRange(0, 65535), default=8765, show_default=True,
              help="TCP port (0 = any free port; the URL goes to DATA/service.json).")
@click.option("--max-upload-mb", type=FiniteFloatRange(0.01, 1024), default=32.0, show_default=True,
              help="Largest accepted upload (frame + metadata).")
@click.option("--read-timeout", "read_timeout_s", type=FiniteFloatRange(0.1, 3600), default=30.0, show_default=True,
              help="Seconds of silence after which a half-sent request or idle connection is closed.")
@click.option("--quality-model", type=click.Path(dir_okay=False, exists=True), envvar="OFS_QUALITY_MODEL",
              default=None, help="Quality Predictor of the quality job (default: the bundled model).")
@click.option("--auto-assess/--no-auto-assess", default=True, show_default=True,
              help="Assess each sortie when its last frame arrives (register a reacquisition sortie's frames).")
@click.option("--reacq-max-images", type=click.IntRange(1, 10_000), default=150, show_default=True,
              help="Most images of the reacquisition mission an automatic assessment plans.")
def command(data_dir: str, host: str, port: int, max_upload_mb: float, read_timeout_s: float,
            quality_model: str | None, auto_assess: bool, reacq_max_images: int) -> None:
    """Serve the workstation API (/v1, OpenAPI at /docs) and the status page at /."""
    check_data_dir(Path(data_dir))
    from ofs_mission.service.config import MIB, ServiceConfig
    from ofs_mission.service.server import serve

    config = ServiceConfig(data_dir=Path(data_dir), max_upload_bytes=int(max_upload_mb * MIB),
                           read_timeout_s=read_timeout_s, auto_jobs=auto_assess,
                           auto_quality_params={"max_images": reacq_max_images},
                           quality_model=Path(quality_model).resolve() if quality_model else None)
    serve(config, host, port, echo=lambda line: click.echo(line, err=False))
