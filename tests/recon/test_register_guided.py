"""Prior-guided 2D–3D matching and the attitude check of ``ofs recon register``, on hand-built geometry:
a window-grid facade whose descriptors repeat, seen from 30 m with a 1.5 m-σ GNSS prior."""

from __future__ import annotations

import numpy as np
import pycolmap
import pytest

from ofs_mission.recon.geometry.register import attitude_spread_deg
from ofs_mission.recon.geometry.register_guided import (
    GuidedOptions,
    PointObservations,
    guided_matches,
    pnp,
    prior_windows,
    write_track_matches,
)

F, W, H = 300.0, 400, 300


def _camera() -> pycolmap.Camera:
    return pycolmap.Camera(model="PINHOLE", width=W, height=H, params=[F, F, W / 2, H / 2])


def _look_north(centre: np.ndarray, yaw_deg: float = 0.0) -> np.ndarray:
    """3×4 cam_from_world of a camera at ``centre`` looking north (+y), level, turned by ``yaw_deg``."""
    a = np.radians(yaw_deg)
    forward = np.array([np.sin(a), np.cos(a), 0.0])
    right = np.array([np.cos(a), -np.sin(a), 0.0])
    r = np.vstack([right, [0.0, 0.0, -1.0], forward])
    return np.hstack([r, (-r @ centre)[:, None]])


def _facade(rng: np.random.Generator) -> tuple[PointObservations, np.ndarray]:
    """Window corners every 1.5 m on a wall at y = 30 m (x −15…15, z 2…20); descriptors repeat every
    12 m along x and every 9 m up, so each descriptor occurs 5–9 times on the wall."""
    xs, zs = np.arange(-15.0, 15.01, 1.5), np.arange(2.0, 20.01, 1.5)
    motif = rng.normal(size=(8, 6, 128))
    xyz, desc = [], []
    for i, x in enumerate(xs):
        for k, z in enumerate(zs):
            xyz.append((x, 30.0, z))
            desc.append(motif[i % 8, k % 6])
    xyz = np.asarray(xyz)
    desc = np.asarray(desc, np.float32)
    desc /= np.linalg.norm(desc, axis=1, keepdims=True)
    seen = np.tile([0.0, -30.0, 40.0], (len(xyz), 1))  # the survey saw the wall from the south, above
    obs = PointObservations(np.arange(len(xyz)), xyz, seen, desc, {})
    return obs, desc


def _keypoints(obs: PointObservations, desc: np.ndarray, truth: np.ndarray, rng: np.random.Generator):
    pc = obs.xyz @ truth[:, :3].T + truth[:, 3]
    uv = pc[:, :2] / pc[:, 2:] * F + [W / 2, H / 2]
    inside = (uv[:, 0] >= 0) & (uv[:, 0] < W) & (uv[:, 1] >= 0) & (uv[:, 1] < H)
    ids = np.flatnonzero(inside)
    kp = uv[ids] + rng.normal(0.0, 0.3, (len(ids), 2))
    d = desc[ids] + rng.normal(0.0, 0.02, desc[ids].shape).astype(np.float32)
    return ids, kp, d / np.linalg.norm(d, axis=1, keepdims=True)


def test_guided_matching_resolves_a_repeated_facade_that_a_global_ratio_test_cannot():
    rng = np.random.default_rng(3)
    obs, desc = _facade(rng)
    truth = _look_north(np.array([0.5, 0.0, 11.0]))
    prior = _look_north(np.array([0.5 + 1.2, -0.9, 11.0 + 0.4]), yaw_deg=0.3)  # a 1.6 m, 0.3° GNSS/gimbal error
    ids, kp, d = _keypoints(obs, desc, truth, rng)
    assert len(ids) > 100
    # whole-image ratio test (what image-to-image matching does): every descriptor has twins
    dist = np.linalg.norm(d[:, None, :] - obs.descriptors[None, :, :], axis=2)
    two = np.sort(dist, axis=1)[:, :2]
    assert np.mean(two[:, 0] < 0.8 * two[:, 1]) < 0.05
    options = GuidedOptions()
    windows = prior_windows(obs, prior, _camera(), 1.5, options)
    # the wall lies 30.9 m ahead of the prior: 300 px × (3 × 1.5 m / 30.9 m + tan 1.5°) = 43.7 + 7.9 px
    assert windows.min() == pytest.approx(51.5, abs=0.2) and windows.max() < 52.0
    found = guided_matches(obs, kp, d, prior, _camera(), windows, options)
    right = sum(obs.point_ids[ids[j]] == pid for j, pid in found.items())
    assert len(found) >= 0.5 * len(ids) and right / len(found) >= 0.95
    idx = sorted(found)
    est = pnp(kp[idx], obs.xyz[[found[j] for j in idx]], _camera(), 4.0)
    m = est["cam_from_world"].matrix()
    assert np.linalg.norm(-m[:, :3].T @ m[:, 3] - np.array([0.5, 0.0, 11.0])) < 0.1  # from 1.6 m off
    # matched again in a tight window round that pose: (nearly) every visible corner, all right
    tight = guided_matches(obs, kp, d, m, _camera(), options.refine_window_px, options)
    assert len(tight) >= 0.95 * len(ids) and all(obs.point_ids[ids[j]] == pid for j, pid in tight.items())


def test_points_seen_only_from_the_far_side_are_not_candidates():
    rng = np.random.default_rng(4)
    obs, desc = _facade(rng)
    truth = _look_north(np.array([0.0, 0.0, 11.0]))
    ids, kp, d = _keypoints(obs, desc, truth, rng)
    behind = PointObservations(obs.point_ids, obs.xyz, np.tile([0.0, 60.0, 11.0], (len(obs.xyz), 1)),
                               obs.descriptors, {})  # observed from the north: > 60° from our ray
    assert guided_matches(behind, kp, d, truth, _camera(), 10.0, GuidedOptions()) == {}
    assert len(guided_matches(obs, kp, d, truth, _camera(), 10.0, GuidedOptions())) >= 0.95 * len(ids)


def test_attitude_spread_ignores_a_common_compass_bias_and_finds_the_turned_pose():
    from scipy.spatial.transform import Rotation

    priors = [Rotation.from_euler("zx", [yaw, -45.0], degrees=True).as_matrix() for yaw in (0, 90, 180, 270, 45)]
    bias = Rotation.from_euler("z", 2.0, degrees=True).as_matrix()  # the flight's compass: 2° off everywhere
    est = [p @ bias.T for p in priors]  # world→camera rotations turned by the bias about the world's up axis
    est[4] = est[4] @ Rotation.from_euler("y", 6.0, degrees=True).as_matrix()  # one pose turned 6° more
    spread = attitude_spread_deg({f"i{k}": e.T @ p for k, (e, p) in enumerate(zip(est, priors, strict=True))})
    assert max(spread[f"i{k}"] for k in range(4)) < 1e-6  # the common 2° bias is no spread
    assert spread["i4"] == pytest.approx(6.0, abs=1e-6)


def test_accepted_inliers_join_the_points_tracks_as_verified_matches(tmp_path):
    db = pycolmap.Database.open(tmp_path / "database.db")
    cam = db.write_camera(_camera())
    new, a, b, unposed = (db.write_image(pycolmap.Image(name=n, camera_id=cam)) for n in ("new", "a", "b", "u"))
    old = pycolmap.TwoViewGeometry()
    old.config = pycolmap.TwoViewGeometryConfiguration.CALIBRATED
    old.inlier_matches = np.array([[0, 5], [1, 6]], np.uint32)
    db.write_two_view_geometry(new, a, old)  # what image matching found for (new, a)
    z = np.zeros((2, 3))
    tracks = {10: [(a, 7), (b, 3), (unposed, 1)], 11: [(a, 6), (b, 4)]}
    obs = PointObservations(np.array([10, 11]), z, z, np.zeros((2, 128), np.float32), tracks)
    # keypoint 2 ↔ point 10 (a:7, b:3); keypoint 3 ↔ point 11 (a:6 is taken by keypoint 1 already)
    added = write_track_matches(db, new, [(2, 10), (3, 11)], obs, registered={a, b})
    assert added == 3
    assert np.asarray(db.read_two_view_geometry(new, a).inlier_matches).tolist() == [[0, 5], [1, 6], [2, 7]]
    assert np.asarray(db.read_two_view_geometry(b, new).inlier_matches).tolist() == [[3, 2], [4, 3]]
    assert db.read_two_view_geometry(new, b).config == pycolmap.TwoViewGeometryConfiguration.CALIBRATED
    assert not db.exists_two_view_geometry(new, unposed)  # only registered images of the track
    db.close()
