"""The model shipped in the package: loads, is small, has the documented size, and never saw the eval scenes."""

import importlib.util
import re
from importlib import resources
from pathlib import Path

import pytest

from ofs_mission.quality.model import parameter_count
from ofs_mission.quality.model_io import load_model

ROOT = Path(__file__).resolve().parents[2]
MODELS = resources.files("ofs_mission.quality") / "models"
CARD = (MODELS / "MODEL_CARD.md").read_text()


def _card_value(label: str) -> str:
    match = re.search(rf"^- {label}: (.+)$", CARD, re.M)
    assert match, f"MODEL_CARD.md has no '- {label}:' line"
    return match.group(1)


def _seeds(label: str) -> set[int]:
    return {int(s) for s in re.findall(r"\d+", _card_value(label))}


def _eval_module():
    spec = importlib.util.spec_from_file_location("eval_quality", ROOT / "benchmarks" / "eval_quality.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="module")
def bundled():
    return load_model(Path(str(MODELS / "quality.pt")))


def test_bundled_model_is_at_most_5_mb():
    assert (MODELS / "quality.pt").stat().st_size <= 5 * 1024 * 1024


def test_bundled_model_loads_with_the_documented_parameter_count(bundled):
    documented = int(_card_value("Parameters").split()[0].replace(",", ""))
    assert parameter_count(bundled.model) == documented
    assert 1_000_000 <= documented <= 1_400_000  # "about 1.2 M" (issue 14 item 3)


def test_card_training_seeds_are_disjoint_from_the_eval_defaults(bundled):
    ev = _eval_module()
    train = _seeds("Training seeds")
    assert train and train <= set(ev.TRAIN_SEEDS)
    assert train.isdisjoint(ev.EVAL_SEEDS)
    assert _seeds("Evaluation seeds") <= set(ev.EVAL_SEEDS)
    # the checkpoint's own card names its training scenes; none is a default held-out scene
    scenes = set(bundled.card["scenes"])
    assert scenes and all(int(name.rsplit("-", 1)[1]) in train for name in scenes)
    assert not any(name.rsplit("-", 1)[0] in ev.HELDOUT_ONLY_PRESETS for name in scenes)


def test_default_split_keeps_held_out_scenes_and_the_unseen_preset_out_of_training():
    _eval_module()
    import make_quality_dataset as mqd  # on sys.path: eval_quality.py puts benchmarks/ there

    runs = mqd.default_runs()
    train = {r.name for r in runs if r.split == "train"}
    held = {r.name for r in runs if r.split == "heldout"}
    assert len(train) == 8 and len(held) == 4 and not train & held
    assert {r.preset for r in runs if r.split == "train"} == {"block", "campus"}
    assert {r.preset for r in runs if r.split == "heldout"} == {"block", "campus", "lakeside"}
    assert [r.split for r in mqd.parse_scenes("block:11-12;lakeside:21;campus:21")] == [
        "train", "train", "heldout", "heldout"]
