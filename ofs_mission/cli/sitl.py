"""``ofs sitl``: dry-run a mission's sorties (kinematic model or PX4 SITL) and report planned vs flown.

Exit code 0 when the dry run finds nothing to fix, 3 when it does (missed photos, overlap below the
request, battery exceeded, a sortie that did not finish), with the reasons on stderr; 2 for user errors.
"""

from __future__ import annotations

from pathlib import Path

import click

from ofs_mission.cli.options import FINITE_FLOAT, ceiling_option, output_dir_option, parse_sortie, sortie_option
from ofs_mission.errors import DryRunProblemError


def parse_sorties(text: str, sortie_count: int) -> list[int]:
    """``all`` or a sortie number counted from 1 → the 0-based sortie indices to fly."""
    index = parse_sortie(text, sortie_count)
    return list(range(sortie_count)) if index is None else [index]


@click.command("sitl")
@click.argument("mission_file", type=click.Path(dir_okay=False))
@sortie_option(default="all", what="Sortie to fly")
@click.option("--engine", type=click.Choice(["kinematic", "px4"]), default="kinematic", show_default=True)
@click.option("--px4", "px4_dir", default=None, type=click.Path(file_okay=False),
              help="PX4 SITL build directory (or PX4-Autopilot tree); default $PX4_SITL_DIR.")
@click.option("--speed-factor", type=FINITE_FLOAT, default=1.0, show_default=True,
              help="PX4 lockstep speed-up (≤ 10 on 2 cores).")
@ceiling_option
@output_dir_option
def command(mission_file: str, sortie: str, engine: str, px4_dir: str | None,
            speed_factor: float, ceiling_m: float, output_dir: str) -> None:
    """Dry-run MISSION_FILE and write flightlog.csv, dryrun.json and dryrun.png to OUTPUT."""
    from rich.console import Console

    from ofs_mission.fileio import check_output_dir
    from ofs_mission.mission import load_mission
    from ofs_mission.sitl.dryrun import dry_run

    check_output_dir(Path(output_dir))  # before flying: a blocked -o fails at once
    mission = load_mission(mission_file, ceiling_m)
    indices = parse_sorties(sortie, len(mission.sorties))
    console = Console(stderr=True)
    with console.status("dry run") as status:
        result = dry_run(mission, indices, output_dir, engine=engine, px4_dir=px4_dir, speed_factor=speed_factor,
                         progress=lambda msg: status.update(msg))
    _print_summary(result.report, result.paths)
    if not result.report.ok:
        reasons = "; ".join(p.message for p in result.report.problems)
        raise DryRunProblemError(f"the dry run found {len(result.report.problems)} problem(s) to fix before "
                                 f"flying: {reasons}")


def _print_summary(report, paths) -> None:  # type: ignore[no-untyped-def]
    from rich.console import Console
    from rich.table import Table

    table = Table(title=f"dry run ({report.engine})")
    for name in ("sortie", "photos planned/taken/missed", "time planned/flown [s]", "battery planned/used/usable [Wh]",
                 "max deviation [m]"):
        table.add_column(name)
    for s in report.sorties:
        table.add_row(str(s.index + 1), f"{s.photos_planned}/{s.photos_taken}/{s.photos_missed}",
                      f"{s.flight_time_planned_s:.0f}/{s.flight_time_flown_s:.0f}",
                      f"{s.battery_planned_wh:.2f}/{s.battery_used_wh:.2f}/{s.battery_usable_wh:.2f}",
                      f"{s.max_path_deviation_m:.1f}")
    console = Console()
    console.print(table)
    for d in report.directions:
        front = "–" if d.front_overlap_min is None else f"{d.front_overlap_min:.0%}"
        side = "–" if d.side_overlap_min is None else f"{d.side_overlap_min:.0%}"
        console.print(f"{d.direction}: front overlap {front} (asked {d.front_overlap_requested:.0%}), "
                      f"side {side} (asked {d.side_overlap_requested:.0%})")
    for w in report.warnings:
        console.print(f"[yellow]warning:[/] {w}")
    console.print(f"wrote {', '.join(str(p) for p in paths.values())}")
