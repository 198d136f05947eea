"""``dry_run(mission, sorties, engine, out_dir) -> DryRunResult``: fly sorties, write the dry-run report.

Writes ``flightlog.csv`` (all flown sorties one after the other, times continuing; each sortie starts
with a ``takeoff`` row and ends with ``land``), ``dryrun.json`` and ``dryrun.png`` into ``out_dir``.
Engines: ``kinematic`` (always available) and ``px4`` (PX4 SITL with SIH; needs a PX4 build).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path

from ofs_mission.errors import SitlError
from ofs_mission.mission import Mission
from ofs_mission.sitl.dryrun_report import DryRunReport, build_report, save_report
from ofs_mission.sitl.flightlog import LogRow, SortieFlight, write_flight_log

ENGINES = ("kinematic", "px4")
ProgressFn = Callable[[str], None]


@dataclass(frozen=True)
class DryRunResult:
    report: DryRunReport
    flights: list[SortieFlight]
    paths: dict[str, Path]


def fly_sortie(mission: Mission, sortie_index: int, engine: str = "kinematic", px4_dir: str | Path | None = None,
               work_dir: Path | None = None, speed_factor: float = 1.0,
               progress: ProgressFn | None = None) -> SortieFlight:
    """Fly one sortie with ``engine``; times start at 0 at take-off."""
    if engine == "kinematic":
        from ofs_mission.sitl.kinematic import fly_kinematic

        return fly_kinematic(mission, sortie_index)
    if engine == "px4":
        from ofs_mission.sitl.px4 import Px4Options, find_px4_build, fly_px4

        options = Px4Options(build_dir=find_px4_build(px4_dir), speed_factor=speed_factor)
        return fly_px4(mission, sortie_index, options, work_dir or Path.cwd(), progress)
    raise _unknown_engine(engine)


def chain_flights(flights: list[SortieFlight]) -> list[SortieFlight]:
    """Shift each sortie's times so it starts where the previous one ended (one continuous log)."""
    out, offset = [], 0.0
    for f in flights:
        start = f.rows[0].time_s if f.rows else 0.0
        shift = offset - start
        rows = [replace(r, time_s=r.time_s + shift) for r in f.rows]
        shots = [replace(s, time_s=s.time_s + shift) for s in f.shots]
        out.append(replace(f, rows=rows, shots=shots, notes=list(f.notes)))
        offset = rows[-1].time_s if rows else offset
    return out


def dry_run(mission: Mission, sortie_indices: list[int], out_dir: str | Path, engine: str = "kinematic",
            px4_dir: str | Path | None = None, speed_factor: float = 1.0,
            progress: ProgressFn | None = None) -> DryRunResult:
    """Fly ``sortie_indices`` with ``engine`` and write flight log, report and picture to ``out_dir``."""
    from ofs_mission.fileio import atomic_write_bytes
    from ofs_mission.sitl.dryrun_plot import render_dryrun_png

    if engine not in ENGINES:  # before flying anything
        raise _unknown_engine(engine)
    out = Path(out_dir)
    say = progress or (lambda _msg: None)
    flights = []
    for k, i in enumerate(sortie_indices):
        say(f"sortie {i + 1} ({k + 1} of {len(sortie_indices)}): flying with {engine}")
        flights.append(fly_sortie(mission, i, engine, px4_dir, out, speed_factor, progress))
    flights = chain_flights(flights)
    report = build_report(mission, flights, engine)
    rows: list[LogRow] = [r.rounded() for f in flights for r in f.rows]
    paths = {"flightlog": out / "flightlog.csv", "report": out / "dryrun.json", "picture": out / "dryrun.png"}
    write_flight_log(rows, paths["flightlog"])
    save_report(report, paths["report"])
    atomic_write_bytes(paths["picture"], render_dryrun_png(mission, flights, report))
    return DryRunResult(report=report, flights=flights, paths=paths)


def _unknown_engine(engine: str) -> SitlError:
    return SitlError(f"unknown dry-run engine {engine!r} (choose {', '.join(ENGINES)})")
