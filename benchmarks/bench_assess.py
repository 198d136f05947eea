"""Between batteries: from the last uploaded frame to a reacquisition mission ready for download.

Targets (issue 15, 2 cores, 640×480 uploads): ≤ 90 s for 150 images, ≤ 5 min for 400, with the cost per
image and the split by stage (geometry, quality prediction, targets, reacquisition planning, outputs).
Anchor: the paper's ≈ 5 min for 1,115 images on an RTX 4090 (geometry 304 s). Each size runs
``run_assessment`` (what ``ofs assess`` and the service's quality job run) in a fresh process on the seeded
200×200 m block surveys of ``geometry_data.py`` (nadir + 4 obliques at 60 m, central 40 m / 130 m squares).
The machine is shared: CPU seconds (process + children) are quoted next to wall seconds.

    nice -n 10 .venv/bin/python benchmarks/bench_assess.py [--areas 40,130] [--model PATH]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

from rich.console import Console
from rich.table import Table

sys.path.insert(0, str(Path(__file__).resolve().parent))
TARGETS_S = {150: 90.0, 400: 300.0}
RUN = r"""
import json, resource, sys, time
from pathlib import Path
from ofs_mission.assess.options import AssessOptions
from ofs_mission.assess.pipeline import run_assessment
t = time.perf_counter()
opts = AssessOptions(model_path=Path(sys.argv[4]) if sys.argv[4] != "-" else None)
doc = run_assessment(sys.argv[1], sys.argv[2], sys.argv[3], opts, force=True).doc
u, c = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
print(json.dumps({"wall_s": time.perf_counter() - t, "cpu_s": u.ru_utime + u.ru_stime + c.ru_utime + c.ru_stime,
                  "peak_mb": u.ru_maxrss / 1024, "doc": doc}))
"""


def mission_file(scene_dir: Path, area_m: float, path: Path) -> Path:
    """The survey mission ``geometry_data.survey`` rendered (same central square, same settings)."""
    from geometry_data import central_survey

    from ofs_mission.mission import save_mission
    from ofs_mission.sitl.scene.io import load_scene

    save_mission(central_survey(load_scene(scene_dir), area_m), path)
    return path


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--areas", default="40,130", help="central planning squares [m] (~150 and ~400 images)")
    ap.add_argument("--seed", type=int, default=3)
    ap.add_argument("--model", default=None, help="Quality model (default: the bundled one)")
    args = ap.parse_args()
    from geometry_data import CACHE, survey

    model = args.model
    rows = []
    for area in [float(a) for a in args.areas.split(",")]:
        scene, cap = survey(args.seed, "block", 200.0, area, 640)
        mission = mission_file(scene, area, CACHE / f"mission-a{area:g}.json")
        out = CACHE / "assess-out" / cap.name
        run = subprocess.run([sys.executable, "-c", RUN, str(cap), str(mission), str(out), model or "-"],
                             capture_output=True, text=True)
        if run.returncode != 0:
            raise SystemExit(run.stderr[-3000:])
        rows.append(json.loads(run.stdout.strip().splitlines()[-1]))
        print(json.dumps({k: v for k, v in rows[-1].items() if k != "doc"} | {"stages": rows[-1]["doc"]["timings_s"],
                                                                            "cpu": rows[-1]["doc"]["cpu_s"]}))
    _table(rows, model)


def _table(rows: list[dict], model: str | None) -> None:
    load = os.getloadavg()
    table = Table(title=f"ofs assess, last frame → reacquisition mission, 640×480 (model: "
                        f"{model or 'bundled'}; load average {load[0]:.1f} / {load[2]:.1f} on "
                        f"{os.cpu_count()} cores)")
    stages = ("geometry", "quality", "targets", "reacquisition", "outputs")
    for col in ("images", "registered", "wall s", "CPU s", *(f"{s} s" for s in stages), "wall s / image",
                "CPU s / image", "target s", "peak MB"):
        table.add_column(col, justify="right")
    for r in rows:
        d = r["doc"]
        n = d["counts"]["frames_arrived"]
        target = next((t for k, t in TARGETS_S.items() if n <= 1.2 * k), None)
        table.add_row(str(n), str(d["counts"]["images_registered"]), f"{r['wall_s']:.0f}", f"{r['cpu_s']:.0f}",
                      *(f"{d['timings_s'][s]:.0f} ({d['cpu_s'][s]:.0f})" for s in stages),
                      f"{r['wall_s'] / n:.2f}", f"{r['cpu_s'] / n:.2f}", "–" if target is None else f"{target:.0f}",
                      f"{r['peak_mb']:.0f}")
    Console(width=200).print(table)
    print("stage cells: wall s (CPU s of this process; geometry runs its chunks in-process)")


if __name__ == "__main__":
    main()
