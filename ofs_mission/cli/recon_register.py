"""``ofs recon register GEOMETRY_DIR NEW_CAPTURES_DIR -o OUT``: new images into a fixed model."""

from __future__ import annotations

import json
from pathlib import Path

import click

from ofs_mission.cli.options import force_option, json_option, output_dir_option


@click.command("register")
@click.argument("geometry_dir", type=click.Path(file_okay=False))
@click.argument("new_captures_dir", type=click.Path(file_okay=False))
@click.option("--tag", default=None, help="Name prefix of the new images (default: the directory's name).")
@click.option("--gate", "gate_m", type=float, default=6.0, show_default=True,
              help="Reject a new pose whose centre is farther than this from its GNSS prior [m].")
@click.option("--min-inliers", type=int, default=20, show_default=True, help="PnP inliers needed.")
@click.option("--max-features", type=int, default=2048, show_default=True, help="SIFT features per image.")
@click.option("--threads", type=int, default=0, show_default=True, help="Threads (0 = all cores).")
@force_option
@output_dir_option
@json_option
def command(geometry_dir: str, new_captures_dir: str, tag: str | None, gate_m: float, min_inliers: int,
            max_features: int, threads: int, force: bool, output_dir: str, as_json: bool) -> None:
    """Register NEW_CAPTURES_DIR into GEOMETRY_DIR (initial poses fixed) and write the joint model to OUT."""
    from ofs_mission.cli.recon_progress import stage_progress
    from ofs_mission.errors import ReconstructionError
    from ofs_mission.recon.geometry.options import GeometryOptions
    from ofs_mission.recon.geometry.register import RegisterOptions
    from ofs_mission.recon.geometry.register_run import run_register

    if gate_m <= 0 or min_inliers < 4:
        raise ReconstructionError("--gate must be positive and --min-inliers at least 4")
    with stage_progress(quiet=as_json) as tick:
        doc = run_register(geometry_dir, new_captures_dir, output_dir,
                           GeometryOptions(max_features=max_features, threads=threads),
                           RegisterOptions(gate_m=gate_m, min_inliers=min_inliers), tag=tag, progress=tick, force=force)
    reg = doc["registration"]
    if as_json:
        click.echo(json.dumps(reg))
        return
    for r in reg["new_images"]:
        if not r["accepted"]:
            click.echo(f"rejected {r['name']}: {r['reason']}")
    click.echo(f"{reg['accepted']} new image(s) registered, {reg['rejected']} rejected; initial poses moved by "
               f"{reg['initial_pose_max_change']:.1e} at most; {doc['points']['count']} points")
    click.echo(f"wrote {Path(output_dir)}/ (sparse/0, points.ply, geometry.json, geometry.png, database.db)")
