"""Step 4: coverage of every region–direction group by the selected strips.

Each target has its principal viewing directions (``grouping.principal_directions``: the scan
directions whose rays lie near its normal); each (target, direction) is one coverage *item*, and the
region–direction group of an item is (its target's capture task, the direction). An item is scored
only by strips of its direction: a strip's score is its strongest usable view pair (both photos pass
the strip rule, angle inside 8°–60°). An item is covered when the best score among the selected
strips of its direction reaches ``coverage_fraction`` (80 %) of its best candidate score from that
direction; a group is satisfied when its covered items carry ``group_weight_fraction`` (95 %) of the
predicted-error weight of its items that have a valid candidate at all. Strips of any task count.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ofs_mission.reacq.support import FamilyTable

N_DIRECTIONS = 5


def strip_scores(ft: FamilyTable) -> np.ndarray:
    """(R, m_f): each row's strongest usable view pair inside the row, at the family's columns."""
    r_n = ft.q.shape[0]
    diag = ft.m_pair[np.arange(r_n), np.arange(r_n)]  # (R, K, m)
    return diag.max(axis=1)


@dataclass(frozen=True)
class FamilyItems:
    """The coverage items a family can score: item indices and the family column of each item's target."""

    items: np.ndarray
    cols: np.ndarray


@dataclass
class CoverageState:
    """Per item (target × principal direction): best candidate score, best selected score, weight, group."""

    best: np.ndarray  # (n,) best candidate strip score from the item's direction
    selected: np.ndarray  # (n,) best selected strip score from the item's direction
    weight: np.ndarray  # (n,) predicted error of the item's target
    group: np.ndarray  # (n,) region–direction group: task × N_DIRECTIONS + direction
    target: np.ndarray = field(default_factory=lambda: np.zeros(0, int))  # (n,) target index
    coverage_fraction: float = 0.8
    group_weight_fraction: float = 0.95
    covered_by: dict[int, int] = field(default_factory=dict)  # item → index of the accepted package
    _unsatisfied: np.ndarray | None = None  # cache, cleared by ``add``

    def covered(self, score: np.ndarray | None = None) -> np.ndarray:
        """Items whose (selected or given) score reaches the coverage fraction of their best score."""
        s = self.selected if score is None else score
        return (self.best > 0) & (s >= self.coverage_fraction * self.best - 1e-9)

    def _fractions(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(group ids, covered weight fraction per group (NaN: no valid item), group index of each item)."""
        ids, inv = np.unique(self.group, return_inverse=True)
        valid = (self.best > 0) & (self.weight > 0)
        total = np.bincount(inv, weights=np.where(valid, self.weight, 0.0), minlength=len(ids))
        cov = np.bincount(inv, weights=np.where(valid & self.covered(), self.weight, 0.0), minlength=len(ids))
        with np.errstate(invalid="ignore", divide="ignore"):
            return ids, np.where(total > 0, cov / total, np.nan), inv

    def group_fractions(self) -> dict[int, float]:
        """Covered share of each group's error weight among items with valid candidates."""
        ids, frac, _ = self._fractions()
        return {int(g): float(f) for g, f in zip(ids, frac, strict=True) if not np.isnan(f)}

    def unsatisfied(self) -> np.ndarray:
        """(n,) True for items in groups below the required weight fraction."""
        if self._unsatisfied is None:
            _, frac, inv = self._fractions()
            bad = ~np.isnan(frac) & (frac < self.group_weight_fraction - 1e-9)
            self._unsatisfied = bad[inv]
        return self._unsatisfied

    def _newly(self, items: np.ndarray, score: np.ndarray) -> np.ndarray:
        best, sel = self.best[items], self.selected[items]
        ok = best > 0
        now = ok & (np.maximum(sel, score) >= self.coverage_fraction * best - 1e-9)
        before = ok & (sel >= self.coverage_fraction * best - 1e-9)
        return now & ~before

    def gain(self, items: np.ndarray, score: np.ndarray) -> float:
        """Error weight newly covered in unsatisfied groups if a package scoring ``score`` at ``items`` is added."""
        new = self._newly(items, score) & self.unsatisfied()[items]
        return float(self.weight[items][new].sum())

    def add(self, items: np.ndarray, score: np.ndarray, package: int = -1) -> np.ndarray:
        """Record an accepted package; returns the groups whose covered weight changed."""
        new = self._newly(items, score)
        for i in items[new]:
            self.covered_by.setdefault(int(i), package)
        self.selected[items] = np.maximum(self.selected[items], score)
        self._unsatisfied = None
        return np.unique(self.group[items[new]])


def coverage_state(tables: dict[int, FamilyTable], fam_items: dict[int, FamilyItems], weight: np.ndarray,
                   group: np.ndarray, target: np.ndarray, coverage_fraction: float,
                   group_weight_fraction: float) -> CoverageState:
    """Initial state: each item's best candidate score over the rows of the families of its direction."""
    best = np.zeros(len(weight))
    for f, fi in fam_items.items():
        if len(fi.items):
            np.maximum.at(best, fi.items, strip_scores(tables[f])[:, fi.cols].max(axis=0))
    return CoverageState(best, np.zeros(len(weight)), weight, group, target, coverage_fraction,
                         group_weight_fraction)
