"""``ofs app-sim``: behave like the phone app against a running ``ofs serve``."""

from __future__ import annotations

import json
import time
from dataclasses import asdict, replace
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
@click.option("--loop", "loop_dir", type=click.Path(file_okay=False), default=None,
              help="Then close the field loop into this folder: wait for the assessment, download the "
                   "reacquisition mission, fly it in --scene, upload those frames, wait for their registration.")
@click.option("--scene", "scene_dir", type=click.Path(exists=True, file_okay=False), default=None,
              help="The synthetic world (ofs sim scene) the reacquisition is flown in (with --loop).")
@click.option("--loop-timeout", "loop_timeout_s", type=FiniteFloatRange(1, 7200), default=900, show_default=True,
              help="Seconds to wait for each heavy job (assessment, registration).")
@click.option("--json", "as_json", is_flag=True, help="Print the delivery report (and feedback) as JSON.")
def command(server: str, survey_id: str, captures_dir: str, token: str | None, token_file: str | None,
            feedback: bool, as_json: bool, loop_dir: str | None, scene_dir: str | None, loop_timeout_s: float,
            **behaviour: Any) -> None:
    """Download SURVEY's mission, upload the frames of CAPTURES in flight order, report delivery."""
    from ofs_mission.appsim.report import feedback_summary, print_delivery, print_feedback
    from ofs_mission.appsim.simulate import SimSettings, check_access, flight_order, request_feedback, run_app_sim
    from ofs_mission.captures import load_captures

    if loop_dir is not None and scene_dir is None:
        raise ServiceError("--loop needs --scene (the world the reacquisition is flown in)")
    secret = read_token(token, token_file)
    if behaviour.get("sortie") is not None:
        behaviour["sortie"] -= 1  # the person counts from 1, the capture records from 0
    settings = SimSettings(**behaviour)  # sortie, realtime, drop, seed, backoff_s, max_attempts, mission_format
    check_access(server, secret, survey_id, settings)
    manifest = load_captures(captures_dir)
    total = len(flight_order(manifest.records, settings.sortie))
    from tqdm import tqdm

    started = time.time()
    with tqdm(total=total, unit="frame", desc="uploading", disable=True if as_json else None, leave=False) as bar:
        report = run_app_sim(server, secret, survey_id, Path(captures_dir), settings, progress=bar.update,
                             manifest=manifest)
    result = request_feedback(server, secret, survey_id) if feedback else None
    if not as_json:
        print_delivery(report)
        if result is not None:
            print_feedback(result)
    loop = None
    if loop_dir is not None:
        say = (lambda line: None) if as_json else click.echo
        loop = close_the_loop(server, secret, survey_id, Path(loop_dir), Path(str(scene_dir)),
                              manifest.camera.width_px, settings, started, loop_timeout_s, say)
    if as_json:
        summary = feedback_summary(result) if result is not None else None
        click.echo(json.dumps({"delivery": report.to_dict(), "feedback": summary,
                               "loop": None if loop is None else asdict(loop)}, indent=1))
    if report.failed or report.rejected or report.conflicts:
        raise ServiceError(f"{len(report.failed)} frame(s) undelivered, {len(report.rejected)} rejected, "
                           f"{report.conflicts} conflicting")


def close_the_loop(server: str, token: str, survey_id: str, out: Path, scene: Path, width_px: int, settings: Any,
                   started: float, timeout_s: float, say: Any) -> Any:
    """Assessment → reacquisition mission → flown in the synthetic world → uploaded → registered."""
    from ofs_mission.appsim.client import ServiceClient
    from ofs_mission.appsim.loop import (
        LoopReport,
        assess_and_download,
        fly_reacquisition,
        wait_for_registration,
    )
    from ofs_mission.appsim.simulate import run_app_sim

    report = LoopReport()
    with ServiceClient(server, token) as client:
        mission_path = assess_and_download(client, survey_id, started, out, timeout_s, report, say)
        captures = fly_reacquisition(mission_path, scene, width_px, out, say)
        uploaded = time.time()
        delivery = run_app_sim(server, token, report.reacq_survey, captures, replace(settings, sortie=None))
        report.reacq_images, report.delivered = delivery.frames, delivery.delivered
        say(f"uploaded {delivery.delivered}/{delivery.frames} reacquisition frames to survey {report.reacq_survey}")
        wait_for_registration(client, report.reacq_survey, uploaded, timeout_s, report, say)
    say(f"pictures: {', '.join(report.files[n] for n in ('assess.png', 'reacq.png'))}; "
        f"markers for QGIS: {report.files['markers.geojson']}; points: {report.files['points.ply']}")
    return report
