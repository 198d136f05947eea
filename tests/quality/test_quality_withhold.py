"""Withholding views for Sparse samples, and the r_drop that follows."""

import numpy as np
import pytest

from ofs_mission.quality.errors import QualityError
from ofs_mission.quality.labels import drop_fraction
from ofs_mission.quality.views import View
from ofs_mission.quality.withhold import keep_by_direction, keep_by_strip, keep_random


def view(yaw, pitch):
    return View.from_angles(f"{yaw}/{pitch}", (0, 0, 50), yaw, pitch, width_px=64, height_px=48, fx_px=50.0)


def test_keep_random_is_seeded_and_sized():
    a = keep_random(20, 0.25, seed=1)
    assert len(a) == 15 and np.array_equal(a, keep_random(20, 0.25, seed=1))
    assert not np.array_equal(a, keep_random(20, 0.25, seed=2))
    with pytest.raises(QualityError):
        keep_random(20, 1.0, seed=0)


def test_keep_by_direction_drops_one_oblique_direction_and_keeps_nadir():
    views = [view(0, -45), view(90, -45), view(180, -45), view(270, -45), view(0, -90), view(350, -45)]
    np.testing.assert_array_equal(keep_by_direction(views, 0.0, 30.0), [1, 2, 3, 4])  # 0° and 350° go


def test_keep_by_strip_and_drop_fraction():
    legs = [0, 0, 1, 1, 2]
    keep = keep_by_strip(legs, [1])
    np.testing.assert_array_equal(keep, [0, 1, 4])
    names = [f"v{i}" for i in range(5)]
    supporting = [{"v0", "v2", "v3"}, {"v4"}]
    np.testing.assert_allclose(drop_fraction(supporting, {names[i] for i in keep}), [2 / 3, 0.0])
