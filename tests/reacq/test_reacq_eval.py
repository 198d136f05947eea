"""Issue 6's evaluation target on the seeded demo scene, through the evaluation script's own code.

≥ 40 % fewer images than the five-direction local scan for ≥ 90 % of its target-local stereo support.
"""

import importlib.util
import sys
from pathlib import Path

import pytest

from ofs_mission.geo.camera import load_camera

EVAL_SCRIPT = Path(__file__).parents[2] / "benchmarks" / "eval_reacq.py"


@pytest.fixture(scope="module")
def evaluation():
    """One run of ``eval_reacq.run_scene`` on demo3, seed 0, and its summary."""
    spec = importlib.util.spec_from_file_location("eval_reacq", EVAL_SCRIPT)
    module = importlib.util.module_from_spec(spec)
    sys.modules.setdefault("eval_reacq", module)
    spec.loader.exec_module(module)
    result = module.run_scene("demo3", 0, load_camera("mini4pro"), -45.0)
    return result, module.summarise(result)


def test_fewer_images_than_the_five_direction_scan_for_most_of_its_support(evaluation):
    result, summary = evaluation
    assert summary["fewer_images"] >= 0.4
    assert summary["support_kept"]["best_pair"] >= 0.9 and summary["support_kept"]["directional"] >= 0.9
    assert summary["target_met"]


def test_every_method_improves_on_the_initial_survey_within_the_same_budget(evaluation):
    result, _ = evaluation
    ours, five = result["methods"]["ours"], result["methods"]["five-direction"]
    assert ours["images"] <= 150 < five["images"]
    assert result["methods"]["nearest-view"]["images"] <= ours["images"]  # the baseline gets at most our budget
    for method in result["methods"].values():
        assert method["best_pair"] > result["initial"]["best_pair"]
