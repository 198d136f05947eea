"""Step 3: candidate families — directions, footprint-derived spacings, heights."""

import math

import numpy as np
import pytest

from ofs_mission.geo.footprint import compute_footprint
from ofs_mission.reacq.candidates import (
    direction_label,
    family_rows,
    generate_candidates,
    task_directions,
    widest_gap_deg,
)
from ofs_mission.reacq.config import ReacqConfig, ReacqLimits
from ofs_mission.reacq.grouping import group_targets
from ofs_mission.reacq.view_quality import Views, camera_tan_halves, fov_score

CFG = ReacqConfig()
LIMITS = ReacqLimits()


def one_task(pos):
    return group_targets(np.atleast_2d(np.asarray(pos, float)), link_m=20.0)[0]


def test_facade_rows_from_footprint_and_overlap(camera):
    target = np.array([[0.0, 0.0, 10.0]])
    rows = family_rows(one_task(target), target, 0.0, -30.0, camera, CFG, LIMITS, interval_mode=False)
    assert len(rows) == 3  # scattered_rows
    mid = rows[1]
    assert mid["alt_m"] == pytest.approx(10.0 + 30.0 * math.sin(math.radians(30)))
    fp = compute_footprint(camera, 15.0, -30.0, 0.0)
    assert mid["spacing_m"] == pytest.approx(0.2 * fp.chord_m(90.0))
    assert mid["photos_xy"][:, 1] == pytest.approx(np.full(len(mid["photos_xy"]), -15.0 / math.tan(math.radians(30))))
    steps = np.diff(mid["photos_xy"][:, 0])
    assert steps == pytest.approx(np.full(len(steps), mid["spacing_m"]))
    spacing_across = abs(rows[2]["photos_xy"][0, 1] - mid["photos_xy"][0, 1])
    assert spacing_across == pytest.approx(0.3 * fp.chord_m(0.0))
    tan_w, tan_h = camera_tan_halves(camera.sensor_width_mm, camera.effective_sensor_height_mm, camera.focal_length_mm)
    pos = np.column_stack([mid["photos_xy"], np.full(len(mid["photos_xy"]), mid["alt_m"])])
    views = Views.from_poses(pos, 0.0, -30.0, tan_w, tan_h)
    assert (fov_score(views, target) > 0.5).sum() >= 3  # the target is seen from ≥ 3 positions


def test_heights_are_clamped_and_unflyable_directions_dropped(camera):
    high = np.array([[0.0, 0.0, 110.0]])
    rows = family_rows(one_task(high), high, 90.0, -90.0, camera, CFG, LIMITS, interval_mode=False)
    assert rows[0]["alt_m"] == LIMITS.max_height_m
    too_high = np.array([[0.0, 0.0, 118.0]])
    assert family_rows(one_task(too_high), too_high, 90.0, -90.0, camera, CFG, LIMITS, False) is None


def test_interval_mode_rounds_to_whole_seconds(camera):
    target = np.array([[0.0, 0.0, 10.0]])
    rows = family_rows(one_task(target), target, 0.0, -30.0, camera, CFG, LIMITS, interval_mode=True)
    interval = rows[0]["spacing_m"] / rows[0]["speed_m_s"]
    assert interval == pytest.approx(round(interval))


def test_widest_gap_and_labels():
    assert widest_gap_deg(np.array([350.0, 10.0, 90.0])) == pytest.approx(220.0)
    assert widest_gap_deg(np.zeros(0)) is None
    assert [direction_label(a, p) for a, p in [(0, -45), (90, -45), (123.0, -30), (45, -90)]] == \
        ["N", "E", "az123.0", "nadir"]


def test_directions_follow_normals_and_existing_gap():
    task = one_task([[0.0, 0.0, 10.0]])
    south_facade = np.array([[0.0, -1.0, 0.0]])
    dirs = task_directions(task, south_facade, np.array([100.0, 120.0, 140.0]), CFG)
    five = [(a, p) for a, p, s in dirs if s == "five"]
    assert five == [(90.0, -90.0), (0.0, -45.0), (90.0, -45.0), (180.0, -45.0), (270.0, -45.0)]
    normal = sorted(a for a, p, s in dirs if s == "normal")
    assert normal == pytest.approx([0.0, 40.0, 320.0])  # look north at the south facade, and ±40°
    gap = [a for a, p, s in dirs if s == "gap"]
    assert gap == pytest.approx([120.0])  # cameras so far at 100–140°: the gap is centred on 300°, look back


def test_generate_candidates_five_only(camera):
    pos = np.array([[0.0, 0.0, 10.0], [4.0, 0.0, 10.0]])
    normals = np.array([[0.0, -1.0, 0.0]] * 2)
    tasks = group_targets(pos, link_m=20.0)
    fams = generate_candidates(tasks, pos, normals, camera, CFG, LIMITS, False, five_only=True)
    assert [f.direction for f in fams] == ["nadir", "N", "E", "S", "W"]
    assert all(len(f.rows) == 3 and f.kind == "strips" for f in fams)
    assert all(r.family == f.index and r.row == j for f in fams for j, r in enumerate(f.rows))
