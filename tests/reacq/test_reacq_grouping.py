"""Steps 1–2: duplicate merge, target selection, capture tasks, principal directions."""

import numpy as np

from ofs_mission.reacq.grouping import direction_bins, group_targets, merge_duplicates, select_targets
from ofs_mission.reacq.targets import Region


def region(rid, chunk, xyz, err, normal=(0, -1, 0), radius=2.0):
    return Region(id=rid, chunk=chunk, enu_m=xyz, normal=normal, radius_m=radius, error=err)


def test_merge_keeps_the_max_error_representative():
    regs = [region("a", 0, (0, 0, 5), 0.5), region("b", 1, (1.0, 0, 5), 0.9), region("c", 2, (0, 1.5, 5), 0.7),
            region("far", 1, (50, 0, 5), 0.4)]
    kept, merged = merge_duplicates(regs, radius_m=3.0)
    assert [r.id for r in kept] == ["b", "far"]
    assert merged.tolist() == [2, 0]


def test_same_chunk_or_opposite_normals_are_not_duplicates():
    regs = [region("a", 0, (0, 0, 5), 0.5), region("b", 0, (1.0, 0, 5), 0.9),
            region("c", 1, (0.5, 0, 5), 0.8, normal=(0, 1, 0))]
    kept, merged = merge_duplicates(regs, radius_m=3.0)
    assert sorted(r.id for r in kept) == ["a", "b", "c"]
    assert merged.sum() == 0


def test_merge_distance_uses_the_larger_radius():
    regs = [region("a", 0, (0, 0, 5), 0.5, radius=6.0), region("b", 1, (5.0, 0, 5), 0.6, radius=1.0)]
    kept, _ = merge_duplicates(regs, radius_m=3.0)
    assert [r.id for r in kept] == ["b"]


def test_select_targets_takes_the_n_largest_errors():
    regs = [region(str(i), 0, (10.0 * i, 0, 0), e) for i, e in enumerate([0.1, 0.9, 0.5, 0.9, 0.3])]
    assert [r.id for r in select_targets(regs, 3)] == ["1", "3", "2"]


def test_direction_bins():
    n = np.array([[0, 0, 1], [0, 1, 0], [1, 0, 0], [0, -1, 0], [-1, 0, 0], [0.3, 0.9, 0.3]], float)
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    assert direction_bins(n).tolist() == [0, 1, 2, 3, 4, 1]


def test_group_targets_links_nearby_and_classifies():
    scattered = np.array([[0, 0, 5], [5, 0, 5], [200, 0, 5]], float)
    line = np.column_stack([np.arange(0, 60, 6.0) + 500, np.zeros(10), np.full(10, 5.0)])
    tasks = group_targets(np.vstack([scattered, line]), link_m=20.0, area_extent_m=40.0)
    sizes = sorted((len(t.targets), t.kind) for t in tasks)
    assert sizes == [(1, "scattered"), (2, "scattered"), (10, "area")]
    big = next(t for t in tasks if t.kind == "area")
    assert big.extent_m == 54.0


def test_group_targets_cuts_long_chains():
    chain = np.column_stack([np.arange(0, 300, 10.0), np.zeros(30), np.zeros(30)])
    tasks = group_targets(chain, link_m=15.0, max_extent_m=120.0)
    assert len(tasks) == 3
    assert max(t.extent_m for t in tasks) <= 120.0
    assert sum(len(t.targets) for t in tasks) == 30
