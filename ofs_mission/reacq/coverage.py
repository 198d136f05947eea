"""Step 4: coverage of every region–direction group by the selected strips.

A strip's score for a target is its strongest usable view pair (both photos pass the strip rule,
angle inside 8°–60°). A target is covered when the best score among the selected strips reaches
``coverage_fraction`` (80 %) of its best candidate score; a group — targets of one capture task sharing
a principal viewing direction — is satisfied when its covered targets carry ``group_weight_fraction``
(95 %) of the predicted-error weight of its targets that have a valid candidate at all.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ofs_mission.reacq.support import FamilyTable


def strip_scores(ft: FamilyTable) -> np.ndarray:
    """(R, m): each row's strongest usable view pair inside the row."""
    r_n = ft.q.shape[0]
    diag = ft.m_pair[np.arange(r_n), np.arange(r_n)]  # (R, K, m)
    return diag.max(axis=1)


@dataclass
class CoverageState:
    """Per-target (task samples, centre samples weighted) best candidate and selected scores."""

    best: np.ndarray  # (m,) best candidate strip score
    selected: np.ndarray  # (m,) best selected strip score
    weight: np.ndarray  # (m,) predicted error on target centres, 0 elsewhere
    group: np.ndarray  # (m,) region–direction group label
    coverage_fraction: float = 0.8
    group_weight_fraction: float = 0.95
    _unsatisfied: np.ndarray | None = None  # cache, cleared by ``add``

    def covered(self, score: np.ndarray | None = None) -> np.ndarray:
        """Targets whose (selected or given) score reaches the coverage fraction of their best score."""
        s = self.selected if score is None else score
        return (self.best > 0) & (s >= self.coverage_fraction * self.best - 1e-9)

    def group_fractions(self) -> dict[int, float]:
        """Covered share of each group's error weight among targets with valid candidates."""
        valid = (self.best > 0) & (self.weight > 0)
        cov = self.covered()
        out = {}
        for g in np.unique(self.group[valid]):
            members = valid & (self.group == g)
            out[int(g)] = float(self.weight[members & cov].sum() / self.weight[members].sum())
        return out

    def unsatisfied(self) -> np.ndarray:
        """(m,) True for targets in groups below the required weight fraction."""
        if self._unsatisfied is None:
            fr = self.group_fractions()
            bad = [g for g, f in fr.items() if f < self.group_weight_fraction - 1e-9]
            self._unsatisfied = np.isin(self.group, bad)
        return self._unsatisfied

    def gain(self, package_score: np.ndarray) -> float:
        """Error weight newly covered in unsatisfied groups if a package with these scores is added."""
        new = self.covered(np.maximum(self.selected, package_score)) & ~self.covered()
        return float(self.weight[new & self.unsatisfied()].sum())

    def add(self, package_score: np.ndarray) -> None:
        """Record an accepted package."""
        self.selected = np.maximum(self.selected, package_score)
        self._unsatisfied = None


def coverage_state(tables: list[FamilyTable], weight: np.ndarray, group: np.ndarray, coverage_fraction: float,
                   group_weight_fraction: float) -> CoverageState:
    """Initial state of one task: best candidate scores over all its families' rows."""
    best = np.zeros(len(weight))
    for ft in tables:
        best = np.maximum(best, strip_scores(ft).max(axis=0))
    return CoverageState(best, np.zeros(len(weight)), weight, group, coverage_fraction, group_weight_fraction)
