"""View quality terms, the 8°–60° angular response, the 35° kernel and the occlusion models."""

import math

import numpy as np
import pytest

from ofs_mission.reacq.surface import RayOccluder, splat_occluder
from ofs_mission.reacq.synthetic import Box, box_mesh, box_world_samples
from ofs_mission.reacq.view_quality import (
    Views,
    angular_response,
    distance_score,
    fov_score,
    gaussian_kernel,
    incidence_score,
    pair_support,
    view_quality,
)


def test_angular_response_is_zero_outside_8_to_60_degrees():
    r = angular_response(np.array([0.0, 7.9, 8.0, 34.0, 60.0, 60.1, 90.0]))
    assert r[[0, 1, 5, 6]].tolist() == [0.0, 0.0, 0.0, 0.0]
    assert r[3] == pytest.approx(1.0)
    assert r[2] == pytest.approx(0.0, abs=1e-12) and r[4] == pytest.approx(0.0, abs=1e-12)
    assert angular_response(21.0) == pytest.approx(math.sin(math.pi * 13 / 52))


def test_gaussian_kernel_35_degrees():
    assert gaussian_kernel(0.0) == 1.0
    assert gaussian_kernel(35.0) == pytest.approx(math.exp(-0.5))
    assert gaussian_kernel(70.0) == pytest.approx(math.exp(-2.0))


@pytest.mark.parametrize("heading, pitch", [(0.0, -90.0), (37.0, -45.0), (200.0, -30.0), (290.0, -60.0)])
def test_views_follow_the_camera_axes_convention(heading, pitch):
    from ofs_mission.geo.footprint import camera_axes

    v = Views.from_poses(np.zeros((1, 3)), heading, pitch, 0.5, 0.4)
    fwd, right, up = camera_axes(heading, pitch)
    assert v.fwd[0] == pytest.approx(fwd, abs=1e-12)
    assert v.right[0] == pytest.approx(right, abs=1e-12) and v.up[0] == pytest.approx(up, abs=1e-12)
    assert v.subset(np.array([0])).fwd[0] == pytest.approx(fwd, abs=1e-12)


def test_fov_score_centre_edge_and_behind():
    v = Views.from_poses(np.array([[0.0, 0.0, 50.0]]), 0.0, -90.0, 0.5, 0.4)
    pts = np.array([[0, 0, 0], [24.0, 0, 0], [26.0, 0, 0], [0, 0, 60.0], [0, 15.0, 0]], float)
    s = fov_score(v, pts)[0]
    assert s[0] == 1.0
    assert s[1] == pytest.approx((1 - 24 / 25) / 0.15)  # 4 % inside the border, ramp over 15 %
    assert s[2] == 0.0 and s[3] == 0.0  # outside the image / behind the camera
    assert s[4] == pytest.approx(1.0)  # image y: 15 / (50 · 0.4) = 0.75 of the half height


def test_incidence_is_confidence_weighted():
    dirs = np.array([[[0, -1.0, 0], [0, 1.0, 0], [0, -math.sqrt(0.5), math.sqrt(0.5)]]])
    normals = np.tile([0.0, -1.0, 0.0], (3, 1))
    assert incidence_score(dirs, normals, np.ones(3))[0].tolist() == pytest.approx([1.0, 0.0, math.sqrt(0.5)])
    assert incidence_score(dirs, normals, np.zeros(3))[0].tolist() == [1.0, 1.0, 1.0]
    half = incidence_score(dirs, normals, np.full(3, 0.5))[0]
    assert half[1] == pytest.approx(0.5)


def test_distance_score():
    s = distance_score(np.array([10.0, 30.0, 60.0, 300.0]), 30.0, 250.0)
    assert s.tolist() == [1.0, 1.0, 0.5, 0.0]


def test_pair_support_known_number():
    a = np.array([0.0, -1.0, 0.0])
    b = np.array([math.sin(math.radians(34)), -math.cos(math.radians(34)), 0.0])
    assert pair_support(np.float64(0.81), a, np.float64(0.64), b) == pytest.approx(0.72)
    assert pair_support(np.float64(1.0), a, np.float64(1.0), a) == 0.0


def test_box_blocks_the_view_behind_it():
    verts, tris = box_mesh([Box(-5, -5, 5, 5, 20)])
    occ = RayOccluder(verts, tris, tolerance_m=0.5)
    cam = np.array([[0.0, -50.0, 10.0]] * 2)
    pts = np.array([[0.0, 20.0, 2.0], [20.0, 20.0, 2.0]])
    assert occ.visible(cam, pts).tolist() == [False, True]


def test_splat_occluder_agrees_with_the_box_mesh(rng):
    boxes = [Box(-10, -10, 10, 10, 20)]
    samples = box_world_samples(boxes, 40.0, 2.0)
    exact = RayOccluder(*box_mesh(boxes), tolerance_m=0.5)
    splats = splat_occluder(samples)
    cams = np.column_stack([rng.uniform(-60, 60, 400), rng.uniform(-60, 60, 400), rng.uniform(15, 80, 400)])
    pts = samples.points[rng.choice(len(samples.points), 400)]
    agree = exact.visible(cams, pts) == splats.visible(cams, pts)
    assert agree.mean() >= 0.95


def test_view_quality_zeroes_occluded_views():
    boxes = [Box(-5, -5, 5, 5, 30)]
    samples = box_world_samples(boxes, 20.0, 2.0)
    occ = RayOccluder(*box_mesh(boxes), tolerance_m=0.5)
    views = Views.from_poses(np.array([[0.0, -40.0, 20.0], [0.0, 40.0, 20.0]]), 0.0, -30.0, 0.6, 0.5)
    target = np.array([[0.0, 7.0, 0.0]])  # ground just north of the box
    q, _ = view_quality(views, target, np.array([[0.0, 0.0, 1.0]]), np.ones(1), 30.0, 250.0, occ)
    q_free, _ = view_quality(views, target, np.array([[0.0, 0.0, 1.0]]), np.ones(1), 30.0, 250.0, None)
    assert q_free[0, 0] > 0 and q[0, 0] == 0.0  # the southern view looks through the box
    q_splat, _ = view_quality(views, target, np.array([[0.0, 0.0, 1.0]]), np.ones(1), 30.0, 250.0,
                              splat_occluder(samples))  # the box's own surface samples block the same view
    assert q_splat[0, 0] == 0.0 and np.array_equal(q_splat[1:], q_free[1:])  # and nothing else


def test_visible_pairs_match_the_dense_fov_score(rng):
    from ofs_mission.reacq import view_quality
    from ofs_mission.reacq.view_quality import visible_pairs

    pts = rng.uniform([-300, -300, 0], [300, 300, 40], (4000, 3))
    pos = rng.uniform([-200, -200, 30], [200, 200, 120], (60, 3))
    views = Views.from_poses(pos, rng.uniform(0, 360, 60), rng.uniform(-90, -20, 60), 0.7, 0.5)
    assert len(views) * len(pts) > view_quality.DENSE_PAIRS  # the binned path
    dense = fov_score(views, pts)
    vi, pi, fov = visible_pairs(views, pts)
    sparse = np.zeros_like(dense)
    sparse[vi, pi] = fov
    assert np.count_nonzero(dense) > 1000 and len(vi) == np.count_nonzero(dense)
    assert np.allclose(sparse, dense, atol=1e-9)
