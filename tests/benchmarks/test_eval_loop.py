"""The closed-loop evaluation's own pieces (benchmarks/eval_loop_*.py): truth-view poses, the strip baselines,
the weak-view subset, the masked exposure-corrected error, per-region error and the metric arithmetic."""

import importlib
import json
import math
import sys
from pathlib import Path

import numpy as np
import pytest

BENCH = Path(__file__).parents[2] / "benchmarks"


@pytest.fixture(scope="module")
def mods():
    sys.path.insert(0, str(BENCH))
    names = ("eval_loop_truth", "eval_loop_metrics", "eval_loop_world", "eval_loop_strips", "eval_loop_targets")
    return {n.split("_", 2)[2]: importlib.import_module(n) for n in names}


ONE_BUILDING = {"buildings": [{"id": 3, "height_m": 20.0, "boxes": [[-10.0, -5.0, 10.0, 5.0, 0.0, 20.0]]}]}


def test_truth_poses_face_each_facade_from_outside(mods):
    t = mods["truth"]
    poses = {p.name: p for p in t.candidate_poses(ONE_BUILDING, 4)}
    assert len(poses) == 12
    south = poses["b3_S_low"]  # south facade y = −5, 16 m out (0.8 × 20 m), aimed at its middle (z 10)
    assert south.heading_deg == pytest.approx(0.0) and south.pitch_deg == -25.0
    assert south.position_m == pytest.approx((0.0, -21.0, 10.0 + 16.0 * math.tan(math.radians(25))))
    assert south.aim_m == pytest.approx((0.0, -5.0, 10.0))
    east = poses["b3_E_street"]  # east facade x = 10, camera 10 m out at 2 m, looking west
    assert east.heading_deg == pytest.approx(270.0) and east.position_m == pytest.approx((20.0, 0.0, 2.0))
    # the aim point lies on the −5° ray from the camera
    drop = east.position_m[2] - east.aim_m[2]
    assert math.degrees(math.atan2(drop, 10.0)) == pytest.approx(5.0)
    assert poses["b3_N_low"].heading_deg == pytest.approx(180.0)
    assert poses["b3_W_low"].heading_deg == pytest.approx(90.0)
    assert t.heading_towards(1.0, 1.0) == pytest.approx(45.0) and t.heading_towards(-1.0, 0.0) == pytest.approx(270.0)
    ne = poses["b3_NE_diagonal"]  # 25 m above the roof, looking back south-west at its centre at −40°
    d = 25.0 / math.tan(math.radians(40.0))
    assert ne.position_m == pytest.approx((d / math.sqrt(2), d / math.sqrt(2), 45.0)) and ne.heading_deg == 225.0
    assert ne.aim_m == (0.0, 0.0, 20.0) and ne.pitch_deg == -40.0


def test_truth_poses_are_dropped_when_blocked_inside_a_solid_or_outside(mods):
    from ofs_mission.reacq.synthetic import Box, box_mesh

    t = mods["truth"]
    poses = t.candidate_poses(ONE_BUILDING, 4)
    target = Box(-10.0, -5.0, 10.0, 5.0, 20.0)
    wall = Box(-30.0, -14.0, 30.0, -13.0, 30.0)  # a wall between the south facade and both its cameras
    rays = t.MeshRays(*box_mesh([target, wall]))

    def no_solid(p):
        return np.zeros(len(p), bool)

    kept = {p.name for p in t.usable(poses, (-100.0, -100.0, 100.0, 100.0), no_solid, rays.free)}
    # the diagonals pass over the 30 m wall (36 m high there); the south facade's two views do not
    assert kept == {p.name for p in poses} - {"b3_S_low", "b3_S_street"}
    alone = t.MeshRays(*box_mesh([target]))
    kept = {p.name for p in t.usable(poses, (-100.0, -100.0, 100.0, 100.0), no_solid, alone.free)}
    assert len(kept) == 12  # the facade itself never blocks its own aim point
    narrow = {p.name for p in t.usable(poses, (-18.0, -100.0, 18.0, 100.0), no_solid, alone.free)}
    diagonals = {"b3_NE_diagonal", "b3_SE_diagonal", "b3_SW_diagonal", "b3_NW_diagonal"}  # at |x| = 21.1 m
    assert narrow == {p.name for p in poses} - {"b3_E_low", "b3_W_low", "b3_E_street", "b3_W_street"} - diagonals

    def in_east_box(p):
        return (p[:, 0] > 15.0) & (p[:, 0] < 40.0)

    kept = {p.name for p in t.usable(poses, (-100.0, -100.0, 100.0, 100.0), in_east_box, alone.free)}
    assert kept == {p.name for p in poses} - {"b3_E_low", "b3_E_street", "b3_NE_diagonal", "b3_SE_diagonal"}


def test_pose_in_model_keeps_every_projection(mods):
    from ofs_mission.recon.geometry.align import Sim3
    from ofs_mission.sitl.render.camera import CameraPose

    t = mods["truth"]
    c, s_ = math.cos(math.radians(30)), math.sin(math.radians(30))
    sim = Sim3(scale=1.5, rotation=((c, -s_, 0.0), (s_, c, 0.0), (0.0, 0.0, 1.0)), translation=(3.0, -2.0, 0.5))
    pose = CameraPose(position_m=(5.0, -20.0, 12.0), heading_deg=10.0, pitch_deg=-30.0)
    w2c = pose.world_to_camera()
    pts = np.array([[0.0, 0.0, 2.0], [4.0, 3.0, 8.0], [-3.0, 1.0, 0.0]])
    model = t.pose_in_model(w2c, sim)
    k = np.array([[100.0, 0, 80], [0, 100.0, 60], [0, 0, 1]])

    def project(m, x):
        cam = x @ m[:3, :3].T + m[:3, 3]
        return (cam @ k.T)[:, :2] / cam[:, 2:3]

    assert project(model, sim.apply(pts)) == pytest.approx(project(w2c, pts), abs=1e-9)
    assert np.linalg.det(model[:3, :3]) == pytest.approx(1.0)


def test_masked_exposure_corrected_error_ignores_sky(mods):
    t = mods["truth"]
    rng = np.random.default_rng(0)
    target = rng.uniform(0.1, 0.9, (6, 8, 3))
    render = 0.5 * target + 0.1  # an exposure difference only: the affine fit removes it
    mask = np.ones((6, 8), bool)
    mask[:2] = False
    render[:2] = 1.0  # the sky (masked) is rendered completely wrong
    err, psnr = t.masked_corrected_error(render, target, mask)
    assert psnr > 100 and float(err.max()) < 1e-10
    render[4, 4] += 0.3  # one wrong scene pixel now costs something
    err, psnr = t.masked_corrected_error(render, target, mask)
    assert err[:2].max() == 0.0 and 20 < psnr < 60


def test_region_error_pools_scene_pixels_of_every_patch(mods):
    t = mods["truth"]
    e0, e1 = np.full((4, 4), 0.01), np.full((4, 4), 0.04)
    m0, m1 = np.ones((4, 4), bool), np.ones((4, 4), bool)
    m1[0, :] = False
    e1[0, :] = 9.0  # sky pixel errors never count
    region = np.array([0, 0, 1])
    view = np.array([0, 1, 1])
    box = np.array([[0, 0, 2, 2], [0, 0, 2, 2], [2, 2, 4, 4]])
    out = t.region_log10_mse(region, view, box, 3, [e0, e1], [m0, m1])
    # region 0: 4 pixels at 0.01 and 2 scene pixels at 0.04 → 0.12 / 6 = 0.02; region 1: 0.04; region 2 unseen
    assert out[:2] == pytest.approx([math.log10(0.02), math.log10(0.04)]) and math.isnan(out[2])


def test_weak_subset_is_the_worst_views_before(mods):
    t = mods["truth"]
    psnr = [20.0, 15.0, float("nan"), 25.0, 14.0, 18.0, 30.0, 16.0]
    assert t.weak_subset(psnr, 0.25) == [4, 1, 7]  # ceil(0.25 × 7 valid) = 2 < minimum 3
    assert t.weak_subset(psnr, 0.5) == [4, 1, 7, 5]
    assert t.weak_subset([float("nan")], 0.5) == []


def test_method_metrics_by_hand(mods):
    m = mods["metrics"]
    eb = np.array([-1.0, -2.0, -3.0, -4.0, -1.5, np.nan, -2.5, -3.5, -1.2, -2.2])
    ea = eb + np.array([-0.5, 0.0, 0.1, 0.0, -0.2, 0.0, 0.0, 0.0, 0.0, -0.3])
    out = m.method_metrics(truth_before=np.array([10.0, 12.0, 20.0]), truth_after=np.array([13.0, 12.5, 19.0]),
                           weak=[0, 1], error_before=eb, error_after=ea, targeted=[0, 4, 5, 4],
                           additional_before=[15.0, float("nan"), 17.0], additional_after=[25.0, 26.0, 27.0])
    # 9 observed regions → worst 20 % = ceil(1.8) = 2 worst: indices 0 (−1.0) and 8 (−1.2)
    assert m.worst_mask(eb).nonzero()[0].tolist() == [0, 8]
    assert out["targets_in_worst20"] == 1.0 and out["targets_observed"] == 2.0
    assert out["weak_psnr_before"] == pytest.approx(11.0) and out["weak_psnr_after"] == pytest.approx(12.75)
    assert out["weak_psnr_gain"] == pytest.approx(1.75)
    assert out["truth_psnr_gain"] == pytest.approx((3.0 + 0.5 - 1.0) / 3)
    assert out["targeted_error_change"] == pytest.approx(-0.35)  # regions 0 and 4; 5 is unobserved
    assert out["all_error_change"] == pytest.approx(-0.9 / 9)
    assert out["targeted_median_initial_psnr"] == pytest.approx(12.5)  # median of 10 and 15 dB
    assert out["additional_psnr_before"] == pytest.approx(16.0) and out["additional_psnr_after"] == pytest.approx(26.0)


def test_average_and_table_mark_unavailable_methods(mods):
    m = mods["metrics"]
    scenes = [{"methods": {"ours": {"available": False, "reason": "no model"}, "random": {"images": 30, "x": 1.0}}},
              {"methods": {"ours": {"images": 20, "x": 3.0}, "random": {"images": 40, "x": float("nan")}}}]
    avg = m.averaged(scenes)
    assert avg["ours"]["images"] == 20.0 and avg["ours"]["scenes"] == 1.0
    assert avg["random"]["images"] == 35.0 and avg["random"]["x"] == 1.0
    lines = m.markdown_table(scenes[0]["methods"])
    assert "| ours | not available (no model) |" in lines[2] and lines[3].startswith("| random | 30 |")
    assert lines[2].count("|") == lines[0].count("|")  # the reason row keeps the column count


def test_stages_run_once_and_keep_their_record(tmp_path, mods):
    w = mods["world"]
    calls = []
    st = w.Stages(tmp_path, tick=calls.append)
    assert st.run("plan/x", lambda: {"images": 3})["images"] == 3
    again = w.Stages(tmp_path, tick=calls.append).run("plan/x", lambda: {"images": 99})
    assert again["images"] == 3 and calls == ["plan/x"] and json.loads(st.stamp("plan/x").read_text())["images"] == 3


def test_unit_scores_keep_order(mods):
    t = mods["targets"]
    assert t.unit_scores(np.array([2.0, 4.0, 3.0])).tolist() == [0.0, 1.0, 0.5]
    assert t.unit_scores(np.array([1.0, 1.0])).tolist() == [0.5, 0.5]
    assert t.unit_scores(np.array([1.0, np.nan, 3.0])).tolist() == [0.0, 0.0, 1.0]


@pytest.fixture(scope="module")
def strip_world(tmp_path_factory):
    from ofs_mission.captures import save_captures
    from ofs_mission.geo.camera import load_camera
    from ofs_mission.reacq.synthetic import DEMO_BOXES, DEMO_ORIGIN, box_world_samples, facade_targets, survey_captures
    from ofs_mission.reacq.targets import save_targets
    from ofs_mission.settings import PlanSettings

    root = tmp_path_factory.mktemp("strips")
    camera = load_camera("mini4pro")
    surface = box_world_samples(list(DEMO_BOXES), 70.0, 2.0)
    save_captures(survey_captures(DEMO_ORIGIN, 80.0, camera, PlanSettings(altitude_m=80, front_overlap=0.7,
                                                                           side_overlap=0.6)), root / "captures.json")
    targets = facade_targets(surface, 30, DEMO_ORIGIN, seed=1)
    save_targets(targets, root / "targets.json")
    return root, camera, surface, targets


def test_strip_baselines_share_targets_and_budget(strip_world, mods):
    from ofs_mission.reacq.config import ReacqLimits
    from ofs_mission.reacq.synthetic import DEMO_BOXES, box_mesh

    root, camera, surface, targets = strip_world
    st, t = mods["strips"], mods["truth"]
    limits = ReacqLimits(n_targets=24, max_images=60, max_path_m=1e5, max_time_s=1e5)
    made = st.strip_missions(root / "targets.json", root, surface, camera, limits, 45,
                             t.MeshRays(*box_mesh(list(DEMO_BOXES))))
    top24 = {str(r.id) for r in sorted(targets.regions, key=lambda r: -r.error)[:24]}
    assert set(made) == {"five-direction", "nearest-view"}
    for name, (mission, ids) in made.items():
        n = st.mission_numbers(mission)
        assert 30 <= n["images"] <= 45, name  # the budget, nearly filled
        assert set(ids) == top24, name  # around the same (planner-selected) targets
    five = made["five-direction"][0]
    pitches = {round(leg.gimbal_pitch_deg) for leg in five.legs}
    assert pitches <= {-90, -45} and len(five.legs) >= 2  # local nadir / oblique grid rows only
    near = made["nearest-view"][0]
    assert all(leg.kind == "reacquisition" for leg in near.legs)


def test_images_a_scan_needs_for_a_gain(mods):
    m = mods["metrics"]
    scans = [(60, 0.4), (40, 0.1), (80, 0.9)]
    assert m.images_for_gain(0.25, scans) == pytest.approx(50.0)  # halfway between 40 and 60 images
    assert m.images_for_gain(0.9, scans) == pytest.approx(80.0)
    assert m.images_for_gain(0.05, scans) == 40.0  # the smallest scan already does better
    assert m.images_for_gain(1.2, scans) is None  # no measured scan reaches it
    assert m.images_for_gain(float("nan"), scans) is None


def test_truth_cameras_move_into_the_model_frame(mods):
    from ofs_mission.recon.geometry.align import Sim3

    t = mods["truth"]
    pose = t.candidate_poses(ONE_BUILDING, 1)[0]
    views = t.TruthViews((pose,), (np.zeros((2, 2, 3), np.uint8),), (np.ones((2, 2), bool),), np.eye(3), (2, 2))
    shift = Sim3(scale=1.0, rotation=tuple(map(tuple, np.eye(3))), translation=(0.0, 0.0, 0.7))
    (m,) = t.model_cameras(views, shift, lambda p: p + np.array([5.0, -3.0, 0.0]))
    centre = -m[:3, :3].T @ m[:3, 3]
    assert centre == pytest.approx(np.array(pose.position_m) + [5.0, -3.0, 0.7])
    assert m[:3, :3] == pytest.approx(t.world_to_camera(pose)[:3, :3])
