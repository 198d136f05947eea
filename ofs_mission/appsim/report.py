"""Print what the simulated phone delivered and what the workstation answered."""

from __future__ import annotations

from typing import Any

from rich.console import Console
from rich.table import Table

from ofs_mission.appsim.simulate import DeliveryReport


def print_delivery(report: DeliveryReport, console: Console | None = None) -> None:
    """One paragraph: frames delivered, retries and injected failures."""
    console = console or Console(width=120)
    console.print(
        f"delivered {report.delivered}/{report.frames} frames to survey {report.survey} in {report.elapsed_s:.1f} s "
        f"({report.stored} new, {report.already_stored} already stored after a lost reply); "
        f"{report.attempts} attempts, injected failures: {report.injected['cut']} cut, "
        f"{report.injected['lost-ack']} lost replies; {report.transport_errors} connection errors, "
        f"{report.server_errors} server errors"
    )
    for item in report.rejected:
        console.print(f"  rejected {item['id']}: {item['status']} {item['detail']}")
    if report.failed:
        console.print(f"  gave up on {len(report.failed)} frame(s): {', '.join(report.failed[:10])}")


def feedback_summary(result: dict[str, Any]) -> dict[str, Any]:
    """The coverage result without the bulky suggested mission document."""
    reacq = result.get("reacquisition")
    if isinstance(reacq, dict):
        reacq = {k: v for k, v in reacq.items() if k not in ("mission", "strips")}
    return {**result, "reacquisition": reacq}


def print_feedback(result: dict[str, Any], console: Console | None = None) -> None:
    """The coverage feedback: per-direction overlap and gaps, then the reacquisition suggestion."""
    console = console or Console(width=120)
    table = Table(title=f"coverage feedback · {result['received_images']}/{result['planned_images']} images")
    for col in ("direction", "images", "front overlap min/med (plan)", "side overlap min/med (plan)",
                "covered", "gap m²"):
        table.add_column(col, justify="right")
    for name, d in result["directions"].items():
        table.add_row(
            name, f"{d['received_images']}/{d['planned_images']}",
            f"{_f(d['front_overlap']['min'])}/{_f(d['front_overlap']['median'])} ({d['planned_front_overlap']:.2f})",
            f"{_f(d['side_overlap']['min'])}/{_f(d['side_overlap']['median'])} ({d['planned_side_overlap']:.2f})",
            f"{d['covered_fraction']:.1%}", f"{d['gap_area_m2']:.0f}",
        )
    console.print(table)
    console.print(f"{result['gap_count']} gap(s), {result['gap_area_m2']:.0f} m² seen by fewer than "
                  f"{result.get('min_views', 2)} images of a direction")
    reacq = result.get("reacquisition")
    if isinstance(reacq, dict) and "error" not in reacq:
        console.print(f"suggested reacquisition ({reacq['planner']}): {reacq['image_count']} photos in "
                      f"{', '.join(reacq['directions'])}, {reacq['flight_time_s'] / 60:.1f} min, "
                      f"{reacq['sortie_count']} sortie(s)")
    elif isinstance(reacq, dict):
        console.print(f"no reacquisition suggestion: {reacq['error']}")


def _f(value: float | None) -> str:
    return "–" if value is None else f"{value:.2f}"
