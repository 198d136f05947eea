"""Base labels from error maps, the Sparse label formula, region matching and the [0, 1] normalisation."""

import io

import numpy as np
import pytest

from ofs_mission.quality.association import Association
from ofs_mission.quality.errors import QualityError
from ofs_mission.quality.labels import (
    TargetNormaliser,
    base_labels,
    drop_fraction,
    load_error_map,
    match_regions,
    sparse_target,
)


def test_error_map_round_trips_the_splat_stage_npz(tmp_path):
    err = np.arange(12, dtype=np.float32).reshape(3, 4) / 100
    buf = io.BytesIO()
    np.savez_compressed(buf, sq_error=err.astype(np.float16), psnr_corrected_db=20.0, held_out=False)
    (tmp_path / "a.npz").write_bytes(buf.getvalue())
    np.testing.assert_allclose(load_error_map(tmp_path / "a.npz"), err, rtol=1e-3)
    (tmp_path / "b.npz").write_bytes(b"junk")
    with pytest.raises(QualityError, match="not a squared-error map"):
        load_error_map(tmp_path / "b.npz")


def test_base_labels_pool_pixels_per_region_and_average_per_view():
    # view 0: error 0.01 everywhere; view 1: 0.01 on the left half, 0.1 on the right half
    maps = [np.full((4, 8), 0.01), np.concatenate([np.full((4, 4), 0.01), np.full((4, 4), 0.1)], 1)]
    # region 0 seen by view 0 (2×2 box) and view 1 (4×2 box straddling the halves); region 1 by nobody;
    # region 2 by view 1 on the right half (2×2)
    assoc = Association(region=np.array([0, 0, 2]), view=np.array([0, 1, 1]), uv=np.zeros((3, 2)),
                        depth_m=np.ones(3), footprint_px=np.ones(3),
                        box=np.array([[0, 0, 2, 2], [2, 0, 6, 2], [6, 2, 8, 4]]), n_regions=3)
    lab = base_labels(assoc, lambda j: maps[j])
    np.testing.assert_allclose(lab.view_pixels, [4, 8, 4])
    np.testing.assert_allclose(lab.view_log10_mse, np.log10([0.01, 0.055, 0.1]))
    # region 0 pools 4 px at 0.01 and 8 px averaging 0.055: (0.04 + 0.44) / 12 = 0.04
    assert lab.region_log10_mse[0] == pytest.approx(np.log10(0.04))
    assert np.isnan(lab.region_log10_mse[1])
    assert lab.region_log10_mse[2] == pytest.approx(-1.0)


def test_sparse_formula_hand_computed():
    # r_drop = τ: Δg_max (1 − e⁻¹) = 0.22 × 0.6321206 = 0.1390665
    assert sparse_target(-2.0, 0.06)[()] == pytest.approx(-2.0 + 0.1390665, abs=1e-7)
    np.testing.assert_allclose(sparse_target([-1.5, -1.5, -1.5], [0.0, 0.5, 1.0]),
                               [-1.5, -1.5 + 0.22 * (1 - np.exp(-0.5 / 0.06)), -1.5 + 0.22 * (1 - np.exp(-1 / 0.06))])
    assert sparse_target(0.0, 1.0)[()] == pytest.approx(0.22, abs=1e-7)  # saturates at Δg_max
    with pytest.raises(QualityError):
        sparse_target(0.0, 1.5)


def test_drop_fraction_and_matching():
    base = [{"a", "b", "c", "d"}, {"a"}, set()]
    np.testing.assert_allclose(drop_fraction(base, kept={"a", "b"}), [0.5, 0.0, 0.0])
    base_c = np.array([[0, 0, 0], [10, 0, 0.0]])
    np.testing.assert_array_equal(match_regions(np.array([[9.5, 0, 0], [5, 5, 0.0], [0.2, 0, 0]]), base_c, 1.0),
                                  [1, -1, 0])


def test_normalisation_is_order_preserving_into_unit_interval():
    norm = TargetNormaliser.fit(np.arange(101.0))  # quantile knots at 0, 1, …, 100
    np.testing.assert_allclose(norm([-5.0, 0.0, 25.0, 37.5, 100.0, 1e6]), [0, 0, 0.25, 0.375, 1, 1])
    rng = np.random.default_rng(0)
    train = rng.normal(-2, 0.4, 500)
    norm = TargetNormaliser.fit(train)
    x = np.sort(rng.normal(-2, 0.6, 300))
    y = norm(x)
    assert (np.diff(y) >= 0).all() and y.min() >= 0 and y.max() <= 1
    inside = (x > train.min()) & (x < train.max())
    assert (np.diff(y[inside]) > 0).all()  # strictly increasing within the training range
    assert TargetNormaliser.from_dict(norm.to_dict()) == norm
    # repeated knots (many equal training values) still give a function
    tied = TargetNormaliser.fit([0, 0, 0, 0, 1])
    assert 0 <= float(tied(0.0)) <= 1 and tied(1.0) == 1.0
    with pytest.raises(QualityError):
        TargetNormaliser.fit([3.0, 3.0])


def test_sparse_labels_match_and_penalise_withheld_support():
    from ofs_mission.quality.labels import sparse_labels

    # Base: region 0 seen by views 0–3, region 1 by views 2–3; views 0 and 1 withheld
    assoc = Association(region=np.array([0, 0, 0, 0, 1, 1]), view=np.array([0, 1, 2, 3, 2, 3]),
                        uv=np.zeros((6, 2)), depth_m=np.ones(6), footprint_px=np.ones(6),
                        box=np.zeros((6, 4), int), n_regions=2)
    base_c = np.array([[0.0, 0, 0], [10.0, 0, 0]])
    lab = sparse_labels(base_c, assoc, np.array([-2.0, -2.5]), np.array([[0.3, 0, 0], [10.1, 0, 0], [50.0, 0, 0]]),
                        kept_views=[2, 3], max_distance_m=1.0)
    np.testing.assert_array_equal(lab.base_index, [0, 1, -1])
    np.testing.assert_allclose(lab.r_drop[:2], [0.5, 0.0])
    assert lab.g_sparse[0] == pytest.approx(-2.0 + 0.22 * (1 - np.exp(-0.5 / 0.06)))
    assert lab.g_sparse[1] == pytest.approx(-2.5)  # nothing it relied on was withheld
    assert np.isnan(lab.g_sparse[2]) and np.isnan(lab.r_drop[2])
