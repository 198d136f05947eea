"""The independent evaluation (benchmarks/eval_reacq.py) on the seeded demo scene: it can say no.

Every method gets at most our image count; a weakened planner (random strips from our own candidates)
must score worse on the held-out measures, and the measures themselves are checked on hand-built views.
"""

import importlib.util
import math
import sys
from pathlib import Path

import numpy as np
import pytest

from ofs_mission.geo.camera import load_camera
from ofs_mission.reacq.synthetic import Box
from ofs_mission.reacq.view_quality import Views

EVAL_SCRIPT = Path(__file__).parents[2] / "benchmarks" / "eval_reacq.py"


@pytest.fixture(scope="module")
def module():
    spec = importlib.util.spec_from_file_location("eval_reacq", EVAL_SCRIPT)
    mod = importlib.util.module_from_spec(spec)
    sys.modules.setdefault("eval_reacq", mod)
    spec.loader.exec_module(mod)
    return mod


@pytest.fixture(scope="module")
def evaluation(module):
    """One run of ``eval_reacq.run_scene`` on demo3, seed 0, at an 80-image budget."""
    return module.run_scene("demo3", 0, load_camera("mini4pro"), budgets=(80,),
                            methods=("ours", "five-direction", "random"))["budgets"][0]["methods"]


def test_every_method_is_scored_at_our_image_count(evaluation):
    ours = evaluation["ours"]["images"]
    assert 60 <= ours <= 80
    for name, m in evaluation.items():
        assert m["images"] <= ours, name  # within the same budget: never more images than ours
        assert m["images"] >= ours - 10, name  # and not far fewer: an equal-count comparison


def test_a_weakened_planner_scores_worse(evaluation):
    ours, rnd = evaluation["ours"], evaluation["random"]
    assert ours["direction_coverage"] > rnd["direction_coverage"] + 0.03
    assert ours["triangulation_coverage"] > rnd["triangulation_coverage"] + 0.1


def test_measures_on_hand_built_views(module):
    """A wall sample facing south seen by three views at 20 m: one head-on, two 20° to either side."""
    mesh = module.MeshScene([Box(-10.0, 0.0, 10.0, 10.0, 20.0)])
    s = module.HeldOut(np.array([[0.0, 0.0, 10.0]]), np.array([[0.0, -1.0, 0.0]]), np.ones(1), np.zeros(1, int))
    az = np.radians([0.0, -20.0, 20.0])
    pos = np.column_stack([20 * np.sin(az), -20 * np.cos(az), np.full(3, 10.0)])
    views = Views.from_poses(pos, np.degrees(-az) % 360.0, 0.0, 0.6, 0.45)
    vis, dirs, dist = module.visibility(views, s, mesh)
    assert vis.tolist() == [[True], [True], [True]] and dist[:, 0] == pytest.approx([20.0] * 3, abs=1e-4)
    m = module.measures(vis, dirs, dist, s)
    assert m["triangulation_coverage"] == 1.0  # 40° between the outer views
    n_dirs = len(module.canonical(np.array([0.0, -1.0, 0.0])))
    # the normal and the two horizontal ring directions (±45°, 25° from the ±20° views); not the three upward
    assert n_dirs == 6 and m["direction_coverage"] == pytest.approx(3 / n_dirs)
    ground = module.HeldOut(np.array([[0.0, -5.0, 0.5]]), np.array([[0.0, 0.0, 1.0]]), np.ones(1), np.zeros(1, int))
    across = Views.from_poses(np.array([[0.0, 30.0, 15.0]]), 180.0, -math.degrees(math.atan2(14.5, 35.0)), 0.6, 0.45)
    assert not module.visibility(across, ground, mesh)[0].any()  # the box is in the way
    elsewhere = module.MeshScene([Box(100.0, 100.0, 110.0, 110.0, 5.0)])
    assert module.visibility(across, ground, elsewhere)[0].all()  # the same view without it
    two = module.measures(vis[:2], dirs[:2], dist[:2], s)
    assert two["triangulation_coverage"] == 0.0  # two views are not a multi-view triangulation
    far = module.measures(vis, dirs, dist * (module.TRIANGULATION_RANGE_M / 19.0), s)
    assert far["triangulation_coverage"] == 0.0 and math.isclose(far["direction_coverage"], m["direction_coverage"])
