"""Frustum culling of points by grid cell, so each view only projects what it can see.

Points are grouped once into square xy cells; each cell is bounded by a sphere (centre of its bounding
box, half its diagonal). A view keeps a cell when the sphere reaches into its frustum, i.e. lies within
ρ of the inner side of all four side planes (through the camera centre and the image edges widened by
``margin_px``) and of the camera plane — a conservative test: no point that projects into the widened
image is ever dropped. On a survey of many views each view keeps a few per cent of the cells.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ofs_mission.quality.views import View


@dataclass(frozen=True)
class CellIndex:
    """Point indices sorted by cell, each cell's [start, end) in that order, and its bounding sphere."""

    order: np.ndarray  # (N,) point indices grouped by cell
    starts: np.ndarray  # (K,)
    ends: np.ndarray  # (K,)
    centres: np.ndarray  # (K, 3)
    radii: np.ndarray  # (K,)

    @classmethod
    def build(cls, points: np.ndarray, cell_m: float = 8.0) -> CellIndex:
        """Group ``points`` (N, 3) into ``cell_m`` square columns."""
        pts = np.asarray(points, float).reshape(-1, 3)
        if len(pts) == 0:
            z = np.zeros(0, int)
            return cls(z, z, z, np.zeros((0, 3)), np.zeros(0))
        ij = np.floor(pts[:, :2] / cell_m).astype(np.int64)
        ij -= ij.min(0)
        key = ij[:, 0] * (int(ij[:, 1].max()) + 1) + ij[:, 1]
        order = np.argsort(key, kind="stable")
        _, starts, counts = np.unique(key[order], return_index=True, return_counts=True)
        ends = starts + counts
        lo = np.minimum.reduceat(pts[order], starts)
        hi = np.maximum.reduceat(pts[order], starts)
        return cls(order, starts, ends, (lo + hi) / 2, np.linalg.norm(hi - lo, axis=1) / 2)

    def visible(self, view: View, margin_px: float = 0.0) -> np.ndarray:
        """Indices of the points in cells whose bounding sphere reaches into the view's widened frustum."""
        cam = (self.centres - view.centre) @ view.r_wc.T
        x, y, z = cam[:, 0], cam[:, 1], cam[:, 2]
        keep = z >= -self.radii
        for lo, hi, f, c, coord in ((-margin_px, view.width_px + margin_px, view.fx_px, view.cx_px, x),
                                    (-margin_px, view.height_px + margin_px, view.fy_px, view.cy_px, y)):
            a, b = (lo - c) / f, (hi - c) / f  # the side planes: coord = a·z and coord = b·z
            keep &= (coord - a * z) / np.hypot(1.0, a) >= -self.radii
            keep &= (b * z - coord) / np.hypot(1.0, b) >= -self.radii
        cells = np.flatnonzero(keep)
        if len(cells) == 0:
            return np.zeros(0, int)
        return np.concatenate([self.order[s:e] for s, e in zip(self.starts[cells], self.ends[cells], strict=True)])
