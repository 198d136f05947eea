"""Kinematic dry-run speed: simulated flight seconds per wall second, and the report's share of the work.

Run: .venv/bin/python benchmarks/bench_dryrun.py   (the dry run of a 1 km² survey should take seconds, not minutes)
"""

from __future__ import annotations

import tempfile
import time

from bench_plan import square_area  # noqa: E402  (benchmarks/ is on sys.path when run as a script)
from rich.console import Console
from rich.table import Table

from ofs_mission.geo.area import load_area
from ofs_mission.geo.camera import load_camera
from ofs_mission.settings import PlanSettings
from ofs_mission.sitl.dryrun import dry_run
from ofs_mission.sitl.dryrun_report import build_report
from ofs_mission.sitl.kinematic import fly_kinematic
from ofs_mission.survey import plan_survey


def main() -> None:
    table = Table(title="ofs sitl --engine kinematic: 5 directions, Mini 4 Pro, 80 m")
    for col in ("area km²", "sorties", "photos", "flown h", "fly s", "report s", "dry_run s", "sim s / wall s"):
        table.add_column(col, justify="right")
    for km2 in (0.1, 1.0):
        mission = plan_survey(load_area(square_area(km2)), load_camera("mini4pro"), PlanSettings(altitude_m=80.0))
        t0 = time.perf_counter()
        flights = [fly_kinematic(mission, i) for i in range(len(mission.sorties))]
        t1 = time.perf_counter()
        build_report(mission, flights, "kinematic")
        t2 = time.perf_counter()
        with tempfile.TemporaryDirectory() as out:
            dry_run(mission, list(range(len(mission.sorties))), out)
        t3 = time.perf_counter()
        flown = sum(f.duration_s for f in flights)
        table.add_row(f"{km2:g}", str(len(mission.sorties)), str(mission.summary.image_count), f"{flown / 3600:.2f}",
                      f"{t1 - t0:.2f}", f"{t2 - t1:.2f}", f"{t3 - t2:.2f}", f"{flown / (t1 - t0):,.0f}")
    Console().print(table)


if __name__ == "__main__":
    main()
