"""``ofs recon``: reconstruction from captures — ``geometry``, ``register`` and ``splat``.

Each subcommand lives in its own module under ``ofs_mission.cli`` (a click command called ``command``)
and is listed in ``RECON_SUBCOMMANDS``; it is imported only when it runs.
"""

from __future__ import annotations

import importlib

import click

# name → (module under ofs_mission.cli, one-line help)
RECON_SUBCOMMANDS: dict[str, tuple[str, str]] = {
    "geometry": ("recon_geometry", "Sparse geometry with per-point confidence from captures (COLMAP or Pi3X)."),
    "register": ("recon_register", "Register new captures into a geometry model with its poses held fixed."),
    "splat": ("recon_splat", "Train a Gaussian-splatting scene (CPU numba or CUDA gsplat) with exposure compensation."),
}


class _LazyReconGroup(click.Group):
    def list_commands(self, ctx: click.Context) -> list[str]:
        return sorted(RECON_SUBCOMMANDS)

    def get_command(self, ctx: click.Context, name: str) -> click.Command | None:
        if name not in RECON_SUBCOMMANDS:
            return None
        return importlib.import_module(f"ofs_mission.cli.{RECON_SUBCOMMANDS[name][0]}").command

    def format_commands(self, ctx: click.Context, formatter: click.HelpFormatter) -> None:
        rows = [(name, RECON_SUBCOMMANDS[name][1]) for name in self.list_commands(ctx)]
        if rows:
            with formatter.section("Commands"):
                formatter.write_dl(rows)


@click.group("recon", cls=_LazyReconGroup)
def command() -> None:
    """Geometry from captures, registration of new images, and Gaussian splatting."""
