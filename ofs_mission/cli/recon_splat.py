"""``ofs recon splat``: train a Gaussian-splatting scene from a geometry and its captures (CPU or CUDA)."""

from __future__ import annotations

import shutil
from pathlib import Path

import click

from ofs_mission.cli.options import output_dir_option

OPENMVS_TOOLS = ("InterfaceCOLMAP", "DensifyPointCloud")


@click.command("splat")
@click.argument("geometry_dir", type=click.Path())
@click.option("--captures", "captures_dirs", required=True, multiple=True, type=click.Path(),
              help="CAPTURE_DIR with captures.json (repeat for a joint model: initial + reacquisition).")
@click.option("--iterations", type=int, default=7000, show_default=True)
@click.option("--resolution", default=None, help="Train at WIDTHxHEIGHT (downscaled captures), e.g. 320x240.")
@click.option("--max-gaussians", type=int, default=1_000_000, show_default=True, help="Cap on the Gaussian count.")
@click.option("--device", type=click.Choice(["auto", "cpu", "cuda"]), default="auto", show_default=True)
@click.option("--color", type=click.Choice(["compact", "sh3"]), default="compact", show_default=True,
              help="compact: 3 DC + 8-d code and a shared 45×8 SH decoder; sh3: 48 SH coefficients.")
@click.option("--exposure/--no-exposure", default=True, show_default=True,
              help="Learn a per-image affine colour transform (auto-exposure, white balance).")
@click.option("--holdout", type=int, default=8, show_default=True, help="Hold out every N-th capture (0 = none).")
@click.option("--dense", type=click.Choice(["none", "openmvs"]), default="none", show_default=True,
              help="Dense initialisation with OpenMVS when its binaries are on PATH.")
@click.option("--seed", type=int, default=0, show_default=True)
@output_dir_option
def command(geometry_dir: str, captures_dirs: tuple[str, ...], iterations: int, resolution: str | None,
            max_gaussians: int, device: str, color: str, exposure: bool, holdout: int, dense: str, seed: int,
            output_dir: str) -> None:
    """Train on GEOMETRY_DIR (COLMAP sparse model, or a synthetic scene dir) and its captures into OUTPUT."""
    from rich.progress import BarColumn, Progress, TextColumn, TimeRemainingColumn

    from ofs_mission.recon.splat.data import parse_resolution
    from ofs_mission.recon.splat.pipeline import run_splat
    from ofs_mission.recon.splat.rasterizer import SplatError, resolve_device
    from ofs_mission.recon.splat.train import TrainConfig

    if holdout < 0:
        raise SplatError("--holdout must be ≥ 0")
    backend = resolve_device(device)
    size = parse_resolution(resolution) if resolution else None
    config = TrainConfig(iterations=iterations, color=color, backend=backend, max_gaussians=max_gaussians,
                         exposure=exposure, seed=seed)
    if dense == "openmvs" and not all(shutil.which(t) for t in OPENMVS_TOOLS):
        click.echo(f"--dense openmvs: {' and '.join(OPENMVS_TOOLS)} not on PATH; starting from the sparse points",
                   err=True)
    columns = (TextColumn("{task.description}"), BarColumn(), TextColumn("{task.completed}/{task.total}"),
               TextColumn("PSNR {task.fields[psnr]:.2f} dB · {task.fields[count]:,} Gaussians"),
               TimeRemainingColumn())
    with Progress(*columns) as bar:
        task = bar.add_task(f"splat ({backend})", total=iterations, psnr=0.0, count=0)
        doc = run_splat(Path(geometry_dir), [Path(d) for d in captures_dirs], Path(output_dir), config, size, holdout,
                        progress=lambda it, p, n: bar.update(task, completed=it, psnr=p, count=n))
    s = doc["summary"]
    held = s["heldout_psnr_corrected_db"]
    click.echo(f"{doc['gaussians']:,} Gaussians after {doc['iterations']} iterations ({backend}, {color}); "
               f"held-out PSNR {s['heldout_psnr_raw_db']} dB raw, {held} dB exposure-corrected"
               if held is not None else f"{doc['gaussians']:,} Gaussians; train PSNR {s['train_psnr_raw_db']} dB")
    click.echo(f"wrote {output_dir}/ (scene.ply, splat.json, heldout.png, errors/)")
