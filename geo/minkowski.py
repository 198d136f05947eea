"""Minkowski sum of a polygon with a small convex shape — the margin a footprint needs around an area."""

from __future__ import annotations

import numpy as np
import shapely
from shapely.geometry import MultiPoint, MultiPolygon, Polygon


def minkowski_sum(area: Polygon | MultiPolygon, convex_xy: np.ndarray) -> Polygon | MultiPolygon:
    """``area ⊕ K`` for a convex polygon K given by its vertices (N, 2), exact for polygonal input.

    The union of ``area`` with the hull of every edge swept by K; interior rings shrink accordingly.
    """
    pieces = [area]
    polys = list(area.geoms) if isinstance(area, MultiPolygon) else [area]
    for poly in polys:
        for ring in (poly.exterior, *poly.interiors):
            coords = np.asarray(ring.coords)[:, :2]
            for a, b in zip(coords[:-1], coords[1:], strict=True):
                swept = np.vstack([a + convex_xy, b + convex_xy])
                pieces.append(MultiPoint(swept).convex_hull)
    return shapely.union_all(pieces)
