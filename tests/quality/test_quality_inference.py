"""The fast prediction path gives the bundled model's numbers: flat batched forward against a per-region
reference forward of ``QualityPredictor``, vectorised packing and descriptors, and the compact JSON writers."""

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import torch

from ofs_mission.fileio import NonFiniteJSONError, strict_json_dumps
from ofs_mission.quality import outputs, regions_io
from ofs_mission.quality.batching import _shape_features
from ofs_mission.quality.model_io import UNOBSERVED_ERROR, load_model, raw_scores, score_arrays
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
    got = raw_scores(bundled, d, g, i, valid, batch_slots=40)  # several batches per view count
    assert np.abs(got - ref).max() <= 1e-4
    assert np.ptp(ref[valid.any(1)]) > 0.05  # the check is not on a constant output
    assert got[0] == got[16] == UNOBSERVED_ERROR
    np.testing.assert_array_equal(score_arrays(bundled, d, g, i, valid), np.clip(got, 0, 1))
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
    one = raw_scores(bundled, d, g, i, valid, threads=1, batch_slots=30)
    two = raw_scores(bundled, d, g, i, valid, threads=2, batch_slots=30)
    np.testing.assert_array_equal(one, two)
    assert torch.get_num_threads() == before  # the caller's thread setting is restored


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
