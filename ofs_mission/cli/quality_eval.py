"""``ofs quality eval MODEL DS``: Recall@20 and Spearman of the model and every baseline, and the ablation."""

from __future__ import annotations

import json
from pathlib import Path

import click

from ofs_mission.cli.options import json_option


@click.command("eval")
@click.argument("model_file", type=click.Path(dir_okay=False))
@click.argument("dataset_dir", type=click.Path(file_okay=False))
@click.option("-o", "--output", "output_file", type=click.Path(dir_okay=False), default=None,
              help="Also write the results as JSON (ofs.quality-eval/1) to this file.")
@click.option("--seed", type=int, default=0, show_default=True, help="Seed of the random baseline.")
@click.option("--precision", type=click.Choice(["auto", "bf16", "fp32"]), default="auto", show_default=True,
              help="Model arithmetic, as `ofs quality predict --precision` (auto: bf16 where the CPU has it).")
@json_option
def command(model_file: str, dataset_dir: str, output_file: str | None, seed: int, precision: str,
            as_json: bool) -> None:
    """Evaluate MODEL_FILE on DATASET_DIR (from `ofs quality dataset`) against the baselines."""
    from ofs_mission.fileio import atomic_write_text, check_output_dir, strict_json_dumps
    from ofs_mission.quality.dataset_dir import load_dataset
    from ofs_mission.quality.eval_run import evaluate, format_table
    from ofs_mission.quality.model_io import load_model

    if output_file:
        check_output_dir(Path(output_file).parent, option="-o")
    model = load_model(Path(model_file))
    doc = evaluate(model, load_dataset(Path(dataset_dir)), seed, precision=precision)
    text = strict_json_dumps(doc, indent=1)
    if output_file:
        atomic_write_text(Path(output_file), text + "\n")
    click.echo(json.dumps(doc) if as_json else format_table(doc))
