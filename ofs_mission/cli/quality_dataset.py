"""``ofs quality dataset RUN_DIR... -o DS``: one samples npz per run directory and ``DS/dataset.json``."""

from __future__ import annotations

import json
from pathlib import Path

import click

from ofs_mission.cli.options import force_option, json_option, output_dir_option


@click.command("dataset")
@click.argument("run_dirs", nargs=-1, required=True, type=click.Path(file_okay=False))
@click.option("--no-sparse", is_flag=True, help="Base samples only (no withheld-view retriangulation).")
@click.option("--seed", type=int, default=0, show_default=True, help="Seed of the withheld views (run k: seed + k).")
@click.option("--append", is_flag=True, help="Add or replace these runs' scenes in an existing dataset.")
@force_option
@output_dir_option
@json_option
def command(run_dirs: tuple[str, ...], no_sparse: bool, seed: int, append: bool, force: bool, output_dir: str,
            as_json: bool) -> None:
    """Build Base and Sparse training samples from RUN_DIRs (captures/, geometry/, splat/) into DS."""
    from ofs_mission.cli.recon_progress import stage_progress
    from ofs_mission.fileio import check_output_dir
    from ofs_mission.quality.dataset_dir import INDEX, build_dataset, check_runs

    out = Path(output_dir)
    check_output_dir(out, keep=() if append else (INDEX,), force=force)
    runs = [Path(r) for r in run_dirs]
    check_runs(runs)
    with stage_progress(quiet=as_json) as tick:
        doc = build_dataset(runs, out, sparse=not no_sparse, seed=seed, append=append, progress=tick)
    if as_json:
        click.echo(json.dumps(doc))
        return
    for s in doc["scenes"]:
        click.echo(f"  {s['name']:<24} {s['regions']:>7} regions ({s['labelled']} labelled), "
                   f"{s['sparse_regions']:>7} sparse, {s['views']} views")
    click.echo(f"wrote {out}/ ({len(doc['scenes'])} scene(s), {INDEX})")
