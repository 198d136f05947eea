"""Realised overlap measured on ground footprint polygons, independently of the planner's spacing rule.

Each photo's footprint polygon (``compute_footprint`` at the pose it was taken from) is cut by a line
through its optical-axis ground point: along the track for front overlap, across it for side overlap.
The overlap is the signed share of the photo's cut that the neighbour's cut also covers,
``(min(hi) − max(lo)) / (hi − lo)``, negative for a gap. The neighbour is the next photo of the strip
(front) or the union of the neighbouring flight line's footprints (side). On flat ground at nadir this is
``1 − gap / extent`` exactly; an oblique trapezoid's cut through the optical axis is at least as long as the
planner's inscribed spacing rectangle, so a plan flown exactly realises at least the request.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import shapely
from shapely.geometry import Polygon
from shapely.geometry.base import BaseGeometry


@dataclass(frozen=True)
class GroundShot:
    """One photo on the ground: its footprint polygon and optical-axis point (local metres)."""

    polygon: Polygon
    centre: np.ndarray


def cut_intervals(geoms, throughs: np.ndarray, direction: np.ndarray) -> np.ndarray:  # type: ignore[no-untyped-def]
    """(N, 2) (lo, hi) positions along ``direction`` (from each ``throughs`` point) where the line through it
    meets the matching geometry (one geometry, or N); the geometry's shadow on that line where they do not meet."""
    throughs = np.atleast_2d(np.asarray(throughs, dtype=float))
    geoms = np.broadcast_to(np.asarray(geoms, dtype=object), (len(throughs),))
    coords, owner = shapely.get_coordinates(geoms, return_index=True)
    rel = coords - throughs[owner]
    reach = np.zeros(len(throughs))
    np.maximum.at(reach, owner, np.abs(rel).max(axis=1))
    reach = 2.0 * reach + 1.0
    ends = np.stack([throughs - reach[:, None] * direction, throughs + reach[:, None] * direction], axis=1)
    cut_coords, cut_owner = shapely.get_coordinates(shapely.intersection(shapely.linestrings(ends), geoms),
                                                    return_index=True)
    out = np.column_stack([np.full(len(throughs), np.inf), np.full(len(throughs), -np.inf)])
    t = (cut_coords - throughs[cut_owner]) @ direction
    np.minimum.at(out[:, 0], cut_owner, t)
    np.maximum.at(out[:, 1], cut_owner, t)
    missed = ~np.isfinite(out[:, 0])
    if missed.any():
        shadow = np.column_stack([np.full(len(throughs), np.inf), np.full(len(throughs), -np.inf)])
        np.minimum.at(shadow[:, 0], owner, rel @ direction)
        np.maximum.at(shadow[:, 1], owner, rel @ direction)
        out[missed] = shadow[missed]
    return out


def cut_interval(geom: BaseGeometry, through: np.ndarray, direction: np.ndarray) -> tuple[float, float]:
    """``cut_intervals`` for one geometry and one point."""
    lo, hi = cut_intervals(geom, np.asarray(through, dtype=float)[None, :], direction)[0]
    return float(lo), float(hi)


def signed_overlaps(own: np.ndarray, other: np.ndarray) -> np.ndarray:
    """Share of each ``own`` interval that ``other`` covers; negative: the gap over ``own``'s length."""
    return (np.minimum(own[:, 1], other[:, 1]) - np.maximum(own[:, 0], other[:, 0])) / (own[:, 1] - own[:, 0])


def front_overlaps(shots: list[GroundShot], along: np.ndarray) -> list[float]:
    """Front overlap of each consecutive pair ``shots[k]`` → ``shots[k + 1]`` on the along-track cut through
    the first photo's optical-axis point."""
    if len(shots) < 2:
        return []
    centres = np.array([s.centre for s in shots[:-1]])
    own = cut_intervals([s.polygon for s in shots[:-1]], centres, along)
    nxt = cut_intervals([s.polygon for s in shots[1:]], centres, along)
    return [float(v) for v in signed_overlaps(own, nxt)]


def side_overlaps(line: list[GroundShot], neighbour: list[GroundShot], along: np.ndarray,
                  across: np.ndarray) -> list[float]:
    """Side overlap of each photo of ``line`` with the neighbouring line's swath (the union of its
    footprints), for the photos whose axis point lies within the neighbour's along-track extent."""
    if not line or not neighbour:
        return []
    reach = np.array([s.centre @ along for s in neighbour])
    mine = [s for s in line if reach.min() - 1e-6 <= s.centre @ along <= reach.max() + 1e-6]
    if not mine:
        return []
    swath = shapely.union_all([s.polygon for s in neighbour])
    centres = np.array([s.centre for s in mine])
    own = cut_intervals([s.polygon for s in mine], centres, across)
    return [float(v) for v in signed_overlaps(own, cut_intervals(swath, centres, across))]
