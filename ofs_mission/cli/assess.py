"""``ofs assess CAPTURES_DIR --mission MISSION -o OUT``: arrived frames → a reacquisition mission, between batteries."""

from __future__ import annotations

import json
from pathlib import Path
from typing import TYPE_CHECKING

import click

from ofs_mission.cli.options import force_option, json_option, output_dir_option, reacq_limit_options

if TYPE_CHECKING:
    from ofs_mission.reacq.config import ReacqLimits


@click.command("assess")
@click.argument("captures_dir", type=click.Path(file_okay=False))
@click.option("--mission", "mission_file", required=True, type=click.Path(dir_okay=False),
              help="The survey's ofs.mission/1 file (area, camera, home).")
@click.option("--camera", default=None, help="Camera of the reacquisition flight (default: the survey's).")
@click.option("--model", "model_path", type=click.Path(dir_okay=False), default=None,
              help="Quality Predictor checkpoint (default: the bundled model).")
@reacq_limit_options
@click.option("--max-features", type=int, default=2048, show_default=True, help="SIFT features per image.")
@click.option("--chunk-images", type=int, default=250, show_default=True, help="Most images per geometry chunk.")
@click.option("--no-occlusion", is_flag=True, help="Plan without ray casting against the surface.")
@force_option
@output_dir_option
@json_option
def command(captures_dir: str, mission_file: str, camera: str | None, model_path: str | None,
            limits: ReacqLimits, max_features: int, chunk_images: int, no_occlusion: bool, force: bool, output_dir: str,
            as_json: bool) -> None:
    """Assess the frames that have arrived in CAPTURES_DIR and plan reacquisition strips for the worst regions."""
    from ofs_mission.assess.options import AssessOptions
    from ofs_mission.assess.pipeline import run_assessment
    from ofs_mission.cli.recon_progress import stage_progress
    from ofs_mission.recon.geometry.options import GeometryOptions

    options = AssessOptions(limits=limits, camera=camera, model_path=Path(model_path) if model_path else None,
                            geometry=GeometryOptions(max_features=max_features, chunk_images=chunk_images),
                            occlusion=not no_occlusion)
    with stage_progress(quiet=as_json) as tick:
        result = run_assessment(captures_dir, mission_file, output_dir, options, progress=tick, force=force)
    doc = result.doc
    if as_json:
        click.echo(json.dumps({k: doc[k] for k in ("counts", "reacquisition", "timings_s", "cpu_s")}, indent=1))
        return
    c, r = doc["counts"], doc["reacquisition"]
    click.echo(f"{c['frames_arrived']}/{c['frames_listed']} frames arrived, {c['images_registered']} registered, "
               f"{c['points']} points, {c['regions']} regions → {c['targets']} targets")
    stages = ", ".join(f"{k} {v:.0f}" for k, v in doc["timings_s"].items())
    click.echo(f"reacquisition: {c['strips']} strips, {c['reacq_images']} images, {r['path_length_m']:.0f} m, "
               f"{r['flight_time_s'] / 60:.1f} min in {c['sorties']} sortie(s); "
               f"{sum(doc['timings_s'].values()):.0f} s ({stages})")
    out = Path(output_dir)
    click.echo(f"wrote {out}/ (mission.json, export/, targets.json, markers.geojson, points.ply, assess.png, "
               "assess.json, geometry/)")
