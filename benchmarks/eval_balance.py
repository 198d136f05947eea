"""Sortie balancing, before (greedy) vs after: per sortie photos, minutes and battery share, on the bundled
examples, a 0.5 km² L-shape and a 1 km² square (Mini 4 Pro defaults, 5 directions where noted).

Run: .venv/bin/python benchmarks/eval_balance.py
"""

from __future__ import annotations

import json
import time
from functools import partial
from pathlib import Path

from rich.console import Console
from rich.table import Table

from ofs_mission import sorties as sorties_mod
from ofs_mission import survey as survey_mod
from ofs_mission.geo.area import load_area
from ofs_mission.geo.camera import load_camera
from ofs_mission.geo.frame import LocalFrame
from ofs_mission.settings import PlanSettings

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
L_HALF_KM2_M = [(0, 0), (1000, 0), (1000, 300), (300, 300), (300, 1000), (0, 1000)]  # 0.3 + 0.21 = 0.51 km²


def _ring(points_m: list[tuple[float, float]]) -> dict:
    frame = LocalFrame(origin_lat_deg=47.37, origin_lon_deg=8.54)
    ring = [list(frame.to_wgs84(x, y)) for x, y in points_m]
    return {"type": "Polygon", "coordinates": [ring + [ring[0]]]}


def cases() -> list[tuple[str, dict, PlanSettings]]:
    out = [(p.stem, json.loads(p.read_text()), PlanSettings()) for p in sorted(EXAMPLES.glob("*.geojson"))]
    out.append(("L-shape 0.5 km² nadir", _ring(L_HALF_KM2_M), PlanSettings(directions=("nadir",))))
    out.append(("L-shape 0.5 km²", _ring(L_HALF_KM2_M), PlanSettings()))
    out.append(("square 1 km² nadir", _ring([(0, 0), (1000, 0), (1000, 1000), (0, 1000)]),
                PlanSettings(directions=("nadir",))))
    return out


def plan(area: dict, settings: PlanSettings, balance: bool):  # type: ignore[no-untyped-def]
    original = survey_mod.pack_sorties
    survey_mod.pack_sorties = partial(sorties_mod.pack_sorties, balance=balance)
    try:
        t = time.perf_counter()
        mission = survey_mod.plan_survey(load_area(area), load_camera("mini4pro"), settings)
        return mission, time.perf_counter() - t
    finally:
        survey_mod.pack_sorties = original


def _row(mission) -> str:  # type: ignore[no-untyped-def]
    return "  ".join(f"{s.image_count}p/{s.flight_time_s / 60:.1f}m/{s.battery_fraction:.0%}" for s in mission.sorties)


def main() -> None:
    table = Table(title="sorties: photos / minutes / battery share (greedy → balanced)")
    for col in ("case", "sorties", "greedy", "balanced", "longest", "shortest", "plan time"):
        table.add_column(col)
    for name, area, settings in cases():
        before, t0 = plan(area, settings, balance=False)
        after, t1 = plan(area, settings, balance=True)
        fb = [s.battery_fraction for s in before.sorties]
        fa = [s.battery_fraction for s in after.sorties]
        table.add_row(name, f"{len(before.sorties)} → {len(after.sorties)}", _row(before), _row(after),
                      f"{max(fb):.0%} → {max(fa):.0%}", f"{min(fb):.0%} → {min(fa):.0%}",
                      f"{t0:.2f} → {t1:.2f} s ({t1 / t0:.1f}×)")
    Console(width=220).print(table)


if __name__ == "__main__":
    main()
