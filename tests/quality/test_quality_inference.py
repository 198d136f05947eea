"""The fast prediction path gives the bundled model's numbers: flat batched forward (float32 and bfloat16)
against a per-region reference forward of ``QualityPredictor``, vectorised packing and descriptors, and the
compact JSON writers."""

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import torch

from ofs_mission.fileio import NonFiniteJSONError, strict_json_dumps
from ofs_mission.quality import inference, outputs, regions_io
from ofs_mission.quality.batching import _shape_features
from ofs_mission.quality.errors import QualityError
from ofs_mission.quality.metrics import spearman
from ofs_mission.quality.model_io import UNOBSERVED_ERROR, load_model, predict_regions, raw_scores, score_arrays
from ofs_mission.quality.regions import build_regions
from ofs_mission.quality.training import from_payload, read_checkpoint

BUNDLED = Path(__file__).resolve().parents[2] / "quality" / "models" / "quality.pt"


@pytest.fixture(scope="module")
def bundled():
    return load_model(BUNDLED)


def _inputs(model, counts, seed=0, front=True):
    """Standardised-scale inputs around the model's training statistics; NaN in every padding slot."""
    rng = np.random.default_rng(seed)
    n, v = len(counts), 32

    def draw(name, shape):
        mean, std = (np.asarray(x, np.float32) for x in model.scaler.stats[name])
        return (mean + std * rng.normal(size=(*shape, len(mean)))).astype(np.float32)

    d, g, i = draw("descriptors", (n,)), draw("geometry", (n, v)), draw("image", (n, v))
    valid = np.arange(v)[None, :] < np.asarray(counts)[:, None]
    if not front:  # valid slots scattered: the path must find them itself
        valid = np.stack([rng.permutation(row) for row in valid])
    g[~valid], i[~valid] = np.nan, np.nan
    return d, g, i, valid


def _reference(model, d, g, i, valid):
    """One region at a time through ``QualityPredictor.forward``, with only its own valid views."""
    out = np.full(len(d), UNOBSERVED_ERROR)
    s = model.scaler
    with torch.no_grad():
        for k in np.flatnonzero(valid.any(1)):
            m = valid[k]
            res = model.model(s.apply("descriptors", d[k:k + 1]), s.apply("geometry", g[k:k + 1, m]),
                              s.apply("image", i[k:k + 1, m]), torch.ones(1, int(m.sum()), dtype=torch.bool))
            out[k] = float(res.region[0])
    return out


@pytest.mark.parametrize("front", [True, False])
def test_bundled_model_batched_path_equals_per_region_forward(bundled, front):
    counts = [0, 1, 2, 3, 5, 8, 10, 10, 10, 11, 17, 32, 32, 1, 4, 10, 0, 24]
    d, g, i, valid = _inputs(bundled, counts, front=front)
    ref = _reference(bundled, d, g, i, valid)
    got = raw_scores(bundled, d, g, i, valid, batch_slots=40, precision="fp32")  # several batches per view count
    assert np.abs(got - ref).max() <= 1e-4
    assert np.ptp(ref[valid.any(1)]) > 0.05  # the check is not on a constant output
    assert got[0] == got[16] == UNOBSERVED_ERROR
    np.testing.assert_array_equal(score_arrays(bundled, d, g, i, valid, batch_slots=40, precision="fp32"),
                                  np.clip(got, 0, 1))
    # and the padded whole-batch forward the model was trained with (masking, NaN padding zeroed)
    obs = valid.any(1)
    s = bundled.scaler
    with torch.no_grad():
        full = bundled.model(s.apply("descriptors", d[obs]), s.apply("geometry", np.nan_to_num(g[obs])),
                             s.apply("image", np.nan_to_num(i[obs])), torch.from_numpy(valid[obs])).region.numpy()
    assert np.abs(got[obs] - full).max() <= 1e-4


def test_worker_count_does_not_change_the_numbers(bundled):
    d, g, i, valid = _inputs(bundled, [3, 7, 7, 12, 1, 9, 9, 9, 20, 2] * 3, seed=1)
    before = torch.get_num_threads()
    for precision in ("fp32", "bf16"):
        one = raw_scores(bundled, d, g, i, valid, threads=1, batch_slots=30, precision=precision)
        two = raw_scores(bundled, d, g, i, valid, threads=2, batch_slots=30, precision=precision)
        np.testing.assert_array_equal(one, two)
    assert torch.get_num_threads() == before  # the caller's thread setting is restored


BF16_TOLERANCE = 5e-3  # raw ê_r; the bundled model's held-out outputs span 1–135 and move by ≤ 5e-4


@pytest.mark.parametrize("front", [True, False])
def test_bf16_path_agrees_with_the_per_region_forward(bundled, front):
    counts = [0, 1, 2, 3, 5, 8, 10, 10, 10, 11, 17, 32, 32, 1, 4, 10, 0, 24] * 3
    d, g, i, valid = _inputs(bundled, counts, seed=2, front=front)
    ref = _reference(bundled, d, g, i, valid)
    got = raw_scores(bundled, d, g, i, valid, batch_slots=40, precision="bf16")
    fp32 = raw_scores(bundled, d, g, i, valid, batch_slots=40, precision="fp32")
    obs = valid.any(1)
    err = np.abs(got - ref)[obs]
    assert err.max() <= BF16_TOLERANCE
    assert err.max() > np.abs(fp32 - ref)[obs].max()  # it did run in bfloat16 (float32 is ≤ 1e-6 here)
    assert got[0] == got[16] == UNOBSERVED_ERROR
    assert spearman(ref[obs], got[obs]) > 0.999  # the ranking survives (random inputs: many near-ties)


def test_bf16_on_a_cpu_without_native_bfloat16(bundled, monkeypatch):
    d, g, i, valid = _inputs(bundled, [3, 7, 12, 1, 9, 20, 2, 32], seed=3)
    native = raw_scores(bundled, d, g, i, valid, precision="bf16")
    monkeypatch.setattr(inference, "native_bf16", lambda: False)
    assert inference.resolve_precision("auto") == "fp32"
    np.testing.assert_array_equal(raw_scores(bundled, d, g, i, valid),  # auto falls back to float32 exactly
                                  raw_scores(bundled, d, g, i, valid, precision="fp32"))
    emulated = raw_scores(bundled, d, g, i, valid, precision="bf16")  # asked for: torch's own bfloat16 kernels
    assert np.abs(emulated - native).max() <= BF16_TOLERANCE
    assert inference.FlatPredictor(bundled.model, "auto").precision == "fp32"


def test_auto_precision_follows_the_cpu(monkeypatch):
    monkeypatch.setattr(inference, "native_bf16", lambda: True)
    assert inference.resolve_precision("auto") == "bf16"
    assert inference.resolve_precision("fp32") == "fp32" and inference.resolve_precision("bf16") == "bf16"
    with pytest.raises(ValueError, match="precision must be one of auto, bf16, fp32"):
        inference.resolve_precision("fp16")


def test_unknown_precision_is_a_quality_error(bundled):
    d, g, i, valid = _inputs(bundled, [3, 4], seed=4)
    with pytest.raises(QualityError, match="precision must be one of"):
        raw_scores(bundled, d, g, i, valid, precision="int8")


def test_self_attention_matches_sdpa_with_padding_rows():
    torch.manual_seed(0)
    b, v, heads, hd = 5, 7, 4, 8
    qkv = torch.randn(b * v, 3 * heads * hd)
    scale = torch.cat([torch.full((heads * hd,), hd ** -0.5), torch.ones(2 * heads * hd)])  # q pre-scaled
    out = inference._self_attention(qkv * scale, b, v, heads, b * v + 9)
    q, k, val = (t.transpose(1, 2) for t in qkv.view(b, v, 3, heads, hd).unbind(2))
    want = torch.nn.functional.scaled_dot_product_attention(q, k, val).transpose(1, 2).reshape(b * v, heads * hd)
    assert out.shape == (b * v + 9, heads * hd)
    torch.testing.assert_close(out[:b * v], want, atol=1e-6, rtol=1e-5)
    assert torch.equal(out[b * v:], torch.zeros(9, heads * hd))


def test_predict_regions_reads_rows_without_building_the_padded_arrays(bundled):
    from types import SimpleNamespace

    from ofs_mission.quality.association import Association
    from ofs_mission.quality.batching import pack_views

    rng = np.random.default_rng(5)
    n, views = 60, 40
    pairs = sorted({(int(r), int(v)) for r, v in zip(rng.integers(0, n, 700), rng.integers(0, views, 700),
                                                      strict=True)})
    region, view = (np.array(x) for x in zip(*pairs, strict=True))
    m = len(region)
    assoc = Association(region=region, view=view, uv=np.zeros((m, 2)), depth_m=np.ones(m),
                        footprint_px=rng.uniform(3, 30, m), box=np.zeros((m, 4), int), n_regions=n + 2)
    d, g, i, _ = _inputs(bundled, [1] * m, seed=6)
    packed = pack_views(assoc, g[:, 0], i[:, 0], max_views=8)  # some regions have more than 8 views
    desc = _inputs(bundled, [1] * (n + 2), seed=7)[0]
    for precision in ("fp32", "bf16"):
        got = predict_regions(bundled, SimpleNamespace(packed=packed, descriptors=desc), batch_slots=64,
                              precision=precision)
        assert "geometry" not in packed.__dict__ and "image" not in packed.__dict__  # never padded
        want = score_arrays(bundled, desc, packed.geometry, packed.image, packed.valid, batch_slots=64,
                            precision=precision)
        np.testing.assert_array_equal(got, want)
        del packed.__dict__["geometry"], packed.__dict__["image"]
    assert (got[-2:] == UNOBSERVED_ERROR).all() and packed.valid.sum(1).max() == 8


def test_bundled_model_file_round_trips_to_the_same_weights(bundled):
    model, _, _, _ = from_payload(read_checkpoint(BUNDLED))
    for (k, a), (_, b) in zip(model.state_dict().items(), bundled.model.state_dict().items(), strict=True):
        assert torch.equal(a, b), k


def test_vectorised_shape_features_equal_the_region_method():
    from ofs_mission.quality.regions import ConfidenceStats, Region

    eig = np.array([[3.0, 2.0, 1.0], [1.0, 1.0, 1.0], [0.0, 0.0, 0.0], [2.0, -1e-9, -1e-9], [-1.0, -2.0, -3.0]])
    conf = ConfidenceStats(mean=0.5, min=0.1, median=0.5, std=0.1)
    want = [Region(id=str(k), chunk=0, centre_m=(0, 0, 0), normal=(0, 0, 1), eigenvalues_m2=tuple(e), radius_m=1.0,
                   point_count=3, confidence=conf).shape_features() for k, e in enumerate(eig)]
    np.testing.assert_array_equal(_shape_features(eig), np.array(want))
    assert _shape_features(eig)[0].tolist() == [1 / 3, 1 / 3, 1 / 3]


def _tagged_regions():
    x, y = np.meshgrid(np.arange(8.0), np.arange(8.0))
    rs = build_regions(np.column_stack([x.ravel(), y.ravel(), 0.01 * x.ravel() ** 2]), np.linspace(0.2, 0.9, 64))
    rs = replace(rs, regions=tuple(replace(r, extra={"note": "kept"}) if k == 0 else r
                                   for k, r in enumerate(rs.regions)))
    err = np.linspace(0, 1, len(rs))
    return rs, err, np.arange(len(rs)) % 5, np.argsort(-err, kind="stable")


def test_regions_document_equals_the_regions_io_document():
    rs, err, views, rank = _tagged_regions()
    tagged = type(rs)(tuple(replace(r, extra={**r.extra, "predicted_error": float(e), "views": int(c), "rank": int(k)})
                            for r, e, c, k in zip(rs.regions, err, views, rank, strict=True)))
    info = {"model": "m", "n_targets": 3}
    want = regions_io.to_dict(tagged, quality=info)
    got = outputs.regions_document(rs, err, views, rank, quality=info)
    assert got == want
    back = regions_io.from_dict(json.loads(outputs.json_bytes(got)))  # schema-valid, round-trips
    assert back.regions[0].extra["note"] == "kept" and back.regions[-1].extra["rank"] == int(rank[-1])


def test_json_bytes_is_compact_json_and_refuses_non_finite_numbers():
    doc = {"a": [1.5, 2, "null-ish"], "b": {"c": None}}
    data = outputs.json_bytes(doc)
    assert data.endswith(b"\n") and data.count(b"\n") == 1
    assert json.loads(data) == doc == json.loads(strict_json_dumps(doc))
    for bad in (float("nan"), float("inf"), np.float64("nan")):
        with pytest.raises(NonFiniteJSONError):
            outputs.json_bytes({"regions": [{"error": bad}]})
