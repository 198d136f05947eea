"""``ofs quality train DS -o model.pt``: seeded, deterministic CPU training with per-epoch checkpoints."""

from __future__ import annotations

from pathlib import Path

import click


@click.command("train")
@click.argument("dataset_dir", type=click.Path(file_okay=False))
@click.option("-o", "--output", "output_file", required=True, type=click.Path(dir_okay=False),
              help="Model file to write (float16 weights, scaler, normalisation, feature columns, card).")
@click.option("--epochs", type=click.IntRange(min=1), default=30, show_default=True)
@click.option("--seed", type=int, default=0, show_default=True, help="Same seed and data, same weights.")
@click.option("--batch-size", type=click.IntRange(min=2), default=64, show_default=True)
@click.option("--lr", type=click.FloatRange(min=0, min_open=True), default=1e-3, show_default=True)
@click.option("--sparse-weight", type=click.FloatRange(min=0), default=0.5, show_default=True,
              help="Regression weight of Sparse samples (0: Base only).")
@click.option("--threads", type=click.IntRange(min=1), default=2, show_default=True)
@click.option("--max-views", type=click.IntRange(min=1), default=None,
              help="Views per region the model sees (largest footprints first; default: all packed, 32). "
                   "Prediction cost grows with it.")
@click.option("--width", type=click.IntRange(min=8), default=192, show_default=True,
              help="Model width d_model (a multiple of 4; 192 → about 1.2 M parameters, the paper's size).")
@click.option("--no-resume", is_flag=True, help="Start over instead of resuming from OUTPUT.ckpt.")
def command(dataset_dir: str, output_file: str, epochs: int, seed: int, batch_size: int, lr: float,
            sparse_weight: float, threads: int, max_views: int | None, width: int, no_resume: bool) -> None:
    """Train the Quality Predictor on DATASET_DIR (from `ofs quality dataset`) and write the model."""
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    from ofs_mission.fileio import check_output_dir
    from ofs_mission.quality.dataset_dir import load_dataset
    from ofs_mission.quality.fit import FitConfig, fit_model

    if width % 4:
        raise click.BadParameter(f"must be a multiple of 4 (four attention heads), got {width}", param_hint="--width")
    out = Path(output_file)
    check_output_dir(out.parent if str(out.parent) else Path("."))
    scenes = load_dataset(Path(dataset_dir))
    config = FitConfig(epochs=epochs, batch_size=batch_size, lr=lr, seed=seed, sparse_weight=sparse_weight,
                       threads=threads, max_views=max_views)
    resume = out.with_name(out.name + ".ckpt")
    if no_resume and resume.exists():
        resume.unlink()
    columns = (TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn())
    with Progress(*columns) as bar:
        task = bar.add_task("training", total=epochs)

        def tick(epoch: int, total: int, losses: dict[str, float]) -> None:
            bar.update(task, completed=epoch,
                       description=f"training · loss {losses.get('total', float('nan')):.4f}")

        size = {"d_model": width, "ff_dim": width * 8 // 3, "fusion_dim": width * 2}
        card = fit_model(scenes, out, config, resume_path=resume, progress=tick, model_kwargs=size,
                         card={"name": out.name, "dataset": str(Path(dataset_dir).resolve())})
    resume.unlink(missing_ok=True)
    n = card["samples"]
    click.echo(f"{card['parameters']:,} parameters; {n['base']} Base + {n['sparse']} Sparse samples from "
               f"{len(scenes)} scene(s); final loss {card['history'][-1]['total']:.4f}")
    click.echo(f"wrote {out} ({out.stat().st_size / 1e6:.2f} MB)")
