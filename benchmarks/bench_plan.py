"""Planning speed for 0.1, 1 and 25 km² (5 directions, Mini 4 Pro, 80 m): photos, seconds, photos/s;
then cost against vertex count: a 0.84 km² L-shaped block whose 6 edges are drawn with 2k, 20k and 200k
vertices (each off the straight edge by ±1 mm), checked to plan the same strips as the 6-vertex block.

Run: .venv/bin/python benchmarks/bench_plan.py [--vertices-only]
(targets: 1 km² in ≤ 0.5 s, cost linear in photo count; 200k vertices in ≤ 3 s)
"""

from __future__ import annotations

import math
import sys
import time

import numpy as np
from rich.console import Console
from rich.table import Table
from shapely.geometry import Polygon

from ofs_mission.geo.area import load_area
from ofs_mission.geo.camera import load_camera
from ofs_mission.geo.frame import LocalFrame
from ofs_mission.settings import PlanLimits, PlanSettings
from ofs_mission.survey import plan_survey


def square_area(km2: float) -> dict:
    """A square of ``km2`` around Zurich, as GeoJSON."""
    half = math.sqrt(km2) * 1000 / 2
    frame = LocalFrame(origin_lat_deg=47.37, origin_lon_deg=8.54)
    ring = [list(frame.to_wgs84(x, y)) for x, y in ((-half, -half), (half, -half), (half, half), (-half, half))]
    return {"type": "Polygon", "coordinates": [ring + [ring[0]]]}


L_BLOCK_M = np.array([(-500, -500), (500, -500), (500, 100), (100, 100), (100, 500), (-500, 500)], float)


def l_block(vertices: int | None = None, jitter_m: float = 0.001) -> dict:
    """The L-shaped block as GeoJSON: its 6 corners, or ``vertices`` points along its edges, ±``jitter_m`` off them."""
    frame = LocalFrame(origin_lat_deg=47.37, origin_lon_deg=8.54)
    ring = L_BLOCK_M
    if vertices:
        ring = np.asarray(Polygon(L_BLOCK_M).exterior.segmentize(Polygon(L_BLOCK_M).length / vertices).coords)[:-1]
        corner = (ring[:, None, :] == L_BLOCK_M[None]).all(axis=2).any(axis=1)
        edge = np.roll(ring, -1, axis=0) - ring
        normal = np.column_stack([-edge[:, 1], edge[:, 0]]) / np.linalg.norm(edge, axis=1)[:, None]
        sign = np.where(np.arange(len(ring)) % 2 == 0, 1.0, -1.0)
        ring = ring + np.where(corner[:, None], 0.0, jitter_m * sign[:, None] * normal)
    coords = frame.to_wgs84_array(ring).tolist()
    return {"type": "Polygon", "coordinates": [coords + [coords[0]]]}


def leg_ends(mission) -> np.ndarray:  # type: ignore[no-untyped-def]
    """Every leg's start and end, WGS84 degrees, in flight order."""
    return np.array([[w.lat_deg, w.lon_deg] for leg in mission.legs for w in (leg.waypoints[0], leg.waypoints[-1])])


def vertex_table(camera, settings) -> None:  # type: ignore[no-untyped-def]
    """Plan time against vertex count, and the largest strip-end difference to the simplified polygon."""
    table = Table(title="ofs plan: 0.84 km² L block, 5 directions — cost against vertex count")
    for col in ("vertices", "seconds", "× 6-vertex s", "legs", "photos", "legs (6 vertices)", "max end Δ m"):
        table.add_column(col, justify="right")
    t0 = time.perf_counter()
    ref = plan_survey(load_area(l_block()), camera, settings)
    base = time.perf_counter() - t0
    table.add_row("6", f"{base:.2f}", "1.0", str(len(ref.legs)), str(ref.summary.image_count), str(len(ref.legs)), "0")
    for n in (2_000, 20_000, 200_000):
        t0 = time.perf_counter()
        mission = plan_survey(load_area(l_block(n)), camera, settings)
        secs = time.perf_counter() - t0
        a, b = leg_ends(mission), leg_ends(ref)
        delta = float(np.max(np.abs(a - b)) * 111_320.0) if a.shape == b.shape else math.inf
        table.add_row(f"{n:,}", f"{secs:.2f}", f"{secs / base:.1f}", str(len(mission.legs)),
                      str(mission.summary.image_count), str(len(ref.legs)), f"{delta:.4f}")
    Console().print(table)


def main() -> None:
    camera = load_camera("mini4pro")
    settings = PlanSettings(altitude_m=80.0)
    if "--vertices-only" in sys.argv:
        vertex_table(camera, settings)
        return
    table = Table(title="ofs plan: 5 directions, Mini 4 Pro, 80 m")
    for col in ("area km²", "photos", "legs", "sorties", "seconds", "photos/s", "µs/photo"):
        table.add_column(col, justify="right")
    rows = []
    for km2 in (0.1, 1.0, 25.0):
        area = load_area(square_area(km2), max_area_km2=30.0)
        best = math.inf
        for _ in range(3 if km2 < 10 else 1):
            t0 = time.perf_counter()
            mission = plan_survey(area, camera, settings, limits=PlanLimits(max_photos=10**6, max_sorties=10**4))
            best = min(best, time.perf_counter() - t0)
        n = mission.summary.image_count
        rows.append((km2, n, best))
        table.add_row(f"{km2:g}", str(n), str(len(mission.legs)), str(mission.summary.sortie_count),
                      f"{best:.3f}", f"{n / best:,.0f}", f"{1e6 * best / n:.1f}")
    Console().print(table)
    (_, n1, t1), (_, n25, t25) = rows[1], rows[2]
    print(f"cost per photo, 25 km² vs 1 km²: {(t25 / n25) / (t1 / n1):.2f}× (1.0 = linear)")
    vertex_table(camera, settings)


if __name__ == "__main__":
    main()
