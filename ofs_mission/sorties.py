"""Battery split: pack legs, in flight order, into sorties that fit the usable flight time.

Greedy packing finds the fewest sorties; balancing then keeps that count and shortens the longest one
(bisection on a tightened budget), so the last battery is not a stub. Each sortie takes off at home,
flies its legs (detouring around no-fly zones), and returns home; it records where the next one resumes,
which is what makes "assess between battery swaps" possible. A leg too long for one battery is split
between two photos.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field, replace

import numpy as np

from ofs_mission.errors import PlanningError
from ofs_mission.flight_time import GIMBAL_SETTLE_S, FlightModel, polyline_length_m
from ofs_mission.geo.routing import NoFlyRouter
from ofs_mission.power import PowerModel


@dataclass(frozen=True)
class LegPlan:
    """A leg in local metres, before it becomes a serialisable ``Leg``."""

    direction: str
    look_azimuth_deg: float
    gimbal_pitch_deg: float
    heading_deg: float
    speed_m_s: float
    start_xy: np.ndarray
    end_xy: np.ndarray
    photos_xy: np.ndarray

    @property
    def length_m(self) -> float:
        return float(np.linalg.norm(self.end_xy - self.start_xy))


@dataclass
class SortiePlan:
    legs: list[LegPlan] = field(default_factory=list)
    approaches: list[list[np.ndarray]] = field(default_factory=list)
    return_path: list[np.ndarray] = field(default_factory=list)
    flight_time_s: float = 0.0
    path_length_m: float = 0.0
    energy_j: float = 0.0


@dataclass(frozen=True)
class Cost:
    """Time, horizontal path length and energy of one piece of a sortie."""

    time_s: float = 0.0
    length_m: float = 0.0
    energy_j: float = 0.0

    def __add__(self, other: Cost) -> Cost:
        return Cost(self.time_s + other.time_s, self.length_m + other.length_m, self.energy_j + other.energy_j)


@dataclass
class _Packer:
    home_xy: np.ndarray
    altitude_m: float
    model: FlightModel
    router: NoFlyRouter | _CachedRouter
    budget_s: float
    power: PowerModel | None
    energy_budget_j: float

    def _path(self, points: list[np.ndarray], speed: float) -> Cost:
        t = self.model.path_time_s(points, speed)
        e = 0.0
        if self.power is not None:
            e = sum(self.power.segment_energy_j(float(np.linalg.norm(b - a)), speed, self.model.accel_m_s2)
                    for a, b in zip(points[:-1], points[1:], strict=True))
        return Cost(t, polyline_length_m(points), e)

    def _hover(self, seconds: float) -> Cost:
        return Cost(seconds, 0.0, self.power.hover_energy_j(seconds) if self.power else 0.0)

    def climb(self) -> Cost:
        t = self.model.climb_time_s(self.altitude_m)
        return Cost(t, 0.0, self.power.climb_energy_j(self.altitude_m, t) if self.power else 0.0)

    def leg_cost(self, pos: np.ndarray, heading: float | None, pitch: float | None, leg: LegPlan):
        """Cost and detour to reach ``leg`` from ``pos`` and fly it."""
        detour = self.router.route(pos, leg.start_xy)
        cost = self._path([pos, *detour, leg.start_xy], self.model.transit_speed_m_s)
        turn = self.model.turn_time_s(heading, leg.heading_deg) if heading is not None else 0.0
        turn += GIMBAL_SETTLE_S if pitch is not None and pitch != leg.gimbal_pitch_deg else 0.0
        cost = cost + self._hover(turn) + self._path([leg.start_xy, leg.end_xy], leg.speed_m_s)
        return cost, detour

    def return_cost(self, pos: np.ndarray):
        detour = self.router.route(pos, self.home_xy)
        cost = self._path([pos, *detour, self.home_xy], self.model.transit_speed_m_s)
        return cost + self._hover(self.model.descent_time_s(self.altitude_m)), detour

    def fits(self, total: Cost) -> bool:
        return total.time_s <= self.budget_s and total.energy_j <= self.energy_budget_j

    def alone_fits(self, leg: LegPlan) -> bool:
        cost, _ = self.leg_cost(self.home_xy, None, None, leg)
        back, _ = self.return_cost(leg.end_xy)
        return self.fits(self.climb() + cost + back)


def pack_sorties(
    legs: list[LegPlan], home_xy: np.ndarray, altitude_m: float, model: FlightModel,
    router: NoFlyRouter, budget_s: float, power: PowerModel | None = None, energy_budget_j: float | None = None,
    *, balance: bool = True,
) -> list[SortiePlan]:
    """Order-preserving split of ``legs`` into sorties within ``budget_s`` (and the energy budget).

    Greedy packing gives the fewest sorties; with ``balance`` that count is kept and the longest sortie is
    made as short as greedy packing under a tightened budget allows (no stub battery at the end).
    """
    packer = _Packer(home_xy, altitude_m, model, _CachedRouter(router), budget_s, power,
                     energy_budget_j if energy_budget_j is not None else float("inf"))
    greedy = _greedy(legs, packer)
    assert greedy is not None
    return _balance(legs, packer, greedy) if balance and len(greedy) > 1 else greedy


def _greedy(legs: list[LegPlan], packer: _Packer, limit: int | None = None) -> list[SortiePlan] | None:
    """Greedy packing under ``packer``'s budgets; None as soon as it needs more than ``limit`` sorties."""
    queue, sorties = deque(legs), []
    cur, acc = SortiePlan(), Cost()
    while queue:
        leg = queue.popleft()
        if not cur.legs and not packer.alone_fits(leg):
            queue.extendleft(reversed(_split(leg)))
            continue
        last = cur.legs[-1] if cur.legs else None
        cost, detour = packer.leg_cost(last.end_xy if last else packer.home_xy, last.heading_deg if last else None,
                                       last.gimbal_pitch_deg if last else None, leg)
        base = acc if cur.legs else packer.climb()
        back, _ = packer.return_cost(leg.end_xy)
        if cur.legs and not packer.fits(base + cost + back):
            sorties.append(_close(cur, packer, acc))
            if limit is not None and len(sorties) >= limit:
                return None  # the rest needs at least one more sortie
            cur, acc = SortiePlan(), Cost()
            queue.appendleft(leg)
            continue
        cur.legs.append(leg)
        cur.approaches.append(detour)
        acc = base + cost
    if cur.legs:
        sorties.append(_close(cur, packer, acc))
    return sorties


def battery_load(sorties: list[SortiePlan], budget_s: float, energy_budget_j: float = float("inf")) -> float:
    """The largest share of the time or energy budget any sortie uses."""
    return max(max(s.flight_time_s / budget_s, s.energy_j / energy_budget_j) for s in sorties)


def _balance(legs: list[LegPlan], packer: _Packer, greedy: list[SortiePlan], steps: int = 12) -> list[SortiePlan]:
    """Bisect a budget scale in (mean load, greedy's max load]: the smallest that still packs into as many sorties."""
    n, budgets = len(greedy), (packer.budget_s, packer.energy_budget_j)
    best, best_load = greedy, battery_load(greedy, *budgets)
    mean = sum(max(s.flight_time_s / budgets[0], s.energy_j / budgets[1]) for s in greedy) / n
    lo, hi = 0.9 * mean, best_load
    for _ in range(steps):
        mid = 0.5 * (lo + hi)
        tight = replace(packer, budget_s=budgets[0] * mid, energy_budget_j=budgets[1] * mid)
        try:
            plan = _greedy(legs, tight, limit=n)
        except PlanningError:  # a strip too long even split, under this tighter budget
            plan = None
        if plan is None:
            lo = mid
            continue
        hi = mid
        load = battery_load(plan, *budgets)
        if load < best_load - 1e-9:
            best, best_load = plan, load
    return best


class _CachedRouter:
    """``NoFlyRouter.route`` remembered per (start, end): balancing packs the same legs several times."""

    def __init__(self, router: NoFlyRouter) -> None:
        self.router = router
        self.memo: dict[bytes, list[np.ndarray]] = {}

    def route(self, a: np.ndarray, b: np.ndarray) -> list[np.ndarray]:
        key = np.concatenate([np.asarray(a, float), np.asarray(b, float)]).tobytes()
        if key not in self.memo:
            self.memo[key] = self.router.route(a, b)
        return self.memo[key]


def _close(cur: SortiePlan, packer: _Packer, acc: Cost) -> SortiePlan:
    back, detour = packer.return_cost(cur.legs[-1].end_xy)
    total = acc + back
    cur.return_path = detour
    cur.flight_time_s, cur.path_length_m, cur.energy_j = total.time_s, total.length_m, total.energy_j
    return cur


def _split(leg: LegPlan) -> list[LegPlan]:
    n = len(leg.photos_xy)
    if n < 2:
        raise PlanningError(
            "a single strip does not fit in one battery even alone: lower the altitude, move home closer, "
            "or reduce the reserve"
        )
    k = n // 2
    first, second = leg.photos_xy[:k], leg.photos_xy[k:]
    return [
        replace(leg, start_xy=first[0], end_xy=first[-1], photos_xy=first),
        replace(leg, start_xy=second[0], end_xy=second[-1], photos_xy=second),
    ]
