"""``ofs quality``: the GS quality model — ``dataset``, ``train``, ``predict`` and ``eval``.

Each subcommand lives in its own module under ``ofs_mission.cli`` (a click command called ``command``)
and is listed in ``QUALITY_SUBCOMMANDS``; it is imported only when it runs.
"""

from __future__ import annotations

import importlib

import click

# name → (module under ofs_mission.cli, one-line help)
QUALITY_SUBCOMMANDS: dict[str, tuple[str, str]] = {
    "dataset": ("quality_dataset", "Build training samples (Base + Sparse) from completed run directories."),
    "train": ("quality_train", "Train the Quality Predictor on a samples dataset (seeded, deterministic on CPU)."),
    "predict": ("quality_predict", "Predict regional error of a geometry run; write regions, targets.json, map."),
    "eval": ("quality_eval", "Recall@20 and Spearman of a model and every baseline on a dataset, plus ablation."),
}


class _LazyQualityGroup(click.Group):
    def list_commands(self, ctx: click.Context) -> list[str]:
        return sorted(QUALITY_SUBCOMMANDS)

    def get_command(self, ctx: click.Context, name: str) -> click.Command | None:
        if name not in QUALITY_SUBCOMMANDS:
            return None
        return importlib.import_module(f"ofs_mission.cli.{QUALITY_SUBCOMMANDS[name][0]}").command

    def format_commands(self, ctx: click.Context, formatter: click.HelpFormatter) -> None:
        rows = [(name, QUALITY_SUBCOMMANDS[name][1]) for name in self.list_commands(ctx)]
        if rows:
            with formatter.section("Commands"):
                formatter.write_dl(rows)


@click.group("quality", cls=_LazyQualityGroup)
def command() -> None:
    """Predict which regions will reconstruct badly, from geometry, images and camera geometry."""
