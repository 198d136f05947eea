"""Write a planned mission's three files together, and summarise it for people and for scripts."""

from __future__ import annotations

from dataclasses import asdict
from pathlib import Path
from typing import Any

from ofs_mission.fileio import check_output_dir, staged_directory, strict_json_dumps, write_file_synced
from ofs_mission.mission import Mission
from ofs_mission.mission_geojson import mission_to_geojson
from ofs_mission.mission_plot import render_mission_png

MISSION_FILES = ("mission.png", "mission.geojson", "mission.json")  # mission.json is published last


def check_plan_output(out_dir: Path, force: bool = False) -> None:
    """Before planning: OUTPUT can be written and holds no mission unless ``force`` (``ofs plan --force``)."""
    check_output_dir(out_dir, MISSION_FILES, force)


def write_plan_outputs(mission: Mission, out_dir: Path) -> dict[str, Path]:
    """mission.json, mission.geojson and mission.png, rendered first, written to a staging folder, then renamed.

    The folder appears whole or not at all; JSON is strict (a NaN refuses to be written).
    """
    payloads = {
        "mission": ("mission.json", (strict_json_dumps(mission.to_dict(), indent=1) + "\n").encode()),
        "geojson": ("mission.geojson", strict_json_dumps(mission_to_geojson(mission)).encode()),
        "png": ("mission.png", render_mission_png(mission)),
    }
    with staged_directory(out_dir, last=("mission.json",)) as staging:
        for name, data in payloads.values():
            write_file_synced(staging / name, data)
    return {key: out_dir / name for key, (name, _) in payloads.items()}


def summary_dict(mission: Mission) -> dict[str, Any]:
    """The ``--json`` summary: totals plus the per-direction decisions."""
    s = mission.summary
    return {
        "image_count": s.image_count,
        "path_length_m": s.path_length_m,
        "flight_time_s": s.flight_time_s,
        "sortie_count": s.sortie_count,
        "area_m2": s.area_m2,
        "sorties": [
            {"index": so.index, "number": so.index + 1, "legs": len(so.leg_indices), "image_count": so.image_count,
             "flight_time_s": so.flight_time_s, "battery_fraction": so.battery_fraction}
            for so in mission.sorties
        ],
        "directions": {d.direction: {k: v for k, v in asdict(d).items() if k != "direction"} for d in s.directions},
    }


def print_summary(mission: Mission, paths: dict[str, Path]) -> None:
    from rich.console import Console
    from rich.table import Table

    s = mission.summary
    table = Table(title=f"{mission.camera.label or mission.camera.name} · {mission.settings.altitude_m:g} m")
    for col in ("direction", "pitch °", "GSD cm/px", "footprint m", "strip m", "photo m", "speed m/s",
                "limited by", "strips", "photos"):
        table.add_column(col, justify="right")
    for d in s.directions:
        table.add_row(
            d.direction, f"{d.gimbal_pitch_deg:g}", f"{d.gsd_cm_px:.2f}",
            f"{d.footprint_m[0]:.1f}×{d.footprint_m[1]:.1f}", f"{d.strip_spacing_m:.1f}",
            f"{d.photo_spacing_m:.1f}", f"{d.speed_m_s:.2f}", d.speed_limit_reason, str(d.strip_count),
            str(d.image_count),
        )
    console = Console(width=140)
    console.print(table)
    console.print(
        f"{s.image_count} photos, {s.path_length_m / 1000:.2f} km, {s.flight_time_s / 60:.1f} min flight "
        f"in {s.sortie_count} sortie(s) (reserve {mission.settings.reserve:.0%})"
    )
    for key, path in paths.items():
        console.print(f"  {key:8s} {path}")
