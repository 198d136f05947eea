"""The vectorised / compiled hot paths give what the plain per-region loops give, and the shipped model is small."""

import numpy as np
import torch

from ofs_mission.quality.association import Association
from ofs_mission.quality.batching import pack_views
from ofs_mission.quality.depth import depth_from_points
from ofs_mission.quality.features_geometry import RegionCues, group_median, photometric_deviation
from ofs_mission.quality.loss import pairwise_rank_loss, view_rank_loss
from ofs_mission.quality.views import View


def random_assoc(rng, n=40, views=9):
    pairs = sorted({(int(r), int(v)) for r, v in zip(rng.integers(0, n, 300), rng.integers(0, views, 300),
                                                      strict=True)})
    region, view = (np.array(x) for x in zip(*pairs, strict=True))
    foot = rng.choice([4.0, 5.0, 6.0], len(region))  # repeated footprints: the view index breaks ties
    return Association(region=region, view=view, uv=np.zeros((len(region), 2)), depth_m=np.ones(len(region)),
                       footprint_px=foot, box=np.zeros((len(region), 4), int), n_regions=n + 3)


def test_pack_views_matches_the_per_region_loop():
    a = random_assoc(np.random.default_rng(1))
    feats = np.arange(len(a), dtype=np.float32)[:, None]
    p = pack_views(a, feats, feats, max_views=5)
    for r in range(a.n_regions):
        own = a.rows_of(r)
        own = own[np.lexsort((a.view[own], -a.footprint_px[own]))][:5]
        assert list(p.rows[r, :len(own)]) == list(own) and (p.rows[r, len(own):] == -1).all()
    assert not p.valid[-3:].any()  # the three regions nobody sees


def test_group_median_and_photometric_deviation_match_numpy():
    rng = np.random.default_rng(2)
    group = np.sort(rng.integers(0, 30, 200))
    colour = rng.random((200, 3))
    med = group_median(group, colour)
    for g in range(30):
        rows = group == g
        if rows.any():
            np.testing.assert_allclose(med[g], np.median(colour[rows], axis=0), atol=1e-15)
        else:
            assert np.isnan(med[g]).all()
    dev = photometric_deviation(group, colour, 30)
    ref = np.array([np.linalg.norm(colour[i] - np.median(colour[group == group[i]], axis=0)) for i in range(200)])
    np.testing.assert_allclose(dev, ref, atol=1e-12)


def test_region_cues_are_member_means():
    rng = np.random.default_rng(3)
    members = [np.array([0, 1, 2]), np.array([5]), np.array([2, 3, 4, 5])]
    track, err, ang = rng.random(6), rng.random(6), rng.random(6)
    normals = np.array([[0, 0, 1.0], [0, 0, 1], [1, 0, 0], [0, 0, 1], [0, 0, 1], [0, 0, -1]])
    c = RegionCues.from_points(members, track, err, ang, normals)
    np.testing.assert_allclose(c.track_length_mean, [track[m].mean() for m in members])
    np.testing.assert_allclose(c.triangulation_angle_mean_deg, [ang[m].mean() for m in members])
    # resultant length of unit normals: (2 up + 1 east)/3 → √5/3; one normal → 1; (east, up, up, down)/4 → 1/√8
    np.testing.assert_allclose(c.normal_agreement, [np.sqrt(5) / 3, 1.0, np.sqrt(2) / 4], atol=1e-12)


def test_point_zbuffer_keeps_the_nearest_point_per_square():
    view = View.from_angles("nadir", (0.0, 0.0, 10.0), 0.0, -90.0, width_px=20, height_px=10, fx_px=10.0)
    pts = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 5.0], [3.0, 0.0, 0.0], [100.0, 0.0, 0.0]])  # last: off-image
    d = depth_from_points(view, pts, splat_px=1)
    uv, z = view.project(pts[:3])
    c, r = np.floor(uv).astype(int).T
    assert d[r[0], c[0]] == 5.0 and d[r[0] - 1, c[0] + 1] == 5.0  # the nearer point (5 m) wins its 3 × 3 square
    assert d[r[2], c[2]] == 10.0 and np.isinf(d[0, 0])  # nothing at the corner
    squares = {(a + dr, b + dc) for a, b in ((r[0], c[0]), (r[2], c[2])) for dr in (-1, 0, 1) for dc in (-1, 0, 1)}
    assert np.isfinite(d).sum() == len(squares)  # only the two on-image points' squares are covered


def test_view_rank_loss_equals_the_grouped_pairwise_loss():
    torch.manual_seed(0)
    pred, target = torch.randn(7, 5), torch.rand(7, 5)
    ok = torch.rand(7, 5) > 0.3
    target[~ok] = float("nan")
    group = torch.arange(7)[:, None].expand(7, 5)[ok]
    ref = pairwise_rank_loss(pred[ok], target[ok], 0.02, group)
    assert torch.allclose(view_rank_loss(pred, target, ok, 0.02), ref, atol=1e-7)


def test_shipped_model_format_is_under_5_mb(tmp_path):
    from ofs_mission.quality.model import PredictorConfig, QualityPredictor, parameter_count
    from ofs_mission.quality.model_io import current_columns, load_model, score_arrays
    from ofs_mission.quality.training import Standardiser, save_checkpoint

    cols = current_columns()
    torch.manual_seed(0)
    model = QualityPredictor(PredictorConfig(region_dim=len(cols["region"]), geometry_dim=len(cols["geometry"]),
                                             image_dim=len(cols["image"]))).eval()
    assert 1.1e6 < parameter_count(model) < 1.3e6
    stats = {k: ((0.0,) * len(cols[c]), (1.0,) * len(cols[c]))
             for k, c in (("descriptors", "region"), ("geometry", "geometry"), ("image", "image"))}
    path = tmp_path / "m.pt"
    save_checkpoint(path, model, Standardiser(stats), columns=cols, half=True)
    assert path.stat().st_size <= 5_000_000
    loaded = load_model(path)
    rng = np.random.default_rng(0)
    d, g, i = (rng.normal(size=s).astype(np.float32) for s in ((6, 18), (6, 4, 25), (6, 4, 13)))
    valid = np.arange(4)[None, :] < np.array([1, 2, 3, 4, 4, 2])[:, None]
    with torch.no_grad():
        full = model(torch.from_numpy(d), torch.from_numpy(g), torch.from_numpy(i), torch.from_numpy(valid)).region
    np.testing.assert_allclose(score_arrays(loaded, d, g, i, valid), np.clip(full.numpy(), 0, 1), atol=2e-2)


def test_single_query_pooling_equals_multihead_attention():
    from ofs_mission.quality.model import single_query_attention

    torch.manual_seed(1)
    mha = torch.nn.MultiheadAttention(32, 4, batch_first=True).eval()
    with torch.no_grad():
        mha.in_proj_bias.normal_()
        mha.out_proj.bias.normal_()
        q, h = torch.randn(50, 32), torch.randn(50, 7, 32)
        pad = torch.rand(50, 7) > 0.6
        pad[:, 0] = False
        for mask in (pad, None):
            ref = mha(q[:, None], h, h, key_padding_mask=mask, need_weights=False)[0][:, 0]
            assert torch.allclose(single_query_attention(mha, q, h, mask), ref, atol=1e-5)


def test_frustum_culling_keeps_every_point_that_projects_into_the_image():
    from ofs_mission.quality.culling import CellIndex

    rng = np.random.default_rng(4)
    pts = np.column_stack([rng.uniform(-200, 200, (20000, 2)), rng.uniform(0, 30, 20000)])
    cells = CellIndex.build(pts, cell_m=8.0)
    assert sorted(cells.order) == list(range(len(pts)))
    for yaw, pitch in ((0, -90), (30, -45), (200, -20)):
        view = View.from_angles("v", (10.0, -5.0, 60.0), yaw, pitch, width_px=64, height_px=48, fx_px=60.0)
        uv, z = view.project(pts)
        inside = np.flatnonzero((z > 0) & (uv[:, 0] > -3) & (uv[:, 0] < 67) & (uv[:, 1] > -3) & (uv[:, 1] < 51))
        kept = cells.visible(view, margin_px=3)
        assert set(inside) <= set(kept.tolist()) and len(kept) < len(pts)
