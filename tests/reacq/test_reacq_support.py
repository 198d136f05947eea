"""Step 5: strip rule, best pairs, the 35° existing-support kernel and g_p(A|H), on hand-built views."""

import math

import numpy as np
import pytest

from ofs_mission.reacq.config import ReacqConfig
from ofs_mission.reacq.support import (
    FamilyTable,
    SampleTables,
    accept_rows,
    added_support,
    history_pairs,
    refresh,
    row_pair_max,
    strip_rule,
)
from ofs_mission.reacq.view_quality import angular_response, gaussian_kernel

CFG = ReacqConfig()


def horiz(deg):
    """Unit direction in the horizontal plane, ``deg`` from the normal (0, −1, 0)."""
    a = math.radians(deg)
    return np.array([math.sin(a), -math.cos(a), 0.0])


def task(existing_deg, q=1.0):
    hq = np.full((1, len(existing_deg)), q, np.float32)
    hu = np.array([[horiz(d) for d in existing_deg]], np.float32).reshape(1, len(existing_deg), 3)
    tt = SampleTables(np.zeros((1, 3)), np.array([[0.0, -1.0, 0.0]]), np.ones(1), np.ones(1), np.zeros(1, int),
                      np.ones(1, bool), hq, hu, history_pairs(hq, hu, CFG))
    return tt


def family(tt, rows_deg, q=None):
    r_n, k_n = len(rows_deg), len(rows_deg[0])
    qq = np.ones((r_n, k_n, 1), np.float32) if q is None else np.asarray(q, np.float32).reshape(r_n, k_n, 1)
    u = np.array([[horiz(d) for d in row] for row in rows_deg], np.float32).reshape(r_n, k_n, 1, 3)
    qq = strip_rule(qq, CFG.min_view_quality, CFG.min_new_positions)
    ft = FamilyTable(0, np.array([0]), qq, u, row_pair_max(qq, u, 8.0, 60.0))
    tt.families[0] = ft
    refresh(ft, tt, CFG)
    return ft


def test_strip_rule_needs_three_positions():
    q = np.array([[[0.9, 0.9], [0.8, 0.8], [0.7, 0.0], [0.0, 0.0]]])  # (R=1, K=4, m=2)
    out = strip_rule(q, 0.05, 3)
    assert out[0, :, 0].tolist() == pytest.approx([0.9, 0.8, 0.7, 0.0])
    assert out[0, :, 1].tolist() == [0.0, 0.0, 0.0, 0.0]


def test_a_strip_seen_from_two_new_positions_gives_no_support():
    tt = task([0.0])
    two = family(tt, [[34.0, 40.0, 46.0]], q=[1.0, 1.0, 0.0])
    assert added_support(two, [0])[0] == 0.0
    tt3 = task([0.0])
    three = family(tt3, [[34.0, 40.0, 46.0]])
    assert added_support(three, [0])[0] == pytest.approx(1.0, abs=1e-6)  # 34° pair with the old view


def test_existing_nearby_support_is_subtracted_with_the_35_degree_kernel():
    tt = task([0.0, 34.0])  # H already has a perfect 34° pair: Hs = [1, 1]
    assert tt.hs[0].tolist() == pytest.approx([1.0, 1.0], abs=1e-6)
    same_side = family(tt, [[34.0, 40.0, 46.0]])
    assert added_support(same_side, [0])[0] == pytest.approx(0.0, abs=1e-6)
    other_side = family(tt, [[-34.0, -40.0, -46.0]])
    expected = max(angular_response(a) - gaussian_kernel(a) for a in (34.0, 40.0, 46.0))
    assert expected == pytest.approx(angular_response(40.0) - gaussian_kernel(40.0))
    assert added_support(other_side, [0])[0] == pytest.approx(expected, abs=1e-5)
    assert expected == pytest.approx(0.4145, abs=1e-3)


def test_pairs_with_another_new_row_count():
    tt = task([])  # no history at all
    ft = family(tt, [[0.0, 2.0, 4.0], [30.0, 32.0, 34.0]])
    assert added_support(ft, [0])[0] == pytest.approx(0.0)  # 2° and 4° baselines: below 8°
    assert added_support(ft, [0, 1])[0] == pytest.approx(1.0, abs=1e-6)  # 0° with 34°


def test_accepting_a_package_updates_h():
    tt = task([0.0])
    ft = family(tt, [[-34.0, -40.0, -46.0]])
    before = added_support(ft, [0])[0]
    accept_rows(tt, ft, [0], CFG)
    assert tt.hq.shape == (1, 4)
    assert before > 0.9 and added_support(ft, [0])[0] == pytest.approx(0.0, abs=1e-6)


def test_family_columns_map_global_samples():
    ft = FamilyTable(0, np.array([2, 5, 9]), np.ones((1, 3, 3), np.float32), np.zeros((1, 3, 3, 3), np.float32),
                     np.zeros((1, 1, 3, 3), np.float32))
    pos, cols = ft.local(np.array([9, 3, 2, 11]))
    assert pos.tolist() == [0, 2] and cols.tolist() == [2, 0]


def test_accepting_one_strip_updates_h_of_every_sample_it_sees():
    """Two samples of different targets (and tasks); the strip of the first family sees both."""
    hq = np.ones((2, 1), np.float32)
    hu = np.array([[horiz(0.0)], [horiz(0.0)]], np.float32)
    st = SampleTables(np.zeros((2, 3)), np.tile([0.0, -1.0, 0.0], (2, 1)), np.ones(2), np.ones(2), np.array([0, 1]),
                      np.ones(2, bool), hq, hu, history_pairs(hq, hu, CFG))
    u = np.array([[[horiz(d), horiz(d)] for d in (-34.0, -40.0, -46.0)]], np.float32)  # (1, 3, 2, 3)
    q = np.ones((1, 3, 2), np.float32)
    first = FamilyTable(0, np.array([0, 1]), q, u, row_pair_max(q, u, 8.0, 60.0))
    second = FamilyTable(1, np.array([1]), q[:, :, :1].copy(), u[:, :, :1].copy(), row_pair_max(q[:, :, :1], u[:, :, :1], 8.0, 60.0))
    st.families = {0: first, 1: second}
    refresh(first, st, CFG)
    refresh(second, st, CFG)
    assert added_support(second, [0])[0] > 0.9
    assert accept_rows(st, first, [0], CFG) == [0, 1]  # both families refreshed
    assert st.hq.shape[1] >= 4 and (st.hq > 0).sum(axis=1).tolist() == [4, 4]  # sample 1 (the other target) too
    assert added_support(second, [0])[0] == pytest.approx(0.0, abs=1e-6)  # nothing left to add there
