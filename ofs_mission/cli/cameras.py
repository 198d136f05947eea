"""``ofs cameras``: the built-in camera profiles as a table (or JSON)."""

from __future__ import annotations

import json

import click

from ofs_mission.cli.options import json_option


@click.command("cameras")
@json_option
def command(as_json: bool) -> None:
    """List the built-in camera profiles and what the DJI SDK supports for each."""
    from rich.console import Console
    from rich.table import Table

    from ofs_mission.geo.camera_profiles import PROFILES

    if as_json:
        click.echo(json.dumps({name: cam.to_dict() for name, cam in PROFILES.items()}, indent=1))
        return
    table = Table(title="Camera profiles")
    for col in ("name", "drone", "sensor mm", "f mm", "image px", "T_min s", "v_max m/s", "gimbal °",
                "flight min", "SDK", "max wp"):
        table.add_column(col)
    for cam in PROFILES.values():
        table.add_row(
            cam.name, cam.label, f"{cam.sensor_width_mm:g}×{cam.sensor_height_mm:g}", f"{cam.focal_length_mm:g}",
            f"{cam.image_width_px}×{cam.image_height_px}", f"{cam.min_capture_interval_s:g}",
            f"{cam.max_speed_m_s:g}", f"{cam.gimbal_pitch_min_deg:g}…{cam.gimbal_pitch_max_deg:+g}",
            f"{cam.flight_time_s / 60:g}", cam.sdk, str(cam.max_waypoints),
        )
    Console(width=160).print(table)
