"""Geometry building blocks with hand-checkable numbers: priors, footprint pairs, chunks, Sim(3),
confidence, PLY, executor (no rendering)."""

from __future__ import annotations

import numpy as np
import pytest

from ofs_mission.errors import ReconstructionError
from ofs_mission.recon.geometry.align import Sim3, chain_order, estimate_sim3
from ofs_mission.recon.geometry.chunks import split_chunks
from ofs_mission.recon.geometry.colmap_ops import median_move_m
from ofs_mission.recon.geometry.confidence import (
    NOISE_FLOOR_PX,
    UNCERTAINTY_SCALE_M,
    PointTable,
    max_triangulation_angle_deg,
    triangulation_sigma,
    uncertainty_confidence,
    uncertainty_m,
)
from ofs_mission.recon.geometry.executor import run_jobs
from ofs_mission.recon.geometry.pairs import footprint, footprint_pairs
from ofs_mission.recon.geometry.ply import read_points_ply, write_points_ply
from ofs_mission.recon.geometry.priors import PosePriorENU, rotation_from_gimbal
from ofs_mission.sitl.render.camera import CameraPose


def _prior(name: str, x: float, y: float, z: float = 60.0, yaw: float = 0.0, pitch: float = -90.0) -> PosePriorENU:
    r = rotation_from_gimbal(yaw, pitch)
    return PosePriorENU(name=name, centre_m=(x, y, z), rotation_wc=tuple(map(tuple, r)), width_px=400,
                        height_px=300, fx_px=300.0, fy_px=300.0, cx_px=200.0, cy_px=150.0,
                        sigma_xy_m=1.5, sigma_z_m=0.5)


@pytest.mark.parametrize(("yaw", "pitch"), [(0.0, -90.0), (37.0, -45.0), (270.0, -60.0)])
def test_prior_rotation_matches_the_renderer_camera(yaw, pitch):
    pose = CameraPose(position_m=(1.0, 2.0, 50.0), heading_deg=yaw, pitch_deg=pitch)
    assert np.allclose(rotation_from_gimbal(yaw, pitch), pose.world_to_camera()[:3, :3], atol=1e-12)


def test_nadir_footprint_is_the_hand_computed_rectangle():
    poly = footprint(_prior("a", 10.0, 20.0, z=60.0))
    # 400×300 px at f = 300 px from 60 m: 80 m × 60 m centred under the camera
    assert poly.area == pytest.approx(80.0 * 60.0, rel=1e-9)
    assert poly.centroid.x == pytest.approx(10.0) and poly.centroid.y == pytest.approx(20.0)


def test_footprint_pairs_grow_linearly_and_skip_disjoint_images():
    priors = [_prior(f"i{k}", 20.0 * k, 0.0) for k in range(60)]  # one strip, 20 m apart, 80 m footprints
    pairs = footprint_pairs(priors, k=4)
    assert (0, 1) in pairs and (0, 3) in pairs and (0, 4) not in pairs  # 4 × 20 m = 80 m: no overlap left
    assert len(pairs) <= 4 * len(priors) and all(j - i <= 3 for i, j in pairs)
    # opposite obliques over the same ground score ≤ 0.5 (axes 90° apart), same-direction ones ≈ overlap
    n = _prior("n", 0, -60, yaw=0.0, pitch=-45.0)
    s = _prior("s", 0, 60, yaw=180.0, pitch=-45.0)
    n2 = _prior("n2", 10, -60, yaw=0.0, pitch=-45.0)
    assert footprint_pairs([n, s, n2], k=2, min_score=0.5) == [(0, 2)]


def test_chunks_respect_the_cap_share_images_and_partition_the_cores():
    rng = np.random.default_rng(1)
    xy = rng.uniform(0, 300, size=(500, 2))
    chunks = split_chunks(xy, chunk_images=120, margin_m=25.0)
    assert len(chunks) >= 5 and all(len(c.images) <= 120 for c in chunks)
    cores = [set(c.core) for c in chunks]
    assert sum(map(len, cores)) == 500 and set().union(*cores) == set(range(500))
    shared = {(a.id, b.id): len(set(a.images) & set(b.images)) for a in chunks for b in chunks if a.id < b.id}
    order = chain_order({k: v for k, v in shared.items() if v}, [len(c.images) for c in chunks])
    assert [p for _, p in order].count(None) == 1  # every chunk is linked to the first through shared images
    for c in chunks:  # neighbours add at most 30 % of the core (at least 12), so slots stay ∝ images
        assert 12 <= len(c.images) - len(c.core) <= max(12, round(0.3 * len(c.core)))
    assert sum(len(c.images) for c in chunks) <= 1.3 * 500 + 12 * len(chunks)
    assert split_chunks(xy[:50], 120, 25.0)[0].images == tuple(range(50))
    with pytest.raises(ReconstructionError):
        split_chunks(xy, 2, 10.0)


def test_sim3_is_recovered_despite_outliers():
    rng = np.random.default_rng(2)
    src = rng.uniform(-50, 50, size=(200, 3))
    angle = np.radians(7.0)
    r = np.array([[np.cos(angle), -np.sin(angle), 0], [np.sin(angle), np.cos(angle), 0], [0, 0, 1]])
    truth = Sim3(scale=1.03, rotation=tuple(map(tuple, r)), translation=(2.0, -1.0, 0.5))
    tgt = truth.apply(src) + rng.normal(0, 0.02, src.shape)
    tgt[:60] += rng.uniform(-20, 20, size=(60, 3))  # 30 % gross outliers
    sim = estimate_sim3(src, tgt, max_error_m=0.2)
    assert sim is not None and sim.scale == pytest.approx(1.03, abs=2e-3)
    assert np.allclose(sim.rotation, r, atol=2e-3) and np.allclose(sim.translation, (2.0, -1.0, 0.5), atol=0.05)
    assert 130 <= sim.inliers <= 145 and sim.correspondences == 200
    assert estimate_sim3(src[:2], tgt[:2]) is None
    back = Sim3.from_pycolmap(truth.to_pycolmap())
    assert np.allclose(back.apply(src), truth.apply(src), atol=1e-9)


def _nadir_obs(point: np.ndarray, centres: np.ndarray, f: float = 100.0):  # type: ignore[no-untyped-def]
    r = np.diag([1.0, -1.0, -1.0])  # looking straight down (x right, y down in the image)
    xyz_cam = np.array([r @ (point - c) for c in centres])
    n = len(centres)
    return np.zeros(n, int), xyz_cam, np.repeat(r[None], n, axis=0), np.full(n, f), np.full(n, f)


def test_triangulation_sigma_is_the_hand_computed_two_view_covariance():
    # two nadir cameras at (±b, 0, h), f = 100 px, point at the origin: information (f/h)²·diag(2, 2, 2b²/h²),
    # so σ = (h/f)·sqrt(1/2 + 1/2 + h²/(2b²)); h = 10, b = 10: 0.1·sqrt(1.5)
    sigma = triangulation_sigma(*_nadir_obs(np.zeros(3), np.array([[-10.0, 0, 10], [10.0, 0, 10]])), n_points=1)
    assert sigma[0] == pytest.approx(0.1 * np.sqrt(1.5), rel=1e-9)
    # half the baseline: depth is worse fixed, h²/(2b²) = 2 → 0.1·sqrt(3)
    narrow = triangulation_sigma(*_nadir_obs(np.zeros(3), np.array([[-5.0, 0, 10], [5.0, 0, 10]])), n_points=1)
    assert narrow[0] == pytest.approx(0.1 * np.sqrt(3.0), rel=1e-9)
    # a third, central view adds (f/h)² to x and y only: diag(3, 3, 2) (f/h)² → 0.1·sqrt(1/3 + 1/3 + 1/2)
    three = triangulation_sigma(*_nadir_obs(np.zeros(3), np.array([[-10.0, 0, 10], [0.0, 0, 10], [10.0, 0, 10]])),
                                n_points=1)
    assert three[0] == pytest.approx(0.1 * np.sqrt(2 / 3 + 0.5), rel=1e-9)
    # one view cannot fix a point
    assert np.isinf(triangulation_sigma(*_nadir_obs(np.zeros(3), np.array([[0.0, 0, 10]])), n_points=1)[0])


def test_triangulation_sigma_keeps_points_apart():
    idx, xyz, r, fx, fy = _nadir_obs(np.zeros(3), np.array([[-10.0, 0, 10], [10.0, 0, 10]]))
    idx2, xyz2, r2, fx2, fy2 = _nadir_obs(np.zeros(3), np.array([[-5.0, 0, 10], [5.0, 0, 10]]))
    both = triangulation_sigma(np.r_[idx, idx2 + 1], np.r_[xyz, xyz2], np.r_[r, r2], np.r_[fx, fx2],
                               np.r_[fy, fy2], n_points=2)
    assert both == pytest.approx([0.1 * np.sqrt(1.5), 0.1 * np.sqrt(3.0)], rel=1e-9)


def test_confidence_falls_with_the_predicted_uncertainty():
    # σ per px 0.2 m, errors 0 and 0.7 px: (0 + 0.3)·0.2 = 0.06 m and (0.7 + 0.3)·0.2 = 0.2 m
    assert uncertainty_m(np.array([0.2, 0.2]), np.array([0.0, 0.7])) == pytest.approx(
        [0.2 * NOISE_FLOOR_PX, 0.2 * (0.7 + NOISE_FLOOR_PX)])
    c = uncertainty_confidence(np.array([0.0, UNCERTAINTY_SCALE_M, 1.0, np.inf]))
    assert c == pytest.approx([1.0, np.exp(-1.0), np.exp(-1.0 / UNCERTAINTY_SCALE_M), 0.0])
    # two cameras 20 m apart, 10 m above a point between them: 2·atan(10/10) = 90°
    angle = max_triangulation_angle_deg(np.zeros(3), np.array([[-10.0, 0, 10], [10.0, 0, 10]]))
    assert angle == pytest.approx(90.0)


def test_median_move_counts_only_cameras_in_both_models():
    before = {"a": np.zeros(3), "b": np.zeros(3), "c": np.zeros(3), "gone": np.zeros(3)}
    after = {"a": np.array([0.0, 0, 0.1]), "b": np.array([3.0, 4, 0]), "c": np.array([0.0, 0.3, 0]),
             "new": np.ones(3)}
    assert median_move_m(before, after) == pytest.approx(0.3)  # moves 0.1, 5, 0.3
    assert median_move_m(before, {"new": np.ones(3)}) == float("inf")


def test_points_ply_round_trips_and_open3d_reads_it(tmp_path):
    n = 50
    rng = np.random.default_rng(3)
    table = PointTable(ids=np.arange(n), xyz=rng.normal(size=(n, 3)) * 100, rgb=rng.integers(0, 255, (n, 3)),
                       track_length=rng.integers(2, 9, n), reprojection_error_px=rng.uniform(0, 2, n),
                       triangulation_angle_deg=rng.uniform(1, 40, n), confidence=rng.uniform(0, 1, n))
    write_points_ply(tmp_path / "p.ply", table)
    back = read_points_ply(tmp_path / "p.ply")
    assert np.array_equal(back["x"], table.xyz[:, 0]) and np.array_equal(back["track_length"], table.track_length)
    assert np.allclose(back["confidence"], table.confidence, atol=1e-7)
    o3d = pytest.importorskip("open3d")
    cloud = o3d.t.io.read_point_cloud(str(tmp_path / "p.ply"))
    assert np.allclose(cloud.point.positions.numpy(), table.xyz, atol=1e-6)
    assert np.allclose(cloud.point["confidence"].numpy().ravel(), table.confidence, atol=1e-6)


def test_in_process_executor_keeps_order_and_reports_each_result():
    seen: list[int] = []
    assert run_jobs(lambda x: x * x, [3, 1, 2], on_done=seen.append) == [9, 1, 4] and seen == [9, 1, 4]
