"""Reading a real run (geometry, images, error maps), known-pose retriangulation and a run's samples."""

import json

import numpy as np
import pycolmap
import pytest

from ofs_mission.errors import ReconstructionError
from ofs_mission.quality.dataset_build import build_run_samples
from ofs_mission.quality.dataset_dir import load_dataset
from ofs_mission.quality.errors import QualityError
from ofs_mission.quality.labels import DELTA_G_MAX, TAU
from ofs_mission.quality.run_inputs import error_loader, error_map_paths, image_loader, load_geometry
from ofs_mission.recon.geometry.ply import read_points_ply
from ofs_mission.recon.geometry.triangulate_known import triangulate_known_poses


def test_views_follow_the_sparse_model(tiny_run):
    geo = load_geometry(tiny_run / "geometry", tiny_run / "captures")
    doc = json.loads((tiny_run / "geometry" / "geometry.json").read_text())
    solved = {e["name"]: e for e in doc["images"] if "centre_m" in e}
    assert len(geo.views) == len(solved) and len(geo.points) == doc["points"]["count"]
    for v in geo.views:
        np.testing.assert_allclose(v.centre, solved[v.name]["centre_m"], atol=1e-9)
        np.testing.assert_allclose(v.r_wc, np.asarray(solved[v.name]["cam_from_world"])[:, :3], atol=1e-9)
    # the points reproject onto their own observations: every point lands inside ≥ 2 images, in front
    inside = np.zeros(len(geo.points), int)
    for v in geo.views:
        uv, z = v.project(geo.points)
        inside += (z > 0) & (uv[:, 0] >= 0) & (uv[:, 0] < v.width_px) & (uv[:, 1] >= 0) & (uv[:, 1] < v.height_px)
    assert np.mean(inside >= 2) > 0.99
    assert geo.origin["alt_m"] == doc["frame"]["origin_alt_amsl_m"] and set(geo.legs) >= {0}
    assert image_loader(tiny_run / "captures", geo.views)(0).shape == (240, 320, 3)


def test_error_maps_are_upsampled_to_the_view(tiny_run):
    geo = load_geometry(tiny_run / "geometry", tiny_run / "captures")
    paths = error_map_paths(tiny_run / "splat", geo.views)
    assert all(p is not None and p.is_file() for p in paths)
    with np.load(paths[0]) as f:
        small = f["sq_error"].astype(np.float32)
    assert small.shape == (60, 80)
    big = error_loader(paths, geo.views)(0)
    np.testing.assert_array_equal(big, np.kron(small, np.ones((4, 4), np.float32)))


def test_known_pose_triangulation_uses_only_kept_images(tiny_run):
    names = sorted(im.name for im in pycolmap.Reconstruction(str(tiny_run / "geometry" / "sparse" / "0"))
                   .images.values())
    full = triangulate_known_poses(tiny_run / "geometry", tiny_run / "captures", names)
    n_run = len(read_points_ply(tiny_run / "geometry" / "points.ply"))
    assert abs(len(full.ids) - n_run) <= 0.05 * n_run  # all images: the run's own points again
    half = triangulate_known_poses(tiny_run / "geometry", tiny_run / "captures", names[::2])
    assert 0 < len(half.ids) < 0.8 * len(full.ids)
    assert half.track_length.max() <= len(names[::2]) and np.median(half.track_length) <= np.median(full.track_length)
    with pytest.raises(ReconstructionError, match="at least 2 posed images"):
        triangulate_known_poses(tiny_run / "geometry", tiny_run / "captures", names[:1])


def test_run_samples_base_sparse_and_cues(tiny_ds):
    (s,) = load_dataset(tiny_ds)  # what build_run_samples gave, through save_scene / load_scene
    n = len(s.regions)
    seen = s.valid.any(1)
    assert n > 100 and seen.mean() > 0.95 and np.isfinite(s.region_log10_mse[seen]).all()
    sp = s.sparse
    assert sp is not None and len(sp.r_drop) > 50 and set(np.unique(sp.variant)) <= {0, 1, 2}
    ok = sp.base_index >= 0
    assert ok.mean() > 0.8 and np.isnan(sp.target_log10_mse[~ok]).all()
    expected = s.region_log10_mse[sp.base_index[ok]] + DELTA_G_MAX * (1 - np.exp(-sp.r_drop[ok] / TAU))
    np.testing.assert_allclose(sp.target_log10_mse[ok], expected, rtol=1e-5, atol=1e-5)
    assert (sp.r_drop[ok] > 0).mean() > 0.5 and (sp.target_log10_mse[ok] >= expected - 1e-5).all()
    assert set(s.cues) >= {"confidence", "view_count", "track_length"} and len(s.cues["confidence"]) == n
    np.testing.assert_array_equal(s.cues["view_count"] > 0, seen)
    assert s.info["views"] > 30 and [v["variant"] for v in s.info["sparse"]][:2] == ["random", "direction"]


def test_not_a_run_directory(tmp_path):
    (tmp_path / "captures").mkdir()
    with pytest.raises(QualityError, match="missing geometry, splat"):
        build_run_samples(tmp_path)
