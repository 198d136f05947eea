"""``ofs app-sim``: behave like the phone app against a running ``ofs serve``."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import click

from ofs_mission.cli.options import FiniteFloatRange
from ofs_mission.errors import ServiceError


def read_token(token: str | None, token_file: str | None) -> str:
    """The bearer token from ``--token``/``OFS_TOKEN`` or from a token file (``DATA/token``)."""
    if token:
        return token.strip()
    if token_file:
        try:
            return Path(token_file).read_text(encoding="ascii").strip()
        except OSError as exc:
            raise ServiceError(f"{token_file}: cannot read the token ({exc.strerror})") from None
    raise ServiceError("no token: pass --token, set OFS_TOKEN, or --token-file DATA/token")


@click.command("app-sim")
@click.option("--server", required=True, help="Service URL, e.g. http://127.0.0.1:8765")
@click.option("--survey", "survey_id", required=True, help="Survey id (from POST /v1/surveys).")
@click.option("--captures", "captures_dir", required=True, type=click.Path(exists=True, file_okay=False),
              help="Capture directory: images + captures.json (ofs.captures/1).")
@click.option("--sortie", type=click.IntRange(min=1), default=None, metavar="N",
              help="Fly only this sortie, counted from 1 (default: all).")
@click.option("--realtime", is_flag=True, help="Upload at the pace the frames were shot.")
@click.option("--drop", type=FiniteFloatRange(0.0, 0.9), default=0.0, show_default=True,
              help="Probability that an upload attempt fails on purpose (cut body or lost reply).")
@click.option("--seed", type=int, default=0, show_default=True, help="Seed of the injected failures.")
@click.option("--backoff", "backoff_s", type=FiniteFloatRange(0.001, 60), default=0.25, show_default=True,
              help="First retry delay [s]; doubles per attempt, with jitter.")
@click.option("--max-attempts", type=click.IntRange(1, 100), default=12, show_default=True)
@click.option("--format", "mission_format", type=click.Choice(["dji-json", "kmz", "plan", "waypoints"]),
              default="dji-json", show_default=True, help="Format the phone downloads each sortie in.")
@click.option("--token", envvar="OFS_TOKEN", default=None, help="Bearer token (or env OFS_TOKEN).")
@click.option("--token-file", type=click.Path(dir_okay=False), default=None, help="File holding the token.")
@click.option("--feedback/--no-feedback", default=True, show_default=True,
              help="After uploading, run the coverage assessment and print it.")
@click.option("--json", "as_json", is_flag=True, help="Print the delivery report (and feedback) as JSON.")
def command(server: str, survey_id: str, captures_dir: str, token: str | None, token_file: str | None,
            feedback: bool, as_json: bool, **behaviour: Any) -> None:
    """Download SURVEY's mission, upload the frames of CAPTURES in flight order, report delivery."""
    from ofs_mission.appsim.report import feedback_summary, print_delivery, print_feedback
    from ofs_mission.appsim.simulate import SimSettings, check_access, flight_order, request_feedback, run_app_sim
    from ofs_mission.captures import load_captures

    secret = read_token(token, token_file)
    if behaviour.get("sortie") is not None:
        behaviour["sortie"] -= 1  # the person counts from 1, the capture records from 0
    settings = SimSettings(**behaviour)  # sortie, realtime, drop, seed, backoff_s, max_attempts, mission_format
    check_access(server, secret, survey_id, settings)
    manifest = load_captures(captures_dir)
    total = len(flight_order(manifest.records, settings.sortie))
    from tqdm import tqdm

    with tqdm(total=total, unit="frame", desc="uploading", disable=True if as_json else None, leave=False) as bar:
        report = run_app_sim(server, secret, survey_id, Path(captures_dir), settings, progress=bar.update,
                             manifest=manifest)
    result = request_feedback(server, secret, survey_id) if feedback else None
    if as_json:
        summary = feedback_summary(result) if result is not None else None
        click.echo(json.dumps({"delivery": report.to_dict(), "feedback": summary}, indent=1))
    else:
        print_delivery(report)
        if result is not None:
            print_feedback(result)
    if report.failed or report.rejected or report.conflicts:
        raise ServiceError(f"{len(report.failed)} frame(s) undelivered, {len(report.rejected)} rejected, "
                           f"{report.conflicts} conflicting")
