"""``ofs export``: mission.json → DJI MSDK JSON, DJI WPML KMZ, QGC .plan or .waypoints."""

from __future__ import annotations

from pathlib import Path

import click

FORMAT_CHOICES = ("dji-json", "kmz", "plan", "waypoints")  # = adapters.export.FORMATS (not imported: lazy CLI)


@click.command("export")
@click.argument("mission_file", type=click.Path(dir_okay=False))
@click.option("--format", "fmt", required=True, type=click.Choice(FORMAT_CHOICES), help="Output format.")
@click.option("--sortie", type=click.IntRange(min=0), default=None,
              help="Only this sortie (0-based; default: all — a ZIP when the format holds one per file).")
@click.option("--firmware", type=click.Choice(["px4", "ardupilot"]), default="px4", show_default=True,
              help="Autopilot for the MAVLink formats.")
@click.option("-o", "--output", required=True, type=click.Path(),
              help="Output file, or an existing directory to write the default file name into.")
def command(mission_file: str, fmt: str, sortie: int | None, firmware: str, output: str) -> None:
    """Export MISSION_FILE (ofs.mission/1) for a drone app or ground station."""
    from ofs_mission.adapters.export import default_filename, export_mission
    from ofs_mission.fileio import atomic_write_bytes
    from ofs_mission.mission import load_mission

    mission = load_mission(mission_file)
    data = export_mission(mission, fmt, sortie, firmware=firmware)
    path = Path(output)
    if path.is_dir() or output.endswith(("/", "\\")):
        path = path / default_filename(mission, fmt, sortie)
    atomic_write_bytes(path, data)
    click.echo(f"wrote {path} ({len(data):,} bytes, {fmt})")
