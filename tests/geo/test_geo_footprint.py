"""Footprints against hand-computed geometry: the QGC nadir oracle and a −45° oblique trapezoid."""

import math

import numpy as np
import pytest

from ofs_mission.errors import GeometryError
from ofs_mission.geo.footprint import compute_footprint


def test_nadir_oracle_gsd_and_size(oracle_camera):
    fp = compute_footprint(oracle_camera, 80.0, -90.0, 0.0)
    assert fp.gsd_cm_px == pytest.approx(2.800, abs=5e-4)
    xs, ys = fp.corners_m[:, 0], fp.corners_m[:, 1]
    assert xs.max() - xs.min() == pytest.approx(112.0, abs=1e-6)  # across the heading
    assert ys.max() - ys.min() == pytest.approx(84.0, abs=1e-6)  # along the heading
    assert np.allclose(fp.centre_m, 0.0, atol=1e-9)


def test_nadir_footprint_rotates_with_heading(oracle_camera):
    fp = compute_footprint(oracle_camera, 80.0, -90.0, 90.0)
    assert np.ptp(fp.corners_m[:, 0]) == pytest.approx(84.0) and np.ptp(fp.corners_m[:, 1]) == pytest.approx(112.0)


def test_oblique_trapezoid_matches_hand_computation(oracle_camera):
    h, pitch = 80.0, -45.0
    fp = compute_footprint(oracle_camera, h, pitch, 0.0)  # looking north
    half_v = math.atan(3000 * 6.3 / 4000 / 2 / 4.5)  # 27.70°
    assert fp.centre_m == pytest.approx([0.0, h], abs=1e-9)  # H / tan 45° ahead
    near_y, far_y = h / math.tan(math.radians(45) + half_v), h / math.tan(math.radians(45) - half_v)
    tl, tr, br, bl = fp.corners_m
    assert tl[1] == pytest.approx(far_y) and tr[1] == pytest.approx(far_y)
    assert bl[1] == pytest.approx(near_y) and br[1] == pytest.approx(near_y)
    # near corners: ray z = −sin45·(1 + tan(half_v)), x = ±(w/2f)·t
    t_near = h / (math.sin(math.radians(45)) * (1 + 0.525))
    assert br[0] == pytest.approx(0.7 * t_near) and bl[0] == pytest.approx(-0.7 * t_near)
    assert tr[0] - tl[0] > br[0] - bl[0]  # the far edge is wider: a trapezoid
    assert fp.gsd_cm_px == pytest.approx(2.8 / math.sin(math.radians(45)), rel=1e-9)


def test_oblique_looking_east_is_the_north_case_rotated(oracle_camera):
    north = compute_footprint(oracle_camera, 60.0, -40.0, 0.0).corners_m
    east = compute_footprint(oracle_camera, 60.0, -40.0, 90.0).corners_m
    assert east == pytest.approx(np.column_stack([north[:, 1], -north[:, 0]]))


@pytest.mark.parametrize("pitch", [-20.0, -27.0, 0.0])
def test_pitch_that_shows_the_horizon_is_refused(oracle_camera, pitch):
    with pytest.raises(GeometryError, match="puts the horizon in view"):
        compute_footprint(oracle_camera, 80.0, pitch, 0.0)


def test_pitch_outside_the_gimbal_range_is_refused(mini4pro):
    with pytest.raises(GeometryError, match="outside mini4pro's range"):
        compute_footprint(mini4pro, 80.0, -95.0, 0.0)
