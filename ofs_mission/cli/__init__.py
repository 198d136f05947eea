"""The ``ofs`` command: one click group; each subcommand lives in its own thin module, imported lazily.

Add a subcommand by writing ``ofs_mission/cli/<name>.py`` with a click command called ``command``
and one line in ``SUBCOMMANDS``. An ``OfsError`` anywhere becomes one line on stderr and exit code 2.
"""

from __future__ import annotations

import importlib
import logging
import sys
import warnings

import click

from ofs_mission.errors import OfsError

# name → (module under ofs_mission.cli, one-line help)
SUBCOMMANDS: dict[str, tuple[str, str]] = {
    "plan": ("plan", "Plan a multidirectional oblique survey from a GeoJSON area."),
    "cameras": ("cameras", "List the built-in camera profiles."),
    "sim": ("sim", "Synthetic scenes and a capture simulator with ground truth (scene, capture)."),
    "reacquire": ("reacquire", "Plan complementary reacquisition strips for low-quality target regions."),
    "export": ("export", "Export a mission to DJI JSON, DJI WPML KMZ, QGC .plan or .waypoints."),
    "upload": ("upload", "Upload one sortie to a MAVLink vehicle and verify it by read-back."),
    "serve": ("serve", "Run the field workstation service (API, uploads, status page)."),
    "sitl": ("sitl", "Dry-run sorties (kinematic model or PX4 SITL) and report planned vs flown."),
    "app-sim": ("app_sim", "Simulate the phone app: download a sortie, upload its frames, print feedback."),
    "recon": ("recon", "Reconstruct from captures: sparse geometry, registration, Gaussian splatting."),
    "quality": ("quality", "GS quality model: training samples, training, prediction of low-quality regions, eval."),
    "assess": ("assess", "Between batteries: arrived frames → predicted quality → a reacquisition mission."),
}


class LazyGroup(click.Group):
    """Imports a subcommand's module only when it runs (keeps ``ofs --help`` fast)."""

    def list_commands(self, ctx: click.Context) -> list[str]:
        return sorted(SUBCOMMANDS)

    def get_command(self, ctx: click.Context, name: str) -> click.Command | None:
        if name not in SUBCOMMANDS:
            return None
        module = importlib.import_module(f"ofs_mission.cli.{SUBCOMMANDS[name][0]}")
        return module.command

    def format_commands(self, ctx: click.Context, formatter: click.HelpFormatter) -> None:
        rows = [(name, SUBCOMMANDS[name][1]) for name in self.list_commands(ctx)]
        with formatter.section("Commands"):
            formatter.write_dl(rows)


@click.group(cls=LazyGroup)
@click.option("-v", "--verbose", count=True, help="More log output (-vv for debug).")
def cli(verbose: int) -> None:
    """OpenFlyScan: plan, export, dry-run and reacquire drone surveys for 3D Gaussian Splatting."""
    level = logging.WARNING - 10 * verbose
    if verbose == 0:  # library warnings (shapely RuntimeWarnings, ...) are not for the operator; -v shows them
        warnings.simplefilter("ignore")
    logging.basicConfig(level=max(level, logging.DEBUG), format="%(levelname)s %(name)s: %(message)s")


def main(argv: list[str] | None = None) -> int:
    """Entry point of the console script: user errors are one line and exit code 2."""
    from ofs_mission.cli.errors import run_guarded

    return run_guarded(lambda: _main(argv))


def _main(argv: list[str] | None) -> int:
    try:
        result = cli.main(args=argv, prog_name="ofs", standalone_mode=False)
    except OfsError as exc:
        from ofs_mission.cli.errors import one_line

        click.echo(f"error: {one_line(exc)}", err=True)
        return exc.exit_code
    except click.exceptions.Abort:
        click.echo("aborted", err=True)
        return 130
    except click.ClickException as exc:  # bad option values, unknown options: one line, like every error
        from ofs_mission.cli.errors import click_error_line

        click.echo(click_error_line(exc), err=True)
        return 2
    except click.exceptions.Exit as exc:
        return int(exc.exit_code or 0)
    return result if isinstance(result, int) else 0  # ctx.exit(n) comes back as n


if __name__ == "__main__":
    sys.exit(main())
