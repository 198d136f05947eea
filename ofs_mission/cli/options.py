"""Options shared by several subcommands, defined once."""

from __future__ import annotations

import click

camera_option = click.option(
    "--camera", default="mini4pro", show_default=True,
    help="Built-in camera profile (see `ofs cameras`) or a JSON profile file.",
)
output_dir_option = click.option(
    "-o", "--output", "output_dir", required=True, type=click.Path(file_okay=False),
    help="Output directory (created if missing).",
)
json_option = click.option("--json", "as_json", is_flag=True, help="Print the result as JSON on stdout.")
