"""End to end on truth geometry: wall + box → regions → views → features → packed tensors → Base labels → ê_r."""

import numpy as np
import torch

from ofs_mission.quality.association import AssociationOptions
from ofs_mission.quality.batching import REGION_COLUMNS
from ofs_mission.quality.depth import MeshDepth
from ofs_mission.quality.features_geometry import GEOMETRY_COLUMNS
from ofs_mission.quality.features_image import IMAGE_COLUMNS
from ofs_mission.quality.model import PredictorConfig, QualityPredictor
from ofs_mission.quality.regions import RegionOptions, build_regions
from ofs_mission.quality.samples import scene_samples


def test_scene_samples_feed_the_predictor(wall_points, behind_box_view, side_view, scene_mesh):
    n_pts = len(wall_points)
    regions = build_regions(wall_points, np.linspace(0.2, 1.0, n_pts), normals=np.tile([1.0, 0, 0], (n_pts, 1)),
                            options=RegionOptions(radius_scale=1.1))
    views = [behind_box_view, side_view]
    rng = np.random.default_rng(0)
    images = [rng.integers(0, 256, (120, 160, 3), dtype=np.uint8) for _ in views]
    # error map: 0.1 on the left half of the behind view, 0.001 elsewhere
    errors = [np.where(np.arange(160)[None, :] < 80, 0.1, 0.001) * np.ones((120, 1)), np.full((120, 160), 0.001)]
    v, t = scene_mesh
    s = scene_samples(regions, views, MeshDepth(v, t).depth, images.__getitem__, error_map=errors.__getitem__,
                      max_views=4, options=AssociationOptions(min_footprint_px=2.0))
    m, n = len(s.association), len(regions)
    assert s.geometry.shape == (m, len(GEOMETRY_COLUMNS)) and s.image.shape == (m, len(IMAGE_COLUMNS))
    assert s.descriptors.shape == (n, len(REGION_COLUMNS)) and np.isfinite(s.descriptors).all()
    assert np.isfinite(s.geometry).all() and np.isfinite(s.image).all()
    seen = s.association.view_counts() > 0
    assert np.isfinite(s.labels.region_log10_mse[seen]).all() and np.isnan(s.labels.region_log10_mse[~seen]).all()
    # the behind view's image right = +y (heading 270°): regions left of centre (y < 0) carry the 0.1 error
    only_behind = np.flatnonzero(s.association.view_counts() == 1)
    y = regions.centres()[:, 1]
    behind_rows = {int(r): row for row, r in enumerate(s.association.region) if s.association.view[row] == 0}
    left = [i for i in only_behind if i in behind_rows and y[i] < -3]
    right = [i for i in behind_rows if y[i] > 3]  # 0.001 in both views' maps there, however pooled
    assert left and right
    np.testing.assert_allclose(s.labels.region_log10_mse[left], -1.0, atol=1e-6)
    np.testing.assert_allclose(s.labels.region_log10_mse[right], -3.0, atol=1e-6)
    torch.manual_seed(0)
    model = QualityPredictor(PredictorConfig(region_dim=len(REGION_COLUMNS), geometry_dim=len(GEOMETRY_COLUMNS),
                                             image_dim=len(IMAGE_COLUMNS), d_model=16, ff_dim=32,
                                             fusion_dim=16)).eval()
    idx = np.flatnonzero(seen)
    with torch.no_grad():
        out = model(torch.from_numpy(s.descriptors[idx]), torch.from_numpy(s.packed.geometry[idx]),
                    torch.from_numpy(s.packed.image[idx]), torch.from_numpy(s.packed.valid[idx]))
    assert out.region.shape == (len(idx),) and torch.isfinite(out.region).all()


def test_scene_samples_round_trip_on_disk(tmp_path, wall_points, behind_box_view, scene_mesh):
    import json

    import pytest

    from ofs_mission.quality.dataset import load_scene, save_scene
    from ofs_mission.quality.errors import QualityError

    n_pts = len(wall_points)
    regions = build_regions(wall_points, np.ones(n_pts), normals=np.tile([1.0, 0, 0], (n_pts, 1)))
    image = np.full((120, 160, 3), 90, np.uint8)
    err = np.full((120, 160), 0.01)
    v, t = scene_mesh
    s = scene_samples(regions, [behind_box_view], MeshDepth(v, t).depth, lambda j: image, error_map=lambda j: err,
                      max_views=2, options=AssociationOptions(min_footprint_px=2.0))
    save_scene(tmp_path / "wall.npz", "wall", s)
    back = load_scene(tmp_path / "wall.npz")
    assert back.name == "wall" and back.regions.regions == regions.regions
    np.testing.assert_array_equal(back.geometry, s.packed.geometry)
    np.testing.assert_array_equal(back.valid, s.packed.valid)
    seen = s.packed.valid[:, 0]
    np.testing.assert_allclose(back.view_log10_mse[seen, 0], -2.0, atol=1e-4)
    assert np.isnan(back.view_log10_mse[:, 1]).all()  # one view: the second slot is padding
    # a file from a build with other feature columns is refused
    with np.load(tmp_path / "wall.npz") as data:
        arrays = {k: data[k] for k in data.files}
    meta = json.loads(str(arrays["meta"]))
    meta["columns"]["image"] = ["other"]
    arrays["meta"] = np.array(json.dumps(meta))
    np.savez(tmp_path / "old.npz", **arrays)
    with pytest.raises(QualityError, match="other feature columns"):
        load_scene(tmp_path / "old.npz")
