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


def test_heights_are_the_papers_geometry_not_clamped(camera):
    high = np.array([[0.0, 0.0, 110.0]])
    rows = family_rows(one_task(high), high, 90.0, -90.0, camera, CFG, LIMITS, interval_mode=False)
    assert rows[0]["alt_m"] == pytest.approx(110.0 + CFG.standoff_m)  # 140 m: above the 120 m limit, still generated
    low = np.array([[0.0, 0.0, 2.0]])
    rows = family_rows(one_task(low), low, 0.0, -30.0, camera, CFG, LIMITS, interval_mode=False)
    assert rows[0]["alt_m"] == pytest.approx(2.0 + 30.0 * math.sin(math.radians(30)))  # 17 m, whatever the limits
    tight = ReacqLimits(min_height_m=20.0)
    rows_tight = family_rows(one_task(low), low, 0.0, -30.0, camera, CFG, tight, interval_mode=False)
    assert rows_tight[0]["alt_m"] == rows[0]["alt_m"]  # the limits do not move the strip


def test_interval_mode_rounds_to_whole_seconds(camera):
    target = np.array([[0.0, 0.0, 10.0]])
    rows = family_rows(one_task(target), target, 0.0, -30.0, camera, CFG, LIMITS, interval_mode=True)
    interval = rows[0]["spacing_m"] / rows[0]["speed_m_s"]
    assert interval == pytest.approx(round(interval))


def test_distance_triggered_rows_keep_the_speed_margin(camera):
    target = np.array([[0.0, 0.0, 10.0]])
    row = family_rows(one_task(target), target, 0.0, -30.0, camera, CFG, LIMITS, interval_mode=False)[0]
    if row["speed_reason"] == "capture_interval":  # the photo interval binds: ≥ 1.02 T_min between triggers
        assert row["spacing_m"] / row["speed_m_s"] == pytest.approx(camera.min_capture_interval_s * 1.02)
    else:
        assert row["spacing_m"] / row["speed_m_s"] >= camera.min_capture_interval_s * 1.02


def test_widest_gap_and_labels():
    assert widest_gap_deg(np.array([350.0, 10.0, 90.0])) == pytest.approx(220.0)
    assert widest_gap_deg(np.zeros(0)) is None
    assert [direction_label(a, p) for a, p in [(0, -45), (90, -45), (123.0, -30), (45, -90)]] == \
        ["N", "E", "az123.0", "nadir"]


def test_scattered_facade_gets_strips_facing_it_only():
    task = one_task([[0.0, 0.0, 10.0]])
    south_facade = np.array([[0.0, -1.0, 0.0]])
    dirs = task_directions(task, south_facade, np.array([100.0, 120.0, 140.0]), CFG)
    assert dirs == [(0.0, CFG.oblique_pitch_deg, "strips")]  # look north at the south facade
    south_west = np.array([[-1.0, -1.0, 0.0]]) / math.sqrt(2.0)
    assert [a for a, _, _ in task_directions(task, south_west, np.zeros(0), CFG)] == [0.0, 90.0]
    roof = np.array([[0.0, 0.0, 1.0]])
    assert len(task_directions(task, roof, np.zeros(0), CFG)) == 5  # nadir and the four obliques


def test_extra_families_only_as_an_option():
    task = one_task([[0.0, 0.0, 10.0]])
    south_facade = np.array([[0.0, -1.0, 0.0]])
    extra = ReacqConfig(extra_families=True)
    dirs = task_directions(task, south_facade, np.array([100.0, 120.0, 140.0]), extra)
    normal = sorted(a for a, p, s in dirs if s == "extra" and p == extra.facade_pitch_deg)
    assert normal == pytest.approx([0.0, 40.0, 120.0, 320.0])  # normal ±40°, and the gap: cameras at 100–140°
    assert [s for _, _, s in task_directions(task, south_facade, np.zeros(0), CFG)] == ["strips"]


def test_area_task_gets_a_local_grid_in_five_directions(camera):
    pos = np.column_stack([np.arange(0, 60, 6.0), np.zeros(10), np.full(10, 5.0)])
    normals = np.tile([0.0, -1.0, 0.0], (10, 1))
    tasks = group_targets(pos, link_m=20.0, area_extent_m=40.0)
    assert tasks[0].kind == "area"
    fams = generate_candidates(tasks, pos, normals, camera, CFG, LIMITS, False)
    assert [f.direction for f in fams] == ["nadir", "N", "E", "S", "W"]
    assert all(f.kind == "grid" and f.source == "grid" for f in fams)
    nadir = fams[0]
    across = np.abs(np.diff([r.photos_xy[0, 1] for r in nadir.rows]))
    fp = compute_footprint(camera, nadir.rows[0].alt_m - 5.0, -90.0, 90.0)
    assert len(nadir.rows) >= 2 and across == pytest.approx(np.full(len(across), 0.3 * fp.chord_m(0.0)))


def test_generate_candidates_five_only(camera):
    pos = np.array([[0.0, 0.0, 10.0], [4.0, 0.0, 10.0]])
    normals = np.array([[0.0, -1.0, 0.0]] * 2)
    tasks = group_targets(pos, link_m=20.0)
    fams = generate_candidates(tasks, pos, normals, camera, CFG, LIMITS, False, five_only=True)
    assert [f.direction for f in fams] == ["nadir", "N", "E", "S", "W"]
    assert all(len(f.rows) == 3 and f.kind == "strips" for f in fams)
    assert [f.direction for f in generate_candidates(tasks, pos, normals, camera, CFG, LIMITS, False)] == ["N"]
    assert all(r.family == f.index and r.row == j for f in fams for j, r in enumerate(f.rows))
