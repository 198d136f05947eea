"""``ofs quality dataset → train → eval`` and ``predict`` on a real tiny run; bad input exits 2 and writes nothing."""

import json

import numpy as np
import pytest
import torch

from ofs_mission.cli import main
from ofs_mission.quality import predict as predict_mod
from ofs_mission.quality.dataset_dir import load_dataset
from ofs_mission.quality.errors import QualityError
from ofs_mission.quality.eval_run import ablation_groups, scored_mask
from ofs_mission.quality.metrics import recall_at, spearman
from ofs_mission.quality.model_io import load_model, score_arrays
from ofs_mission.quality.predict import OUTPUT_NAMES, predict_quality
from ofs_mission.quality.regions_io import load_regions
from ofs_mission.quality.training import read_checkpoint
from ofs_mission.reacq.targets import TargetSet, load_targets

TRAIN = ["--epochs", "1", "--width", "32", "--seed", "1", "--batch-size", "256"]


@pytest.fixture(scope="module")
def small_model(tiny_ds):
    path = tiny_ds.parent / "model.pt"
    assert main(["quality", "train", str(tiny_ds), "-o", str(path), *TRAIN]) == 0
    return path


def test_dataset_index_lists_the_run(tiny_ds, tiny_run):
    doc = json.loads((tiny_ds / "dataset.json").read_text())
    assert doc["schema"] == "ofs.quality-dataset/1" and [s["name"] for s in doc["scenes"]] == [tiny_run.name]
    (scene,) = load_dataset(tiny_ds)
    entry = doc["scenes"][0]
    assert len(scene.regions) == entry["regions"] and len(scene.sparse.r_drop) == entry["sparse_regions"] > 0
    assert [v["variant"] for v in entry["sparse"]][:2] == ["random", "direction"]


def test_training_is_deterministic_and_resumable_file_is_removed(tiny_ds, small_model, tmp_path, capsys):
    again = tmp_path / "again.pt"
    assert main(["quality", "train", str(tiny_ds), "-o", str(again), *TRAIN]) == 0
    assert "parameters" in capsys.readouterr().out
    a, b = read_checkpoint(small_model), read_checkpoint(again)
    for k in a["state"]:
        assert torch.equal(a["state"][k], b["state"][k]), k
    assert a["card"]["history"] == b["card"]["history"]
    assert a["columns"]["geometry"][0] == "dir_t1" and a["card"]["max_views"] == 32
    assert not (tmp_path / "again.pt.ckpt").exists()


def test_eval_reports_ours_every_baseline_and_the_ablation(tiny_ds, small_model, tmp_path):
    out = tmp_path / "eval.json"
    assert main(["quality", "eval", str(small_model), str(tiny_ds), "-o", str(out)]) == 0
    doc = json.loads(out.read_text())
    assert doc["precision"] in ("bf16", "fp32")  # auto: what this CPU has
    assert set(doc["mean"]) == {"ours", "confidence-only", "coverage", "sfm-support", "swiftmap", "random"}
    assert all(0 <= m["recall"] <= 1 and -1 <= m["spearman"] <= 1 for m in doc["mean"].values())
    assert [r["removed"] for r in doc["ablation"]["mean"]] == [
        "none", "+ image", "+ backbone confidence", "+ relative camera geometry"]
    assert doc["ablation"]["mean"][0]["recall"] == pytest.approx(doc["mean"]["ours"]["recall"])
    # the last row has every ablated column at its training mean, all at once (cumulative), scored by the model
    model, (scene,) = load_model(small_model), load_dataset(tiny_ds)
    mask = scored_mask(scene)
    arrays = {"descriptors": scene.descriptors[mask].copy(), "geometry": scene.geometry[mask].copy(),
              "image": scene.image[mask].copy()}
    for _, group in ablation_groups():
        for which, cols in group.items():
            arrays[which][..., cols] = np.asarray(model.scaler.stats[which][0], np.float32)[cols]
    ablated = score_arrays(model, arrays["descriptors"], arrays["geometry"], arrays["image"], scene.valid[mask])
    true = scene.region_log10_mse[mask].astype(float)
    assert doc["ablation"]["mean"][-1]["spearman"] == pytest.approx(spearman(true, ablated))
    assert doc["ablation"]["mean"][-1]["recall"] == pytest.approx(recall_at(true, ablated))
    assert doc["ablation"]["mean"][1]["spearman"] != doc["ablation"]["mean"][0]["spearman"]  # the image inputs count
    fp32 = tmp_path / "eval32.json"
    assert main(["quality", "eval", str(small_model), str(tiny_ds), "--precision", "fp32", "-o", str(fp32)]) == 0
    doc32 = json.loads(fp32.read_text())
    assert doc32["precision"] == "fp32"
    assert abs(doc32["mean"]["ours"]["spearman"] - doc["mean"]["ours"]["spearman"]) < 0.01


def test_predict_writes_four_files_that_the_planner_reads(tiny_run, small_model, tmp_path):
    out = tmp_path / "pred"
    r = predict_quality(tiny_run / "geometry", tiny_run / "captures", out, model_path=small_model, n_targets=10)
    assert sorted(p.name for p in out.iterdir()) == sorted(OUTPUT_NAMES.values())
    assert r.regions == len(r.errors) > 100 and ((r.errors >= 0) & (r.errors <= 1)).all()
    assert {"regions", "association", "image features", "model", "write"} <= set(r.timings)
    targets = load_targets(r.paths["targets"])
    assert len(targets.regions) == r.regions
    assert TargetSet.from_dict(r.targets, validate=False) == targets  # the document handed on is the file's
    assert TargetSet.from_dict(r.targets, validate=False).to_dict() == targets.to_dict()
    np.testing.assert_allclose(targets.arrays()["error"], r.errors, atol=1e-12)
    regions = load_regions(r.paths["regions_json"])
    np.testing.assert_allclose([x.extra["predicted_error"] for x in regions.regions], r.errors, atol=1e-12)
    assert sorted(x.extra["rank"] for x in regions.regions) == list(range(r.regions))
    head = r.paths["regions_ply"].read_bytes()[:400].decode("ascii", "replace")
    assert f"element vertex {r.regions}\n" in head
    assert r.paths["map_png"].read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    again = predict_quality(tiny_run / "geometry", tiny_run / "captures", tmp_path / "p2", model_path=small_model)
    np.testing.assert_array_equal(again.errors, r.errors)


def test_predict_precision_option_fp32_and_bf16_give_the_same_files(tiny_run, small_model, tmp_path, capsys):
    base = ["quality", "predict", str(tiny_run / "geometry"), "--captures", str(tiny_run / "captures"),
            "--model", str(small_model), "--json"]
    docs = {}
    for precision in ("fp32", "bf16"):
        out = tmp_path / precision
        assert main([*base, "--precision", precision, "-o", str(out)]) == 0
        assert json.loads(capsys.readouterr().out)["precision"] == precision
        docs[precision] = (json.loads((out / OUTPUT_NAMES["regions_json"]).read_text()),
                           json.loads((out / OUTPUT_NAMES["targets"]).read_text()))
        assert sorted(p.name for p in out.iterdir()) == sorted(OUTPUT_NAMES.values())
    (r32, t32), (r16, t16) = docs["fp32"], docs["bf16"]
    assert r32["quality"]["precision"] == "fp32" and t16["quality"]["precision"] == "bf16"
    for a, b in ((r32, r16), (t32, t16)):  # same structure: keys, region ids and order
        assert a.keys() == b.keys() and len(a["regions"]) == len(b["regions"])
        assert [(x["id"], sorted(x)) for x in a["regions"]] == [(y["id"], sorted(y)) for y in b["regions"]]
    e32, e16 = (np.array([x["error"] for x in t["regions"]]) for t in (t32, t16))
    assert np.abs(e32 - e16).max() <= 5e-3 and np.abs(e32 - e16).max() > 0  # bf16 ran, within tolerance
    assert spearman(e32, e16) > 0.99


def test_predict_refuses_an_unknown_precision(tiny_run, small_model, tmp_path, capsys):
    out = tmp_path / "out"
    code = main(["quality", "predict", str(tiny_run / "geometry"), "--captures", str(tiny_run / "captures"),
                 "--model", str(small_model), "--precision", "fp16", "-o", str(out)])
    err = capsys.readouterr().err.strip()
    assert code == 2 and not out.exists()
    assert err.startswith("error: ") and "\n" not in err and "fp16" in err
    with pytest.raises(QualityError, match="precision must be one of auto, bf16, fp32"):
        predict_quality(tiny_run / "geometry", tiny_run / "captures", out, model_path=small_model, precision="fp16")
    assert not out.exists()


def test_missing_bundled_model_is_refused(tiny_run, tmp_path, monkeypatch, capsys):
    class NoModels:
        @staticmethod
        def files(_package):
            return tmp_path

    monkeypatch.setattr(predict_mod, "resources", NoModels)
    out = tmp_path / "out"
    code = main(["quality", "predict", str(tiny_run / "geometry"), "--captures", str(tiny_run / "captures"),
                 "-o", str(out)])
    assert code == 2 and not out.exists()
    assert capsys.readouterr().err.strip() == "error: no bundled quality model; pass --model PATH"


@pytest.mark.parametrize("case", ["dataset-not-a-run", "train-no-dataset", "eval-bad-model", "predict-no-geometry",
                                  "predict-missing-model"])
def test_bad_input_is_one_line_exit_2_and_writes_nothing(case, tiny_run, small_model, tmp_path, capsys):
    empty = tmp_path / "empty"
    empty.mkdir()
    out = tmp_path / "out"
    bad_model = tmp_path / "bad.pt"
    bad_model.write_bytes(b"not a model")
    args = {
        "dataset-not-a-run": ["quality", "dataset", str(empty), "-o", str(out)],
        "train-no-dataset": ["quality", "train", str(empty), "-o", str(out / "m.pt")],
        "eval-bad-model": ["quality", "eval", str(bad_model), str(empty)],
        "predict-no-geometry": ["quality", "predict", str(empty), "--captures", str(tiny_run / "captures"),
                                "--model", str(small_model), "-o", str(out)],
        "predict-missing-model": ["quality", "predict", str(tiny_run / "geometry"), "--captures",
                                  str(tiny_run / "captures"), "--model", str(tmp_path / "nope.pt"), "-o", str(out)],
    }[case]
    assert main(args) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("error: ") and "\n" not in err and "Traceback" not in err
    assert not out.exists()
    expected = {"dataset-not-a-run": "not a run directory", "train-no-dataset": "not a quality dataset",
                "eval-bad-model": "not a quality model checkpoint", "predict-no-geometry": "geometry.json: missing",
                "predict-missing-model": "no such file"}[case]
    assert expected in err


def test_resumed_training_equals_a_straight_run_and_max_views_reaches_predict(tiny_ds, tmp_path):
    from ofs_mission.quality.fit import FitConfig, fit_model
    from ofs_mission.quality.model_io import load_model

    scenes = load_dataset(tiny_ds)
    size = {"d_model": 16, "ff_dim": 32, "fusion_dim": 16}
    straight = fit_model(scenes, tmp_path / "a.pt", FitConfig(epochs=2, batch_size=256, max_views=4),
                         model_kwargs=size)
    resume = tmp_path / "b.pt.ckpt"
    fit_model(scenes, tmp_path / "b.pt", FitConfig(epochs=1, batch_size=256, max_views=4), model_kwargs=size,
              resume_path=resume)
    resumed = fit_model(scenes, tmp_path / "b.pt", FitConfig(epochs=2, batch_size=256, max_views=4),
                        model_kwargs=size, resume_path=resume)
    assert resumed["history"] == straight["history"] and len(straight["history"]) == 2
    a, b = read_checkpoint(tmp_path / "a.pt"), read_checkpoint(tmp_path / "b.pt")
    assert all(torch.equal(a["state"][k], b["state"][k]) for k in a["state"])
    assert load_model(tmp_path / "a.pt").max_views == 4
