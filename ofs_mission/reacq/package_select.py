"""Packages, feasibility and the greedy ``A* = argmax_{A∈F(H)} Σ_p w_p g_p(A|H) / n(A)`` loop.

A package is a contiguous row range of one family. With rows already selected in that family, it
also brings the intermediate rows that keep the scan continuous (the hull of old and new rows), and
``n(A)`` counts every image it adds. Feasibility (image count, estimated path length, estimated
flight time, heights) is checked for the best package only; an infeasible one is skipped until its
family's gain changes, and recorded with the limit it breaks.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field

import numpy as np

from ofs_mission.flight_time import GIMBAL_SETTLE_S, FlightModel
from ofs_mission.reacq.candidates import Family, Row
from ofs_mission.reacq.config import ReacqLimits

MIN_RATIO = 1e-6


def effective_rows(lo: int, hi: int, selected: set[int]) -> list[int]:
    """Rows a package [lo, hi] adds: the hull of it and the selected rows, minus those selected."""
    a = min([lo, *selected])
    b = max([hi, *selected])
    return [r for r in range(a, b + 1) if r not in selected]


def family_packages(fam: Family) -> list[tuple[int, int]]:
    """All contiguous row ranges (lo, hi) of a family."""
    n = len(fam.rows)
    return [(lo, hi) for lo in range(n) for hi in range(lo, n)]


@dataclass
class Selection:
    """Accepted rows (per family), the estimated tour through them, and what was accepted when."""

    home_xy: np.ndarray
    model: FlightModel
    battery_s: float = math.inf  # usable flight time of one battery (sortie)
    rows: dict[int, set[int]] = field(default_factory=dict)
    tour: list[tuple[Row, bool]] = field(default_factory=list)  # (row, flown end → start)
    images: int = 0
    log: list[dict] = field(default_factory=list)
    rejected: list[dict] = field(default_factory=list)  # best packages the feasibility check refused, and why

    def selected(self, family: int) -> set[int]:
        """Rows already selected in ``family``."""
        return self.rows.setdefault(family, set())

    def add(self, rows: list[Row], tour: list[tuple[Row, bool]]) -> None:
        """Record accepted rows and the tour that includes them."""
        for r in rows:
            self.selected(r.family).add(r.row)
        self.images += sum(r.n_images for r in rows)
        self.tour = tour

    def all_rows(self) -> list[Row]:
        """Selected rows in estimated tour order."""
        return [r for r, _ in self.tour]


def _tour_points(tour: list[tuple[Row, bool]]) -> tuple[np.ndarray, np.ndarray]:
    """(n, 3) start and end points of the tour's rows in flown direction."""
    if not tour:
        return np.zeros((0, 3)), np.zeros((0, 3))
    se = np.vstack([r.ends6 for r, _ in tour])
    rev = np.array([rv for _, rv in tour])[:, None]
    return np.where(rev, se[:, 3:], se[:, :3]), np.where(rev, se[:, :3], se[:, 3:])


def insert_rows(tour: list[tuple[Row, bool]], rows: list[Row], home_xy: np.ndarray) -> list[tuple[Row, bool]]:
    """Cheapest insertion of each row (either direction) into a home → … → home tour."""
    home = np.array([[*home_xy, 0.0]])
    out = list(tour)
    for row in rows:
        starts, ends = _tour_points(out)
        prev_end = np.vstack([home, ends])  # end of the element before each slot (home first)
        next_start = np.vstack([starts, home])  # start of the element after each slot (home last)
        base = np.linalg.norm(next_start - prev_end, axis=1)
        options = []
        for rev in (False, True):
            s, e = row.ends_3d(rev)
            cost = np.linalg.norm(prev_end - s, axis=1) + np.linalg.norm(next_start - e, axis=1) - base
            k = int(np.argmin(cost))
            options.append((float(cost[k]), k, rev))
        _, slot, rev = min(options)
        out.insert(slot, (row, rev))
    return out


def _segment_times(model: FlightModel, dist: np.ndarray, speed: np.ndarray) -> np.ndarray:
    """Vectorised ``FlightModel.segment_time_s`` (start and end at rest)."""
    a = model.accel_m_s2
    cruise = dist / speed + speed / a
    short = 2.0 * np.sqrt(np.maximum(dist, 0.0) / a)
    return np.where(dist <= 0, 0.0, np.where(dist >= speed * speed / a, cruise, short))


def tour_cost(tour: list[tuple[Row, bool]], home_xy: np.ndarray, model: FlightModel,
              battery_s: float = math.inf) -> tuple[float, float]:
    """(path length m, flight time s) of home → rows → home, straight 3-D transits, stops at every vertex.

    When the time exceeds one battery, each extra sortie adds a return to home and back from the
    farthest strip end, and a landing and take-off (a conservative estimate of ``pack_sorties``).
    """
    if not tour:
        return 0.0, 0.0
    home = np.array([[*home_xy, 0.0]])
    starts, ends = _tour_points(tour)
    hops = np.linalg.norm(np.vstack([starts, home]) - np.vstack([home, ends]), axis=1)
    lengths = np.linalg.norm(ends - starts, axis=1)
    speeds = np.array([r.speed_m_s for r, _ in tour])
    heading = np.array([r.heading_deg for r, _ in tour])
    pitch = np.array([r.pitch_deg for r, _ in tour])
    time = _segment_times(model, hops, np.full(len(hops), model.transit_speed_m_s)).sum()
    time += _segment_times(model, lengths, speeds).sum()
    turn = np.abs((np.diff(heading) + 180.0) % 360.0 - 180.0)
    time += turn.sum() / model.yaw_rate_deg_s + GIMBAL_SETTLE_S * np.count_nonzero(np.diff(pitch))
    top = float(starts[:, 2].max())
    cycle = model.climb_time_s(top) + model.descent_time_s(top)
    path = float(hops.sum() + lengths.sum())
    time += cycle
    extra = math.ceil(time / battery_s) - 1 if math.isfinite(battery_s) else 0
    if extra > 0:
        far = float(np.linalg.norm(ends - home, axis=1).max())
        path += extra * 2.0 * far
        time += extra * (2.0 * float(_segment_times(model, np.array([far]), np.array([model.transit_speed_m_s]))[0])
                         + cycle)
    return path, float(time)


def height_detail(rows: list[Row], limits: ReacqLimits) -> str:
    """Why a package breaks the height limits, in words."""
    lo, hi = min(r.alt_m for r in rows), max(r.alt_m for r in rows)
    return (f"strips at {lo:.1f}–{hi:.1f} m above home, limits {limits.min_height_m:.1f}–"
            f"{limits.max_height_m:.1f} m")


def check_feasible(rows: list[Row], sel: Selection, limits: ReacqLimits) -> tuple[str | None, list]:
    """(None, new tour) when adding ``rows`` stays inside the limits, else (the violated limit, [])."""
    if sel.images + sum(r.n_images for r in rows) > limits.max_images:
        return "max_images", []
    if any(not (limits.min_height_m - 1e-6 <= r.alt_m <= limits.max_height_m + 1e-6) for r in rows):
        return "height", []
    tour = insert_rows(sel.tour, rows, sel.home_xy)
    path, time = tour_cost(tour, sel.home_xy, sel.model, sel.battery_s)
    if path > limits.max_path_m:
        return "max_path_m", []
    if time > limits.max_time_s:
        return "max_time_s", []
    return None, tour


@dataclass(frozen=True)
class Candidate:
    """One package: family ``family`` rows [lo, hi], in capture task ``task``."""

    task: int
    family: int
    lo: int
    hi: int


def greedy_select(candidates: list[Candidate], families: list[Family], sel: Selection, limits: ReacqLimits,
                  gain: Callable[[Candidate, list[int]], float],
                  accept: Callable[[Candidate, list[int]], Iterable[int] | None],
                  stage: str, max_steps: int = 100000) -> int:
    """Accept feasible packages by best gain per added image until no gain is left; returns the count.

    ``accept`` returns the families whose gains the accepted package changed (None: all of them);
    only their packages are re-scored. Refused packages are recorded in ``sel.rejected`` with the reason.
    """
    by_family: dict[int, list[int]] = {}
    for i, c in enumerate(candidates):
        by_family.setdefault(c.family, []).append(i)
    ratio = np.full(len(candidates), -np.inf)
    dirty, accepted = set(by_family), 0
    for _ in range(max_steps):
        for f in dirty:
            for i in by_family.get(f, []):
                c = candidates[i]
                eff = effective_rows(c.lo, c.hi, sel.selected(c.family))
                n = sum(families[c.family].rows[r].n_images for r in eff)
                ratio[i] = gain(c, eff) / n if eff and n else -np.inf
        dirty = set()
        best = int(np.argmax(ratio)) if len(ratio) else -1
        if best < 0 or not math.isfinite(ratio[best]) or ratio[best] <= MIN_RATIO:
            break
        c = candidates[best]
        eff = effective_rows(c.lo, c.hi, sel.selected(c.family))
        rows = [families[c.family].rows[r] for r in eff]
        reason, tour = check_feasible(rows, sel, limits)
        if reason is not None:
            if not any(r["family"] == c.family and r["rows"] == eff and r["reason"] == reason for r in sel.rejected):
                sel.rejected.append({"stage": stage, "family": c.family, "task": c.task, "rows": eff, "reason": reason,
                                     "detail": height_detail(rows, limits) if reason == "height" else ""})
            ratio[best] = -np.inf
            continue
        sel.log.append({"stage": stage, "family": c.family, "task": c.task, "rows": eff,
                        "images": sum(r.n_images for r in rows), "gain_per_image": round(float(ratio[best]), 6)})
        sel.add(rows, tour)
        changed = accept(c, eff)
        dirty = set(by_family) if changed is None else {c.family, *changed}
        accepted += 1
    return accepted
