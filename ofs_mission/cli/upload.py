"""``ofs upload``: one sortie → a MAVLink vehicle, proven by reading the mission back."""

from __future__ import annotations

import click

from ofs_mission.cli.options import FiniteFloatRange, ceiling_option, parse_sortie


@click.command("upload")
@click.argument("mission_file", type=click.Path(dir_okay=False))
@click.option("--sortie", required=True, metavar="N", help="Sortie to upload, counted from 1.")
@click.option("--connect", "connection", default="udpout:127.0.0.1:14540", show_default=True,
              help="pymavlink connection: udpout:HOST:PORT, udpin:0.0.0.0:PORT, tcp:HOST:PORT, /dev/ttyUSB0,57600.")
@click.option("--backend", type=click.Choice(["pymavlink", "mavsdk"]), default="pymavlink", show_default=True)
@click.option("--firmware", type=click.Choice(["px4", "ardupilot"]), default="px4", show_default=True)
@click.option("--timeout", "timeout_s", type=FiniteFloatRange(0.1, 600), default=5.0, show_default=True,
              help="Longest silence from the vehicle before giving up [s].")
@click.option("--retries", type=click.IntRange(0, 10), default=2, show_default=True,
              help="Whole-transfer retries when the read-back does not match.")
@click.option("--stall-timeout", "stall_s", type=FiniteFloatRange(0.1, 3600), default=20.0, show_default=True,
              help="Longest the vehicle may answer without taking a new item [s] (each transfer also has a "
                   "deadline of 30 s + 0.5 s per item).")
@ceiling_option
def command(mission_file: str, sortie: str, connection: str, backend: str, firmware: str, timeout_s: float,
            retries: int, stall_s: float, ceiling_m: float) -> None:
    """Upload sortie SORTIE of MISSION_FILE and verify it item by item."""
    from rich.progress import Progress, TaskID

    from ofs_mission.adapters.mavlink.items import mission_items
    from ofs_mission.adapters.mavlink.transport import Limits, parse_connection, upload
    from ofs_mission.mission import load_mission

    parse_connection(connection)  # a malformed --connect fails before the mission is read
    mission = load_mission(mission_file, ceiling_m)
    index = parse_sortie(sortie, len(mission.sorties), allow_all=False)
    assert index is not None
    items = mission_items(mission, index, firmware)
    with Progress(transient=True) as bar:
        tasks: dict[str, TaskID] = {}

        def progress(phase: str, done: int, total: int) -> None:
            """One rich task per phase (upload, verify)."""
            if phase not in tasks:
                tasks[phase] = bar.add_task(phase, total=total)
            bar.update(tasks[phase], completed=done, total=total)

        result = upload(connection, items, backend=backend, timeout_s=timeout_s, retries=retries, progress=progress,
                        limits=Limits(stall_s=stall_s))
    click.echo(f"verified {result.item_count} items on {connection} in {result.seconds:.2f} s "
               f"({result.retransmissions} retransmissions, {result.attempts} attempt(s), {backend})")
