"""``ofs plan``: GeoJSON area → mission.json, mission.geojson, mission.png and a summary."""

from __future__ import annotations

import math
from pathlib import Path
from typing import TYPE_CHECKING

import click

from ofs_mission.cli.options import (
    FINITE_FLOAT,
    camera_option,
    ceiling_option,
    force_option,
    json_option,
    output_dir_option,
)
from ofs_mission.errors import PlanningError

if TYPE_CHECKING:
    from ofs_mission.mission import Home


def parse_home(text: str | None) -> Home | None:
    """``LAT,LON[,ALT_AMSL]`` → Home."""
    from ofs_mission.mission import Home

    if text is None:
        return None
    try:
        parts = [float(p) for p in text.split(",")]
    except ValueError:
        raise PlanningError(f"--home must be LAT,LON[,ALT], got {text!r}") from None
    if len(parts) not in (2, 3) or not (-90 <= parts[0] <= 90 and -180 <= parts[1] <= 180):
        raise PlanningError(f"--home must be LAT,LON[,ALT] in degrees, got {text!r}")
    if not all(math.isfinite(p) for p in parts):  # 'nan' and 'inf' parse as floats
        raise PlanningError(f"--home must be finite numbers, got {text!r}")
    return Home(lat_deg=parts[0], lon_deg=parts[1], alt_amsl_m=parts[2] if len(parts) == 3 else 0.0)


def parse_grid_angle(text: str) -> float | None:
    if text.lower() == "auto":
        return None
    try:
        value = float(text)
    except ValueError:
        raise PlanningError(f"--grid-angle must be 'auto' or degrees, got {text!r}") from None
    if not math.isfinite(value):
        raise PlanningError(f"--grid-angle must be 'auto' or finite degrees, got {text!r}")
    return value % 180.0


def check_plan_numbers(altitude: float, ceiling_m: float, max_area_km2: float) -> None:
    """The altitude ceiling (explicit override only) and a finite, positive area limit."""
    if altitude > ceiling_m:
        raise PlanningError(f"--altitude {altitude:g} m is above the {ceiling_m:g} m ceiling (pass "
                            f"--max-altitude {altitude:g} where you are authorised to fly that high)")
    if not (math.isfinite(max_area_km2) and max_area_km2 > 0):
        raise PlanningError(f"--max-area-km2 must be a positive number, got {max_area_km2:g}")


@click.command("plan")
@click.argument("area_file", type=click.Path(dir_okay=False))
@camera_option
@click.option("--altitude", type=FINITE_FLOAT, default=80.0, show_default=True, help="Flight height above home [m].")
@click.option("--front-overlap", type=FINITE_FLOAT, default=0.8, show_default=True)
@click.option("--side-overlap", type=FINITE_FLOAT, default=0.7, show_default=True)
@click.option("--directions", default="nadir,N,E,S,W", show_default=True, help="nadir, compass names or azimuths.")
@click.option("--oblique-pitch", type=FINITE_FLOAT, default=-45.0, show_default=True,
              help="Gimbal pitch of obliques [°].")
@click.option("--grid-angle", default="auto", show_default=True, help="Flight-line azimuth [°] or 'auto'.")
@click.option("--speed", type=FINITE_FLOAT, default=None, help="Requested speed [m/s] (capped by camera and overlap).")
@click.option("--home", default=None, help="Take-off point LAT,LON[,ALT_AMSL] (default: area edge nearest its centre).")
@click.option("--reserve", type=FINITE_FLOAT, default=0.25, show_default=True, help="Battery fraction kept in reserve.")
@click.option("--keepout", type=FINITE_FLOAT, default=0.0, show_default=True, help="Buffer around no-fly holes [m].")
@click.option("--capture-mode", type=click.Choice(["distance", "interval"]), default=None,
              help="Photo trigger (default: interval for DJI apps, distance for MAVLink).")
@click.option("--max-area-km2", type=FINITE_FLOAT, default=5.0, show_default=True)
@click.option("--max-photos", type=click.IntRange(min=1), default=100_000, show_default=True,
              help="Refuse plans with more photos (checked on an estimate before planning).")
@click.option("--max-sorties", type=click.IntRange(min=1), default=200, show_default=True,
              help="Refuse plans needing more sorties (checked on an estimate before planning).")
@ceiling_option
@output_dir_option
@force_option
@json_option
def command(area_file: str, camera: str, altitude: float, front_overlap: float, side_overlap: float,
            directions: str, oblique_pitch: float, grid_angle: str, speed: float | None, home: str | None,
            reserve: float, keepout: float, capture_mode: str | None, max_area_km2: float, max_photos: int,
            max_sorties: int, ceiling_m: float, output_dir: str, force: bool, as_json: bool) -> None:
    """Plan a multidirectional oblique survey of AREA_FILE (GeoJSON) and write it to OUTPUT."""
    from ofs_mission.fileio import strict_json_dumps
    from ofs_mission.geo.area import load_area
    from ofs_mission.geo.camera import load_camera
    from ofs_mission.plan_outputs import check_plan_output, summary_dict, write_plan_outputs
    from ofs_mission.settings import PlanLimits, PlanSettings
    from ofs_mission.survey import plan_survey

    check_plan_output(Path(output_dir), force)  # before planning: a blocked -o fails in milliseconds
    check_plan_numbers(altitude, ceiling_m, max_area_km2)
    settings = PlanSettings(
        altitude_m=altitude, front_overlap=front_overlap, side_overlap=side_overlap,
        directions=tuple(d.strip() for d in directions.split(",") if d.strip()),
        oblique_pitch_deg=oblique_pitch, grid_angle_deg=parse_grid_angle(grid_angle), speed_m_s=speed,
        reserve=reserve, keepout_m=keepout, capture_mode=capture_mode,
    )
    limits = PlanLimits(max_photos=max_photos, max_sorties=max_sorties)
    mission = plan_survey(load_area(area_file, max_area_km2), load_camera(camera), settings, parse_home(home), limits)
    paths = write_plan_outputs(mission, Path(output_dir))
    if as_json:
        click.echo(strict_json_dumps(summary_dict(mission), indent=1))
    else:
        from ofs_mission.plan_outputs import print_summary

        print_summary(mission, paths)
