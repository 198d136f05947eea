"""Support measures, input conversion of the initial captures, and input validation."""

import math

import numpy as np
import pytest

from ofs_mission.errors import ReacquisitionError
from ofs_mission.reacq.config import ReacqConfig, ReacqLimits
from ofs_mission.reacq.metrics import best_pair_support, canonical_directions, directional_support
from ofs_mission.reacq.plan import existing_views
from ofs_mission.reacq.surface import load_surface
from ofs_mission.reacq.synthetic import DEMO_ORIGIN
from ofs_mission.reacq.view_quality import gaussian_kernel


def test_canonical_directions_stay_above_the_horizon():
    up = canonical_directions(np.array([0.0, 0.0, 1.0]))
    wall = canonical_directions(np.array([0.0, -1.0, 0.0]))
    assert len(up) == 9 and len(wall) == 6
    assert np.all(wall[:, 2] >= -0.09)
    assert np.allclose(np.linalg.norm(wall, axis=1), 1.0)


def test_directional_support_known_number():
    a = math.radians(17.0)
    hu = np.array([[[math.sin(a), 0.0, math.cos(a)], [-math.sin(a), 0.0, math.cos(a)]]])  # 34° pair about "up"
    hq = np.ones((1, 2))
    d = directional_support(hq, hu, np.array([[0.0, 0.0, 1.0]]))
    assert d[0] == pytest.approx((1.0 + 8 * gaussian_kernel(45.0)) / 9.0, abs=1e-9)
    assert best_pair_support(hq, hu)[0] == pytest.approx(1.0)
    assert directional_support(hq[:, :1], hu[:, :1], np.array([[0.0, 0.0, 1.0]]))[0] == 0.0


def test_existing_views_are_in_the_targets_frame(captures):
    views = existing_views(captures, DEMO_ORIGIN)
    rec = captures.records[5]
    x, y = DEMO_ORIGIN.frame().to_local(rec.lon_deg, rec.lat_deg)
    assert views.pos[5] == pytest.approx([x, y, rec.alt_rel_m], abs=1e-6)
    assert views.fwd[5] == pytest.approx([0.0, 0.0, -1.0], abs=1e-9)  # nadir survey
    assert views.tan_half_w[5] == pytest.approx(rec.width_px / (2 * rec.fx_px))
    assert existing_views(None, DEMO_ORIGIN) is None


def test_existing_views_shift_by_the_origin_altitude(captures):
    from ofs_mission.reacq.targets import TargetOrigin

    lower = TargetOrigin(lat_deg=DEMO_ORIGIN.lat_deg, lon_deg=DEMO_ORIGIN.lon_deg, alt_m=DEMO_ORIGIN.alt_m - 10.0)
    dz = existing_views(captures, lower).pos[:, 2] - existing_views(captures, DEMO_ORIGIN).pos[:, 2]
    assert dz == pytest.approx(np.full(len(dz), 10.0))


def test_surface_without_normals_is_refused(tmp_path):
    import open3d as o3d

    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.random.default_rng(0).random((10, 3))))
    o3d.io.write_point_cloud(str(tmp_path / "bare.ply"), pcd)
    with pytest.raises(ReacquisitionError, match="no normals"):
        load_surface(tmp_path / "bare.ply")


@pytest.mark.parametrize("kwargs, message", [
    ({"max_images": 0}, "max images"),
    ({"min_height_m": 50.0, "max_height_m": 40.0}, "min height"),
    ({"max_path_m": float("nan")}, "max_path_m"),
    ({"n_targets": 0}, "targets"),
])
def test_limits_are_validated(kwargs, message):
    with pytest.raises(ReacquisitionError, match=message):
        ReacqLimits(**kwargs)


def test_config_is_validated():
    with pytest.raises(ReacquisitionError, match="stereo"):
        ReacqConfig(stereo_min_deg=60.0, stereo_max_deg=8.0)
    with pytest.raises(ReacquisitionError, match="occlusion"):
        ReacqConfig(occlusion="voxel")


def test_view_direction_coverage_counts_observed_directions():
    from ofs_mission.reacq.metrics import view_direction_coverage

    up = np.array([[0.0, 0.0, 1.0]])
    c = canonical_directions(up[0])
    hu = c[None, :3]  # views exactly along three of the nine canonical directions
    assert view_direction_coverage(np.ones((1, 3)), hu, up)[0] == pytest.approx(3 / 9)
    assert view_direction_coverage(np.full((1, 3), 0.1), hu, up)[0] == 0.0  # too weak to count
