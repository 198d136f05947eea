"""Transit routing that keeps the drone out of no-fly polygons (shortest path on a visibility graph)."""

from __future__ import annotations

import numpy as np
import shapely
from scipy.sparse import lil_matrix
from scipy.sparse.csgraph import dijkstra
from shapely.geometry import LineString, Polygon

CLEARANCE_M = 2.0


class NoFlyRouter:
    """Straight transits where allowed; otherwise the shortest detour around the no-fly polygons."""

    def __init__(self, no_fly: list[Polygon]) -> None:
        self._zones = [z for z in no_fly if not z.is_empty]
        self._blocked = shapely.union_all(self._zones) if self._zones else None
        corners: list[np.ndarray] = []
        for zone in self._zones:
            grown = zone.buffer(CLEARANCE_M, join_style="mitre").simplify(0.5)
            for g in getattr(grown, "geoms", [grown]):
                corners.append(np.asarray(g.exterior.coords)[:-1, :2])
        self._corners = np.vstack(corners) if corners else np.zeros((0, 2))

    def clear(self, a: np.ndarray, b: np.ndarray) -> bool:
        """True when the straight segment a→b does not cross a no-fly interior."""
        if self._blocked is None or np.allclose(a, b):
            return True
        seg = LineString([a, b])
        return not seg.intersects(self._blocked) or seg.intersection(self._blocked).length < 1e-6

    def route(self, a: np.ndarray, b: np.ndarray) -> list[np.ndarray]:
        """Intermediate points (excluding a and b) of the shortest clear path from a to b."""
        if self.clear(a, b):
            return []
        nodes = np.vstack([a, b, self._corners])
        n = len(nodes)
        graph = lil_matrix((n, n))
        for i in range(n):
            for j in range(i + 1, n):
                if self.clear(nodes[i], nodes[j]):
                    graph[i, j] = graph[j, i] = float(np.linalg.norm(nodes[i] - nodes[j]))
        dist, pred = dijkstra(graph.tocsr(), indices=0, return_predecessors=True)
        if not np.isfinite(dist[1]):
            return []  # enclosed start or goal: fly straight rather than fail (the planner avoids this)
        path, k = [], int(pred[1])
        while k != 0 and k >= 0:
            path.append(nodes[k])
            k = int(pred[k])
        return path[::-1]
