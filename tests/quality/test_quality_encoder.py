"""The optional image encoder: a local torch.export file, patches cropped and embedded per observation."""

import numpy as np
import pytest
import torch

from ofs_mission.quality.association import Association
from ofs_mission.quality.encoder import encoder_features, load_encoder
from ofs_mission.quality.errors import QualityError


class MeanColour(torch.nn.Module):
    """Embedding = per-channel mean and max of the patch (easy to compute by hand)."""

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return torch.cat([x.mean((2, 3)), x.amax((2, 3))], 1)


def test_local_torchscript_encoder_embeds_each_patch(tmp_path):
    batch = torch.export.Dim("batch", min=1, max=4096)
    program = torch.export.export(MeanColour(), (torch.zeros(2, 3, 8, 8),), dynamic_shapes={"x": {0: batch}})
    torch.export.save(program, str(tmp_path / "enc.pt2"))
    enc = load_encoder(tmp_path / "enc.pt2", input_px=8)
    image = np.zeros((20, 20, 3), np.uint8)
    image[:10, :10] = (255, 0, 51)
    assoc = Association(region=np.array([0, 1]), view=np.array([0, 0]), uv=np.zeros((2, 2)), depth_m=np.ones(2),
                        footprint_px=np.ones(2), box=np.array([[0, 0, 10, 10], [10, 10, 20, 20]]), n_regions=2)
    f = encoder_features(assoc, lambda j: image, enc)
    assert f.shape == (2, 6)
    np.testing.assert_allclose(f[0], [1.0, 0.0, 0.2, 1.0, 0.0, 0.2], atol=1e-6)
    np.testing.assert_allclose(f[1], 0.0, atol=1e-6)
    one = Association(region=np.array([0]), view=np.array([0]), uv=np.zeros((1, 2)), depth_m=np.ones(1),
                      footprint_px=np.ones(1), box=np.array([[0, 0, 10, 10]]), n_regions=1)
    np.testing.assert_allclose(encoder_features(one, lambda j: image, enc), f[:1], atol=1e-6)  # a batch of one


def test_missing_or_bad_encoder_files_are_one_line_errors(tmp_path):
    with pytest.raises(QualityError, match="never downloaded"):
        load_encoder(tmp_path / "nope.pt")
    (tmp_path / "bad.pt").write_bytes(b"junk")
    with pytest.raises(QualityError, match="not a torch.export program"):
        load_encoder(tmp_path / "bad.pt")


def test_scene_samples_append_encoder_columns(tmp_path, wall_points, behind_box_view, scene_mesh):
    from ofs_mission.quality.association import AssociationOptions
    from ofs_mission.quality.dataset import load_scene, save_scene
    from ofs_mission.quality.depth import MeshDepth
    from ofs_mission.quality.encoder import PatchEncoder
    from ofs_mission.quality.features_image import IMAGE_COLUMNS
    from ofs_mission.quality.regions import build_regions
    from ofs_mission.quality.samples import scene_samples

    n = len(wall_points)
    regions = build_regions(wall_points, np.ones(n), normals=np.tile([1.0, 0, 0], (n, 1)))
    image = np.full((120, 160, 3), 51, np.uint8)
    v, t = scene_mesh
    s = scene_samples(regions, [behind_box_view], MeshDepth(v, t).depth, lambda j: image,
                      error_map=lambda j: np.full((120, 160), 0.01), options=AssociationOptions(min_footprint_px=2.0),
                      encoder=PatchEncoder(MeanColour(), input_px=4))
    assert s.image.shape[1] == len(IMAGE_COLUMNS) + 6
    np.testing.assert_allclose(s.image[:, len(IMAGE_COLUMNS):], 0.2, atol=1e-6)
    save_scene(tmp_path / "s.npz", "s", s)
    assert load_scene(tmp_path / "s.npz").image.shape[-1] == len(IMAGE_COLUMNS) + 6
