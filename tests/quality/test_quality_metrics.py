"""Tie-aware Recall@20 against hand-computed cases and brute force; Spearman; the baseline scores."""

import itertools

import numpy as np
import pytest

from ofs_mission.quality.association import Association
from ofs_mission.quality.baselines import (
    RegionCueTable,
    confidence_only,
    coverage,
    cue_table,
    random_scores,
    sfm_support,
    swiftmap,
    unit_rank,
    view_diversity,
)
from ofs_mission.quality.errors import QualityError
from ofs_mission.quality.features_geometry import GEOMETRY_COLUMNS, RegionCues
from ofs_mission.quality.metrics import inclusion_probability, recall_at, spearman, top_count
from ofs_mission.quality.regions import ConfidenceStats, Region, RegionSet

TRUE = np.arange(10.0)  # regions 8 and 9 are the true top 20 %


def brute_force_recall(true, pred, k):
    """Average recall over every tie-breaking of the prediction (exhaustive, small n)."""
    hits = []
    for perm in itertools.permutations(range(len(pred))):
        order = sorted(range(len(pred)), key=lambda i: (-pred[i], perm[i]))  # random tie-break by perm
        top_true = set(np.argsort(-np.asarray(true), kind="stable")[:k])
        hits.append(len(set(order[:k]) & top_true) / k)
    return float(np.mean(hits))


def test_top_count_rounds_half_up():
    assert [top_count(n, 0.2) for n in (1, 5, 10, 12, 13, 100)] == [1, 1, 2, 2, 3, 20]


def test_recall_without_ties():
    assert recall_at(TRUE, TRUE) == 1.0
    assert recall_at(TRUE, -TRUE) == 0.0
    pred = TRUE.copy()
    pred[8], pred[0] = -1.0, 100.0  # one of the two found
    assert recall_at(TRUE, pred) == 0.5


def test_recall_when_ties_cross_the_cutoff():
    # all tied: every region has a 2/10 chance → E|P∩T| = 2 × 0.2 → recall 0.2
    assert recall_at(TRUE, np.zeros(10)) == pytest.approx(0.2)
    # region 9 clearly first; regions 8, 0, 1 tie for the last slot: region 8 gets it with p = 1/3
    pred = np.zeros(10)
    pred[9], pred[[8, 0, 1]] = 5.0, 3.0
    assert recall_at(TRUE, pred) == pytest.approx((1 + 1 / 3) / 2)
    np.testing.assert_allclose(inclusion_probability(pred, 2), [1 / 3, 1 / 3, 0, 0, 0, 0, 0, 0, 1 / 3, 1])


def test_recall_matches_brute_force_tie_breaking():
    rng = np.random.default_rng(4)
    true = rng.permutation(7).astype(float)
    for _ in range(5):
        pred = rng.integers(0, 3, 7).astype(float)
        for frac in (0.2, 0.45):
            k = top_count(7, frac)
            assert recall_at(true, pred, frac) == pytest.approx(brute_force_recall(true, pred, k))


def test_unscored_regions_tie_at_the_top():
    # regions 8 and 9 unscored (NaN) → predicted failures → both in the top 2
    pred = np.r_[np.arange(8.0), np.nan, np.nan]
    assert recall_at(TRUE, pred) == 1.0
    # three unscored regions share two slots: region 9 (true top) is in with p = 2/3; region 8 is scored low
    pred = np.r_[np.nan, np.nan, np.arange(2.0, 8.0), -1.0, np.nan]
    assert recall_at(TRUE, pred) == pytest.approx((2 / 3) / 2)
    with pytest.raises(QualityError):
        recall_at(TRUE, TRUE[:5])


def test_spearman():
    assert spearman(TRUE, TRUE ** 3) == pytest.approx(1.0)
    assert spearman(TRUE, -TRUE) == pytest.approx(-1.0)
    assert spearman(TRUE, np.ones(10)) == 0.0
    # hand-computed: ranks (1,2,3,4) vs (2,1,4,3): d² = 4 → ρ = 1 − 6·4/(4·15) = 0.6
    assert spearman([1.0, 2, 3, 4], [2.0, 1, 4, 3]) == pytest.approx(0.6)


def table(**kw):
    base = dict(confidence=np.array([0.9, 0.5, 0.1]), density=np.array([10.0, 5.0, 0.0]),
                normal_consistency=np.array([1.0, 0.5, 0.0]), view_count=np.array([10.0, 5.0, 1.0]),
                view_diversity=np.array([0.5, 0.25, 0.0]), track_length=np.array([8.0, 4.0, 2.0]),
                reprojection_error_px=np.array([0.3, 0.6, 1.2]), gsd_m=np.array([0.02, 0.04, 0.08]))
    base.update(kw)
    return RegionCueTable(**base)


def test_baseline_scores_hand_computed():
    c = table()
    np.testing.assert_allclose(confidence_only(c), [0.1, 0.5, 0.9])
    np.testing.assert_allclose(coverage(c), [0.0, 0.5, 1.0])  # ranks of count and diversity agree
    np.testing.assert_allclose(sfm_support(c), [0.0, 0.5, 1.0])
    # region 1: every term min–max normalises to 0.5 → 1 − (0.4 + 0.3 + 0.2 + 0.1)·0.5 = 0.5
    np.testing.assert_allclose(swiftmap(c), [0.0, 0.5, 1.0], atol=1e-12)
    # only the density term differs: region 1 gets density 1 → quality 0.4·0.5 + 0.3 + 0.2·0.5 + 0.1·0.5
    odd = table(density=np.array([0.0, 10.0, 0.0]))
    assert swiftmap(odd)[1] == pytest.approx(1 - (0.2 + 0.3 + 0.1 + 0.05))
    np.testing.assert_allclose(unit_rank(np.array([3.0, 1.0, 3.0])), [0.75, 0.0, 0.75])
    r = random_scores(50, seed=3)
    assert np.array_equal(r, random_scores(50, seed=3)) and not np.array_equal(r, random_scores(50, seed=4))


def test_view_diversity_and_cue_table():
    # region 0: two opposite views → diversity 1; region 1: two identical views → 0; region 2: unseen
    d = np.array([[1.0, 0, 0], [-1.0, 0, 0], [0, 0, 1.0], [0, 0, 1.0]])
    np.testing.assert_allclose(view_diversity(np.array([0, 0, 1, 1]), d, 3), [1.0, 0.0, 0.0])
    regs = tuple(Region(id=f"0:{i}", chunk=0, centre_m=(float(i), 0.0, 0.0), normal=(0.0, 0.0, 1.0),
                        eigenvalues_m2=(1.0, 1.0, 0.0), radius_m=1.0, point_count=10 * (i + 1),
                        confidence=ConfidenceStats(mean=0.5, min=0.1, median=0.5, std=0.1)) for i in range(3))
    assoc = Association(region=np.array([0, 0, 1, 1]), view=np.array([0, 1, 0, 1]), uv=np.zeros((4, 2)),
                        depth_m=np.ones(4), footprint_px=np.ones(4), box=np.zeros((4, 4), int), n_regions=3)
    geo = np.zeros((4, len(GEOMETRY_COLUMNS)), np.float32)
    geo[:, :3] = d
    geo[:, GEOMETRY_COLUMNS.index("gsd_m")] = [0.05, 0.02, 0.1, 0.1]
    t = cue_table(RegionSet(regs), assoc, geo, RegionCues.none(3))
    np.testing.assert_allclose(t.density, np.array([10.0, 20.0, 30.0]) / np.pi)
    np.testing.assert_allclose(t.view_count, [2, 2, 0])
    np.testing.assert_allclose(t.gsd_m, [0.02, 0.1, np.inf], rtol=1e-6)
    np.testing.assert_allclose(t.view_diversity, [1.0, 0.0, 0.0], atol=1e-7)
