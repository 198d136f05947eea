"""``ofs export``: mission.json → DJI MSDK JSON, DJI WPML KMZ, QGC .plan or .waypoints."""

from __future__ import annotations

from pathlib import Path

import click

from ofs_mission.cli.options import ceiling_option, parse_sortie, sortie_option

FORMAT_CHOICES = ("dji-json", "kmz", "plan", "waypoints")  # = adapters.export.FORMATS (not imported: lazy CLI)


@click.command("export")
@click.argument("mission_file", type=click.Path(dir_okay=False))
@click.option("--format", "fmt", required=True, type=click.Choice(FORMAT_CHOICES), help="Output format.")
@sortie_option(what="Only this sortie (default: all; several KMZ files go into a folder, other formats into a ZIP)")
@click.option("--kmz-photos", type=click.Choice(["points", "timed"]), default="points", show_default=True,
              help="KMZ photos: a waypoint with a photo at every planned position (DJI Fly executes it), or one "
                   "interval trigger per strip (you start a timed shot by hand).")
@click.option("--firmware", type=click.Choice(["px4", "ardupilot"]), default="px4", show_default=True,
              help="Autopilot for the MAVLink formats.")
@click.option("-o", "--output", required=True, type=click.Path(),
              help="Output file, or a directory to write the default file name(s) into.")
@ceiling_option
def command(mission_file: str, fmt: str, sortie: str | None, kmz_photos: str, firmware: str, output: str,
            ceiling_m: float) -> None:
    """Export MISSION_FILE (ofs.mission/1) for a drone app or ground station."""
    from ofs_mission.mission import load_mission

    mission = load_mission(mission_file, ceiling_m)
    index = parse_sortie(sortie, len(mission.sorties))
    if fmt == "kmz":
        _export_kmz(mission, index, kmz_photos, output)
        return
    from ofs_mission.adapters.export import default_filename, export_mission
    from ofs_mission.fileio import atomic_write_bytes

    data = export_mission(mission, fmt, index, firmware=firmware)
    path = Path(output)
    if path.is_dir() or output.endswith(("/", "\\")):
        path = path / default_filename(mission, fmt, index)
    atomic_write_bytes(path, data)
    click.echo(f"wrote {path} ({len(data):,} bytes, {fmt})")


def _export_kmz(mission, index: int | None, photos: str, output: str) -> None:  # type: ignore[no-untyped-def]
    """One KMZ per DJI mission: a single file, or a folder of per-sortie/per-part files; counts per sortie."""
    from ofs_mission.adapters.dji.wpml import point_mode_flight_time_s, timed_instruction, waypoint_counts
    from ofs_mission.adapters.export import export_files
    from ofs_mission.adapters.route import sortie_indices
    from ofs_mission.errors import MissionFormatError
    from ofs_mission.fileio import atomic_write_bytes

    files = export_files(mission, "kmz", index, kmz_photos=photos)
    path = Path(output)
    to_dir = path.is_dir() or output.endswith(("/", "\\"))
    single = len(files) == 1 and not to_dir
    if len(files) > 1 and not to_dir and output.lower().endswith((".kmz", ".zip")):
        raise MissionFormatError(f"this export is {len(files)} KMZ files (DJI Fly opens one mission per file): "
                                 f"give a folder, e.g. -o {Path(output).with_suffix('')}/")
    if single:
        atomic_write_bytes(path, files[0][1])
        click.echo(f"wrote {path} ({len(files[0][1]):,} bytes, kmz)")
    else:
        path.mkdir(parents=True, exist_ok=True)
        for name, data in files:
            atomic_write_bytes(path / name, data)
        click.echo(f"wrote {len(files)} KMZ files into {path}/")
    usable = mission.camera.flight_time_s * (1.0 - mission.settings.reserve)
    for s in sortie_indices(mission, index):
        counts = waypoint_counts(mission, s, photos=photos)
        photos_n = sum(leg.photo_count for leg in mission.sortie_legs(s))
        click.echo(f"sortie {s + 1} of {len(mission.sorties)}: {len(counts)} KMZ file(s), waypoints "
                   f"{' + '.join(map(str, counts))}, {photos_n} planned photos")
        stop_go = point_mode_flight_time_s(mission, s)
        if photos == "points" and stop_go > usable:
            click.echo(f"warning: sortie {s + 1}: DJI Fly stops at every photo waypoint, about {stop_go / 60:.1f} min "
                       f"of flight (planned {mission.sorties[s].flight_time_s / 60:.1f} min for continuous flight), "
                       f"more than the {usable / 60:.1f} min the battery allows: plan with more sorties "
                       "(a larger --reserve) or use --kmz-photos timed", err=True)
    if photos == "timed":
        click.echo(timed_instruction(mission))
