"""``ofs quality predict GEOMETRY_DIR --captures DIR -o OUT``: predicted regional error and reacquisition targets."""

from __future__ import annotations

import json
from pathlib import Path

import click

from ofs_mission.cli.options import force_option, json_option, output_dir_option


@click.command("predict")
@click.argument("geometry_dir", type=click.Path(file_okay=False))
@click.option("--captures", "captures_dir", required=True, type=click.Path(file_okay=False),
              help="The captures the geometry was built from (ofs.captures/1 + images).")
@click.option("--model", "model_path", type=click.Path(dir_okay=False), default=None,
              help="Model file from `ofs quality train` (default: the bundled model).")
@click.option("--targets", "n_targets", type=click.IntRange(min=1), default=24, show_default=True,
              help="Number of targets suggested to `ofs reacquire` (targets.json lists every region).")
@click.option("--precision", type=click.Choice(["auto", "bf16", "fp32"]), default="auto", show_default=True,
              help="Model arithmetic: auto = bfloat16 matrix products where the CPU has native bfloat16 "
                   "(AMX / AVX512-BF16), else float32; fp32 forces float32.")
@force_option
@output_dir_option
@json_option
def command(geometry_dir: str, captures_dir: str, model_path: str | None, n_targets: int, precision: str,
            force: bool, output_dir: str, as_json: bool) -> None:
    """Predict ê_r for every region of GEOMETRY_DIR: regions.json, regions.ply, targets.json, quality.png."""
    from ofs_mission.cli.recon_progress import stage_progress
    from ofs_mission.fileio import check_output_dir
    from ofs_mission.quality.predict import OUTPUT_NAMES, predict_quality

    out = Path(output_dir)
    check_output_dir(out, keep=tuple(OUTPUT_NAMES.values()), force=force)
    with stage_progress(quiet=as_json) as tick:
        result = predict_quality(Path(geometry_dir), Path(captures_dir), out,
                                 model_path=Path(model_path) if model_path else None, n_targets=n_targets,
                                 progress=tick, precision=precision)
    if as_json:
        click.echo(json.dumps({"regions": result.regions, "observed": result.observed, "precision": result.precision,
                               "paths": {k: str(v) for k, v in result.paths.items()},
                               "timings_s": {k: round(v, 3) for k, v in result.timings.items()}}))
        return
    top = sorted(result.errors, reverse=True)[:n_targets]
    click.echo(f"{result.regions} regions ({result.observed} observed); mean predicted error "
               f"{result.errors.mean():.3f}, top {len(top)} ≥ {min(top):.3f}; {result.timings['total']:.1f} s "
               f"({result.precision})")
    click.echo(f"wrote {out}/ ({', '.join(OUTPUT_NAMES.values())})")
