"""``ofs reacquire``: targets + initial captures + surface samples → a reacquisition mission and its report."""

from __future__ import annotations

import json
from pathlib import Path
from typing import TYPE_CHECKING, Any

import click

from ofs_mission.cli.options import camera_option, json_option, output_dir_option, reacq_limit_options

if TYPE_CHECKING:
    from ofs_mission.mission import Mission
    from ofs_mission.reacq.config import ReacqConfig, ReacqLimits


@click.command("reacquire")
@click.argument("targets_file", type=click.Path(dir_okay=False))
@click.option("--captures", "captures_file", required=True, type=click.Path(),
              help="The initial survey's ofs.captures/1 manifest (or its directory).")
@click.option("--surface", "surface_file", required=True, type=click.Path(dir_okay=False),
              help="Surface samples with normals (PLY point cloud, ENU metres of the targets' origin).")
@camera_option
@reacq_limit_options
@click.option("--no-occlusion", is_flag=True, help="Skip ray casting against the surface samples.")
@click.option("--extra-families", is_flag=True,
              help="Also offer strips facing each facade normal (±40°) and the existing views' widest gap "
                   "(not in the paper; benchmarks/eval_reacq.py compares both).")
@output_dir_option
@json_option
def command(targets_file: str, captures_file: str, surface_file: str, camera: str, limits: ReacqLimits,
            no_occlusion: bool, extra_families: bool, output_dir: str, as_json: bool) -> None:
    """Plan complementary reacquisition strips for the worst regions of TARGETS_FILE (ofs.targets/1)."""
    from ofs_mission.captures import load_captures
    from ofs_mission.geo.camera import load_camera
    from ofs_mission.reacq.config import ReacqConfig
    from ofs_mission.reacq.surface import load_surface
    from ofs_mission.reacq.targets import load_targets

    config = ReacqConfig(occlusion="none" if no_occlusion else "splat", extra_families=extra_families)
    inputs = (load_targets(targets_file), load_captures(captures_file), load_surface(surface_file),
              load_camera(camera))
    mission, report = _plan(inputs, limits, config)
    paths = write_reacq_outputs(mission, report, Path(output_dir))
    if as_json:
        click.echo(json.dumps({k: report[k] for k in ("counts", "mission", "limits_met", "support")}, indent=1))
    else:
        s = mission.summary
        click.echo(f"{len(mission.legs)} strips, {s.image_count} images, {s.path_length_m:.0f} m, "
                   f"{s.flight_time_s / 60:.1f} min in {s.sortie_count} sortie(s); support "
                   f"{report['support']['best_pair_before']:.3f} → {report['support']['best_pair_after']:.3f}")
        groups = [g for g in report["coverage"] if g["satisfied"] is not None]
        rejected = report["selection"]["rejected"]["counts"]
        click.echo(f"  region–direction groups covered: {sum(g['satisfied'] for g in groups)} of {len(groups)}"
                   + (f"; refused by limits: {', '.join(f'{k} {v}' for k, v in rejected.items())}" if rejected else ""))
        for key, path in paths.items():
            click.echo(f"  {key:8s} {path}")


def _plan(inputs: tuple, limits: ReacqLimits, config: ReacqConfig) -> tuple[Mission, dict[str, Any]]:
    from rich.progress import Progress, TaskID

    from ofs_mission.reacq.plan import plan_reacquisition

    targets, captures, surface, camera = inputs
    with Progress(transient=True) as bar:
        tasks: dict[str, TaskID] = {}

        def progress(stage: str, done: int, total: int) -> None:
            if stage not in tasks:
                tasks[stage] = bar.add_task(stage, total=total)
            bar.update(tasks[stage], completed=done)

        return plan_reacquisition(targets, captures, surface, camera, limits, config, progress=progress)


def write_reacq_outputs(mission: Mission, report: dict[str, Any], out_dir: Path) -> dict[str, Path]:
    """mission.json, mission.geojson, reacq_report.json and reacq.png; all rendered before any is written."""
    from ofs_mission.fileio import atomic_write_bytes, strict_json_dumps
    from ofs_mission.mission_geojson import mission_to_geojson
    from ofs_mission.reacq.report import render_reacq_png

    payloads = {
        "mission": ("mission.json", (strict_json_dumps(mission.to_dict(), indent=1) + "\n").encode()),
        "geojson": ("mission.geojson", strict_json_dumps(mission_to_geojson(mission)).encode()),
        "report": ("reacq_report.json", (strict_json_dumps(report, indent=1) + "\n").encode()),
        "png": ("reacq.png", render_reacq_png(mission, report)),
    }
    paths = {}
    for key, (name, data) in payloads.items():
        paths[key] = out_dir / name
        atomic_write_bytes(paths[key], data)
    return paths
