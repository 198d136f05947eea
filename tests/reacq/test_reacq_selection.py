"""Steps 4–6: coverage bookkeeping, packages and feasibility, greedy gain per image, TSP order."""

import math

import numpy as np
import pytest

from ofs_mission.flight_time import FlightModel
from ofs_mission.reacq.candidates import Family, Row
from ofs_mission.reacq.config import ReacqLimits
from ofs_mission.reacq.coverage import CoverageState
from ofs_mission.reacq.ordering import order_rows, transit_length_m
from ofs_mission.reacq.package_select import (
    Candidate,
    Selection,
    check_feasible,
    effective_rows,
    family_packages,
    greedy_select,
    insert_rows,
    tour_cost,
)


def row(fam, j, x, y0=0.0, n=5, alt=40.0, step=10.0):
    pts = np.column_stack([np.full(n, x), y0 + step * np.arange(n)])
    return Row(family=fam, row=j, photos_xy=pts, alt_m=alt, heading_deg=0.0, pitch_deg=-45.0, look_az_deg=0.0,
               speed_m_s=5.0, spacing_m=step, direction="N")


def fam(index, task, rows):
    return Family(index=index, task=task, kind="strips", direction="N", source="five", rows=tuple(rows))


def selection(camera):
    return Selection(np.zeros(2), FlightModel.from_camera(camera))


def test_coverage_80_percent_rule_and_95_percent_groups():
    cs = CoverageState(best=np.array([1.0, 1.0, 0.5, 0.0]), selected=np.zeros(4),
                       weight=np.array([0.9, 0.05, 0.5, 0.7]), group=np.array([0, 0, 1, 1]))
    score = np.array([0.85, 0.79, 0.0, 1.0])
    every = np.arange(4)
    assert cs.covered(score).tolist() == [True, False, False, False]  # item 3 has no valid candidate
    assert cs.gain(every, score) == pytest.approx(0.9)
    assert cs.gain(np.array([1, 2]), score[[1, 2]]) == 0.0
    assert cs.add(every, score, package=0).tolist() == [0]  # group 0 changed
    fr = cs.group_fractions()
    assert fr[0] == pytest.approx(0.9 / 0.95) and fr[1] == 0.0
    assert fr[0] < 0.95  # 94.7 %: group 0 still unsatisfied
    assert cs.gain(np.array([1]), np.array([0.8])) == pytest.approx(0.05)
    cs.add(np.array([1, 2]), np.array([0.8, 0.4]), package=1)
    assert cs.group_fractions() == {0: 1.0, 1: 1.0}
    assert cs.covered_by == {0: 0, 1: 1, 2: 1}
    assert cs.gain(every, np.ones(4)) == 0.0  # satisfied groups gain nothing


def test_packages_bring_their_intermediate_rows():
    assert effective_rows(4, 4, {1, 2}) == [3, 4]
    assert effective_rows(0, 0, {2}) == [0, 1]
    assert effective_rows(1, 2, set()) == [1, 2]
    assert effective_rows(2, 2, {2}) == []
    assert family_packages(fam(0, 0, [row(0, j, 10.0 * j) for j in range(3)])) == \
        [(0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2)]


def test_tour_cost_known_numbers(camera):
    r = row(0, 0, 0.0, y0=30.0, n=4)  # (0, 30) → (0, 60) at 40 m
    path, time = tour_cost([(r, False)], np.zeros(2), FlightModel.from_camera(camera))
    assert path == pytest.approx(50.0 + 30.0 + math.hypot(60.0, 40.0))
    assert time > path / camera.max_speed_m_s


def test_insertion_puts_a_row_between_its_neighbours():
    a, b, c = row(0, 0, 100.0), row(1, 0, 300.0), row(2, 0, 200.0)
    tour = insert_rows([(a, False), (b, False)], [c], np.zeros(2))
    assert [r.family for r, _ in tour] == [0, 2, 1]


def test_greedy_picks_the_best_gain_per_image(camera):
    fams = [fam(0, 0, [row(0, 0, 0.0, n=10)]), fam(1, 1, [row(1, 0, 20.0, n=3)])]
    gains = {0: 10.0, 1: 6.0}
    sel = selection(camera)

    def gain(c, eff):
        return gains[c.family]

    def accept(c, eff):
        gains[c.family] = 0.0

    cands = [Candidate(0, 0, 0, 0), Candidate(1, 1, 0, 0)]
    n = greedy_select(cands, fams, sel, ReacqLimits(), gain, accept, "support")
    assert n == 2
    assert [e["family"] for e in sel.log] == [1, 0]  # 2.0 per image before 1.0 per image
    assert sel.log[0]["gain_per_image"] == pytest.approx(2.0)
    assert sel.images == 13


def test_greedy_skips_infeasible_packages(camera):
    fams = [fam(0, 0, [row(0, 0, 0.0, n=10)]), fam(1, 1, [row(1, 0, 20.0, n=3)])]
    sel = selection(camera)
    n = greedy_select([Candidate(0, 0, 0, 0), Candidate(1, 1, 0, 0)], fams, sel, ReacqLimits(max_images=12),
                      lambda c, e: 10.0 if c.family == 0 else 6.0 * (1 - sel.images / 100), lambda c, e: None, "x")
    assert n == 1 and [e["family"] for e in sel.log] == [1]


@pytest.mark.parametrize("limits, rows, reason", [
    (ReacqLimits(max_images=4), [row(0, 0, 0.0, n=5)], "max_images"),
    (ReacqLimits(max_path_m=500.0), [row(0, 0, 400.0)], "max_path_m"),
    (ReacqLimits(max_time_s=30.0), [row(0, 0, 100.0)], "max_time_s"),
    (ReacqLimits(max_height_m=120.0), [row(0, 0, 0.0, alt=130.0)], "height"),
    (ReacqLimits(min_height_m=20.0), [row(0, 0, 0.0, alt=12.0)], "height"),
    (ReacqLimits(), [row(0, 0, 0.0)], None),
])
def test_feasibility_limits(camera, limits, rows, reason):
    got, tour = check_feasible(rows, selection(camera), limits)
    assert got == reason
    assert (len(tour) == 1) == (reason is None)


def test_tsp_order_is_never_longer_than_the_input(rng):
    xs = rng.permutation(np.arange(0, 800, 80.0))
    rows = [row(k, 0, x, y0=float(rng.uniform(-50, 50))) for k, x in enumerate(xs)]
    home = np.zeros(2)
    initial = [(r, False) for r in rows]
    order = order_rows(rows, home, initial=initial)
    assert sorted(r.family for r, _ in order) == list(range(len(rows)))
    assert transit_length_m(order, home) <= transit_length_m(initial, home) + 1e-9
    by_x = sorted(rows, key=lambda r: r.start_xy[0])
    sweep = [(r, k % 2 == 1) for k, r in enumerate(by_x)]
    assert transit_length_m(order, home) <= transit_length_m(sweep, home) + 1e-6


def test_tsp_keeps_a_better_input_order():
    rows = [row(0, 0, 0.0), row(1, 0, 50.0)]
    initial = [(rows[0], False), (rows[1], True)]
    out = order_rows(rows, np.zeros(2), initial=initial)
    assert transit_length_m(out, np.zeros(2)) <= transit_length_m(initial, np.zeros(2)) + 1e-9


def test_tour_cost_adds_a_return_per_extra_sortie(camera):
    model = FlightModel.from_camera(camera)
    tour = [(row(k, 0, 100.0 * k, n=20), False) for k in range(1, 6)]
    path1, time1 = tour_cost(tour, np.zeros(2), model)
    path2, time2 = tour_cost(tour, np.zeros(2), model, battery_s=time1 / 2.5)  # three sorties
    far = max(np.hypot(*r.end_xy) for r, _ in tour)
    assert path2 - path1 == pytest.approx(2 * 2 * np.hypot(far, 40.0), rel=1e-6)
    assert time2 > time1
