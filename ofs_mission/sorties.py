"""Battery split: pack legs, in flight order, into sorties that fit the usable flight time.

Each sortie takes off at home, flies its legs (detouring around no-fly zones), and returns home; it
records where the next one resumes, which is what makes "assess between battery swaps" possible.
A leg too long for one battery is split between two photos.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field, replace

import numpy as np

from ofs_mission.errors import PlanningError
from ofs_mission.flight_time import GIMBAL_SETTLE_S, FlightModel, polyline_length_m
from ofs_mission.geo.routing import NoFlyRouter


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


@dataclass
class _Packer:
    home_xy: np.ndarray
    altitude_m: float
    model: FlightModel
    router: NoFlyRouter
    budget_s: float

    def leg_cost(self, pos: np.ndarray, heading: float | None, pitch: float | None, leg: LegPlan):
        """(time, length, detour) to reach ``leg`` from ``pos`` and fly it."""
        detour = self.router.route(pos, leg.start_xy)
        path = [pos, *detour, leg.start_xy]
        t = self.model.path_time_s(path, self.model.transit_speed_m_s)
        t += self.model.turn_time_s(heading, leg.heading_deg) if heading is not None else 0.0
        t += GIMBAL_SETTLE_S if pitch is not None and pitch != leg.gimbal_pitch_deg else 0.0
        t += self.model.segment_time_s(leg.length_m, leg.speed_m_s)
        return t, polyline_length_m(path) + leg.length_m, detour

    def return_cost(self, pos: np.ndarray):
        detour = self.router.route(pos, self.home_xy)
        path = [pos, *detour, self.home_xy]
        t = self.model.path_time_s(path, self.model.transit_speed_m_s) + self.model.descent_time_s(self.altitude_m)
        return t, polyline_length_m(path), detour

    def alone_fits(self, leg: LegPlan) -> bool:
        t, _, _ = self.leg_cost(self.home_xy, None, None, leg)
        rt, _, _ = self.return_cost(leg.end_xy)
        return self.model.climb_time_s(self.altitude_m) + t + rt <= self.budget_s


def pack_sorties(
    legs: list[LegPlan], home_xy: np.ndarray, altitude_m: float, model: FlightModel,
    router: NoFlyRouter, budget_s: float,
) -> list[SortiePlan]:
    """Greedy, order-preserving split of ``legs`` into sorties of at most ``budget_s`` seconds."""
    packer = _Packer(home_xy, altitude_m, model, router, budget_s)
    queue, sorties = deque(legs), []
    cur, t_acc, len_acc = SortiePlan(), 0.0, 0.0
    while queue:
        leg = queue.popleft()
        if not cur.legs and not packer.alone_fits(leg):
            queue.extendleft(reversed(_split(leg)))
            continue
        pos = cur.legs[-1].end_xy if cur.legs else home_xy
        heading = cur.legs[-1].heading_deg if cur.legs else None
        pitch = cur.legs[-1].gimbal_pitch_deg if cur.legs else None
        t, length, detour = packer.leg_cost(pos, heading, pitch, leg)
        base = t_acc if cur.legs else model.climb_time_s(altitude_m)
        rt, rlen, _ = packer.return_cost(leg.end_xy)
        if cur.legs and base + t + rt > budget_s:
            sorties.append(_close(cur, packer, t_acc, len_acc))
            cur, t_acc, len_acc = SortiePlan(), 0.0, 0.0
            queue.appendleft(leg)
            continue
        cur.legs.append(leg)
        cur.approaches.append(detour)
        t_acc, len_acc = base + t, len_acc + length
    if cur.legs:
        sorties.append(_close(cur, packer, t_acc, len_acc))
    return sorties


def _close(cur: SortiePlan, packer: _Packer, t_acc: float, len_acc: float) -> SortiePlan:
    rt, rlen, detour = packer.return_cost(cur.legs[-1].end_xy)
    cur.return_path = detour
    cur.flight_time_s = t_acc + rt
    cur.path_length_m = len_acc + rlen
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
