"""SfM works on the synthetic world: SIFT matches triangulated with the true poses land on the mesh.

A small version of ``benchmarks/eval_scene_sfm.py`` (142 images at 640×480 there): 20 central
captures of a seeded block at 320×240. With the old 1–4 m periodic tiles 16 % of these points lay
more than 1 m from the mesh (167 points); with the aperiodic materials about 6 % (≈ 340 points).
"""

from __future__ import annotations

import numpy as np
import pytest

from ofs_mission.geo.area import load_area
from ofs_mission.geo.camera import load_camera
from ofs_mission.settings import PlanSettings
from ofs_mission.sitl.capture.sfm_probe import ProbeOptions, mesh_distance, probe_captures
from ofs_mission.sitl.capture.shots import central_shots, shots_from_mission
from ofs_mission.sitl.capture.simulate import CaptureOptions, simulate_captures
from ofs_mission.sitl.scene.materials import material_id
from ofs_mission.sitl.scene.world import generate_scene
from ofs_mission.survey import plan_survey

pytest.importorskip("pycolmap")


@pytest.fixture(scope="module")
def probed(tmp_path_factory):
    root = tmp_path_factory.mktemp("sfm")
    scene = generate_scene(3, (200.0, 200.0), "block", max_height_m=60.0)
    mission = plan_survey(load_area(scene.area_geojson()), load_camera("mini4pro"), PlanSettings(altitude_m=70))
    shots = central_shots(shots_from_mission(mission), scene.frame, 20)
    simulate_captures(mission, scene, shots, root / "cap", CaptureOptions(width_px=320, truth_maps=False))
    result = probe_captures(root / "cap", scene, root / "work", ProbeOptions(mapping=False))
    return scene, shots, root, result


def test_capture_sfm_central_shots_see_the_centre_from_every_direction(probed):
    scene, shots, _root, _result = probed
    assert len(shots) == 20
    assert len({round(s.gimbal_pitch_deg) for s in shots}) == 2  # nadir and obliques
    assert len({round(s.heading_deg) % 360 for s in shots if s.gimbal_pitch_deg > -80}) >= 3


def test_capture_sfm_truth_pose_points_lie_on_the_mesh(probed):
    _scene, _shots, _root, result = probed
    assert result.images == 20 and result.verified_pairs > 50
    assert result.truth_points > 200
    assert result.truth_outlier_fraction < 0.11
    assert result.truth_median_distance_m < 0.3


def test_capture_sfm_mesh_distance_is_exact_on_known_points(probed):
    scene, _shots, _root, _result = probed
    x1 = scene.extent_m[2]
    points = np.array([[x1 + 100.0, 0.0, 0.7], [x1 + 120.0, 10.0, -2.5]])  # over the open field of the margin
    dist, material = mesh_distance(scene, points)
    assert dist == pytest.approx([0.7, 2.5], abs=1e-3)
    assert np.all(material == material_id("field"))
