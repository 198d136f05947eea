"""``ofs recon geometry CAPTURES_DIR -o OUT``: sparse geometry with per-point confidence from captures."""

from __future__ import annotations

import json
from pathlib import Path

import click

from ofs_mission.cli.options import force_option, json_option, output_dir_option


@click.command("geometry")
@click.argument("captures_dir", type=click.Path(file_okay=False))
@click.option("--backend", type=click.Choice(["colmap", "pi3x"]), default="colmap", show_default=True,
              help="Per-chunk geometry: COLMAP (CPU SIFT + known-pose SfM) or a local Pi3X checkpoint.")
@click.option("--checkpoint", type=click.Path(dir_okay=False), default=None,
              help="Pi3X weights (a local file; nothing is downloaded).")
@click.option("--chunk-images", type=int, default=250, show_default=True,
              help="Most images per chunk; larger surveys are split into overlapping footprint chunks.")
@click.option("--ray-address", default=None,
              help="Run chunk jobs on Ray: auto, HOST:PORT or local (needs openflyscan[ray]).")
@click.option("--max-features", type=int, default=2048, show_default=True, help="SIFT features per image.")
@click.option("--pairs", "pair_neighbours", type=int, default=12, show_default=True,
              help="Footprint-overlap partners per image.")
@click.option("--ba-rounds", type=int, default=6, show_default=True,
              help="Most rounds of pose-prior bundle adjustment + retriangulation (stops when cameras settle).")
@click.option("--gnss-sigma", type=float, default=1.5, show_default=True, help="Horizontal GNSS 1-sigma [m].")
@click.option("--threads", type=int, default=0, show_default=True, help="Threads (0 = all cores).")
@force_option
@output_dir_option
@json_option
def command(captures_dir: str, backend: str, checkpoint: str | None, chunk_images: int, ray_address: str | None,
            max_features: int, pair_neighbours: int, ba_rounds: int, gnss_sigma: float, threads: int,
            force: bool, output_dir: str, as_json: bool) -> None:
    """Reconstruct CAPTURES_DIR (ofs.captures/1) into OUT: sparse/0, points.ply, geometry.json."""
    from ofs_mission.cli.recon_progress import stage_progress
    from ofs_mission.recon.geometry.options import GeometryOptions
    from ofs_mission.recon.geometry.pipeline import run_geometry

    options = GeometryOptions(chunk_images=chunk_images, max_features=max_features,
                              pair_neighbours=pair_neighbours, ba_rounds=ba_rounds, gnss_sigma_m=gnss_sigma,
                              threads=threads)
    with stage_progress(quiet=as_json) as tick:
        run = run_geometry(captures_dir, output_dir, options, backend=backend, ray_address=ray_address,
                           checkpoint=checkpoint, progress=tick, force=force)
    doc = run.doc
    if as_json:
        click.echo(json.dumps({k: doc[k] for k in ("registered", "image_count", "points", "timings_s", "pairs")}))
        return
    changes = [e["centre_change_m"] for e in doc["images"] if e["registered"]]
    pts = doc["points"]
    click.echo(f"{doc['registered']}/{doc['image_count']} images registered in {len(doc['chunks'])} chunk(s), "
               f"{pts['count']} points (median confidence {pts.get('median_confidence', 0):.2f}), "
               f"median centre change vs GNSS {_median(changes):.2f} m, {sum(doc['timings_s'].values()):.0f} s")
    click.echo(f"wrote {Path(output_dir)}/ (sparse/0, points.ply, geometry.json, geometry.png, database.db)")


def _median(values: list[float]) -> float:
    values = sorted(values)
    return values[len(values) // 2] if values else float("nan")
