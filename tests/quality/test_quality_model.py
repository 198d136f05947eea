"""The Quality Predictor and its loss: size, shapes, padding mask, determinism, and that it can learn."""

import numpy as np
import pytest
import torch

from ofs_mission.quality.association import Association
from ofs_mission.quality.batching import REGION_COLUMNS, pack_views, region_descriptors
from ofs_mission.quality.features_geometry import GEOMETRY_COLUMNS
from ofs_mission.quality.features_image import IMAGE_COLUMNS
from ofs_mission.quality.loss import LossConfig, pairwise_rank_loss, quality_loss
from ofs_mission.quality.model import PredictorConfig, QualityPredictor, parameter_count
from ofs_mission.quality.regions import build_regions

R, G, IM = len(REGION_COLUMNS), len(GEOMETRY_COLUMNS), len(IMAGE_COLUMNS)


@pytest.fixture(autouse=True)
def one_torch_thread():
    """Tiny tensors: threads only contend on the shared machine."""
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


def make_model(seed=0, **kw):
    torch.manual_seed(seed)
    return QualityPredictor(PredictorConfig(region_dim=R, geometry_dim=G, image_dim=IM, **kw)).eval()


def batch(b=5, v=6, seed=1):
    g = torch.Generator().manual_seed(seed)
    valid = torch.arange(v)[None, :] < torch.randint(1, v + 1, (b,), generator=g)[:, None]
    return (torch.randn(b, R, generator=g), torch.randn(b, v, G, generator=g), torch.randn(b, v, IM, generator=g),
            valid)


def test_default_size_is_about_1_2_million_parameters():
    n = parameter_count(make_model())
    print(f"Quality Predictor parameters: {n:,}")
    assert 1.1e6 <= n <= 1.3e6


def test_output_shapes():
    out = make_model()(*batch())
    assert out.region.shape == (5,) and out.branch_estimates.shape == (5, 2) and out.view.shape == (5, 6, 2)


def test_padded_views_do_not_change_the_output():
    model = make_model()
    region, geo, img, valid = batch(b=3, v=4)
    valid[:] = torch.tensor([True, True, True, False])
    with torch.no_grad():
        ref = model(region, geo[:, :3], img[:, :3], valid[:, :3]).region
        junk_g, junk_i = geo.clone(), img.clone()
        junk_g[:, 3], junk_i[:, 3] = 1e3, float("nan")
        padded = model(region, torch.cat([junk_g, torch.randn(3, 5, G)], 1),
                       torch.cat([junk_i, torch.randn(3, 5, IM)], 1),
                       torch.cat([valid, torch.zeros(3, 5, dtype=torch.bool)], 1)).region
    torch.testing.assert_close(padded, ref, atol=1e-5, rtol=1e-5)
    with pytest.raises(ValueError, match="at least one valid view"):
        model(region, geo, img, torch.zeros_like(valid))


def test_same_seed_same_model_and_output():
    x = batch()
    with torch.no_grad():
        a, b, c = make_model(7)(*x).region, make_model(7)(*x).region, make_model(8)(*x).region
    torch.testing.assert_close(a, b, atol=0, rtol=0)
    assert not torch.allclose(a, c)


def test_rank_loss_hand_computed():
    # one ordered pair (target 1 > 0): softplus(−(p₀ − p₁)) = log(1 + e^{−1}) for p = (1, 0)
    loss = pairwise_rank_loss(torch.tensor([1.0, 0.0]), torch.tensor([1.0, 0.0]), margin=0.02)
    assert float(loss) == pytest.approx(np.log1p(np.exp(-1.0)), rel=1e-6)
    # pairs inside the margin, or in other groups, carry no signal
    assert float(pairwise_rank_loss(torch.tensor([0.0, 1.0]), torch.tensor([0.51, 0.5]), margin=0.02)) == 0.0
    assert float(pairwise_rank_loss(torch.tensor([0.0, 1.0]), torch.tensor([1.0, 0.0]), 0.02,
                                    group=torch.tensor([0, 1]))) == 0.0


def test_overfits_a_tiny_dataset():
    torch.manual_seed(0)
    b, v = 16, 4
    region, geo, img, valid = batch(b=b, v=v, seed=3)
    target = torch.sigmoid(region[:, 0] + geo[:, 0, 0])  # a learnable function of the inputs, in (0, 1)
    view_target = target[:, None].expand(b, v).clone()
    model = make_model(0, d_model=16, ff_dim=32, fusion_dim=16).train()
    opt = torch.optim.Adam(model.parameters(), lr=1e-2)
    first = last = None
    for _ in range(120):
        opt.zero_grad()
        terms = quality_loss(model(region, geo, img, valid), target, view_target, valid, LossConfig())
        terms["total"].backward()
        opt.step()
        last = {k: float(t.detach()) for k, t in terms.items()}
        first = first or last
    model.eval()
    with torch.no_grad():
        pred = model(region, geo, img, valid).region
    from scipy.stats import spearmanr

    assert last["reg"] < 0.05 * first["reg"] and last["rank"] < first["rank"]
    assert float((pred - target).abs().mean()) < 0.03
    assert spearmanr(pred.numpy(), target.numpy()).statistic > 0.95


def test_descriptors_and_packing_from_regions():
    pts = np.column_stack([np.repeat(np.arange(6.0), 6), np.tile(np.arange(6.0), 6), np.zeros(36)])
    regions = build_regions(pts, np.ones(36))
    n = len(regions)
    # region 0 seen by views 2, 0, 1 with footprints 5, 9, 7; every other region by view 0 only
    region = np.array([0, 0, 0, *range(1, n)])
    view = np.array([0, 1, 2, *([0] * (n - 1))])
    foot = np.array([9.0, 7.0, 5.0, *([4.0] * (n - 1))])
    m = len(region)
    assoc = Association(region=region, view=view, uv=np.zeros((m, 2)), depth_m=np.ones(m), footprint_px=foot,
                        box=np.zeros((m, 4), int), n_regions=n)
    geo = np.arange(m * G, dtype=np.float32).reshape(m, G)
    img = np.ones((m, IM), np.float32)
    desc = region_descriptors(regions, assoc, geo)
    assert desc.shape == (n, R)
    assert desc[0, REGION_COLUMNS.index("log10_views")] == pytest.approx(np.log10(3))
    packed = pack_views(assoc, geo, img, max_views=2)
    assert packed.geometry.shape == (n, 2, G)
    np.testing.assert_array_equal(packed.rows[0], [0, 1])  # the two largest footprints
    np.testing.assert_array_equal(packed.valid[1], [True, False])
    assert (packed.geometry[1, 1] == 0).all()


def test_packing_without_any_observation_gives_padding_only():
    empty = Association(region=np.zeros(0, int), view=np.zeros(0, int), uv=np.zeros((0, 2)), depth_m=np.zeros(0),
                        footprint_px=np.zeros(0), box=np.zeros((0, 4), int), n_regions=3)
    packed = pack_views(empty, np.zeros((0, G), np.float32), np.zeros((0, IM), np.float32), max_views=4)
    assert packed.geometry.shape == (3, 4, G) and packed.image.shape == (3, 4, IM) and not packed.valid.any()
