"""The flight path of one sortie as an ordered list of points, shared by every adapter.

A sortie is: take off at home, then for each leg its approach detour (transit, no photos), the leg's
entry and exit (capturing in between), then the return detour and home. Adapters turn this list into
DJI actions, WPML placemarks or MAVLink items, so they all fly the same path.
"""

from __future__ import annotations

from dataclasses import dataclass

from ofs_mission.errors import MissionFormatError
from ofs_mission.mission import Leg, Mission, Waypoint

ROLES = ("approach", "entry", "exit", "return")


@dataclass(frozen=True, kw_only=True)
class RoutePoint:
    """One point of a sortie's path; ``leg`` is set on a leg's entry and exit only."""

    waypoint: Waypoint
    role: str  # "approach" | "entry" | "exit" | "return"
    leg: Leg | None = None


def transit_speed_m_s(mission: Mission) -> float:
    """Speed between legs: the settings' transit speed capped by the airframe (as the planner assumes)."""
    wanted = mission.settings.transit_speed_m_s or mission.camera.max_speed_m_s
    return min(wanted, mission.camera.max_speed_m_s)


def sortie_route(mission: Mission, sortie: int) -> list[RoutePoint]:
    """The ordered points of sortie ``sortie`` (0-based), without take-off and landing."""
    legs = _sortie_legs(mission, sortie)
    s = mission.sorties[sortie]
    points: list[RoutePoint] = []
    for k, leg in enumerate(legs):
        approach = s.approach_paths[k] if k < len(s.approach_paths) else ()
        points += [RoutePoint(waypoint=w, role="approach") for w in approach]
        points.append(RoutePoint(waypoint=leg.waypoints[0], role="entry", leg=leg))
        points.append(RoutePoint(waypoint=leg.waypoints[-1], role="exit", leg=leg))
    points += [RoutePoint(waypoint=w, role="return") for w in s.return_path]
    return points


def sortie_indices(mission: Mission, sortie: int | None) -> list[int]:
    """``[sortie]`` (checked) or every sortie of the mission when ``sortie`` is None."""
    if sortie is None:
        return list(range(len(mission.sorties)))
    _sortie_legs(mission, sortie)
    return [sortie]


def _sortie_legs(mission: Mission, sortie: int) -> list[Leg]:
    """``mission.sortie_legs`` that also refuses a negative number (a list index would take it)."""
    if sortie < 0:
        raise MissionFormatError(f"sortie numbers start at 0, got {sortie}")
    return mission.sortie_legs(sortie)  # raises MissionFormatError for a sortie that does not exist
