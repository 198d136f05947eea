"""Parallel survey strips for one view direction: spacing, capture points, boustrophedon order.

Strips are laid out so that the *optical-axis ground points* sweep the area grown by half a footprint
chord; for obliques the drone lines are then shifted against the look direction by the footprint
centre offset (≈ H / tan|pitch|), so facades on the area boundary are seen. Drone lines are cut out of
no-fly polygons (holes and their keep-out buffer).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import shapely
from shapely.geometry import LineString, MultiPoint, MultiPolygon, Polygon

from ofs_mission.geo.footprint import Footprint
from ofs_mission.geo.minkowski import minkowski_sum

KEEP_MARGIN_M = 1.0  # a photo is kept while its footprint comes this close to the area


@dataclass(frozen=True)
class StripLayout:
    """How one direction's strips are spaced, from its footprint and the requested overlaps.

    Spacings come from the largest track-aligned rectangle inside the footprint (the footprint itself at
    nadir), so the requested overlap holds over the whole image, not only at its centre.
    """

    grid_angle_deg: float  # azimuth of the flight lines
    strip_spacing_m: float  # (1 − side_overlap) × footprint width across track
    photo_spacing_m: float  # (1 − front_overlap) × footprint length along track
    footprint_across_m: float
    footprint_along_m: float
    rect_centre_m: np.ndarray  # centre of that rectangle relative to the drone, local x/y


@dataclass(frozen=True)
class Strip:
    """One straight flight segment with its capture points, all in local metres."""

    start_xy: np.ndarray
    end_xy: np.ndarray
    photos_xy: np.ndarray  # (N, 2) drone positions at capture, start to end


def track_axes(grid_angle_deg: float) -> tuple[np.ndarray, np.ndarray]:
    """Unit along-track (towards the azimuth) and across-track (to its right) vectors."""
    a = math.radians(grid_angle_deg)
    return np.array([math.sin(a), math.cos(a)]), np.array([math.cos(a), -math.sin(a)])


def strip_layout(fp: Footprint, grid_angle_deg: float, front_overlap: float, side_overlap: float) -> StripLayout:
    """Spacings from the footprint's largest inscribed track-aligned rectangle."""
    along, across = track_axes(grid_angle_deg)
    centre = (float(fp.centre_m @ along), float(fp.centre_m @ across))
    (a_lo, a_hi), (c_lo, c_hi) = inscribed_rectangle(fp.corners_m @ along, fp.corners_m @ across, centre)
    centre = (a_lo + a_hi) / 2 * along + (c_lo + c_hi) / 2 * across
    return StripLayout(
        grid_angle_deg=grid_angle_deg,
        strip_spacing_m=(1.0 - side_overlap) * (c_hi - c_lo),
        photo_spacing_m=(1.0 - front_overlap) * (a_hi - a_lo),
        footprint_across_m=c_hi - c_lo,
        footprint_along_m=a_hi - a_lo,
        rect_centre_m=centre,
    )


def inscribed_rectangle(a: np.ndarray, c: np.ndarray, centre: tuple[float, float], samples: int = 61):
    """Largest axis-aligned rectangle in the convex polygon (a, c) that contains ``centre`` (the optical axis).

    Along-track bounds at across position c are lo(c) convex / hi(c) concave, so a rectangle over
    [c1, c2] spans [max(lo(c1), lo(c2)), min(hi(c1), hi(c2))]: search (c1, c2) on a grid, then twice on
    a finer grid around the best pair. Keeping the optical-axis point inside stops the rectangle
    drifting into the oblique far field.
    """
    a_c, c_c = centre
    lows = np.unique(np.concatenate([np.linspace(c.min(), c_c, samples), c[c <= c_c]]))
    highs = np.unique(np.concatenate([np.linspace(c_c, c.max(), samples), c[c >= c_c]]))
    best = (c_c, c_c)
    for _ in range(3):
        best = _best_pair(a, c, a_c, lows, highs, best)
        step_lo, step_hi = np.ptp(lows) / samples, np.ptp(highs) / samples
        lows = np.clip(np.linspace(best[0] - step_lo, best[0] + step_lo, samples), c.min(), c_c)
        highs = np.clip(np.linspace(best[1] - step_hi, best[1] + step_hi, samples), c_c, c.max())
    (lo1, lo2), (hi1, hi2) = (_along_bounds(a, c, np.array(best)))
    return (float(max(lo1, lo2)), float(min(hi1, hi2))), (float(best[0]), float(best[1]))


def _best_pair(a, c, a_c, lows, highs, fallback):  # type: ignore[no-untyped-def]
    """The (c1, c2) among the candidates giving the largest rectangle that contains the along position a_c."""
    lo1, hi1 = _along_bounds(a, c, lows)
    lo2, hi2 = _along_bounds(a, c, highs)
    a_lo = np.maximum(lo1[:, None], lo2[None, :])
    a_hi = np.minimum(hi1[:, None], hi2[None, :])
    ok = (a_lo <= a_c + 1e-9) & (a_hi >= a_c - 1e-9) & (a_hi > a_lo)
    area = np.where(ok, (a_hi - a_lo) * (highs[None, :] - lows[:, None]), -1.0)
    i, j = np.unravel_index(int(np.argmax(area)), area.shape)
    return (float(lows[i]), float(highs[j])) if area[i, j] > 0 else fallback


def _along_bounds(a: np.ndarray, c: np.ndarray, grid: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """For each across value in ``grid``, the along-track extent of the convex polygon (a, c)."""
    lo, hi = np.full(len(grid), np.inf), np.full(len(grid), -np.inf)
    n = len(a)
    for k in range(n):
        a0, c0, a1, c1 = a[k], c[k], a[(k + 1) % n], c[(k + 1) % n]
        if abs(c1 - c0) < 1e-12:
            hit = np.isclose(grid, c0)
            lo[hit] = np.minimum(lo[hit], min(a0, a1))
            hi[hit] = np.maximum(hi[hit], max(a0, a1))
            continue
        t = (grid - c0) / (c1 - c0)
        ok = (t >= -1e-9) & (t <= 1 + 1e-9)
        val = a0 + np.clip(t, 0, 1) * (a1 - a0)
        lo[ok] = np.minimum(lo[ok], val[ok])
        hi[ok] = np.maximum(hi[ok], val[ok])
    return lo, hi


def auto_grid_angle(area: Polygon | MultiPolygon) -> float:
    """Line azimuth with the fewest turns: lines parallel to the hull edge of minimum width."""
    hull = np.asarray(area.convex_hull.exterior.coords)[:, :2]
    best_angle, best_width = 0.0, math.inf
    for a, b in zip(hull[:-1], hull[1:], strict=True):
        d = b - a
        if np.hypot(*d) < 1e-9:
            continue
        azimuth = math.degrees(math.atan2(d[0], d[1])) % 180.0
        _, across = track_axes(azimuth)
        proj = hull @ across
        width = float(proj.max() - proj.min())
        if width < best_width - 1e-6:
            best_angle, best_width = azimuth, width
    return round(best_angle, 6)


def coverage_region(area: Polygon | MultiPolygon, footprint: Footprint, layout: StripLayout):  # type: ignore[no-untyped-def]
    """Where the rectangle-centre ground points must sweep (relative to the drone: ``layout.rect_centre_m``).

    A ground point q is inside the spacing rectangle R of every rectangle centre in q + (c_R − R), and
    the optical axis hits q from the centre point q + (c_R − C); the region is the area's Minkowski sum
    with the hull of both, so every point gets the full overlap and is seen along the optical axis.
    """
    along, across = track_axes(layout.grid_angle_deg)
    ha, hc = layout.footprint_along_m / 2.0, layout.footprint_across_m / 2.0
    reflected = [s * ha * along + t * hc * across for s, t in ((1, 1), (1, -1), (-1, -1), (-1, 1))]
    kernel = np.array([*reflected, layout.rect_centre_m - footprint.centre_m])
    return minkowski_sum(area, np.asarray(MultiPoint(kernel).convex_hull.exterior.coords)[:-1])


def layout_strips(
    area: Polygon | MultiPolygon,
    layout: StripLayout,
    footprint: Footprint,
    no_fly: Polygon | MultiPolygon | None = None,
) -> list[list[Strip]]:
    """Strips per flight line (lines ordered across track, segments along it), not yet ordered for flight.

    The rectangle-centre lines are then moved by −c_R to where the drone flies (for obliques this
    is the outward shift of ≈ H / tan|pitch| against the look direction).
    """
    region = coverage_region(area, footprint, layout)
    centre_offset_xy = layout.rect_centre_m
    along, across = track_axes(layout.grid_angle_deg)
    pts = np.asarray(shapely.get_coordinates(region))
    c = pts @ across
    a = pts @ along
    n_lines = max(1, math.ceil((c.max() - c.min()) / layout.strip_spacing_m) + 1)
    c_mid = (c.max() + c.min()) / 2.0
    offsets = c_mid + (np.arange(n_lines) - (n_lines - 1) / 2.0) * layout.strip_spacing_m
    a0, a1 = a.min() - 1.0, a.max() + 1.0
    lines = []
    for off in offsets:
        ground = LineString([a0 * along + off * across, a1 * along + off * across]).intersection(region)
        segments = [s for s in _line_parts(ground) if s.length > 1e-6]
        strips = []
        for seg in segments:
            drone = shapely.transform(seg, lambda xy: xy - centre_offset_xy)
            pieces = _line_parts(drone.difference(no_fly)) if no_fly is not None else [drone]
            placed = [_strip_with_photos(p, along, layout.photo_spacing_m, no_fly) for p in pieces if p.length > 1e-6]
            strips += [s for s in (_trim_to_area(s, footprint, area) for s in placed) if s is not None]
        strips.sort(key=lambda s: float(s.start_xy @ along))
        if strips:
            lines.append(strips)
    return lines


def _trim_to_area(strip: Strip, footprint: Footprint, area: Polygon | MultiPolygon) -> Strip | None:
    """The strip without its end photos whose footprint stays more than ``KEEP_MARGIN_M`` off the area (they
    see no area point, so no point loses a view); None when no photo sees the area."""
    margin_m = KEEP_MARGIN_M
    polys = shapely.polygons(footprint.corners_m[None, :, :] + strip.photos_xy[:, None, :])
    seen = np.flatnonzero(shapely.dwithin(polys, area, margin_m))
    if not len(seen):
        return None
    photos = strip.photos_xy[seen[0]:seen[-1] + 1]
    return Strip(start_xy=photos[0].copy(), end_xy=photos[-1].copy(), photos_xy=photos)


def boustrophedon(lines: list[list[Strip]], start_xy: np.ndarray) -> list[Strip]:
    """Lawnmower order over the lines; of the four corner entries, the one nearest ``start_xy``."""
    best: list[Strip] = []
    best_d = math.inf
    for line_order in (lines, lines[::-1]):
        for first_forward in (True, False):
            order = []
            for i, line in enumerate(line_order):
                forward = first_forward == (i % 2 == 0)
                order += line if forward else [_reverse(s) for s in line[::-1]]
            d = float(np.linalg.norm(order[0].start_xy - start_xy)) if order else 0.0
            if d < best_d - 1e-9:
                best, best_d = order, d
    return best


def _strip_with_photos(
    seg: LineString, along: np.ndarray, spacing: float, no_fly: Polygon | MultiPolygon | None
) -> Strip:
    coords = np.asarray(seg.coords)[:, :2]
    start, end = coords[0], coords[-1]
    if (end - start) @ along < 0:
        start, end = end, start
    length = float(np.linalg.norm(end - start))
    direction = (end - start) / length
    n = math.ceil(length / spacing - 1e-9) + 1
    overshoot = (n - 1) * spacing - length
    s_ext, e_ext = start - direction * overshoot / 2, end + direction * overshoot / 2
    if no_fly is not None and LineString([s_ext, e_ext]).crosses(no_fly):
        n = max(1, math.floor(length / spacing + 1e-9) + 1)
        s_ext, e_ext = start, start + direction * (n - 1) * spacing
    photos = s_ext + np.outer(np.arange(n) * spacing, direction)
    return Strip(start_xy=s_ext, end_xy=e_ext if n > 1 else s_ext, photos_xy=photos)


def _reverse(strip: Strip) -> Strip:
    return Strip(start_xy=strip.end_xy, end_xy=strip.start_xy, photos_xy=strip.photos_xy[::-1].copy())


def _line_parts(geom) -> list[LineString]:  # type: ignore[no-untyped-def]
    if geom.is_empty:
        return []
    if isinstance(geom, LineString):
        return [geom]
    parts = []
    for g in getattr(geom, "geoms", []):
        parts += _line_parts(g)
    return parts


def guaranteed_views(front_overlap: float, side_overlap: float) -> int:
    """Images that see every area point of one direction: ⌊1/(1−f)⌋ · ⌊1/(1−s)⌋ (rectangle lattice)."""
    return math.floor(1.0 / (1.0 - front_overlap) + 1e-9) * math.floor(1.0 / (1.0 - side_overlap) + 1e-9)
