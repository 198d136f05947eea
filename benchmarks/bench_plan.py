"""Planning speed for 0.1, 1 and 25 km² (5 directions, Mini 4 Pro, 80 m): photos, seconds, photos/s.

Run: .venv/bin/python benchmarks/bench_plan.py   (target: 1 km² in ≤ 0.5 s, cost linear in photo count)
"""

from __future__ import annotations

import math
import time

from rich.console import Console
from rich.table import Table

from ofs_mission.geo.area import load_area
from ofs_mission.geo.camera import load_camera
from ofs_mission.geo.frame import LocalFrame
from ofs_mission.settings import PlanSettings
from ofs_mission.survey import plan_survey


def square_area(km2: float) -> dict:
    """A square of ``km2`` around Zurich, as GeoJSON."""
    half = math.sqrt(km2) * 1000 / 2
    frame = LocalFrame(origin_lat_deg=47.37, origin_lon_deg=8.54)
    ring = [list(frame.to_wgs84(x, y)) for x, y in ((-half, -half), (half, -half), (half, half), (-half, half))]
    return {"type": "Polygon", "coordinates": [ring + [ring[0]]]}


def main() -> None:
    camera = load_camera("mini4pro")
    settings = PlanSettings(altitude_m=80.0)
    table = Table(title="ofs plan: 5 directions, Mini 4 Pro, 80 m")
    for col in ("area km²", "photos", "legs", "sorties", "seconds", "photos/s", "µs/photo"):
        table.add_column(col, justify="right")
    rows = []
    for km2 in (0.1, 1.0, 25.0):
        area = load_area(square_area(km2), max_area_km2=30.0)
        best = math.inf
        for _ in range(3 if km2 < 10 else 1):
            t0 = time.perf_counter()
            mission = plan_survey(area, camera, settings)
            best = min(best, time.perf_counter() - t0)
        n = mission.summary.image_count
        rows.append((km2, n, best))
        table.add_row(f"{km2:g}", str(n), str(len(mission.legs)), str(mission.summary.sortie_count),
                      f"{best:.3f}", f"{n / best:,.0f}", f"{1e6 * best / n:.1f}")
    Console().print(table)
    (_, n1, t1), (_, n25, t25) = rows[1], rows[2]
    print(f"cost per photo, 25 km² vs 1 km²: {(t25 / n25) / (t1 / n1):.2f}× (1.0 = linear)")


if __name__ == "__main__":
    main()
