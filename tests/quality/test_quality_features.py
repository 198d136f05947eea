"""Per-view features against hand-computed values."""

import numpy as np
import pytest

from ofs_mission.quality.association import Association
from ofs_mission.quality.features_geometry import GEOMETRY_COLUMNS, RegionCues, geometry_features, region_frames
from ofs_mission.quality.features_image import IMAGE_COLUMNS, frame_luminance, image_features, patch_features
from ofs_mission.quality.regions import ConfidenceStats, Region, RegionSet
from ofs_mission.quality.views import View

S3 = np.sqrt(3.0)


def one_region() -> RegionSet:
    r = Region(id="0:0", chunk=0, centre_m=(0.0, 0.0, 0.0), normal=(0.0, 0.0, 1.0), eigenvalues_m2=(0.25, 0.25, 0.01),
               radius_m=1.0, point_count=100, confidence=ConfidenceStats(mean=0.7, min=0.2, median=0.75, std=0.1))
    return RegionSet((r,))


def assoc_for(views, region=0):
    m = len(views)
    uv_z = [v.project(np.zeros((1, 3))) for v in views]
    depth = np.array([z[0] for _, z in uv_z])
    return Association(region=np.full(m, region), view=np.arange(m), uv=np.array([uv[0] for uv, _ in uv_z]),
                       depth_m=depth, footprint_px=2 * 1.0 * 100 / depth, box=np.tile([0, 0, 4, 4], (m, 1)),
                       n_regions=1)


def col(features, name):
    return features[:, GEOMETRY_COLUMNS.index(name)]


def test_region_frame_is_right_handed_with_horizontal_t1():
    f = region_frames(np.array([[1.0, 0, 0], [0, 0, 1.0]]))
    np.testing.assert_allclose(f[0], [[0, 1, 0], [0, 0, 1], [1, 0, 0]], atol=1e-12)  # wall: t1 = y, t2 = up
    np.testing.assert_allclose(f[1], [[0, -1, 0], [1, 0, 0], [0, 0, 1]], atol=1e-12)  # ground
    assert np.linalg.det(f[0]) == pytest.approx(1.0)


def test_geometry_features_of_a_30_degree_oblique_view():
    # 20 m from the region, 30° from its normal, due south of it, looking straight at it (pitch −60°)
    v = View.from_angles("a", (0.0, -10.0, 10 * S3), 0.0, -60.0, width_px=64, height_px=48, fx_px=100.0)
    rs = one_region()
    f = geometry_features(rs, [v], assoc_for([v]))
    assert f.shape == (1, len(GEOMETRY_COLUMNS)) and f.dtype == np.float32
    # ground frame rows: t1 = −y, t2 = x, n = z; direction to the camera (0, −½, √3/2)
    np.testing.assert_allclose(f[0, :3], [0.5, 0.0, S3 / 2], atol=1e-6)
    np.testing.assert_allclose(f[0, 3:6], [-0.5, 0.0, -S3 / 2], atol=1e-6)  # optical axis points back at it
    assert col(f, "log10_distance_m")[0] == pytest.approx(np.log10(20.0))
    assert col(f, "incidence_deg")[0] == pytest.approx(30.0, abs=1e-4)
    assert col(f, "off_axis_deg")[0] == pytest.approx(0.0, abs=0.05)
    assert col(f, "gsd_m")[0] == pytest.approx(20.0 / 100.0)  # z-depth 20 m / f 100 px
    assert col(f, "gsd_slant_m")[0] == pytest.approx(0.2 / np.cos(np.radians(30)), rel=1e-5)
    assert col(f, "log10_footprint_px")[0] == pytest.approx(1.0)  # 2 m sphere at 20 m, f = 100: 10 px
    assert col(f, "conf_mean")[0] == pytest.approx(0.7) and col(f, "conf_min")[0] == pytest.approx(0.2)
    assert col(f, "log10_points")[0] == pytest.approx(2.0)
    assert col(f, "thickness")[0] == pytest.approx(0.1)  # √0.01 / 1 m
    assert col(f, "angular_spread_deg")[0] == pytest.approx(0.0, abs=0.05)  # one view: no spread


def test_cross_view_consistency_columns():
    # two views 30° either side of the normal in the x–z plane: each is 30° from their mean (the normal)
    a = View.from_angles("a", (10.0, 0.0, 10 * S3), 270.0, -60.0, width_px=64, height_px=48, fx_px=100.0)
    b = View.from_angles("b", (-10.0, 0.0, 10 * S3), 90.0, -60.0, width_px=64, height_px=48, fx_px=100.0)
    cues = RegionCues.from_points([np.array([0, 1, 2])], np.array([2, 3, 4]), np.array([0.5, 1.0, 1.5]),
                                  np.array([3.0, 6.0, 9.0]), normals=np.array([[0, 0, 1.0], [0, 0, 1.0], [1.0, 0, 0]]))
    colours = np.array([[0.2, 0.2, 0.2], [0.5, 0.6, 0.2]])
    f = geometry_features(one_region(), [a, b], assoc_for([a, b]), cues, patch_colour=colours)
    np.testing.assert_allclose(col(f, "direction_offset_deg"), [30.0, 30.0], atol=1e-4)
    np.testing.assert_allclose(col(f, "angular_spread_deg"), [30.0, 30.0], atol=1e-4)
    np.testing.assert_allclose(col(f, "log10_views"), [np.log10(2)] * 2, rtol=1e-6)
    assert col(f, "track_length_mean")[0] == pytest.approx(3.0)
    assert col(f, "reprojection_error_mean_px")[0] == pytest.approx(1.0)
    assert col(f, "triangulation_angle_mean_deg")[0] == pytest.approx(6.0)
    assert col(f, "normal_agreement")[0] == pytest.approx(np.hypot(1, 2) / 3)  # |(1, 0, 2)| / 3
    # median of two colours is their midpoint: each deviates by half their distance |(0.3, 0.4, 0)| / 2
    np.testing.assert_allclose(col(f, "photometric_deviation"), [0.25, 0.25], rtol=1e-6)


def test_patch_features_hand_computed():
    flat = np.full((8, 8, 3), 128, np.uint8)
    f = dict(zip(IMAGE_COLUMNS, patch_features(flat, 0.5), strict=True))
    assert f["mean_r"] == pytest.approx(128 / 255) and f["std_g"] == pytest.approx(0.0, abs=1e-7)
    assert f["gradient_energy"] == pytest.approx(0.0, abs=1e-12) and f["entropy_bits"] == 0.0
    assert f["saturation_mean"] == 0.0
    assert f["relative_luminance"] == pytest.approx(128 / 255 / 0.5, rel=1e-6)
    # a horizontal grey ramp rising 0.1 per pixel: dx² = 0.01, dy = 0
    ramp = np.repeat(np.repeat((np.arange(8) * 25.5).round().astype(np.uint8)[None, :, None], 4, 0), 3, 2)
    g = dict(zip(IMAGE_COLUMNS, patch_features(ramp, 0.5), strict=True))
    assert g["gradient_energy"] == pytest.approx(0.01, rel=0.02)
    # half black, half white: entropy 1 bit, half the pixels clipped and specular (white, unsaturated)
    half = np.zeros((4, 4, 3), np.uint8)
    half[:, 2:] = 255
    h = dict(zip(IMAGE_COLUMNS, patch_features(half, 0.5), strict=True))
    assert h["entropy_bits"] == pytest.approx(1.0)
    assert h["clipped_fraction"] == 0.5 and h["specular_fraction"] == 0.5
    assert h["std_r"] == pytest.approx(0.5)
    # pure red: saturation 1, Rec. 601 luminance 0.299
    red = np.zeros((2, 2, 3), np.uint8)
    red[..., 0] = 255
    assert patch_features(red, 1.0)[IMAGE_COLUMNS.index("saturation_mean")] == pytest.approx(1.0)
    assert frame_luminance(red) == pytest.approx(0.299)


def test_image_features_read_each_boxed_patch():
    image = np.zeros((10, 10, 3), np.uint8)
    image[:5, :5] = 200
    assoc = Association(region=np.array([0, 1]), view=np.array([0, 0]), uv=np.zeros((2, 2)), depth_m=np.ones(2),
                        footprint_px=np.full(2, 5.0), box=np.array([[0, 0, 5, 5], [5, 5, 10, 10]]), n_regions=2)
    loads = []
    f = image_features(assoc, lambda j: loads.append(j) or image)
    assert loads == [0]
    assert f[0, 0] == pytest.approx(200 / 255) and f[1, 0] == 0.0
    assert f[0, IMAGE_COLUMNS.index("frame_luminance")] == pytest.approx(0.25 * 200 / 255, rel=1e-5)


def test_summed_area_features_match_the_per_patch_reference():
    from ofs_mission.quality.features_image import boxes_features

    rng = np.random.default_rng(5)
    image = rng.integers(0, 256, (40, 50, 3), dtype=np.uint8)
    image[:10, :10] = 255  # clipped, specular corner
    boxes = np.array([[0, 0, 10, 10], [3, 4, 20, 31], [49, 39, 50, 40], [10, 0, 11, 25], [0, 0, 50, 40]])
    fast = boxes_features(image, boxes)
    lum = frame_luminance(image)
    ref = np.array([patch_features(image[v0:v1, u0:u1], lum) for u0, v0, u1, v1 in boxes])
    np.testing.assert_allclose(fast, ref, rtol=1e-4, atol=1e-5)
